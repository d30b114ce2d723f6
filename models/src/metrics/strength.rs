//! Strength contour error: how far apart the motions' intensity over time is (paper eq. 8).

use super::{MetricsError, check_pair, too_short};
use crate::Motion;
use crate::contract::MOTION_VALUES_PER_FRAME;

/// The strength contour's pooling window, in 30 Hz frames (2 s).
pub const SCE_POOL_FRAMES: usize = 60;
/// The strength contour's pooling stride, in 30 Hz frames (1 s).
pub const SCE_POOL_STRIDE: usize = 30;

/// `log(1e7 · mean_i (C(Ŷ)_i − C(Y)_i)² + 1)`, where the strength contour `C` is the absolute
/// mean over the 26 coordinates of the frame-to-frame differences (0 at the first frame),
/// average-pooled over 2 s windows every 1 s. Needs 60 frames (2 s).
pub fn strength_contour_error(predicted: &Motion, truth: &Motion) -> Result<f64, MetricsError> {
    check_pair(predicted, truth)?;
    if predicted.frames() < SCE_POOL_FRAMES {
        return Err(too_short("SCE", SCE_POOL_FRAMES, predicted.frames()));
    }
    let (p, t) = (strength_contour(predicted), strength_contour(truth));
    let squared: f64 = p.iter().zip(&t).map(|(a, b)| (a - b).powi(2)).sum();
    Ok((squared / p.len() as f64 * 1e7 + 1.0).ln())
}

/// The pooled strength contour: one value per second (windows of [`SCE_POOL_FRAMES`]).
pub fn strength_contour(motion: &Motion) -> Vec<f64> {
    let flat = motion.as_flat();
    let frame = |t: usize| &flat[t * MOTION_VALUES_PER_FRAME..(t + 1) * MOTION_VALUES_PER_FRAME];
    let speed: Vec<f64> = (0..motion.frames())
        .map(|t| {
            if t == 0 {
                return 0.0;
            }
            let sum: f64 = frame(t - 1)
                .iter()
                .zip(frame(t))
                .map(|(a, b)| f64::from(*a) - f64::from(*b))
                .sum();
            (sum / MOTION_VALUES_PER_FRAME as f64).abs()
        })
        .collect();
    let windows = speed.len().saturating_sub(SCE_POOL_FRAMES) / SCE_POOL_STRIDE + 1;
    (0..windows)
        .map(|w| {
            let start = w * SCE_POOL_STRIDE;
            speed[start..start + SCE_POOL_FRAMES].iter().sum::<f64>() / SCE_POOL_FRAMES as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::tests::motion;
    use super::*;

    #[test]
    fn sce_by_hand_for_constant_speeds() {
        // Every coordinate moves 0.001 per frame in the truth and 0.003 in the prediction: the
        // contour is 0.001 (resp. 0.003) except the first window, which holds one zero.
        let truth = motion(150, |t, _| 0.001 * t as f64);
        let fast = motion(150, |t, _| 0.5 - 0.003 * t as f64);
        let contour = strength_contour(&truth);
        assert_eq!(contour.len(), 4); // (150 − 60) / 30 + 1
        assert!((contour[0] - 0.001 * 59.0 / 60.0).abs() < 1e-9);
        assert!(contour[1..].iter().all(|c| (c - 0.001).abs() < 1e-9));
        let first = 0.002 * 59.0 / 60.0;
        let expected = ((first * first + 3.0 * 0.002f64.powi(2)) / 4.0 * 1e7 + 1.0).ln();
        let sce = strength_contour_error(&fast, &truth).unwrap();
        assert!((sce - expected).abs() < 1e-4, "{sce} vs {expected}");
    }

    #[test]
    fn sce_sees_intensity_not_position() {
        let truth = motion(120, |t, _| 0.001 * t as f64);
        let shifted = motion(120, |t, _| 0.3 + 0.001 * t as f64);
        assert!(strength_contour_error(&shifted, &truth).unwrap() < 1e-6);
    }
}
