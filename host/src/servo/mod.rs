//! Driving Dynamixel servos.
//!
//! - [`ServoBus`]: the small trait of a chain of servos (ping, read, write, Sync Write, Sync
//!   Read, reboot), with [`DynamixelBus`] over a serial port (a U2D2 or the simulator's
//!   pseudo-terminal: instructions written by the `dynamixel2` crate, answers read with
//!   deadlines of the wire's time) and [`VirtualServoBus`] (the simulator's servos in memory)
//!   side by side;
//! - [`ServoMap`]: a robot's servo map from TOML: IDs, models, offsets, directions, limits;
//! - [`ServoChain`]: the robot's servos managed safely over any bus: every command passes the
//!   safety limiter, torque comes on without a jump and goes off on drop and on hardware errors;
//! - [`scan`]: finding servos and USB adapters.

mod bus;
mod chain;
mod config;
mod dynamixel;
mod latency;
pub mod scan;
mod virtual_bus;

pub use bus::{AnswerWait, BusError, PingReply, ServoBus};
pub use chain::{ChainError, MAX_JOINTS, ServoChain, ServoState, Unanswered};
pub use config::{
    ConfigError, LimiterModeName, LimiterSettings, ServoConfig, ServoJoint, ServoMap, known_models,
};
pub use dynamixel::DynamixelBus;
pub use virtual_bus::VirtualServoBus;
