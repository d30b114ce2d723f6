//! Evaluating a generator on a held-out split: the paper's metrics on windows (as the official
//! evaluator computes them) and the beat alignment of whole pieces against their known beats.
//! The generator is burn's module or an exported ONNX file run by tract, as the runtime runs it
//! ([`MotionSource`]), so that a shipped model is measured as it ships.

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Distribution, Tensor, TensorData};
use serde::Serialize;

use crate::Motion;
use crate::contract::{
    MEL_FRAMES_PER_MOTION_FRAME, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS, NOISE_DIM,
};
use crate::dataset::{DatasetError, Split};
use crate::discriminator::Discriminator;
use crate::generator::Generator;
use crate::m2snet::MotionEncoder;
use crate::metrics::{
    BeatAlignment, MetricsError, MotionMetrics, beat_alignment, motion_metrics, sync_error,
    wasserstein_distance,
};

/// What makes motion of music, one window at a time.
pub trait MotionSource {
    /// `(1, 30·S, 13, 2)` motion of `(1, 90·S, 128)` features and `(1, S, 8)` noise.
    fn motion(&self, mel: Tensor<3>, noise: Tensor<3>) -> Result<Tensor<4>, EvaluationError>;
}

impl MotionSource for Generator {
    fn motion(&self, mel: Tensor<3>, noise: Tensor<3>) -> Result<Tensor<4>, EvaluationError> {
        Ok(self.forward(mel, noise))
    }
}

/// An exported generator (ONNX, as `conductor-train export` writes it and the runtime loads
/// it) run by tract for windows of one length.
pub struct OnnxGenerator {
    path: PathBuf,
    seconds: usize,
    plan: std::sync::Arc<tract_onnx::prelude::TypedRunnableModel>,
}

impl OnnxGenerator {
    /// Loads `path` and plans it for windows of `seconds`.
    pub fn open(path: &Path, seconds: usize) -> Result<Self, EvaluationError> {
        use tract_onnx::prelude::{
            DatumExt, Framework, InferenceModelExt, IntoRunnable, TractError,
        };
        let onnx = |e: TractError| EvaluationError::Onnx {
            path: path.to_path_buf(),
            reason: format!("{e:#}"),
        };
        let mel_frames = seconds * MOTION_FRAME_HZ as usize * MEL_FRAMES_PER_MOTION_FRAME;
        let plan = tract_onnx::onnx()
            .model_for_path(path)
            .and_then(|m| {
                m.with_input_fact(0, f32::fact([1, mel_frames, N_MELS]).into())?
                    .with_input_fact(1, f32::fact([1, seconds, NOISE_DIM]).into())?
                    .into_optimized()?
                    .into_runnable()
            })
            .map_err(onnx)?;
        Ok(Self {
            path: path.to_path_buf(),
            seconds,
            plan,
        })
    }
}

impl MotionSource for OnnxGenerator {
    fn motion(&self, mel: Tensor<3>, noise: Tensor<3>) -> Result<Tensor<4>, EvaluationError> {
        use tract_onnx::prelude::{IntoTValue, TractError, tvec};
        let onnx = |e: TractError| EvaluationError::Onnx {
            path: self.path.clone(),
            reason: format!("{e:#}"),
        };
        let device = mel.device();
        let [_, frames, _] = mel.dims();
        if frames != self.seconds * MOTION_FRAME_HZ as usize * MEL_FRAMES_PER_MOTION_FRAME {
            return Err(EvaluationError::Onnx {
                path: self.path.clone(),
                reason: format!(
                    "planned for {} s windows, given {frames} frames",
                    self.seconds
                ),
            });
        }
        let input = |t: Tensor<3>| {
            let dims = t.dims();
            tract_onnx::prelude::Tensor::from_shape(&dims, &values(t)).map(|t| t.into_tvalue())
        };
        let outputs = self
            .plan
            .run(tvec![
                input(mel).map_err(onnx)?,
                input(noise).map_err(onnx)?
            ])
            .map_err(onnx)?;
        let motion = outputs[0]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
            .map_err(onnx)?;
        let frames = frames / MEL_FRAMES_PER_MOTION_FRAME;
        if motion.len() != frames * MOTION_VALUES_PER_FRAME {
            return Err(EvaluationError::Onnx {
                path: self.path.clone(),
                reason: format!("{} motion values for {frames} frames", motion.len()),
            });
        }
        Ok(Tensor::from_data(
            TensorData::new(motion, [1, frames, 13, 2]),
            &device,
        ))
    }
}

