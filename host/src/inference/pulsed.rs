//! The generator streamed with tract-pulse: three mel frames (one 30 Hz frame's worth, the music
//! encoder's stride) in, one keypoint frame out, delayed by the network's lookahead.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::SimpleState;
use tract_pulse::internal::{PulsedModel, PulsedModelExt};

use conductor_models::contract::{
    MEL_FRAMES_PER_MOTION_FRAME, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS, NOISE_DIM,
};

use super::pulsable::{Rewrites, make_pulsable, split_noise_branch};
use crate::inference::model_file::ModelFile;
use crate::inference::{InferenceError, SECONDS_SYMBOL, chain};

/// Mel frames per pulse: the music encoder's time stride.
pub const MEL_FRAMES_PER_PULSE: usize = MEL_FRAMES_PER_MOTION_FRAME;
/// Name of the pulsed model's streaming symbol: keypoint frames.
const FRAMES_SYMBOL: &str = "T";

/// Seconds of noise codes computed at a time.
pub const CODES_BLOCK_S: usize = 30;

/// Seconds of noise on either side of a second that its noise codes depend on (the branch's
/// four transposed convolutions reach about 1.5 s; one more for safety).
pub const NOISE_REACH_S: usize = 3;

/// The noise branch, run on windows of noise, with a plan per window length.
struct NoiseBranch {
    typed: TypedModel,
    seconds: Symbol,
    plans: HashMap<usize, Arc<TypedRunnableModel>>,
}

impl NoiseBranch {
    /// Noise codes `(C, 30·n)` of `n` seconds of noise `(n, 8)`.
    fn run(&mut self, noise: &[f32]) -> TractResult<Tensor> {
        let n = noise.len() / NOISE_DIM;
        let plan = match self.plans.get(&n) {
            Some(plan) => plan.clone(),
            None => {
                let values = HashMap::from([(self.seconds.clone(), TDim::from(n as i64))]);
                let plan = self
                    .typed
                    .set_symbols(&values)?
                    .into_optimized()?
                    .into_runnable()?;
                self.plans.insert(n, plan.clone());
                plan
            }
        };
        let input = Tensor::from_shape(&[1, n, NOISE_DIM], noise)?;
        Ok(plan
            .run(tvec![input.into_tvalue()])?
            .remove(0)
            .into_tensor())
    }
}

/// The pulsed generator and its streaming state.
pub struct PulsedGenerator {
    path: PathBuf,
    state: TypedSimpleState,
    noise_branch: NoiseBranch,
    /// Noise codes of a block of seconds, (1, C, 30·n): (first second, seconds, codes).
    codes: Option<(usize, usize, Tensor)>,
    delay_frames: usize,
    rewrites: Rewrites,
    pulses: usize,
}

