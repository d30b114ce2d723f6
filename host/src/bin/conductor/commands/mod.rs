//! One module per command.

pub mod beats;
pub mod bench;
pub mod conduct;
pub mod eval;
pub mod generate;
pub mod listen;
pub mod mel;
pub mod robot;
pub mod servo;
pub mod sim;
