//! What a run records.
//!
//! The control loop sends every cycle to the recorder ([`recording`]) through a bounded queue
//! that drops (and counts) rather than block ([`telemetry`]); the recorder logs it to MCAP as it
//! comes ([`mcap_log`], with the robot and the figure for Foxglove's 3D panel from [`scene`] in
//! the schemas of [`foxglove`]) and writes the recording's arrays and report at the end
//! ([`output`]);
//! [`analysis`] measures the servo lag, the tracking, the beat alignment and the latency budget.

pub mod analysis;
pub mod foxglove;
pub mod mcap_log;
pub mod output;
pub mod recording;
pub mod scene;
pub mod telemetry;
