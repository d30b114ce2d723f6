//! The robots that ship inside `conductor`, and finding a robot by name or path.

use std::path::{Path, PathBuf};

use conductor_kinematics::{DescriptionError, RobotModel};

use crate::servo::{ConfigError, ServoMap};

/// A bundled robot: its MJCF and its servo map, compiled into the binary.
pub struct BundledRobot {
    /// Its name.
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    mjcf: &'static str,
    servos: &'static str,
}

/// The robots of `models/robots/`.
pub const BUNDLED: [BundledRobot; 2] = [
    BundledRobot {
        name: "conductor",
        description: "the default conducting upper body: two 4-joint arms and a 2-joint head, ten XM430-W210",
        mjcf: include_str!("../../../models/robots/conductor.xml"),
        servos: include_str!("../../../models/robots/conductor.servos.toml"),
    },
    BundledRobot {
        name: "conductor-3dof",
        description: "the 3-joint-per-arm variant (no upper-arm yaw): eight XM430-W210",
        mjcf: include_str!("../../../models/robots/conductor-3dof.xml"),
        servos: include_str!("../../../models/robots/conductor-3dof.servos.toml"),
    },
];

/// The default robot's name.
pub const DEFAULT_ROBOT: &str = "conductor";

/// Why a robot could not be found or loaded.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The description is wrong.
    #[error(transparent)]
    Description(#[from] DescriptionError),
    /// The servo map is wrong.
    #[error(transparent)]
    Servos(#[from] ConfigError),
    /// Neither a bundled name nor an existing file.
    #[error("no robot {given:?}: give a file (MJCF .xml or URDF) or one of: {known}")]
    Unknown {
        /// What was asked.
        given: String,
        /// The bundled names.
        known: String,
    },
}

/// A robot: its kinematic model and, where there is one, its servo map.
pub struct Robot {
    /// Where it came from (a bundled name or a path).
    pub origin: String,
    /// The kinematic model.
    pub model: RobotModel,
    /// The servo map (bundled, or `NAME.servos.toml` beside a description file).
    pub servos: Option<ServoMap>,
}

/// Whether `name` is a bundled robot's name.
pub fn is_bundled(name: &str) -> bool {
    BUNDLED.iter().any(|r| r.name == name)
}

/// The robot `name_or_path` names: a bundled one, or an MJCF/URDF file with its servo map
/// (`NAME.servos.toml`) beside it, if it has one.
pub fn find(name_or_path: &str) -> Result<Robot, RobotError> {
    if let Some(bundled) = BUNDLED.iter().find(|r| r.name == name_or_path) {
        let origin = PathBuf::from(format!("{}.xml (bundled)", bundled.name));
        let model = conductor_kinematics::mjcf::parse(bundled.mjcf, &origin)?;
        let servos = ServoMap::parse(
            bundled.servos,
            Path::new(&format!("{}.servos.toml (bundled)", bundled.name)),
        )?;
        return Ok(Robot {
            origin: bundled.name.to_string(),
            model,
            servos: Some(servos),
        });
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        return Err(RobotError::Unknown {
            given: name_or_path.to_string(),
            known: BUNDLED
                .iter()
                .map(|r| r.name)
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let model = conductor_kinematics::load(path)?;
    let servo_file = path.with_extension("servos.toml");
    let servos = servo_file
        .exists()
        .then(|| ServoMap::load(&servo_file))
        .transpose()?;
    Ok(Robot {
        origin: path.display().to_string(),
        model,
        servos,
    })
}
