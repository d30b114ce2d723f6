//! The servo map of a robot: which servo drives which joint, and the joint's limits.
//!
//! ```toml
//! baud = 1000000            # bits per second (default 1 Mbps)
//!
//! [limiter]                 # optional
//! mode = "preserve-beat"    # or "delay"
//!
//! [[joint]]
//! name = "right_elbow"
//! id = 4
//! model = "XM430-W210"
//! offset_deg = 0.0          # servo angle (0 at its centre, tick 2048) where the joint is at 0
//! direction = -1            # +1: joint and servo turn the same way
//! min_deg = -5.0            # joint range
//! max_deg = 140.0
//! max_velocity_deg_s = 270.0          # optional: 80 % of the model's no-load speed
//! max_acceleration_deg_s2 = 2000.0
//! profile_velocity_deg_s = 200.0      # optional: the servo's own profile (default: the maxima)
//! profile_acceleration_deg_s2 = 1500.0
//! ```
//!
//! The limiter enforces the maxima on every command; the servo's profile velocity and
//! acceleration are a second, independent bound inside the servo.
//!
//! Servo angle = `offset_deg + direction · joint angle`; the joint's whole range must map into
//! the servo's 0–4095 ticks.

use std::path::{Path, PathBuf};

use firmware_shared::dynamixel::MAX_SERVO_ID;
use firmware_shared::dynamixel::control_table::Model;
use firmware_shared::dynamixel::units::{TICKS_PER_TURN, Ticks};
use firmware_shared::safety::{JointLimits, LimiterMode};

/// Part of the model's no-load speed allowed when the file gives no velocity limit.
const DEFAULT_SPEED_FRACTION: f32 = 0.8;

fn default_baud() -> u32 {
    1_000_000
}

fn default_direction() -> i8 {
    1
}

/// The servo models a map may name, comma-separated (for messages).
pub fn known_models() -> String {
    firmware_shared::dynamixel::control_table::MODELS
        .iter()
        .map(|m| m.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// How the limiter meets its bounds (see [`LimiterMode`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimiterModeName {
    /// Shrink too-fast strokes, keep their timing.
    #[default]
    PreserveBeat,
    /// Keep the amplitude, arrive late.
    Delay,
}

/// The `[limiter]` table.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LimiterSettings {
    /// The mode.
    #[serde(default)]
    pub mode: LimiterModeName,
}

impl LimiterSettings {
    /// The limiter's mode.
    pub fn mode(&self) -> LimiterMode {
        match self.mode {
            LimiterModeName::PreserveBeat => LimiterMode::preserve_beat(),
            LimiterModeName::Delay => LimiterMode::Delay,
        }
    }
}

/// One `[[joint]]`: a servo and the joint it drives.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServoJoint {
    /// The joint's name.
    pub name: String,
    /// The servo's ID.
    pub id: u8,
    /// The servo model, e.g. `XM430-W210`.
    pub model: String,
    /// Servo angle at the joint's zero, degrees.
    #[serde(default)]
    pub offset_deg: f32,
    /// +1 or −1.
    #[serde(default = "default_direction")]
    pub direction: i8,
    /// Lowest joint angle, degrees.
    pub min_deg: f32,
    /// Highest joint angle, degrees.
    pub max_deg: f32,
    /// Largest joint speed, degrees per second.
    pub max_velocity_deg_s: Option<f32>,
    /// Largest joint acceleration, degrees per second squared.
    pub max_acceleration_deg_s2: f32,
    /// The servo's Profile Velocity, degrees per second (default: `max_velocity_deg_s`).
    pub profile_velocity_deg_s: Option<f32>,
    /// The servo's Profile Acceleration, degrees per second squared (default:
    /// `max_acceleration_deg_s2`).
    pub profile_acceleration_deg_s2: Option<f32>,
}

/// A robot's servos.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// Baud rate of the bus.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The limiter.
    #[serde(default)]
    pub limiter: LimiterSettings,
    /// The joints, in the robot's joint order.
    #[serde(rename = "joint")]
    pub joints: Vec<ServoJoint>,
}

/// A servo map that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid servo map.
    #[error("{}: {message}", origin.display())]
    Parse {
        /// The file.
        origin: PathBuf,
        /// The TOML parser's message, with line and column.
        message: String,
    },
    /// A joint's entry is wrong.
    #[error("{}: joint {joint:?}: {message}", origin.display())]
    Joint {
        /// The file.
        origin: PathBuf,
        /// The joint.
        joint: String,
        /// What is wrong.
        message: String,
    },
}

/// A checked servo map: every joint's model known, IDs unique, limits enforceable and inside
/// the servo's travel.
#[derive(Clone, Debug)]
pub struct ServoMap {
    /// The configuration as read.
    pub config: ServoConfig,
    /// Each joint's servo model.
    pub models: Vec<&'static Model>,
    /// Each joint's limits, radians.
    pub limits: Vec<JointLimits>,
}

