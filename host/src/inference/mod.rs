//! The M²S-GAN generator run with tract on an ONNX model (`mel`, `noise` → `motion`).
//!
//! The model is loaded with a symbolic length `S` (seconds) and specialised to each window
//! length it is run on: a concrete shape lets tract choose its convolution kernels and layouts
//! for that length, and the specialised plans are kept for reuse. The music encoder's max pools
//! and, on CPUs with AVX-512F or AVX2, its residual 3×3 layers run on conductor's own kernels inside
//! tract's plan ([`fused_layers`]).
//!
//! - [`model_file`]: an ONNX file, or one of the bundled models;
//! - [`offline`]: whole pieces of any length, in overlapping windows cross-faded without seams;
//! - [`pulsable`]: the ONNX graph rewritten so that tract-pulse can stream it (zero padding in
//!   place of reflect padding along time, padded average pools split into pad + pool), and split
//!   at the noise branch. The rewritten network, run on a whole piece
//!   ([`GeneratorModel::load_pulsable`]), equals the official one within 1.3e-6 beyond its
//!   8.8 s lookahead of either end;
//! - [`pulsed`]: the rewritten network pulsed by tract-pulse, one second a pulse, with its
//!   lookahead read from tract (264 frames, 8.80 s); its frames equal the same network's on the
//!   whole piece exactly, from the start to a lookahead before the end;
//! - [`listener`]: streaming features, noise drawn ahead, the pulsed generator, stamped frames;
//! - [`bounded`]: a shorter lookahead: the offline network on a sliding window.
//!
//! The noise branch is not pulsed: tract-pulse 0.23.10 misstates the delay of its strided
//! transposed convolutions (the first reports 13 frames where its output is 1 late), which put
//! the noise codes out of step with the music codes by about 1e-2 of output. Noise is drawn ahead
//! from a seed anyway, so the branch runs on windows of noise that reach 3 s past the seconds
//! they give codes for, 30 s of codes at a time.

pub mod bounded;
pub mod fused_layers;
pub mod listener;
pub mod model_file;
pub mod offline;
pub mod pulsable;
pub mod pulsed;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use tract_onnx::prelude::*;

use conductor_models::contract::{
    MEL_FRAME_HZ, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS, NOISE_DIM,
};

pub use bounded::BoundedListener;
pub use fused_layers::Fused;
pub use listener::{KeypointStream, Listener, StampedKeypoints, file_reference, median_p99};
pub use model_file::{Bundled, ModelFile};
pub use offline::{draw_noise, generate_motion, noise_seconds_for};
pub use pulsable::{Rewrites, SplitGenerator, make_pulsable, split_noise_branch};
pub use pulsed::{CODES_BLOCK_S, NOISE_REACH_S, PulsedGenerator};

/// Name of the symbolic length, in seconds, of the model's inputs.
pub const SECONDS_SYMBOL: &str = "S";

/// Errors of model loading and inference.
#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    /// The model file cannot be read.
    #[error("{path}")]
    Io {
        /// The model file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// tract cannot load or prepare the model.
    #[error("{path}: not a usable generator model: {reason}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// tract's message, with its causes.
        reason: String,
    },
    /// The inputs do not fit the model.
    #[error("{0}")]
    Input(String),
    /// tract failed while running.
    #[error("inference failed: {0}")]
    Run(String),
    /// The live input could not be resampled to the feature rate.
    #[error("resampling the input")]
    Resample(#[from] crate::audio::ResampleError),
    /// The streamed network produced NaN or infinite keypoints.
    #[error("the network produced a non-finite keypoint at frame {0} of the stream")]
    NonFiniteStream(usize),
    /// The network produced NaN or infinite keypoints.
    #[error("the network produced a non-finite keypoint at frame {frame} of a {seconds} s window")]
    NonFinite {
        /// Frame of the window.
        frame: usize,
        /// Window length.
        seconds: usize,
    },
}

/// tract's error with its causes, on one line.
pub(crate) fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

/// Which kernels run the music encoder's residual layers and pools.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderKernels {
    /// conductor's pools, and its direct 3×3 convolution where the CPU has AVX-512F or AVX2
    /// ([`fused_layers`]); the rest is tract's.
    Fused,
    /// tract's own convolutions (the benchmark's and tests' comparison).
    Tract,
}

/// A loaded generator with its plans per window length.
pub struct GeneratorModel {
    path: PathBuf,
    typed: TypedModel,
    seconds: Symbol,
    kernels: EncoderKernels,
    plans: HashMap<usize, (Arc<TypedRunnableModel>, Fused)>,
}

impl GeneratorModel {
    /// Loads an ONNX generator (a file, or the bundled one) and checks its inputs and output.
    pub fn load(model: impl Into<ModelFile>) -> Result<Self, InferenceError> {
        Self::load_as(&model.into(), false, EncoderKernels::Fused)
    }

    /// Loads an ONNX generator with the music encoder on `kernels`.
    pub fn load_with(
        model: impl Into<ModelFile>,
        kernels: EncoderKernels,
    ) -> Result<Self, InferenceError> {
        Self::load_as(&model.into(), false, kernels)
    }

    /// Loads an ONNX generator rewritten as the streamed one is (zero padding along time, see
    /// [`make_pulsable`](crate::inference::make_pulsable)): the whole-sequence twin of
    /// [`PulsedGenerator`](crate::inference::PulsedGenerator).
    pub fn load_pulsable(model: impl Into<ModelFile>) -> Result<Self, InferenceError> {
        Self::load_as(&model.into(), true, EncoderKernels::Tract)
    }

