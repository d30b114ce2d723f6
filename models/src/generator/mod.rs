//! The M²S-GAN generator, defined with burn exactly as the official checkpoint expects.
//!
//! `G(mel, z)`: the music encoder turns the `(N, 90·S, 128)` mel features into `(N, 30·S, 64)`
//! music codes; the noise branch up-samples `(N, S, 8)` noise (one vector per second) to
//! `(N, 30·S, 64)`; the pose decoder (a non-causal TCN) maps their concatenation to
//! `(N, 30·S, 13, 2)` keypoints in [0, 1].
//!
//! The official code pads with reflection at the sequence ends, so a window must be long enough
//! for the widest reflection: see [`MIN_SECONDS`].

mod frozen_music_encoder;
mod music_encoder;
mod noise;
pub mod onnx;
mod pose_decoder;

use burn::module::Module;
use burn::tensor::{Device, Tensor};

pub use frozen_music_encoder::{FrozenEncoderError, FrozenMusicEncoder};
pub use music_encoder::MusicEncoder;
pub use noise::NoiseUpsampler;
pub use pose_decoder::{PoseDecoder, TCN_DILATIONS, TCN_KERNEL, TemporalBlock, WeightNormConv1d};

use crate::checkpoint::{ImportError, OfficialNetwork, load_official_into};
use crate::contract::{MEL_FRAME_HZ, NOISE_DIM};

/// Loads the official generator checkpoint (`M2SGAN_official_pretrained.pt`) on `device`.
pub fn load_official(path: &std::path::Path, device: &Device) -> Result<Generator, ImportError> {
    let mut generator = Generator::new(device);
    load_official_into(path, OfficialNetwork::Generator, &mut generator)?;
    Ok(generator)
}

/// The shortest input the generator accepts, in seconds of music. The TCN's last block reflects
/// `2 · 32` frames at each end of a 30 Hz sequence, which must be shorter than the sequence.
pub const MIN_SECONDS: usize = 3;

/// Which generator: the official one, or the streaming variant whose pose decoder looks at most
/// `lookahead_frames` (30 Hz) ahead. Saved beside a trained generator as `generator.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct GeneratorShape {
    /// `None`: the official, centred decoder (8.4 s ahead).
    pub lookahead_frames: Option<usize>,
}

/// The M²S-GAN generator.
#[derive(Module, Debug)]
pub struct Generator {
    /// Mel features to music codes.
    pub music_encoder: MusicEncoder,
    /// Noise to per-frame noise codes.
    pub noise: NoiseUpsampler,
    /// Codes to keypoints.
    pub decoder: PoseDecoder,
}

impl Generator {
    /// A generator with freshly initialised weights (running statistics at their defaults).
    pub fn new(device: &Device) -> Self {
        Self {
            music_encoder: MusicEncoder::new(device),
            noise: NoiseUpsampler::new(device),
            decoder: PoseDecoder::new(device),
        }
    }

    /// A generator of `shape` with fresh weights.
    pub fn with_shape(device: &Device, shape: GeneratorShape) -> Self {
        let mut generator = Self::new(device);
        if let Some(frames) = shape.lookahead_frames {
            generator.decoder = PoseDecoder::with_lookahead(device, frames);
        }
        generator
    }

    /// `mel`: `(N, 90·S, 128)`; `noise`: `(N, S, 8)`; returns `(N, 30·S, 13, 2)` keypoints.
    ///
    /// Panics (in burn) if the shapes disagree or `S` is below [`MIN_SECONDS`]; callers check
    /// shapes first (see [`check_input_shapes`]).
    pub fn forward(&self, mel: Tensor<3>, noise: Tensor<3>) -> Tensor<4> {
        self.forward_codes(self.music_encoder.forward(mel), noise)
    }

    /// The generator after its music encoder: `music`: `(N, 30·S, 64)` music codes; `noise`:
    /// `(N, S, 8)`; returns `(N, 30·S, 13, 2)` keypoints. Training with a frozen encoder computes
    /// the codes once.
    pub fn forward_codes(&self, music: Tensor<3>, noise: Tensor<3>) -> Tensor<4> {
        let noise = self.noise.forward(noise);
        let motion = self.decoder.forward(Tensor::cat(vec![music, noise], 2));
        let [n, frames, _] = motion.dims();
        motion.reshape([n, frames, firmware_shared::KEYPOINT_COUNT, 2])
    }
}

/// Shape errors of a generator call.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ShapeError {
    /// The mel frames are not 90 per noise vector.
    #[error(
        "mel has {mel_frames} frames but noise has {noise_seconds} vectors: need 90 mel frames per noise vector"
    )]
    Mismatch {
        /// Mel frames.
        mel_frames: usize,
        /// Noise vectors.
        noise_seconds: usize,
    },
    /// The window is too short for the network's reflection padding.
    #[error("{seconds} s of music is too short: the generator needs at least {MIN_SECONDS} s")]
    TooShort {
        /// Seconds given.
        seconds: usize,
    },
    /// A dimension other than time is wrong.
    #[error("noise vectors have {got} values, expected {NOISE_DIM}")]
    NoiseDim {
        /// Values per vector.
        got: usize,
    },
}

/// Checks that `mel_frames` mel frames and `noise_seconds` noise vectors of `noise_dim` values
/// form a valid generator input.
pub fn check_input_shapes(
    mel_frames: usize,
    noise_seconds: usize,
    noise_dim: usize,
) -> Result<(), ShapeError> {
    if noise_dim != NOISE_DIM {
        return Err(ShapeError::NoiseDim { got: noise_dim });
    }
    if mel_frames != noise_seconds * MEL_FRAME_HZ as usize {
        return Err(ShapeError::Mismatch {
            mel_frames,
            noise_seconds,
        });
    }
    if noise_seconds < MIN_SECONDS {
        return Err(ShapeError::TooShort {
            seconds: noise_seconds,
        });
    }
    Ok(())
}
