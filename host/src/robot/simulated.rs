//! A robot in the simulator: its servo map's servos, each mounted on its joint of the robot's
//! rigid-body dynamics, resting at the description's zero pose (clamped into the ranges).

use conductor_sim::{
    ArmDynamics, DynamicsError, Mount, SimError, Simulation, VirtualBus, VirtualServo,
};
use firmware_shared::dynamixel::control_table::Model;
use firmware_shared::dynamixel::units::Ticks;

use crate::robot::bundled::Robot;

/// Why a robot cannot be simulated.
#[derive(Debug, thiserror::Error)]
pub enum SimulatedRobotError {
    /// No servo map to say which servo drives which joint.
    #[error("{0}: no servo map (NAME.servos.toml beside the description) to mount servos on")]
    NoServoMap(String),
    /// A servo map entry names a joint or model the simulator does not know.
    #[error("{origin}: {message}")]
    ServoMap {
        /// The robot.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// The dynamics cannot be set up.
    #[error("{origin}")]
    Dynamics {
        /// The robot.
        origin: String,
        /// Why.
        source: DynamicsError,
    },
    /// The servos cannot be mounted.
    #[error("{origin}")]
    Mount {
        /// The robot.
        origin: String,
        /// Why.
        source: SimError,
    },
}

/// The robot's servos on its simulated body, at rest.
pub fn simulate(robot: &Robot) -> Result<Simulation, SimulatedRobotError> {
    let origin = robot.origin.clone();
    let map = robot
        .servos
        .as_ref()
        .ok_or_else(|| SimulatedRobotError::NoServoMap(origin.clone()))?;
    let mut dynamics =
        ArmDynamics::new(robot.model.clone()).map_err(|source| SimulatedRobotError::Dynamics {
            origin: origin.clone(),
            source,
        })?;
    let q = robot.model.rest_pose_rad();
    let zeros = vec![0.0; q.len()];
    dynamics
        .set_state(&q, &zeros)
        .map_err(|source| SimulatedRobotError::Dynamics {
            origin: origin.clone(),
            source,
        })?;
    let mut servos = Vec::new();
    let mut mounts = Vec::new();
    for joint in map.joints() {
        let bad = |message: String| SimulatedRobotError::ServoMap {
            origin: origin.clone(),
            message,
        };
        let model = Model::by_name(&joint.model).ok_or_else(|| {
            bad(format!(
                "joint {}: unknown servo model {}",
                joint.name, joint.model
            ))
        })?;
        let index = robot
            .model
            .hinge_index(&joint.name)
            .ok_or_else(|| bad(format!("joint {} is not in the description", joint.name)))?;
        servos.push(VirtualServo::new(model, joint.id, Ticks(2048)));
        mounts.push(Mount {
            servo_id: joint.id,
            joint: index,
            offset_rad: f64::from(joint.offset_deg.to_radians()),
            direction: f64::from(joint.direction),
        });
    }
    Simulation::with_arm(VirtualBus::new(servos), dynamics, &mounts)
        .map_err(|source| SimulatedRobotError::Mount { origin, source })
}
