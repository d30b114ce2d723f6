//! The M²S-GAN paper's evaluation metrics (section 6.2), computed exactly as the official
//! evaluation code computes them, plus beat alignment against known beats.
//!
//! Where the paper's formulas and the official code differ, the code is followed, since it made
//! the paper's numbers: RDE averages the 26 PSDs and the squared differences (the paper writes
//! sums), SCE averages the 26 absolute speeds (the paper writes a sum) and SE is the L1 distance
//! of motion features (the paper writes MSE). The two metrics that need networks, SE and W-dis,
//! take the networks' outputs ([`sync_error`], [`wasserstein_distance`]): the networks live behind
//! the `train` feature. [`beat_onset_contrast`] says how clearly music marks given beats.

mod beats;
mod onsets;
mod rhythm;
mod strength;
pub mod welch;

pub use beats::{
    BeatAlignment, ICTUS_MIN_DEPTH, ICTUS_MIN_SPACING_S, ICTUS_TOLERANCE_S, align_ictus,
    beat_alignment, ictus_times_in, ictus_times_s,
};
pub use onsets::beat_onset_contrast;
pub use rhythm::{RDE_BINS, rhythm_density_error};
pub use strength::{SCE_POOL_FRAMES, SCE_POOL_STRIDE, strength_contour_error};

use crate::Motion;
use crate::contract::MOTION_VALUES_PER_FRAME;

/// Errors of the metrics: the two motions cannot be compared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Prediction and truth have different lengths.
    #[error("the prediction has {predicted} frames but the truth has {truth}")]
    LengthMismatch {
        /// Frames of the prediction.
        predicted: usize,
        /// Frames of the truth.
        truth: usize,
    },
    /// Too few frames for a metric's window.
    #[error("{metric} needs at least {needed} frames ({needed_s:.1} s), the motion has {frames}")]
    TooShort {
        /// The metric.
        metric: &'static str,
        /// Frames needed.
        needed: usize,
        /// The same in seconds at 30 Hz.
        needed_s: f64,
        /// Frames given.
        frames: usize,
    },
    /// A value is NaN or infinite.
    #[error("the {which} motion has a non-finite value at frame {frame}")]
    NonFinite {
        /// `"predicted"` or `"true"`.
        which: &'static str,
        /// The first frame with one.
        frame: usize,
    },
}

/// The model-free metrics of a predicted motion against the true one.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MotionMetrics {
    /// Mean squared error over all values.
    pub mse: f64,
    /// Rhythm density error (see [`rhythm_density_error`]).
    pub rde: f64,
    /// Strength contour error (see [`strength_contour_error`]).
    pub sce: f64,
    /// Standard deviation of the prediction ([`standard_deviation`]).
    pub sd: f64,
    /// Standard deviation of the truth.
    pub sd_truth: f64,
    /// Standard deviation percentage: `100 · sd / sd_truth`.
    pub sdp: f64,
}

/// Computes [`MotionMetrics`] of `predicted` against `truth` (same length, at least
/// [`welch::SEGMENT_SAMPLES`] frames).
pub fn motion_metrics(predicted: &Motion, truth: &Motion) -> Result<MotionMetrics, MetricsError> {
    check_pair(predicted, truth)?;
    let sd = standard_deviation(predicted);
    let sd_truth = standard_deviation(truth);
    Ok(MotionMetrics {
        mse: mean_squared_error(predicted, truth)?,
        rde: rhythm_density_error(predicted, truth)?,
        sce: strength_contour_error(predicted, truth)?,
        sd,
        sd_truth,
        sdp: 100.0 * sd / sd_truth,
    })
}

/// The mean of the squared differences of all `(T, 13, 2)` values.
pub fn mean_squared_error(predicted: &Motion, truth: &Motion) -> Result<f64, MetricsError> {
    check_pair(predicted, truth)?;
    let (p, t) = (predicted.as_flat(), truth.as_flat());
    let sum: f64 = p
        .iter()
        .zip(t)
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
        .sum();
    Ok(sum / p.len().max(1) as f64)
}

/// The paper's SD: each of the 26 coordinates' standard deviation over time (unbiased, as
/// `torch.std`), averaged. 0 for fewer than two frames.
pub fn standard_deviation(motion: &Motion) -> f64 {
    let frames = motion.frames();
    if frames < 2 {
        return 0.0;
    }
    let columns = columns(motion);
    columns
        .iter()
        .map(|c| {
            let mean = c.iter().sum::<f64>() / frames as f64;
            (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (frames - 1) as f64).sqrt()
        })
        .sum::<f64>()
        / MOTION_VALUES_PER_FRAME as f64
}

/// Sync error: the mean absolute difference of the motion encoder's features of the predicted
/// and the true motion (the official code's L1), features as flat equal-length slices.
pub fn sync_error(predicted_features: &[f32], true_features: &[f32]) -> f64 {
    let n = predicted_features.len().min(true_features.len()).max(1);
    predicted_features
        .iter()
        .zip(true_features)
        .map(|(a, b)| f64::from((a - b).abs()))
        .sum::<f64>()
        / n as f64
}

