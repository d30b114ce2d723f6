//! `conductor conduct`: the live runtime from sound to servos.
//!
//! Threads, as in the design: the listening stage ([`stage`]: capture or file, streaming
//! features and the pulsed generator) sends stamped keypoint frames to the control loop
//! ([`control`]: a fixed rate, keypoints interpolated to the music's present plus the servo
//! lag, retargeting, the safety limiter, one Sync Write and one Sync Read a cycle, soft start
//! and stop, the watchdog, faults), which sends every cycle to the recorder
//! ([`crate::record`]).
//!
//! - [`config`]: the TOML configuration and its checks;
//! - [`listening`]: the reader's loop from a source's ring to a keypoint stream, and latency;
//! - [`timeline`]: the frame gate (NaN and wild frames rejected) and interpolation;
//! - [`run`]: one run, from the robot and its bus to the report.

pub mod config;
pub mod control;
pub mod listening;
pub mod run;
pub mod stage;
pub mod timeline;

pub use config::ConductConfig;
pub use control::StopReason;
pub use run::{ConductError, ConductInput, ConductReport, ConductRun, Playback, conduct};