impl ServoMap {
    /// Reads and checks a servo map file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and checks a servo map; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let config: ServoConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        let joint_error = |joint: &ServoJoint, message: String| ConfigError::Joint {
            origin: origin.to_path_buf(),
            joint: joint.name.clone(),
            message,
        };
        if config.joints.is_empty() {
            return Err(ConfigError::Parse {
                origin: origin.to_path_buf(),
                message: "no [[joint]] entries".into(),
            });
        }
        let mut models = Vec::new();
        let mut limits = Vec::new();
        for (i, joint) in config.joints.iter().enumerate() {
            if joint.id > MAX_SERVO_ID {
                return Err(joint_error(
                    joint,
                    format!("ID {} is above {MAX_SERVO_ID}", joint.id),
                ));
            }
            if let Some(other) = config.joints[..i].iter().find(|j| j.id == joint.id) {
                return Err(joint_error(
                    joint,
                    format!("ID {} is also joint {:?}'s", joint.id, other.name),
                ));
            }
            if let Some(other) = config.joints[..i].iter().find(|j| j.name == joint.name) {
                return Err(joint_error(
                    joint,
                    format!("name used twice (also ID {})", other.id),
                ));
            }
            if joint.direction != 1 && joint.direction != -1 {
                return Err(joint_error(
                    joint,
                    format!("direction {} is neither 1 nor -1", joint.direction),
                ));
            }
            let model = Model::by_name(&joint.model).ok_or_else(|| {
                joint_error(
                    joint,
                    format!(
                        "unknown model {:?} (known: {})",
                        joint.model,
                        known_models()
                    ),
                )
            })?;
            let max_velocity_deg_s = joint
                .max_velocity_deg_s
                .unwrap_or(DEFAULT_SPEED_FRACTION * model.no_load_speed_rad_s().to_degrees());
            let l = JointLimits {
                min_rad: joint.min_deg.to_radians(),
                max_rad: joint.max_deg.to_radians(),
                max_velocity_rad_s: max_velocity_deg_s.to_radians(),
                max_acceleration_rad_s2: joint.max_acceleration_deg_s2.to_radians(),
            };
            l.validate()
                .map_err(|e| joint_error(joint, e.to_string()))?;
            if max_velocity_deg_s > model.no_load_speed_rad_s().to_degrees() {
                return Err(joint_error(
                    joint,
                    format!(
                        "max_velocity_deg_s {max_velocity_deg_s} is above the {}'s no-load speed of {:.0} deg/s",
                        model.name,
                        model.no_load_speed_rad_s().to_degrees()
                    ),
                ));
            }
            for end in [joint.min_deg, joint.max_deg] {
                let ticks = servo_ticks(joint, end.to_radians());
                if !(0..TICKS_PER_TURN).contains(&ticks.0) {
                    return Err(joint_error(
                        joint,
                        format!(
                            "joint angle {end} deg maps to servo tick {}, outside 0–4095",
                            ticks.0
                        ),
                    ));
                }
            }
            for (name, value, max) in [
                (
                    "profile_velocity_deg_s",
                    joint.profile_velocity_deg_s,
                    max_velocity_deg_s,
                ),
                (
                    "profile_acceleration_deg_s2",
                    joint.profile_acceleration_deg_s2,
                    joint.max_acceleration_deg_s2,
                ),
            ] {
                if let Some(v) = value
                    && !(v > 0.0 && v <= max)
                {
                    return Err(joint_error(
                        joint,
                        format!("{name} {v} must be above 0 and at most {max}"),
                    ));
                }
            }
            models.push(model);
            limits.push(l);
        }
        Ok(Self {
            config,
            models,
            limits,
        })
    }

    /// The servo profile of joint `index`: (velocity rad/s, acceleration rad/s²).
    pub fn profile(&self, index: usize) -> (f32, f32) {
        let joint = &self.config.joints[index];
        let limits = &self.limits[index];
        (
            joint
                .profile_velocity_deg_s
                .map_or(limits.max_velocity_rad_s, f32::to_radians),
            joint
                .profile_acceleration_deg_s2
                .map_or(limits.max_acceleration_rad_s2, f32::to_radians),
        )
    }

    /// The servos' limits for each joint of `model` (`None` for a joint without a servo), in
    /// the range both the model and the servo allow: what the retargeter plans within.
    pub fn motion_limits(
        &self,
        model: &conductor_kinematics::RobotModel,
    ) -> Vec<Option<JointLimits>> {
        let mut per_hinge = vec![None; model.dof()];
        for (joint, limits) in self.joints().iter().zip(&self.limits) {
            let Some(h) = model.hinge_index(&joint.name) else {
                continue;
            };
            let (min_rad, max_rad) = model.hinges[h].range_rad.map_or(
                (limits.min_rad, limits.max_rad),
                |(low, high)| {
                    (
                        limits.min_rad.max(low as f32),
                        limits.max_rad.min(high as f32),
                    )
                },
            );
            if min_rad < max_rad {
                per_hinge[h] = Some(JointLimits {
                    min_rad,
                    max_rad,
                    ..*limits
                });
            }
        }
        per_hinge
    }

    /// The joints.
    pub fn joints(&self) -> &[ServoJoint] {
        &self.config.joints
    }

    /// The servo IDs in joint order.
    pub fn ids(&self) -> Vec<u8> {
        self.config.joints.iter().map(|j| j.id).collect()
    }

    /// The index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.config.joints.iter().position(|j| j.name == name)
    }

    /// Servo ticks for joint `index` at `angle_rad`.
    pub fn to_ticks(&self, index: usize, angle_rad: f32) -> Ticks {
        servo_ticks(&self.config.joints[index], angle_rad)
    }

    /// Joint angle, rad, of joint `index` when its servo reads `ticks`.
    pub fn to_joint_rad(&self, index: usize, ticks: Ticks) -> f32 {
        let joint = &self.config.joints[index];
        (ticks.to_rad() - joint.offset_deg.to_radians()) * f32::from(joint.direction)
    }

    /// The joint range of `index` in servo ticks, (low, high).
    pub fn tick_range(&self, index: usize) -> (Ticks, Ticks) {
        let joint = &self.config.joints[index];
        let (a, b) = (
            servo_ticks(joint, joint.min_deg.to_radians()),
            servo_ticks(joint, joint.max_deg.to_radians()),
        );
        (a.min(b), a.max(b))
    }
}

