//! The simulator: virtual Dynamixel servos on a pseudo-terminal, servo and arm physics, checked
//! against MuJoCo.
//!
//! Nothing is implemented here yet: the simulator issue builds this crate. It is a workspace
//! member now so that the dependency graph of `../shared/DESIGN.md` holds from the start.
#![warn(missing_docs)]
