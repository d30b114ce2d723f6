//! The generator streamed with tract-pulse: one second of mel frames and one noise vector in,
//! one second of keypoint frames out, delayed by the network's lookahead.

use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::SimpleState;
use tract_pulse::internal::{PulsedModel, PulsedModelExt};

use conductor_models::contract::{
    MEL_FRAME_HZ, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS, NOISE_DIM,
};

use super::pulsable::{Rewrites, make_pulsable};
use crate::inference::{InferenceError, SECONDS_SYMBOL};

/// Mel frames per pulse: one second.
pub const MEL_FRAMES_PER_PULSE: usize = MEL_FRAME_HZ as usize;
/// Keypoint frames per pulse: one second.
pub const MOTION_FRAMES_PER_PULSE: usize = MOTION_FRAME_HZ as usize;

fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

/// The pulsed generator and its streaming state.
pub struct PulsedGenerator {
    path: PathBuf,
    state: TypedSimpleState,
    delay_frames: usize,
    rewrites: Rewrites,
    pulses: usize,
}

impl PulsedGenerator {
    /// Loads an ONNX generator, rewrites it to pulse along time (see
    /// [`make_pulsable`](super::pulsable::make_pulsable)) and prepares its streaming state.
    pub fn load(path: &Path) -> Result<Self, InferenceError> {
        let bytes = std::fs::read(path).map_err(|source| InferenceError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let model_error = |reason: String| InferenceError::Model {
            path: path.to_path_buf(),
            reason,
        };
        let onnx = tract_onnx::onnx();
        let mut proto = onnx
            .proto_model_for_read(&mut bytes.as_slice())
            .map_err(|e| model_error(chain(&e)))?;
        let rewrites = make_pulsable(&mut proto).map_err(model_error)?;
        let typed = onnx
            .model_for_proto_model(&proto)
            .and_then(|m| m.into_typed())
            .and_then(|m| m.into_decluttered())
            .map_err(|e| model_error(chain(&e)))?;
        let seconds = typed.symbols.sym(SECONDS_SYMBOL);
        let pulsed = PulsedModel::new(&typed, seconds, &1.to_dim())
            .map_err(|e| model_error(format!("cannot stream it: {}", chain(&e))))?;
        let output = pulsed
            .output_outlets()
            .and_then(|o| pulsed.outlet_fact(o[0]).cloned())
            .map_err(|e| model_error(chain(&e)))?;
        let delay_frames = output
            .stream
            .as_ref()
            .map(|s| s.delay)
            .ok_or_else(|| model_error("the pulsed output has no streaming axis".into()))?;
        let plan = pulsed
            .into_typed()
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| model_error(chain(&e)))?;
        let state = SimpleState::new(&plan).map_err(|e| model_error(chain(&e)))?;
        Ok(Self {
            path: path.to_path_buf(),
            state,
            delay_frames,
            rewrites,
            pulses: 0,
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The network's lookahead: keypoint frames (30 Hz) between a pulse's input and the output
    /// frame that describes its start.
    pub fn delay_frames(&self) -> usize {
        self.delay_frames
    }

    /// The lookahead in seconds.
    pub fn delay_s(&self) -> f64 {
        self.delay_frames as f64 / f64::from(MOTION_FRAME_HZ)
    }

    /// What the rewrite for pulsing changed.
    pub fn rewrites(&self) -> Rewrites {
        self.rewrites
    }

    /// Pulses run so far.
    pub fn pulses(&self) -> usize {
        self.pulses
    }

    /// Runs one pulse: `mel` is one second, (90, 128) row-major; `noise` one 8-d vector.
    /// Returns (30, 26) keypoint values: output frame `k` of the stream (counting every pulse's
    /// frames) is keypoint frame `k − delay_frames()`; the first `delay_frames()` are not
    /// keypoints yet.
    pub fn push(&mut self, mel: &[f32], noise: &[f32]) -> Result<Vec<f32>, InferenceError> {
        if mel.len() != MEL_FRAMES_PER_PULSE * N_MELS || noise.len() != NOISE_DIM {
            return Err(InferenceError::Input(format!(
                "a pulse is {MEL_FRAMES_PER_PULSE} mel frames of {N_MELS} bands and one noise vector of {NOISE_DIM}; got {} and {} values",
                mel.len(),
                noise.len()
            )));
        }
        let run = |e: anyhow::Error| InferenceError::Run(chain(&e));
        let mel = Tensor::from_shape(&[1, MEL_FRAMES_PER_PULSE, N_MELS], mel).map_err(run)?;
        let noise = Tensor::from_shape(&[1, 1, NOISE_DIM], noise).map_err(run)?;
        let outputs = self
            .state
            .run(tvec![mel.into_tvalue(), noise.into_tvalue()])
            .map_err(run)?;
        let motion = outputs[0]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
            .map_err(run)?;
        if motion.len() != MOTION_FRAMES_PER_PULSE * MOTION_VALUES_PER_FRAME {
            return Err(InferenceError::Run(format!(
                "a pulse gave {} values, not {} frames",
                motion.len(),
                MOTION_FRAMES_PER_PULSE
            )));
        }
        self.pulses += 1;
        // Frames before the stream's start carry no keypoints; after it, NaN is an error.
        let first_real = self
            .delay_frames
            .saturating_sub((self.pulses - 1) * MOTION_FRAMES_PER_PULSE);
        if let Some(i) = motion
            .iter()
            .skip(first_real.min(MOTION_FRAMES_PER_PULSE) * MOTION_VALUES_PER_FRAME)
            .position(|v| !v.is_finite())
        {
            return Err(InferenceError::NonFinite {
                frame: i / MOTION_VALUES_PER_FRAME,
                seconds: 1,
            });
        }
        Ok(motion)
    }
}