fn servo_ticks(joint: &ServoJoint, angle_rad: f32) -> Ticks {
    Ticks::from_rad(joint.offset_deg.to_radians() + f32::from(joint.direction) * angle_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
baud = 57600
[limiter]
mode = "delay"

[[joint]]
name = "right_elbow"
id = 4
model = "XM430-W210"
offset_deg = 10.0
direction = -1
min_deg = -5.0
max_deg = 140.0
max_acceleration_deg_s2 = 2000.0

[[joint]]
name = "head_pan"
id = 9
model = "xl430-w250"
min_deg = -60
max_deg = 60
max_velocity_deg_s = 180
max_acceleration_deg_s2 = 1500
"#;

    fn parse(text: &str) -> Result<ServoMap, ConfigError> {
        ServoMap::parse(text, Path::new("robot.toml"))
    }

    #[test]
    fn a_good_map_loads_and_converts_both_ways() {
        let map = parse(GOOD).expect("valid");
        assert_eq!(map.config.baud, 57600);
        assert_eq!(map.ids(), [4, 9]);
        let expected = 0.8 * 77.0 * std::f32::consts::TAU / 60.0;
        assert!((map.limits[0].max_velocity_rad_s - expected).abs() < 1e-5);
        // Joint 0 rad is servo 10 deg: 2048 + 114 ticks; direction −1 turns positive joint
        // angles into lower ticks.
        assert_eq!(map.to_ticks(0, 0.0), Ticks(2048 + 114));
        assert!(map.to_ticks(0, 1.0).0 < map.to_ticks(0, 0.0).0);
        for angle in [-0.05f32, 0.3, 2.0] {
            let back = map.to_joint_rad(0, map.to_ticks(0, angle));
            assert!((back - angle).abs() < 0.002, "{angle} → {back}");
        }
        let (low, high) = map.tick_range(0);
        assert!(low < high);
        assert_eq!(map.profile(1), (180f32.to_radians(), 1500f32.to_radians()));
    }

    #[test]
    fn mistakes_name_the_file_and_the_joint() {
        let message = |text: &str| parse(text).expect_err("invalid").to_string();
        let duplicate = GOOD.replace("id = 9", "id = 4");
        assert!(message(&duplicate).contains("\"head_pan\": ID 4 is also joint \"right_elbow\""));
        let unknown = GOOD.replace("xl430-w250", "AX-12");
        assert!(message(&unknown).contains("unknown model \"AX-12\""));
        let too_fast = GOOD.replace("max_velocity_deg_s = 180", "max_velocity_deg_s = 900");
        assert!(message(&too_fast).contains("no-load speed"));
        let empty = GOOD.replace("min_deg = -60", "min_deg = 60");
        assert!(message(&empty).contains("head_pan"));
        let beyond = GOOD.replace("max_deg = 140.0", "max_deg = 260.0");
        assert!(message(&beyond).contains("outside 0–4095"));
        let typo = GOOD.replace("offset_deg", "ofset_deg");
        let m = message(&typo);
        assert!(
            m.starts_with("robot.toml:") && m.contains("ofset_deg"),
            "{m}"
        );
        let direction = GOOD.replace("direction = -1", "direction = 2");
        assert!(message(&direction).contains("direction 2"));
        let profile = GOOD.replace(
            "max_velocity_deg_s = 180",
            "max_velocity_deg_s = 180\nprofile_velocity_deg_s = 200",
        );
        assert!(
            message(&profile)
                .contains("profile_velocity_deg_s 200 must be above 0 and at most 180")
        );
    }
}
