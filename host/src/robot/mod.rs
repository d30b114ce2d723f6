//! The robot: the bundled ones, finding one by name or path ([`bundled`]), and its servos
//! mounted on its simulated body ([`simulated`]).

pub mod bundled;
pub mod servo_map;
pub mod simulated;

pub use bundled::{
    BUNDLED, BundledRobot, ChosenMap, Robot, RobotError, find, find_description, find_with_map,
    is_bundled, map_beside,
};
pub use servo_map::{StartingServoMap, StartingServoMapError, starting_servo_map};
pub use simulated::{SimulatedRobotError, simulate};
