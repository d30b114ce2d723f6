//! The beat network (`conductor-train train-beats`, ONNX: `mel` `(1, T, 128)` → `beats`
//! `(1, T, 29)`: beat, downbeat and the tempo belief's 27 bins; or `(1, T, 2)`, a network made
//! before the tempo output) run with tract: over a whole piece at once, or streamed one 90 Hz
//! frame at a time with tract-pulse. The network is causal, so both give the same activations.

use std::collections::HashMap;
use std::path::PathBuf;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::SimpleState;
use tract_pulse::internal::{PulsedModel, PulsedModelExt};

use conductor_models::MelSpectrogram;
use conductor_models::beats::Activation;
use conductor_models::beats::tempo::TEMPO_BINS;
use conductor_models::contract::N_MELS;

use crate::inference::chain;
use crate::inference::model_file::ModelFile;

/// The network's time symbol: 90 Hz frames.
const FRAMES_SYMBOL: &str = "T";
/// Activations per frame: beat, downbeat.
const BEAT_OUTPUTS: usize = 2;
/// Outputs per frame of a network with a tempo output: the activations, then the tempo bins.
const OUTPUTS_WITH_TEMPO: usize = BEAT_OUTPUTS + TEMPO_BINS;

/// Errors of the beat network.
#[derive(Debug, thiserror::Error)]
pub enum BeatNetworkError {
    /// The model file cannot be read.
    #[error("{path}")]
    Io {
        /// The model file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// tract cannot load, check or prepare the model.
    #[error("{path}: not a usable beat network: {reason}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// tract failed while running it.
    #[error("beat network: {0}")]
    Run(String),
    /// A beat network was given to trackers that follow the onset function.
    #[error("{path}: a beat network is followed only by the network's trackers, not the onsets'")]
    NotFollowed {
        /// The model file.
        path: PathBuf,
    },
}

/// A loaded network: its graph, time symbol, label and outputs per frame.
struct Loaded {
    typed: TypedModel,
    frames: Symbol,
    path: PathBuf,
    outputs: usize,
}

/// Loads, checks and declutters the ONNX beat network.
fn load_typed(model: &ModelFile) -> Result<Loaded, BeatNetworkError> {
    let path = model.label();
    let bytes = model.read().map_err(|e| match e {
        crate::inference::InferenceError::Io { path, source } => {
            BeatNetworkError::Io { path, source }
        }
        other => BeatNetworkError::Model {
            path: path.clone(),
            reason: other.to_string(),
        },
    })?;
    let bad = |reason: String| BeatNetworkError::Model {
        path: path.clone(),
        reason,
    };
    let typed = tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .and_then(|m| m.into_typed())
        .and_then(|m| m.into_decluttered())
        .map_err(|e| bad(chain(&e)))?;
    let frames = typed.symbols.sym(FRAMES_SYMBOL);
    let shape = |outlet| {
        typed
            .outlet_fact(outlet)
            .map(|f| f.shape.to_tvec())
            .map_err(|e| bad(chain(&e)))
    };
    let t = TDim::from(frames.clone());
    if typed.inputs.len() != 1 || typed.outputs.len() != 1 {
        return Err(bad(format!(
            "expected one input (mel) and one output (beats), found {} and {}",
            typed.inputs.len(),
            typed.outputs.len()
        )));
    }
    let expected = |width: usize| tvec![1.into(), t.clone(), (width as i64).into()];
    let mel = shape(typed.inputs[0])?;
    if mel != expected(N_MELS) {
        return Err(bad(format!(
            "mel has shape {mel:?}, expected {:?} (T = frames, symbolic)",
            expected(N_MELS)
        )));
    }
    let beats = shape(typed.outputs[0])?;
    let Some(outputs) = [OUTPUTS_WITH_TEMPO, BEAT_OUTPUTS]
        .into_iter()
        .find(|&width| beats == expected(width))
    else {
        return Err(bad(format!(
            "beats has shape {beats:?}, expected {:?} or {:?} (T = frames, symbolic)",
            expected(OUTPUTS_WITH_TEMPO),
            expected(BEAT_OUTPUTS)
        )));
    };
    Ok(Loaded {
        typed,
        frames,
        path,
        outputs,
    })
}

/// A frame's activation from its `outputs` (beat, downbeat, then the tempo bins if any) and
/// its `bands`.
fn activation(outputs: &[f32], bands: &[f32]) -> Activation {
    Activation::from_network(
        outputs.first().copied().unwrap_or(0.0),
        outputs.get(1).copied().unwrap_or(0.0),
        outputs.get(BEAT_OUTPUTS..).unwrap_or(&[]),
        bands,
    )
}

/// The beat network for whole pieces.
pub struct BeatNetwork(Loaded);

impl BeatNetwork {
    /// Loads an ONNX beat network (a file, or the bundled one) and checks its signature.
    pub fn load(model: impl Into<ModelFile>) -> Result<Self, BeatNetworkError> {
        load_typed(&model.into()).map(Self)
    }