/// The networks that measure SE and W-dis, when available.
pub struct Judges<'a> {
    /// The motion encoder of an M²S-Net trained on the test split (the sync error).
    pub sync: Option<&'a MotionEncoder>,
    /// A trained critic (the Wasserstein distance).
    pub critic: Option<&'a Discriminator>,
}

/// Mean metrics over a split.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationReport {
    /// Pieces evaluated.
    pub pieces: usize,
    /// Windows the paper's metrics were averaged over.
    pub windows: usize,
    /// Window length, s.
    pub window_s: usize,
    /// The model-free metrics, each the mean over the windows (SDP from the mean SDs).
    #[serde(flatten)]
    pub metrics: MotionMetrics,
    /// Mean sync error, with a sync network.
    pub se: Option<f64>,
    /// Mean W-dis, with a critic.
    pub w_dis: Option<f64>,
    /// Beat alignment of the generated motion, averaged over pieces with beats.
    pub beat_alignment: Option<MeanAlignment>,
    /// The same for the true motion (the dataset's own conductor).
    pub truth_beat_alignment: Option<MeanAlignment>,
}

/// Beat alignment averaged over pieces.
#[derive(Debug, Clone, Serialize)]
pub struct MeanAlignment {
    /// Mean F-measure (± 70 ms).
    pub f_measure: f64,
    /// Mean precision.
    pub precision: f64,
    /// Mean recall.
    pub recall: f64,
    /// Median of the pieces' tempo ratios.
    pub tempo_ratio: Option<f64>,
    /// Median of the pieces' median ictus-to-beat offsets, s.
    pub median_offset_s: Option<f64>,
    /// Pieces.
    pub pieces: usize,
}

fn mean_alignment(all: &[BeatAlignment]) -> Option<MeanAlignment> {
    if all.is_empty() {
        return None;
    }
    let mean =
        |f: &dyn Fn(&BeatAlignment) -> f64| all.iter().map(f).sum::<f64>() / all.len() as f64;
    let median = |f: &dyn Fn(&BeatAlignment) -> Option<f64>| {
        let mut v: Vec<f64> = all.iter().filter_map(f).collect();
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| v[v.len() / 2])
    };
    Some(MeanAlignment {
        f_measure: mean(&|a| a.f_measure),
        precision: mean(&|a| a.precision),
        recall: mean(&|a| a.recall),
        tempo_ratio: median(&|a| a.tempo_ratio),
        median_offset_s: median(&|a| a.median_offset_s),
        pieces: all.len(),
    })
}

/// Errors of an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    /// The split cannot be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// A metric cannot be computed.
    #[error("{piece}")]
    Metric {
        /// The piece's folder.
        piece: String,
        /// Why.
        source: MetricsError,
    },
    /// An ONNX generator cannot be loaded or run.
    #[error("{path}: {reason}")]
    Onnx {
        /// The file.
        path: PathBuf,
        /// tract's message.
        reason: String,
    },
    /// No piece is long enough for one window.
    #[error("no piece of {split} is {window_s} s long")]
    NoWindow {
        /// The split's folder.
        split: String,
        /// The window length.
        window_s: usize,
    },
}

