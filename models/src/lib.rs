//! The model contract of conductor and the companion training crate.
//!
//! Always built (the runtime links it):
//! - [`beats`]: beat tracking (activations, the causal and offline bar-pointer trackers, the
//!   metre) and the lock of a motion's strokes onto the beats;
//! - [`contract`]: rates and shapes the network expects and produces;
//! - [`dataset`]: datasets in the ConductorMotion100 layout;
//! - [`features`]: the official M²S-GAN mel features, bit-for-bit the pipeline of the official
//!   code (librosa + OpenCV), which is the network's input contract;
//! - [`figure`]: what the PNG figures share (the bundled font, the PNG writer);
//! - [`heap`]: keeping large tensors' memory in the process between uses (glibc);
//! - [`kernels`]: CPU kernels for the music encoder's residual layers and pools, which the
//!   runtime runs inside tract's plan;
//! - [`motion`]: keypoint sequences, the network's output;
//! - [`metrics`]: the paper's evaluation metrics and beat alignment;
//! - [`npy`]: reading and writing the `.npy` arrays of the ConductorMotion100 layout;
//! - [`wav`]: writing 16-bit PCM wav files.
//!
//! Behind the `train` cargo feature (never enabled by the runtime):
//! - [`beat_network`]: the causal beat network and its ONNX export;
//! - [`generator`]: the M²S-GAN generator defined with burn and the ONNX export that the runtime
//!   runs with tract;
//! - [`m2snet`]: M²S-Net (the music and motion encoders and the fuse layers);
//! - [`discriminator`]: the critic of M²S-GAN;
//! - [`evaluate`]: a generator's metrics on a held-out split;
//! - [`checkpoint`]: the import of the official PyTorch checkpoints;
//! - [`synthetic`]: the synthetic dataset (composed, rendered and conducted pieces);
//! - [`train`]: the two training stages, their runs and checkpoints.
#![warn(missing_docs)]

pub mod beats;
pub mod contract;
pub mod dataset;
pub mod features;
pub mod figure;
pub mod heap;
pub mod kernels;
pub mod metrics;
pub mod motion;
pub mod npy;
pub mod wav;

#[cfg(feature = "train")]
pub mod beat_network;
#[cfg(feature = "train")]
pub mod checkpoint;
#[cfg(feature = "train")]
pub mod discriminator;
#[cfg(feature = "train")]
pub mod evaluate;
#[cfg(feature = "train")]
pub mod generator;
#[cfg(feature = "train")]
pub mod m2snet;
#[cfg(feature = "train")]
mod onnx_graph;
#[cfg(feature = "train")]
pub mod synthetic;
#[cfg(feature = "train")]
pub mod train;

/// Burn's seed is process-wide: library tests that draw random weights take turns on it, so
/// that a test's weights are those of its own seed whatever runs beside it.
#[cfg(all(test, feature = "train"))]
pub(crate) fn seed_for_test(
    device: &burn::tensor::Device,
    seed: u64,
) -> std::sync::MutexGuard<'static, ()> {
    static SEEDED: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let turn = SEEDED.lock().unwrap_or_else(|e| e.into_inner());
    device.seed(seed);
    turn
}

pub use features::{MelError, MelExtractor, MelFrame, MelSpectrogram, Reference, StreamingMel};
pub use motion::Motion;