    fn load_as(
        model: &ModelFile,
        pulsable: bool,
        kernels: EncoderKernels,
    ) -> Result<Self, InferenceError> {
        let bytes = model.read()?;
        let path = model.label();
        let model_error = |e: anyhow::Error| InferenceError::Model {
            path: path.clone(),
            reason: chain(&e),
        };
        let onnx = tract_onnx::onnx();
        let mut proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(model_error)?;
        if pulsable {
            make_pulsable(&mut proto).map_err(|reason| InferenceError::Model {
                path: path.clone(),
                reason,
            })?;
        }
        let typed = onnx
            .model_for_proto_model(&proto)
            .and_then(|m| m.into_typed())
            .and_then(|m| m.into_decluttered())
            .map_err(model_error)?;
        let seconds = typed.symbols.sym(SECONDS_SYMBOL);
        let this = Self {
            path,
            typed,
            seconds,
            kernels,
            plans: HashMap::new(),
        };
        this.check_signature()?;
        Ok(this)
    }

    fn check_signature(&self) -> Result<(), InferenceError> {
        let bad = |reason: String| InferenceError::Model {
            path: self.path.clone(),
            reason,
        };
        if self.typed.inputs.len() != 2 || self.typed.outputs.len() != 1 {
            return Err(bad(format!(
                "expected inputs (mel, noise) and one output, found {} inputs and {} outputs",
                self.typed.inputs.len(),
                self.typed.outputs.len()
            )));
        }
        let fact = |outlet| {
            self.typed
                .outlet_fact(outlet)
                .map(|f| f.shape.to_tvec())
                .map_err(|e| bad(chain(&e)))
        };
        let s = TDim::from(self.seconds.clone());
        let want = [
            (
                self.typed.inputs[0],
                tvec![
                    1.into(),
                    s.clone() * MEL_FRAME_HZ as i64,
                    (N_MELS as i64).into()
                ],
                "mel",
            ),
            (
                self.typed.inputs[1],
                tvec![1.into(), s.clone(), (NOISE_DIM as i64).into()],
                "noise",
            ),
            (
                self.typed.outputs[0],
                tvec![1.into(), s * MOTION_FRAME_HZ as i64, 13.into(), 2.into()],
                "motion",
            ),
        ];
        for (outlet, expected, name) in want {
            let got = fact(outlet)?;
            if got != expected {
                return Err(bad(format!(
                    "{name} has shape {got:?}, expected {expected:?} (S = seconds, symbolic)"
                )));
            }
        }
        Ok(())
    }

    fn plan(&mut self, seconds: usize) -> Result<Arc<TypedRunnableModel>, InferenceError> {
        if let Some((plan, _)) = self.plans.get(&seconds) {
            return Ok(plan.clone());
        }
        let values = HashMap::from([(self.seconds.clone(), TDim::from(seconds as i64))]);
        let mut fused = Fused::default();
        let plan = self
            .typed
            .set_symbols(&values)
            .and_then(|mut m| {
                // With every length concrete, the rewrite can check each layer's shapes.
                if self.kernels == EncoderKernels::Fused {
                    fused = fused_layers::fuse_music_encoder(&mut m)?;
                }
                m.into_optimized()
            })
            .and_then(|m| m.into_runnable())
            .map_err(|e| InferenceError::Model {
                path: self.path.clone(),
                reason: chain(&e),
            })?;
        self.plans.insert(seconds, (plan.clone(), fused));
        Ok(plan)
    }

    /// What runs on conductor's kernels in the plan for `seconds`-long windows (made if needed).
    pub fn fused(&mut self, seconds: usize) -> Result<Fused, InferenceError> {
        self.plan(seconds)?;
        Ok(self
            .plans
            .get(&seconds)
            .map(|(_, f)| *f)
            .unwrap_or_default())
    }

    /// Runs one window: `mel` is `(90·S, 128)` row-major and `noise` `(S, 8)`; returns
    /// `(30·S, 26)` keypoint values.
    pub fn run(&mut self, mel: &[f32], noise: &[f32]) -> Result<Vec<f32>, InferenceError> {
        let seconds = noise.len() / NOISE_DIM;
        if noise.len() != seconds * NOISE_DIM
            || mel.len() != seconds * MEL_FRAME_HZ as usize * N_MELS
        {
            return Err(InferenceError::Input(format!(
                "a window needs 90·S mel frames of 128 bands and S noise vectors of 8; got {} mel values and {} noise values",
                mel.len(),
                noise.len()
            )));
        }
        for (name, values, width) in [("mel", mel, N_MELS), ("noise", noise, NOISE_DIM)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(InferenceError::Input(format!(
                    "{name} value {} at row {}, column {} of the window is not finite",
                    values[i],
                    i / width,
                    i % width
                )));
            }
        }
        let plan = self.plan(seconds)?;
        let run = |e: anyhow::Error| InferenceError::Run(chain(&e));
        let mel =
            Tensor::from_shape(&[1, seconds * MEL_FRAME_HZ as usize, N_MELS], mel).map_err(run)?;
        let noise = Tensor::from_shape(&[1, seconds, NOISE_DIM], noise).map_err(run)?;
        let outputs = plan
            .run(tvec![mel.into_tvalue(), noise.into_tvalue()])
            .map_err(run)?;
        let motion = outputs[0]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
            .map_err(run)?;
        if let Some(i) = motion.iter().position(|v| !v.is_finite()) {
            return Err(InferenceError::NonFinite {
                frame: i / MOTION_VALUES_PER_FRAME,
                seconds,
            });
        }
        Ok(motion)
    }
}
