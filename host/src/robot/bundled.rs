//! The robots that ship inside `conductor`, and finding a robot by name or path.

use std::path::{Path, PathBuf};

use conductor_kinematics::retarget::{RetargetError, RetargetMap};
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
pub const BUNDLED: [BundledRobot; 3] = [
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
    BundledRobot {
        name: "robotis-op3",
        description: "the ROBOTIS OP3 humanoid (MuJoCo Menagerie, Apache-2.0) on a stand: 3-joint arms and a 2-joint head driven, eight XM430-W350 with its real IDs; legs held",
        mjcf: include_str!("../../../models/robots/robotis-op3.xml"),
        servos: include_str!("../../../models/robots/robotis-op3.servos.toml"),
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
    /// No retarget map can be found from the description.
    #[error("robot {robot}")]
    Map {
        /// The robot.
        robot: String,
        /// Why.
        source: RetargetError,
    },
    /// The retarget map given (or beside the description) is wrong.
    #[error("retarget map {}", path.display())]
    MapFile {
        /// The map's file.
        path: PathBuf,
        /// What is wrong.
        source: RetargetError,
    },
    /// A map file cannot be read.
    #[error("cannot read the retarget map {}", path.display())]
    MapRead {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Neither a bundled name nor an existing file.
    #[error("no robot {given:?}: give a file (MJCF .xml or URDF) or one of: {known}")]
    Unknown {
        /// What was asked.
        given: String,
        /// The bundled names.
        known: String,
    },
}

/// A robot: its kinematic model, its retarget map and, where there is one, its servo map.
pub struct Robot {
    /// Where it came from (a bundled name or a path).
    pub origin: String,
    /// The kinematic model.
    pub model: RobotModel,
    /// The servo map (bundled, or `NAME.servos.toml` beside a description file).
    pub servos: Option<ServoMap>,
    /// The retarget map, or why none was found (a robot without arms can still be shown).
    map: Result<ChosenMap, RetargetError>,
}

/// The retarget map a robot uses, and where it came from.
#[derive(Clone, Debug)]
pub struct ChosenMap {
    /// The map.
    pub map: RetargetMap,
    /// `"found from the description"` or the map file's path.
    pub origin: String,
    /// Why each part was chosen (found maps only).
    pub reasons: Vec<String>,
}

impl Robot {
    /// The retarget map, or why the robot cannot be retargeted to.
    pub fn retarget_map(&self) -> Result<&ChosenMap, RobotError> {
        self.map.as_ref().map_err(|e| RobotError::Map {
            robot: self.origin.clone(),
            source: e.clone(),
        })
    }
}

/// Where a description's own retarget map is: `NAME.map.toml` beside `NAME.xml`/`NAME.urdf`.
pub fn map_beside(description: &Path) -> PathBuf {
    description.with_extension("map.toml")
}

/// The map in `path`, checked against `model`.
fn read_map(path: &Path, model: &RobotModel) -> Result<ChosenMap, RobotError> {
    let text = std::fs::read_to_string(path).map_err(|source| RobotError::MapRead {
        path: path.to_path_buf(),
        source,
    })?;
    let origin = path.display().to_string();
    let invalid = |source: RetargetError| RobotError::MapFile {
        path: path.to_path_buf(),
        source,
    };
    let map = RetargetMap::parse(&text).map_err(invalid)?;
    map.check(model).map_err(invalid)?;
    Ok(ChosenMap {
        map,
        origin,
        reasons: Vec::new(),
    })
}

/// The map found from the description.
fn found_map(model: &RobotModel) -> Result<ChosenMap, RetargetError> {
    RetargetMap::find(model).map(|found| ChosenMap {
        map: found.map,
        origin: "found from the description".into(),
        reasons: found.reasons,
    })
}

/// Whether `name` is a bundled robot's name.
pub fn is_bundled(name: &str) -> bool {
    BUNDLED.iter().any(|r| r.name == name)
}

/// The robot `name_or_path` names: a bundled one, or an MJCF/URDF file with its servo map
/// (`NAME.servos.toml`) and retarget map (`NAME.map.toml`) beside it, if it has them.
pub fn find(name_or_path: &str) -> Result<Robot, RobotError> {
    find_with_map(name_or_path, None)
}

/// [`find`], with the retarget map in `map` (a TOML file) rather than beside the description
/// or found from it.
pub fn find_with_map(name_or_path: &str, map: Option<&Path>) -> Result<Robot, RobotError> {
    let mut robot = find_robot(name_or_path, true)?;
    if let Some(path) = map {
        robot.map = Ok(read_map(path, &robot.model)?);
    }
    Ok(robot)
}

/// [`find`] without the servo map (`servos` is `None`): for making one, whatever is beside.
pub fn find_description(name_or_path: &str) -> Result<Robot, RobotError> {
    find_robot(name_or_path, false)
}

fn find_robot(name_or_path: &str, with_servos: bool) -> Result<Robot, RobotError> {
    if let Some(bundled) = BUNDLED.iter().find(|r| r.name == name_or_path) {
        let origin = PathBuf::from(format!("{}.xml (bundled)", bundled.name));
        let model = conductor_kinematics::mjcf::parse(bundled.mjcf, &origin)?;
        let servos = ServoMap::parse(
            bundled.servos,
            Path::new(&format!("{}.servos.toml (bundled)", bundled.name)),
        )?;
        return Ok(Robot {
            origin: bundled.name.to_string(),
            map: found_map(&model),
            model,
            servos: with_servos.then_some(servos),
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
    let servos = (with_servos && servo_file.exists())
        .then(|| ServoMap::load(&servo_file))
        .transpose()?;
    let origin = path.display().to_string();
    let beside = map_beside(path);
    let map = if beside.exists() {
        Ok(read_map(&beside, &model)?)
    } else {
        found_map(&model)
    };
    Ok(Robot {
        origin,
        model,
        servos,
        map,
    })
}