/// W-dis: the critic's mean score of the true motion minus its mean score of the predicted one.
pub fn wasserstein_distance(critic_on_truth: &[f32], critic_on_predicted: &[f32]) -> f64 {
    mean(critic_on_truth) - mean(critic_on_predicted)
}

fn mean(values: &[f32]) -> f64 {
    values.iter().map(|v| f64::from(*v)).sum::<f64>() / values.len().max(1) as f64
}

/// The 26 coordinate time series of a motion, in `f64`.
fn columns(motion: &Motion) -> Vec<Vec<f64>> {
    let flat = motion.as_flat();
    (0..MOTION_VALUES_PER_FRAME)
        .map(|j| {
            flat.iter()
                .skip(j)
                .step_by(MOTION_VALUES_PER_FRAME)
                .map(|v| f64::from(*v))
                .collect()
        })
        .collect()
}

fn check_pair(predicted: &Motion, truth: &Motion) -> Result<(), MetricsError> {
    if predicted.frames() != truth.frames() {
        return Err(MetricsError::LengthMismatch {
            predicted: predicted.frames(),
            truth: truth.frames(),
        });
    }
    for (which, motion) in [("predicted", predicted), ("true", truth)] {
        if let Some(i) = motion.as_flat().iter().position(|v| !v.is_finite()) {
            return Err(MetricsError::NonFinite {
                which,
                frame: i / MOTION_VALUES_PER_FRAME,
            });
        }
    }
    Ok(())
}

fn too_short(metric: &'static str, needed: usize, frames: usize) -> MetricsError {
    MetricsError::TooShort {
        metric,
        needed,
        needed_s: needed as f64 / f64::from(crate::contract::MOTION_FRAME_HZ),
        frames,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A motion whose coordinate `j` at frame `t` is `f(t, j)`.
    pub(crate) fn motion(frames: usize, f: impl Fn(usize, usize) -> f64) -> Motion {
        let values = (0..frames)
            .flat_map(|t| (0..MOTION_VALUES_PER_FRAME).map(move |j| (t, j)))
            .map(|(t, j)| f(t, j) as f32)
            .collect();
        Motion::from_flat(values).unwrap()
    }

    #[test]
    fn mse_and_sd_by_hand() {
        // Truth alternates 0, 1 on every coordinate; the prediction is 0.5 throughout.
        let truth = motion(4, |t, _| (t % 2) as f64);
        let flat = motion(4, |_, _| 0.5);
        assert!((mean_squared_error(&flat, &truth).unwrap() - 0.25).abs() < 1e-12);
        // Unbiased std of 0, 1, 0, 1: sqrt(1 / 3).
        assert!((standard_deviation(&truth) - (1.0f64 / 3.0).sqrt()).abs() < 1e-7);
        assert_eq!(standard_deviation(&flat), 0.0);
    }

    #[test]
    fn sdp_is_the_amplitude_ratio() {
        let wave = |a: f64| move |t: usize, j: usize| 0.5 + a * ((t as f64) * 0.3 + j as f64).sin();
        let truth = motion(300, wave(0.1));
        let half = motion(300, wave(0.05));
        let m = motion_metrics(&half, &truth).unwrap();
        assert!((m.sdp - 50.0).abs() < 1e-3, "{}", m.sdp);
        let same = motion_metrics(&truth, &truth).unwrap();
        assert_eq!((same.mse, same.rde, same.sce), (0.0, 0.0, 0.0));
        assert!((same.sdp - 100.0).abs() < 1e-9);
    }

    #[test]
    fn mismatched_short_and_non_finite_motions_are_refused() {
        let a = motion(300, |_, _| 0.5);
        let b = motion(299, |_, _| 0.5);
        assert_eq!(
            motion_metrics(&a, &b),
            Err(MetricsError::LengthMismatch {
                predicted: 300,
                truth: 299
            })
        );
        let short = motion(100, |_, _| 0.5);
        assert!(matches!(
            motion_metrics(&short, &short),
            Err(MetricsError::TooShort { needed: 256, .. })
        ));
        let nan = motion(300, |t, _| if t == 7 { f64::NAN } else { 0.5 });
        assert_eq!(
            motion_metrics(&nan, &a),
            Err(MetricsError::NonFinite {
                which: "predicted",
                frame: 7
            })
        );
    }

    #[test]
    fn network_metrics_from_outputs() {
        assert!((sync_error(&[1.0, 2.0, 3.0], &[1.0, 0.0, 4.0]) - 1.0).abs() < 1e-12);
        assert!((wasserstein_distance(&[1.0, 3.0], &[0.5]) - 1.5).abs() < 1e-12);
    }
}
