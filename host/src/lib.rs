//! The `conductor` runtime: from sound to keypoints to servos.
//!
//! - [`audio`]: audio input: files of any common format, rate and channel count, decoded, mixed
//!   down and resampled to the feature rate;
//! - [`beats`]: beat tracking: the beat network run with tract, whole or streamed, and the
//!   trackers on its activations;
//! - [`inference`]: the M²S-GAN generator run with tract on ONNX models;
//! - [`model_file`]: a model file, or the bundled model;
//! - [`live`]: the generator streamed with tract-pulse;
//! - [`generate`]: whole pieces of any length, in overlapping windows cross-faded without seams;
//! - [`bench`]: the measured comparisons against the Python reference implementations;
//! - [`bench_conduct`]: whole conducting runs: the latency budget and the beat offset;
//! - [`bench_ik`]: inverse kinematics against ikpy, and the retargeting throughput;
//! - [`bench_listen`]: the live pipeline's inference time and latency;
//! - [`bench_servos`]: the servo control cycle against its wire time;
//! - [`bench_sim`]: the simulator's speed against MuJoCo's;
//! - [`robots`]: the bundled robots, and finding a robot by name or path;
//! - [`servo`]: the Dynamixel bus, the servo map and safe servo management;
//! - [`simulated`]: a robot's servos mounted on its simulated body;
//! - [`conduct`]: the runtime that joins them: sound to servos, safe, recorded;
//! - [`demo`]: the bundled demo piece;
//! - [`render`]: a recording as a page to watch and a beat plot.
//!
//! The binary (`src/main.rs`) is a thin command line over these modules.
#![warn(missing_docs)]

pub mod audio;
pub mod beats;
pub mod bench;
pub mod bench_beats;
pub mod bench_conduct;
pub mod bench_ik;
pub mod bench_listen;
pub mod bench_servos;
pub mod bench_sim;
pub mod conduct;
pub mod demo;
pub mod generate;
pub mod inference;
pub mod live;
pub mod model_file;
pub mod render;
pub mod robots;
pub mod servo;
pub mod simulated;
