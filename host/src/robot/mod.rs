//! The robot: the bundled ones, finding one by name or path ([`bundled`]), and its servos
//! mounted on its simulated body ([`simulated`]).

pub mod bundled;
pub mod simulated;

pub use bundled::{BUNDLED, BundledRobot, Robot, RobotError, find, is_bundled};
pub use simulated::{SimulatedRobotError, simulate};
