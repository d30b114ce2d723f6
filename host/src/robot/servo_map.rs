//! A starting servo map for any robot (`conductor robot servos FILE`): one servo per joint that
//! conducting moves (the arms and the head of the retarget map; every joint on request), IDs in
//! the description's tree order, one servo model, each joint's range centred on the servo's
//! travel, directions from the joint axes, speed limits from the description and the servo.
//! A starting point to check against the real robot, not its wiring.

use conductor_kinematics::RobotModel;
use firmware_shared::dynamixel::control_table::Model;

use crate::servo::{LimiterSettings, MAX_JOINTS, ServoConfig, ServoJoint};

/// The range a joint gets when the description gives none, degrees either side of zero.
pub const UNLIMITED_RANGE_DEG: f32 = 150.0;
/// The widest range a servo's one turn holds with a margin at both ends, degrees.
pub const WIDEST_RANGE_DEG: f32 = 350.0;
/// Acceleration limit of the arms' joints (conducting strokes of up to 3 Hz keep their shape),
/// deg/s², and of every other joint.
pub const ARM_ACCELERATION_DEG_S2: f32 = 6000.0;
/// See [`ARM_ACCELERATION_DEG_S2`].
pub const OTHER_ACCELERATION_DEG_S2: f32 = 1500.0;
/// Part of the servo's no-load speed a joint may use.
const SPEED_FRACTION: f32 = 0.8;

/// A generated servo map and what to check in it.
#[derive(Clone, Debug)]
pub struct StartingServoMap {
    /// The map.
    pub config: ServoConfig,
    /// One line per thing to check on the real robot.
    pub notes: Vec<String>,
}

/// Why no servo map can be made.
#[derive(Debug, thiserror::Error)]
pub enum StartingServoMapError {
    /// More joints than the control loop drives.
    #[error(
        "robot {robot:?} has {joints} joints, more than the {MAX_JOINTS} one servo chain drives"
    )]
    TooManyJoints {
        /// The robot.
        robot: String,
        /// Its joints.
        joints: usize,
    },
    /// No joints at all.
    #[error("robot {0:?}: no joints to put servos on")]
    NoJoints(String),
}

