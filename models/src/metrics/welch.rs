//! Welch's power spectral density, as `scipy.signal.welch(x, fs)` computes it with its defaults:
//! a periodic Hann window of 256 samples (the whole signal when shorter), half-overlapping
//! segments, each segment's mean removed, one-sided density scaling, segments averaged.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// scipy's default segment length, in samples.
pub const SEGMENT_SAMPLES: usize = 256;

/// The one-sided PSD of `signal` sampled at `rate_hz`: `segment / 2 + 1` bins spaced
/// `rate_hz / segment` apart, in (unit²)/Hz, where `segment` is [`SEGMENT_SAMPLES`] or the
/// signal's length when shorter. Empty for an empty signal.
pub fn welch_psd(signal: &[f64], rate_hz: f64) -> Vec<f64> {
    let segment = signal.len().min(SEGMENT_SAMPLES);
    if segment == 0 {
        return Vec::new();
    }
    let step = segment - segment / 2;
    let segments = (signal.len() - segment / 2) / step;
    // Periodic Hann (scipy's get_window default for spectral analysis).
    let window: Vec<f64> = (0..segment)
        .map(|n| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * n as f64 / segment as f64).cos())
        .collect();
    let scale = 1.0 / (rate_hz * window.iter().map(|w| w * w).sum::<f64>());
    let bins = segment / 2 + 1;
    let fft = FftPlanner::new().plan_fft_forward(segment);
    let mut buffer = vec![Complex::new(0.0, 0.0); segment];
    let mut psd = vec![0.0; bins];
    for s in 0..segments {
        let part = &signal[s * step..s * step + segment];
        let mean = part.iter().sum::<f64>() / segment as f64;
        for ((b, x), w) in buffer.iter_mut().zip(part).zip(&window) {
            *b = Complex::new((x - mean) * w, 0.0);
        }
        fft.process(&mut buffer);
        for (p, b) in psd.iter_mut().zip(&buffer) {
            *p += b.norm_sqr() * scale;
        }
    }
    for (k, p) in psd.iter_mut().enumerate() {
        *p /= segments as f64;
        // One-sided: fold the negative frequencies in, except DC and (even length) Nyquist.
        let nyquist = segment.is_multiple_of(2) && k == segment / 2;
        if k != 0 && !nyquist {
            *p *= 2.0;
        }
    }
    psd
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sine_puts_its_power_at_its_frequency_and_parseval_holds() {
        // 30 Hz sampling, a 1.875 Hz sine (bin 16 exactly) of amplitude 2: power A²/2 = 2.
        let rate = 30.0;
        let signal: Vec<f64> = (0..900)
            .map(|n| 2.0 * (2.0 * std::f64::consts::PI * 1.875 * n as f64 / rate).sin())
            .collect();
        let psd = welch_psd(&signal, rate);
        assert_eq!(psd.len(), 129);
        let peak = (0..psd.len())
            .max_by(|&a, &b| psd[a].total_cmp(&psd[b]))
            .unwrap();
        assert_eq!(peak, 16);
        // The integral of the density is the signal's power (Hann leaks into the neighbours).
        let power: f64 = psd.iter().sum::<f64>() * rate / SEGMENT_SAMPLES as f64;
        assert!((power - 2.0).abs() < 0.02, "power {power}");
    }

    #[test]
    fn a_constant_has_no_power_and_short_signals_use_one_segment() {
        assert!(welch_psd(&[3.0; 600], 30.0).iter().all(|p| p.abs() < 1e-20));
        assert_eq!(welch_psd(&[1.0, 2.0, 0.0, 5.0], 30.0).len(), 3);
        assert!(welch_psd(&[], 30.0).is_empty());
    }
}
