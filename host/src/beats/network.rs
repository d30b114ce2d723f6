//! The beat network (`conductor-train train-beats`, ONNX: `mel` `(1, T, 128)` → `beats`
//! `(1, T, 29)`: beat, downbeat and the tempo belief's 27 bins; or `(1, T, 2)`, a network made
//! before the tempo output) run with tract: over a whole piece at once, or streamed one 90 Hz
//! frame at a time with tract-pulse. The network is causal, so both give the same activations.
//!
//! A network for whole files (`train-beats --lookahead-frames N`, the file's metadata
//! `lookahead_frames`) hears `N` frames past each frame before it speaks of it: its
//! activations are read that much later, after the piece has been followed by `N` frames of
//! silence. It cannot be streamed.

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
    /// A network that hears past each beat was asked to run on a stream.
    #[error(
        "{path}: this beat network hears {frames} frames (90 Hz) past each beat, so it follows whole files only, not a stream"
    )]
    NotCausal {
        /// The model file.
        path: PathBuf,
        /// Its lookahead, frames.
        frames: usize,
    },
    /// A beat network was given to trackers that follow the onset function.
    #[error("{path}: a beat network is followed only by the network's trackers, not the onsets'")]
    NotFollowed {
        /// The model file.
        path: PathBuf,
    },
}

/// The metadata property that holds a network's lookahead, as tract names it.
const LOOKAHEAD_PROPERTY: &str = "onnx.metadata_props.lookahead_frames";
/// The longest lookahead taken (frames): more than the network's receptive field is not a
/// network this project makes.
const MAX_LOOKAHEAD_FRAMES: usize = 1024;

/// A loaded network: its graph, time symbol, label, outputs per frame and lookahead (frames).
struct Loaded {
    typed: TypedModel,
    frames: Symbol,
    path: PathBuf,
    outputs: usize,
    lookahead_frames: usize,
}

/// The lookahead that `typed`'s metadata names (0 without one).
fn lookahead_frames(typed: &TypedModel) -> Result<usize, String> {
    let Some(value) = typed.properties.get(LOOKAHEAD_PROPERTY) else {
        return Ok(0);
    };
    let text = value
        .try_as_plain_ram()
        .ok()
        .and_then(|v| v.as_slice::<String>().ok().and_then(|s| s.first().cloned()))
        .ok_or("its lookahead_frames metadata is not text")?;
    text.trim()
        .parse::<usize>()
        .ok()
        .filter(|&n| n <= MAX_LOOKAHEAD_FRAMES)
        .ok_or(format!(
            "its lookahead_frames metadata {text:?} is not a number of frames from 0 to {MAX_LOOKAHEAD_FRAMES}"
        ))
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
    let lookahead_frames = lookahead_frames(&typed).map_err(bad)?;
    Ok(Loaded {
        typed,
        frames,
        path,
        outputs,
        lookahead_frames,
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

    /// Frames (90 Hz) it hears past each frame before it speaks of it: 0 for a causal network.
    pub fn lookahead_frames(&self) -> usize {
        self.0.lookahead_frames
    }

    /// Every frame's activations of a whole spectrogram. Non-finite bands are read as silence
    /// (0), as the stream reads them; a network with a lookahead hears the piece followed by
    /// that much silence.
    pub fn activations(&self, mel: &MelSpectrogram) -> Result<Vec<Activation>, BeatNetworkError> {
        let mut bands: Vec<f32> = mel
            .as_flat()
            .iter()
            .map(|v| if v.is_finite() { *v } else { 0.0 })
            .collect();
        if bands.is_empty() {
            return Ok(Vec::new());
        }
        let frames = bands.len() / N_MELS;
        bands.resize((frames + self.0.lookahead_frames) * N_MELS, 0.0);
        let outputs = self.run(&bands)?;
        Ok(outputs
            .chunks_exact(self.0.outputs)
            .skip(self.0.lookahead_frames)
            .zip(bands.chunks_exact(N_MELS).take(frames))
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
            lookahead_frames,
            ..
        } = load_typed(&model.into())?;
        if lookahead_frames > 0 {
            return Err(BeatNetworkError::NotCausal {
                path,
                frames: lookahead_frames,
            });
        }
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