/// The starting servo map of `model` with `servo` on each joint of `servoed` (joint indices;
/// IDs follow the description's order); those in `arm_joints` get the arms' acceleration
/// limit.
pub fn starting_servo_map(
    model: &RobotModel,
    servoed: &[usize],
    arm_joints: &[usize],
    servo: &'static Model,
) -> Result<StartingServoMap, StartingServoMapError> {
    if servoed.is_empty() {
        return Err(StartingServoMapError::NoJoints(model.name.clone()));
    }
    if servoed.len() > MAX_JOINTS {
        return Err(StartingServoMapError::TooManyJoints {
            robot: model.name.clone(),
            joints: servoed.len(),
        });
    }
    let mut poses = Vec::new();
    model.forward(&model.rest_pose_rad(), &mut poses);
    let servo_speed_deg_s = SPEED_FRACTION * servo.no_load_speed_rad_s().to_degrees();
    let mut notes = Vec::new();
    let mut unlimited = Vec::new();
    let mut stronger = Vec::new();
    let mut joints = Vec::new();
    let mut order = servoed.to_vec();
    order.sort_unstable();
    order.dedup();
    for (id, &index) in order.iter().enumerate() {
        let hinge = &model.hinges[index];
        let (mut min_deg, mut max_deg) = match hinge.range_rad {
            Some((low, high)) => (low.to_degrees() as f32, high.to_degrees() as f32),
            None => {
                unlimited.push(hinge.name.as_str());
                (-UNLIMITED_RANGE_DEG, UNLIMITED_RANGE_DEG)
            }
        };
        let mid = 0.5 * (min_deg + max_deg);
        if max_deg - min_deg > WIDEST_RANGE_DEG {
            notes.push(format!(
                "{}: its range {min_deg:.0}…{max_deg:.0}° is more than a servo's turn holds; \
                 narrowed to {WIDEST_RANGE_DEG:.0}° about its middle",
                hinge.name
            ));
            min_deg = mid - 0.5 * WIDEST_RANGE_DEG;
            max_deg = mid + 0.5 * WIDEST_RANGE_DEG;
        }
        // The servo turns positive about the world axis the joint's axis mostly points along,
        // so that mirrored joints of the two sides get mirrored servos.
        let axis = poses[hinge.body].rotation * hinge.axis.into_inner();
        let dominant = axis.iamax();
        let direction: i8 = if axis[dominant] < 0.0 { -1 } else { 1 };
        let velocity = hinge.max_velocity_rad_s.map_or(servo_speed_deg_s, |v| {
            (v.to_degrees() as f32).min(servo_speed_deg_s)
        });
        if let Some(torque) = hinge.max_torque_nm
            && torque > f64::from(servo.stall_torque_nm)
        {
            stronger.push(format!("{} {torque:.1}", hinge.name));
        }
        joints.push(ServoJoint {
            name: hinge.name.clone(),
            id: (id + 1) as u8,
            model: servo.name.to_string(),
            offset_deg: -f32::from(direction) * mid,
            direction,
            min_deg,
            max_deg,
            max_velocity_deg_s: Some(velocity),
            max_acceleration_deg_s2: if arm_joints.contains(&index) {
                ARM_ACCELERATION_DEG_S2
            } else {
                OTHER_ACCELERATION_DEG_S2
            },
            profile_velocity_deg_s: None,
            profile_acceleration_deg_s2: None,
        });
    }
    if !stronger.is_empty() {
        notes.push(format!(
            "the description's actuators are stronger than the {}'s {:.1} N·m stall torque \
             (N·m): {}; choose a stronger servo (--servo) or expect the joints to sag",
            servo.name,
            servo.stall_torque_nm,
            stronger.join(", ")
        ));
    }
    if !unlimited.is_empty() {
        notes.insert(
            0,
            format!(
                "the description gives no range for {}: ±{UNLIMITED_RANGE_DEG:.0}° chosen, which \
                 keeps the servos inside one turn but does not know the robot's body; narrow them \
                 before torque goes on a real robot",
                unlimited.join(", ")
            ),
        );
    }
    Ok(StartingServoMap {
        config: ServoConfig {
            baud: 1_000_000,
            limiter: LimiterSettings::default(),
            joints,
        },
        notes,
    })
}

impl StartingServoMap {
    /// The map as TOML with `header` and the notes as comments.
    pub fn to_toml(&self, header: &str) -> String {
        let mut out = String::new();
        for line in header.lines() {
            out.push_str(&format!("# {line}\n"));
        }
        for note in &self.notes {
            out.push_str(&format!("# check: {note}\n"));
        }
        out.push_str(&toml::to_string(&self.config).unwrap_or_default());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::ServoMap;

    #[test]
    fn the_bundled_robot_gets_a_map_the_servo_map_checks_accept() {
        let robot = crate::robot::find("conductor").expect("bundled");
        let xm = Model::by_name("XM430-W210").expect("known");
        let all: Vec<usize> = (0..robot.model.dof()).collect();
        let map = starting_servo_map(&robot.model, &all, &[0, 1, 2, 3], xm).expect("map");
        let text = map.to_toml("test");
        let parsed = ServoMap::parse(&text, std::path::Path::new("generated.toml")).expect("valid");
        assert_eq!(parsed.config.joints.len(), robot.model.dof());
        let given = robot.servos.expect("bundled map");
        for (generated, bundled) in parsed.config.joints.iter().zip(given.config.joints.iter()) {
            // The same IDs, ranges and centring as the hand-written map.
            assert_eq!(generated.name, bundled.name);
            assert_eq!(generated.id, bundled.id);
            assert!(
                (generated.min_deg - bundled.min_deg).abs() < 0.01,
                "{}",
                generated.name
            );
            assert!(
                (generated.max_deg - bundled.max_deg).abs() < 0.01,
                "{}",
                generated.name
            );
            let mid = 0.5 * (generated.min_deg + generated.max_deg);
            assert!((generated.offset_deg + f32::from(generated.direction) * mid).abs() < 1e-3);
        }
        // Mirrored shoulders turn opposite ways about the world's y.
        let direction = |name: &str| {
            parsed
                .config
                .joints
                .iter()
                .find(|j| j.name == name)
                .expect("joint")
                .direction
        };
        assert_eq!(
            direction("right_shoulder_roll"),
            -direction("left_shoulder_roll")
        );
    }
}