impl PulsedGenerator {
    /// Loads an ONNX generator, rewrites it to pulse along time (see
    /// [`make_pulsable`](super::pulsable::make_pulsable)), splits off its noise branch (see
    /// [`split_noise_branch`](super::pulsable::split_noise_branch)) and prepares the streaming
    /// state.
    pub fn load(model: impl Into<ModelFile>) -> Result<Self, InferenceError> {
        let model = model.into();
        let bytes = model.read()?;
        let path = model.label();
        let model_error = |reason: String| InferenceError::Model {
            path: path.clone(),
            reason,
        };
        let tract_error = |e: anyhow::Error| model_error(chain(&e));
        let onnx = tract_onnx::onnx();
        let mut proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(tract_error)?;
        let rewrites = make_pulsable(&mut proto).map_err(model_error)?;
        let split = split_noise_branch(&proto).map_err(model_error)?;
        let branch = onnx
            .model_for_proto_model(&split.noise_branch)
            .and_then(|m| m.into_typed())
            .and_then(|m| m.into_decluttered())
            .map_err(tract_error)?;
        let seconds = branch.symbols.sym(SECONDS_SYMBOL);
        let codes_fact = branch
            .output_outlets()
            .and_then(|o| branch.outlet_fact(o[0]).cloned())
            .map_err(tract_error)?;
        let channels = codes_fact
            .shape
            .get(1)
            .and_then(|d| d.as_i64())
            .map(|c| c as usize)
            .ok_or_else(|| model_error(format!("noise codes of shape {:?}", codes_fact.shape)))?;
        let mut main = onnx
            .model_for_proto_model(&split.main)
            .map_err(tract_error)?;
        // Stream in keypoint frames, not seconds: a pulse is one frame.
        let t = main.symbols.sym(FRAMES_SYMBOL);
        let frames = TDim::from(t.clone());
        let mel_shape = [
            1.to_dim(),
            frames.clone() * MEL_FRAMES_PER_PULSE as i64,
            N_MELS.to_dim(),
        ];
        let codes_shape = [1.to_dim(), channels.to_dim(), frames];
        main.set_input_fact(0, f32::fact(mel_shape).into())
            .and_then(|()| main.set_input_fact(1, f32::fact(codes_shape).into()))
            .map_err(tract_error)?;
        let typed = main
            .into_typed()
            .and_then(|m| m.into_decluttered())
            .map_err(tract_error)?;
        let pulsed = PulsedModel::new(&typed, t, &1.to_dim())
            .map_err(|e| model_error(format!("cannot stream it: {}", chain(&e))))?;
        let output = pulsed
            .output_outlets()
            .and_then(|o| pulsed.outlet_fact(o[0]).cloned())
            .map_err(tract_error)?;
        let delay_frames = output
            .stream
            .as_ref()
            .map(|s| s.delay)
            .ok_or_else(|| model_error("the pulsed output has no streaming axis".into()))?;
        let plan = pulsed
            .into_typed()
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(tract_error)?;
        let state = SimpleState::new(&plan).map_err(tract_error)?;
        Ok(Self {
            path,
            state,
            noise_branch: NoiseBranch {
                typed: branch,
                seconds,
                plans: HashMap::new(),
            },
            codes: None,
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

    /// Runs one pulse: `mel` is the next 3 mel frames, (3, 128) row-major; `noise` is the
    /// stream's noise from its start, (n, 8): it should reach [`CODES_BLOCK_S`] +
    /// [`NOISE_REACH_S`] seconds past the present one, or to the stream's end (noise is drawn
    /// ahead from a seed, so a live stream has it; with less, the codes are computed more often). Returns one keypoint frame (26 values): output frame `k` of the stream (counting
    /// pulses) is keypoint frame `k − delay_frames()`; the first `delay_frames()` are not
    /// keypoints yet.
    pub fn push(&mut self, mel: &[f32], noise: &[f32]) -> Result<Vec<f32>, InferenceError> {
        let frame = self.pulses;
        let second = frame / MOTION_FRAME_HZ as usize;
        let known = noise.len() / NOISE_DIM;
        if mel.len() != MEL_FRAMES_PER_PULSE * N_MELS
            || !noise.len().is_multiple_of(NOISE_DIM)
            || known <= second
        {
            return Err(InferenceError::Input(format!(
                "frame {frame}: {MEL_FRAMES_PER_PULSE} mel frames of {N_MELS} bands and the noise up to second {second} are needed; got {} mel values and {known} noise vectors",
                mel.len()
            )));
        }
        let run = |e: anyhow::Error| InferenceError::Run(chain(&e));
        let per_second = MOTION_FRAME_HZ as usize;
        if self
            .codes
            .as_ref()
            .is_none_or(|(first, n, _)| second < *first || second >= first + n)
        {
            // The codes of a block of seconds at once (so that the branch runs once every
            // CODES_BLOCK_S seconds, not every second), from a window that reaches as far past
            // each as they depend, or to the stream's end.
            let from = second.saturating_sub(NOISE_REACH_S);
            let to = (second + CODES_BLOCK_S + NOISE_REACH_S).min(known);
            let valid_to = if to == known { to } else { to - NOISE_REACH_S };
            let codes = self
                .noise_branch
                .run(&noise[from * NOISE_DIM..to * NOISE_DIM])
                .and_then(|c| {
                    c.slice(
                        2,
                        (second - from) * per_second,
                        (valid_to - from) * per_second,
                    )
                })
                .map_err(run)?;
            self.codes = Some((second, valid_to - second, codes));
        }
        let codes = match &self.codes {
            Some((first, _, c)) => {
                let at = frame - first * per_second;
                c.slice(2, at, at + 1).map_err(run)?
            }
            None => return Err(InferenceError::Run("no noise codes".into())),
        };
        let mel = Tensor::from_shape(&[1, MEL_FRAMES_PER_PULSE, N_MELS], mel).map_err(run)?;
        let outputs = self
            .state
            .run(tvec![mel.into_tvalue(), codes.into_tvalue()])
            .map_err(run)?;
        let motion = outputs[0]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
            .map_err(run)?;
        if motion.len() != MOTION_VALUES_PER_FRAME {
            return Err(InferenceError::Run(format!(
                "a pulse gave {} values, not one keypoint frame",
                motion.len()
            )));
        }
        self.pulses += 1;
        // Frames before the stream's start carry no keypoints; after it, NaN is an error.
        if frame >= self.delay_frames && motion.iter().any(|v| !v.is_finite()) {
            return Err(InferenceError::NonFiniteStream(frame - self.delay_frames));
        }
        Ok(motion)
    }
}