/// Generates every piece of `split` window by window (`window_s` each, noise drawn from
/// `seed`) and compares it with the truth.
pub fn evaluate(
    generator: &dyn MotionSource,
    split: &Split,
    window_s: usize,
    seed: u64,
    judges: &Judges,
    device: &Device,
) -> Result<EvaluationReport, EvaluationError> {
    device.seed(seed);
    let frames = window_s * MOTION_FRAME_HZ as usize;
    let (mut sums, mut windows) = ([0.0f64; 5], 0usize);
    let (mut se, mut w_dis) = (Vec::new(), Vec::new());
    let (mut alignments, mut truth_alignments) = (Vec::new(), Vec::new());
    for index in 0..split.pieces.len() {
        let piece = split.piece(index)?;
        let name = piece.dir.display().to_string();
        let count = piece.motion.frames() / frames;
        let mut generated = Vec::with_capacity(count * frames * MOTION_VALUES_PER_FRAME);
        for w in 0..count {
            let mel_frames = frames * MEL_FRAMES_PER_MOTION_FRAME;
            let mel = &piece.mel.as_flat()[w * mel_frames * N_MELS..(w + 1) * mel_frames * N_MELS];
            let mel = Tensor::<3>::from_data(
                TensorData::new(mel.to_vec(), [1, mel_frames, N_MELS]),
                device,
            );
            let noise = Tensor::<3>::random(
                [1, window_s, NOISE_DIM],
                Distribution::Normal(0.0, 1.0),
                device,
            );
            let fake = generator.motion(mel, noise)?;
            let truth_values = piece.motion.as_flat()
                [w * frames * MOTION_VALUES_PER_FRAME..(w + 1) * frames * MOTION_VALUES_PER_FRAME]
                .to_vec();
            let real = Tensor::<4>::from_data(
                TensorData::new(truth_values.clone(), [1, frames, 13, 2]),
                device,
            );
            if let Some(encoder) = judges.sync {
                let a: Vec<f32> = values(encoder.forward(fake.clone()));
                let b: Vec<f32> = values(encoder.forward(real.clone()));
                se.push(sync_error(&a, &b));
            }
            if let Some(critic) = judges.critic {
                let on_real: Vec<f32> = values(critic.forward(real));
                let on_fake: Vec<f32> = values(critic.forward(fake.clone()));
                w_dis.push(wasserstein_distance(&on_real, &on_fake));
            }
            let fake_values: Vec<f32> = values(fake);
            let (p, t) = (
                Motion::from_flat(fake_values.clone()).expect("whole frames"),
                Motion::from_flat(truth_values).expect("whole frames"),
            );
            let m = motion_metrics(&p, &t).map_err(|source| EvaluationError::Metric {
                piece: name.clone(),
                source,
            })?;
            for (s, v) in sums.iter_mut().zip([m.mse, m.rde, m.sce, m.sd, m.sd_truth]) {
                *s += v;
            }
            windows += 1;
            generated.extend(fake_values);
        }
        if let (Some(beats), false) = (&piece.beats, generated.is_empty()) {
            let motion = Motion::from_flat(generated).expect("whole frames");
            alignments.push(beat_alignment(&motion, &beats.beats));
            let truth =
                Motion::from_flat(piece.motion.as_flat()[..motion.as_flat().len()].to_vec())
                    .expect("whole frames");
            truth_alignments.push(beat_alignment(&truth, &beats.beats));
        }
    }
    if windows == 0 {
        return Err(EvaluationError::NoWindow {
            split: split.dir.display().to_string(),
            window_s,
        });
    }
    let mean = |i: usize| sums[i] / windows as f64;
    let average = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    Ok(EvaluationReport {
        pieces: split.pieces.len(),
        windows,
        window_s,
        metrics: MotionMetrics {
            mse: mean(0),
            rde: mean(1),
            sce: mean(2),
            sd: mean(3),
            sd_truth: mean(4),
            sdp: 100.0 * mean(3) / mean(4),
        },
        se: average(&se),
        w_dis: average(&w_dis),
        beat_alignment: mean_alignment(&alignments),
        truth_beat_alignment: mean_alignment(&truth_alignments),
    })
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec()
        .unwrap_or_default()
}
