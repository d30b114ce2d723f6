//! A robot in the simulator: its servo map's servos, each mounted on its joint of the robot's
//! rigid-body dynamics, resting at the description's zero pose (clamped into the ranges).
//!
//! Joints without a servo in the map are locked at their rest angle (a conducting robot's
//! legs and waist stand still; nothing would hold them up). A servo is part of the robot's
//! dynamics: where a description gives a servoed joint no armature (it models the links, not
//! the motors), the joint gets the servo's rotor inertia through its gearbox; and the physics
//! steps at most 1 ms, the servos' own control period (a description's 2 ms step would run
//! their position loop at half its rate).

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

/// The XM430-W210's rotor inertia through its 212.6:1 gearbox, kg·m² (the bundled robots'
/// armature), and its no-load speed, rpm: another model's reflected inertia is taken as this
/// scaled by the square of the speed ratio (the same motor behind a different gear).
const XM430_W210_ARMATURE_KG_M2: f64 = 0.002;
const XM430_W210_NO_LOAD_RPM: f64 = 77.0;
/// The servos' control period, s: the longest physics step.
const SERVO_PERIOD_S: f64 = 0.001;

/// The reflected rotor inertia of `model`, kg·m².
pub fn servo_armature_kg_m2(model: &Model) -> f64 {
    let ratio = XM430_W210_NO_LOAD_RPM / f64::from(model.no_load_speed_rpm);
    XM430_W210_ARMATURE_KG_M2 * ratio * ratio
}

/// The robot's servos on its simulated body, at rest.
pub fn simulate(robot: &Robot) -> Result<Simulation, SimulatedRobotError> {
    let origin = robot.origin.clone();
    let map = robot
        .servos
        .as_ref()
        .ok_or_else(|| SimulatedRobotError::NoServoMap(origin.clone()))?;
    let rest = robot.model.rest_pose_rad();
    let unservoed: Vec<usize> = (0..robot.model.dof())
        .filter(|&h| map.joint_index(&robot.model.hinges[h].name).is_none())
        .collect();
    let mut body = robot.model.with_locked(&unservoed, &rest);
    body.physics.timestep_s = body.physics.timestep_s.min(SERVO_PERIOD_S);
    for joint in map.joints() {
        if let (Some(h), Some(model)) =
            (body.hinge_index(&joint.name), Model::by_name(&joint.model))
            && body.hinges[h].dynamics.armature_kg_m2 == 0.0
        {
            body.hinges[h].dynamics.armature_kg_m2 = servo_armature_kg_m2(model);
        }
    }
    let mut dynamics = ArmDynamics::new(body).map_err(|source| SimulatedRobotError::Dynamics {
        origin: origin.clone(),
        source,
    })?;
    let q = dynamics.model().rest_pose_rad();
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
        let index = dynamics
            .model()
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
