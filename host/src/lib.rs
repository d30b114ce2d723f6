//! The `conductor` runtime: from sound to keypoints to servos.
//!
//! The modules follow the data path, each using only those above it:
//! - [`audio`]: sound in: files of any common format, rate and channel count decoded, mixed
//!   down and resampled to the feature rate; a file played in real time and the microphone,
//!   each behind a lock-free ring; the bundled demo piece;
//! - [`inference`]: the M²S-GAN generator run with tract: the model file or a bundled model,
//!   whole pieces in cross-faded windows, and live listening (the graph rewritten for
//!   tract-pulse, the pulsed generator, the bounded-lookahead listener);
//! - [`beats`]: beat tracking: the beat network run with tract, whole or streamed, and the
//!   trackers on its activations;
//! - [`servo`]: the Dynamixel bus, the servo map and safe servo management;
//! - [`robot`]: the bundled robots, finding a robot by name or path, and a robot's servos
//!   mounted on its simulated body;
//! - [`record`]: what a run records: the telemetry queue, the recorder, the MCAP log, the
//!   recording's files, and the analysis of what it measured;
//! - [`runtime`]: `conductor conduct`: the listening stage, the control loop and the run that
//!   joins them, sound to servos, safe and recorded;
//! - [`render`]: a recording as a page to watch and a beat plot.
//!
//! The binary (`src/bin/conductor/`) is a command line over these modules, with the
//! benchmarks against the reference implementations.
#![warn(missing_docs)]

pub mod audio;
pub mod beats;
pub mod inference;
pub mod record;
pub mod render;
pub mod robot;
pub mod runtime;
pub mod servo;

/// An error with its causes on one line, `what: why: why …` (as `{:#}` prints an `anyhow`
/// error), for errors that travel on as text: a stop reason, a field of the report. Each error
/// of this crate says only its own part, so that a chain prints every cause once.
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        text.push_str(": ");
        text.push_str(&e.to_string());
        cause = e.source();
    }
    text
}
