//! Rhythm density error: how far apart the motions' rhythm spectra are (paper eq. 7).

use super::welch::{SEGMENT_SAMPLES, welch_psd};
use super::{MetricsError, check_pair, columns, too_short};
use crate::Motion;
use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};

/// The Welch bins compared, `6..26` of 256-frame segments: 0.70 Hz (40 BPM, the slowest
/// tempo the paper allows for) to 2.93 Hz.
pub const RDE_BINS: std::ops::Range<usize> = 6..26;

/// `log(1e7 · mean_k (P̄(Ŷ)_k − P̄(Y)_k)² + 1)` over the bins [`RDE_BINS`], where `P̄` is the
/// mean over the 26 coordinates of their Welch PSDs at 30 Hz. Needs 256 frames (8.5 s).
pub fn rhythm_density_error(predicted: &Motion, truth: &Motion) -> Result<f64, MetricsError> {
    check_pair(predicted, truth)?;
    if predicted.frames() < SEGMENT_SAMPLES {
        return Err(too_short("RDE", SEGMENT_SAMPLES, predicted.frames()));
    }
    let (p, t) = (mean_psd(predicted), mean_psd(truth));
    let squared: f64 = RDE_BINS.map(|k| (p[k] - t[k]).powi(2)).sum();
    Ok((squared / RDE_BINS.len() as f64 * 1e7 + 1.0).ln())
}

fn mean_psd(motion: &Motion) -> Vec<f64> {
    let mut sum = vec![0.0; SEGMENT_SAMPLES / 2 + 1];
    for column in columns(motion) {
        for (s, p) in sum
            .iter_mut()
            .zip(welch_psd(&column, f64::from(MOTION_FRAME_HZ)))
        {
            *s += p;
        }
    }
    sum.iter()
        .map(|s| s / MOTION_VALUES_PER_FRAME as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::tests::motion;
    use super::*;

    #[test]
    fn rde_by_hand_for_a_beat_at_a_bin_frequency() {
        // Every coordinate beats at 1.875 Hz (bin 16) with amplitude a; the other is still.
        // Welch of a sine on a bin: the Hann window puts a fraction into bins 15, 16, 17;
        // P(16) = a² · n / (4 · fs · Σw²/n) ... computed here from the window directly.
        let a = 0.01;
        let n = SEGMENT_SAMPLES as f64;
        let beat = motion(900, |t, _| {
            0.5 + a * (2.0 * std::f64::consts::PI * 1.875 * t as f64 / 30.0).sin()
        });
        let still = motion(900, |_, _| 0.5);
        // A bin-centred sine through a periodic Hann window: |X_16| = a·n/4, |X_15| = |X_17| = a·n/8;
        // density = 2|X|² / (fs · Σw²) with Σw² = 3n/8.
        let density = |x: f64| 2.0 * x * x / (30.0 * 3.0 * n / 8.0);
        let centre = density(a * n / 4.0);
        let side = density(a * n / 8.0);
        let expected = ((centre.powi(2) + 2.0 * side.powi(2)) / 20.0 * 1e7 + 1.0).ln();
        let rde = rhythm_density_error(&beat, &still).unwrap();
        assert!(
            (rde - expected).abs() < 1e-4 * expected,
            "{rde} vs {expected}"
        );
        // Symmetric, and a slow sway below 0.7 Hz does not count.
        assert!((rhythm_density_error(&still, &beat).unwrap() - rde).abs() < 1e-12);
        let sway = motion(900, |t, _| {
            0.5 + 0.05 * (2.0 * std::f64::consts::PI * 0.2 * t as f64 / 30.0).sin()
        });
        assert!(rhythm_density_error(&sway, &still).unwrap() < 0.05 * rde);
    }
}