    /// A plan for `frames` frames: a concrete length lets tract choose its kernels (the graph is
    /// small: planning takes milliseconds).
    fn plan(&self, frames: usize) -> Result<Arc<TypedRunnableModel>, BeatNetworkError> {
        let values = HashMap::from([(self.0.frames.clone(), TDim::from(frames as i64))]);
        self.0
            .typed
            .set_symbols(&values)
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| BeatNetworkError::Model {
                path: self.0.path.clone(),
                reason: chain(&e),
            })
    }

    /// Runs `frames` frames (`(frames, 128)` row-major) at once: `(frames, outputs)` values.
    fn run(&self, mel: &[f32]) -> Result<Vec<f32>, BeatNetworkError> {
        let frames = mel.len() / N_MELS;
        let plan = self.plan(frames)?;
        let run = |e: anyhow::Error| BeatNetworkError::Run(chain(&e));
        let input = Tensor::from_shape(&[1, frames, N_MELS], mel).map_err(run)?;
        let output = plan.run(tvec![input.into_tvalue()]).map_err(run)?;
        let view = output[0].try_as_plain_ram().map_err(run)?;
        Ok(view.as_slice::<f32>().map_err(run)?.to_vec())
    }

    /// Every frame's activations of a whole spectrogram. Non-finite bands are read as silence
    /// (0), as the stream reads them.
    pub fn activations(&self, mel: &MelSpectrogram) -> Result<Vec<Activation>, BeatNetworkError> {
        let bands: Vec<f32> = mel
            .as_flat()
            .iter()
            .map(|v| if v.is_finite() { *v } else { 0.0 })
            .collect();
        if bands.is_empty() {
            return Ok(Vec::new());
        }
        let outputs = self.run(&bands)?;
        Ok(outputs
            .chunks_exact(self.0.outputs)
            .zip(bands.chunks_exact(N_MELS))
            .map(|(o, b)| activation(o, b))
            .collect())
    }
}

/// The beat network streamed: one frame in, its activations out, at once (the network is
/// causal: the pulsed model has no delay).
pub struct BeatNetworkStream {
    state: TypedSimpleState,
    frames: usize,
}

impl BeatNetworkStream {
    /// Loads an ONNX beat network and prepares its streaming state.
    pub fn load(model: impl Into<ModelFile>) -> Result<Self, BeatNetworkError> {
        let Loaded {
            typed,
            frames,
            path,
            ..
        } = load_typed(&model.into())?;
        let bad = |reason: String| BeatNetworkError::Model {
            path: path.clone(),
            reason,
        };
        let pulsed = PulsedModel::new(&typed, frames, &1.to_dim())
            .map_err(|e| bad(format!("cannot stream it: {}", chain(&e))))?;
        let delay = pulsed
            .output_outlets()
            .and_then(|o| pulsed.outlet_fact(o[0]).cloned())
            .map_err(|e| bad(chain(&e)))?
            .stream
            .map(|s| s.delay)
            .ok_or_else(|| bad("the pulsed output has no streaming axis".into()))?;
        if delay != 0 {
            return Err(bad(format!(
                "it looks {delay} frames ahead; the beat network must be causal"
            )));
        }
        let plan = pulsed
            .into_typed()
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| bad(chain(&e)))?;
        let state = SimpleState::new(&plan).map_err(|e| bad(chain(&e)))?;
        Ok(Self { state, frames: 0 })
    }

    /// The next frame's activations (`bands`: 128 values in [0, 1], highest band first;
    /// non-finite ones read as 0).
    pub fn push(&mut self, bands: &[f32; N_MELS]) -> Result<Activation, BeatNetworkError> {
        let bands = bands.map(|v| if v.is_finite() { v } else { 0.0 });
        let run = |e: anyhow::Error| BeatNetworkError::Run(chain(&e));
        let input = Tensor::from_shape(&[1, 1, N_MELS], &bands).map_err(run)?;
        let output = self.state.run(tvec![input.into_tvalue()]).map_err(run)?;
        let view = output[0].try_as_plain_ram().map_err(run)?;
        let values = view.as_slice::<f32>().map_err(run)?;
        self.frames += 1;
        Ok(activation(values, &bands))
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }
}
