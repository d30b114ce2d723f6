//! The official M²S-GAN mel features: the network's input contract.
//!
//! Exactly the pipeline of the official code, which uses librosa 0.11 and OpenCV:
//! 1. STFT with a 2048-point periodic Hann window, hop 256, centred frames with zero padding;
//!    power spectrum (`|X|²`);
//! 2. 128 Slaney mel bands over 0–11 025 Hz with Slaney area normalisation;
//! 3. `power_to_db(ref=max)`: `10·log10(max(1e-10, P)) − 10·log10(max(1e-10, max P))`, floored at
//!    80 dB below the peak;
//! 4. `|dB + 80| / 80`, so the features lie in [0, 1] (1 at the loudest band of the file);
//! 5. the frequency axis flipped (column 0 is the highest band);
//! 6. the time axis resized linearly from 86.13 Hz to `int(len / 22 050 · 90)` frames at 90 Hz,
//!    as OpenCV's `INTER_LINEAR` does.
//!
//! The input is mono audio at [`SAMPLE_RATE_HZ`]; decoding and resampling are the caller's job.

mod filterbank;
mod log10;
mod resize;
mod streaming;

use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

pub use filterbank::{FFT_BINS, MelFilterBank};
pub use log10::log10_positive;
pub use resize::resize_rows_linear;
pub use streaming::{MelFrame, Reference, StreamingMel};

use crate::contract::{HOP_SAMPLES, N_FFT, N_MELS, SAMPLE_RATE_HZ, mel_frames_for_samples};

/// Floor of the power before taking logarithms (librosa's `amin`).
pub const AMIN: f32 = 1e-10;
/// Dynamic range kept below the peak, in dB (librosa's `top_db`).
pub const TOP_DB: f32 = 80.0;

/// Errors of feature extraction.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MelError {
    /// The audio is shorter than one 90 Hz frame.
    #[error(
        "audio too short for one mel frame: {samples} samples at {SAMPLE_RATE_HZ} Hz, need at least {required}"
    )]
    TooShort {
        /// Samples given.
        samples: usize,
        /// Samples needed for one frame.
        required: usize,
    },
    /// A sample is NaN or infinite.
    #[error("audio sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
        /// Its value.
        value: f32,
    },
}

/// Mel features at [`MEL_FRAME_HZ`](crate::contract::MEL_FRAME_HZ): `(frames, 128)` values in
/// [0, 1], row-major, column 0 the highest band.
#[derive(Clone, Debug, PartialEq)]
pub struct MelSpectrogram {
    frames: usize,
    values: Vec<f32>,
}

impl MelSpectrogram {
    /// Wraps `(frames, 128)` row-major values. Returns `None` unless the length is a multiple of 128.
    pub fn from_flat(values: Vec<f32>) -> Option<Self> {
        values.len().is_multiple_of(N_MELS).then_some(Self {
            frames: values.len() / N_MELS,
            values,
        })
    }

    /// Number of 90 Hz frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The row-major `(frames, 128)` values.
    pub fn as_flat(&self) -> &[f32] {
        &self.values
    }

    /// Frame `t` (128 bands, highest first).
    pub fn frame(&self, t: usize) -> &[f32] {
        &self.values[t * N_MELS..(t + 1) * N_MELS]
    }

    /// Consumes the spectrogram, returning its values.
    pub fn into_flat(self) -> Vec<f32> {
        self.values
    }
}

/// Computes the official features. Holds the FFT plan, window and filter bank, so build it once
/// and reuse it.
///
/// Frames are transformed two at a time: one windowed frame in the real part and the next in the
/// imaginary part of a single complex FFT. Both spectra follow from the Hermitian symmetry of real
/// signals (`A[k] = (Z[k] + Z*[N−k]) / 2`, `B[k] = (Z[k] − Z*[N−k]) / 2i`), so the pair costs one
/// complex transform and no twiddle pass.
pub struct MelExtractor {
    fft: Arc<dyn Fft<f32>>,
    window: Vec<f32>,
    filters: MelFilterBank,
    buffer: Vec<Complex<f32>>,
    scratch: Vec<Complex<f32>>,
    power: [Vec<f32>; 2],
}

impl Default for MelExtractor {
    fn default() -> Self {
        Self::new()
    }
}

impl MelExtractor {
    /// Plans the FFT and precomputes the window and filter bank.
    pub fn new() -> Self {
        let fft = FftPlanner::<f32>::new().plan_fft_forward(N_FFT);
        // scipy.signal.get_window("hann", N, fftbins=True): the periodic Hann window.
        let window = (0..N_FFT)
            .map(|n| {
                let phase = 2.0 * std::f64::consts::PI * n as f64 / N_FFT as f64;
                (0.5 - 0.5 * phase.cos()) as f32
            })
            .collect();
        let scratch = vec![Complex::default(); fft.get_inplace_scratch_len()];
        Self {
            fft,
            window,
            filters: MelFilterBank::official(),
            buffer: vec![Complex::default(); N_FFT],
            scratch,
            power: [vec![0.0; FFT_BINS], vec![0.0; FFT_BINS]],
        }
    }

    /// The filter bank in use.
    pub fn filters(&self) -> &MelFilterBank {
        &self.filters
    }

    /// Mel band powers of one STFT frame: `window` holds [`N_FFT`] samples centred on the frame's
    /// time; writes [`N_MELS`] powers, lowest band first.
    pub fn frame_power(&mut self, window: &[f32], mel: &mut [f32]) {
        let mut unused = [0.0; N_MELS];
        self.frame_pair_power(window, None, mel, &mut unused);
    }

    /// Mel band powers of two STFT frames in one transform; `second` absent counts as silence.
    fn frame_pair_power(
        &mut self,
        first: &[f32],
        second: Option<&[f32]>,
        mel_first: &mut [f32],
        mel_second: &mut [f32],
    ) {
        match second {
            Some(second) => {
                for (((z, &a), &b), &w) in self
                    .buffer
                    .iter_mut()
                    .zip(first)
                    .zip(second)
                    .zip(&self.window)
                {
                    *z = Complex::new(a * w, b * w);
                }
            }
            None => {
                for ((z, &a), &w) in self.buffer.iter_mut().zip(first).zip(&self.window) {
                    *z = Complex::new(a * w, 0.0);
                }
            }
        }
        self.fft
            .process_with_scratch(&mut self.buffer, &mut self.scratch);
        let [power_first, power_second] = &mut self.power;
        // |A[k]|² = |Z[k] + Z*[N−k]|² / 4 and |B[k]|² = |Z[k] − Z*[N−k]|² / 4. Bins 0 and N/2
        // are their own mirrors; bins 1..N/2 pair with the upper half read backwards.
        let pair_power = |z: Complex<f32>, mirror: Complex<f32>| {
            let (sum_re, sum_im) = (z.re + mirror.re, z.im - mirror.im);
            let (diff_re, diff_im) = (z.re - mirror.re, z.im + mirror.im);
            (
                0.25 * (sum_re * sum_re + sum_im * sum_im),
                0.25 * (diff_re * diff_re + diff_im * diff_im),
            )
        };
        let last = FFT_BINS - 1;
        for k in [0, last] {
            (power_first[k], power_second[k]) = pair_power(self.buffer[k], self.buffer[k]);
        }
        // Exact-length slices, so that the loop below compiles without bounds checks.
        let lower = &self.buffer[1..last];
        let upper = &self.buffer[FFT_BINS..];
        let (first, second) = (&mut power_first[1..last], &mut power_second[1..last]);
        let n = lower.len();
        for j in 0..n {
            (first[j], second[j]) = pair_power(lower[j], upper[n - 1 - j]);
        }
        self.filters.apply(power_first, mel_first);
        self.filters.apply(power_second, mel_second);
    }

    /// Mel band powers of the centred STFT at 86.13 Hz: `(1 + len / 256, 128)`, lowest band first.
    pub fn power_spectrogram(&mut self, samples: &[f32]) -> Vec<f32> {
        let half = N_FFT / 2;
        let mut padded = vec![0.0; samples.len() + N_FFT];
        padded[half..half + samples.len()].copy_from_slice(samples);
        let frames = 1 + samples.len() / HOP_SAMPLES;
        let mut out = vec![0.0; frames * N_MELS];
        let window_at = |t: usize| t * HOP_SAMPLES..t * HOP_SAMPLES + N_FFT;
        for (pair, mel) in out.chunks_mut(2 * N_MELS).enumerate() {
            let t = 2 * pair;
            let (mel_first, mel_second) = mel.split_at_mut(N_MELS);
            if mel_second.is_empty() {
                self.frame_power(&padded[window_at(t)], mel_first);
            } else {
                self.frame_pair_power(
                    &padded[window_at(t)],
                    Some(&padded[window_at(t + 1)]),
                    mel_first,
                    mel_second,
                );
            }
        }
        out
    }

    /// The official features of mono audio at [`SAMPLE_RATE_HZ`].
    pub fn extract(&mut self, samples: &[f32]) -> Result<MelSpectrogram, MelError> {
        let frames_90 = mel_frames_for_samples(samples.len());
        if frames_90 == 0 {
            return Err(MelError::TooShort {
                samples: samples.len(),
                required: (SAMPLE_RATE_HZ as usize)
                    .div_ceil(crate::contract::MEL_FRAME_HZ as usize),
            });
        }
        if let Some((index, &value)) = samples.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(MelError::NonFinite { index, value });
        }
        let mut power = self.power_spectrogram(samples);
        let peak = power.iter().copied().fold(0.0f32, f32::max);
        normalise_db(&mut power, peak);
        flip_bands(&mut power);
        let frames_stft = power.len() / N_MELS;
        let values = resize_rows_linear(&power, frames_stft, N_MELS, frames_90);
        Ok(MelSpectrogram {
            frames: frames_90,
            values,
        })
    }
}

/// Converts band powers in place to the network's [0, 1] scale against the reference power
/// `reference` (the file's peak in the official features): `(max(dB, −80) + 80) / 80`.
pub fn normalise_db(power: &mut [f32], reference: f32) {
    let ref_db = 10.0 * log10_positive(reference.max(AMIN));
    // librosa floors at (max of the dB values) − top_db; the max is 0 dB when the reference is
    // the peak, and lower for a reference above every value.
    // Two loops: the first vectorises, a running maximum inside it would not.
    for p in power.iter_mut() {
        *p = 10.0 * log10_positive(p.max(AMIN)) - ref_db;
    }
    let max_db = power.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let floor = max_db - TOP_DB;
    for p in power.iter_mut() {
        *p = (p.max(floor) + TOP_DB).abs() / TOP_DB;
    }
}

/// Reverses the band order of each 128-band row (the official features put the highest band first).
pub fn flip_bands(rows: &mut [f32]) {
    for row in rows.chunks_exact_mut(N_MELS) {
        row.reverse();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::MEL_FRAME_HZ;

    fn tone(freq_hz: f64, seconds: f64) -> Vec<f32> {
        let n = (seconds * SAMPLE_RATE_HZ as f64) as usize;
        (0..n)
            .map(|i| {
                (2.0 * std::f64::consts::PI * freq_hz * i as f64 / SAMPLE_RATE_HZ as f64).sin()
                    as f32
                    * 0.5
            })
            .collect()
    }

    #[test]
    fn frame_count_follows_the_official_formula() {
        let mut mel = MelExtractor::new();
        let samples = tone(440.0, 2.5);
        let out = mel.extract(&samples).expect("long enough");
        assert_eq!(out.frames(), (2.5 * MEL_FRAME_HZ as f64) as usize);
        assert!(out.as_flat().iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn a_tone_peaks_in_its_band() {
        let mut mel = MelExtractor::new();
        let out = mel.extract(&tone(1000.0, 1.0)).expect("long enough");
        let frame = out.frame(out.frames() / 2);
        let (loudest, value) = frame
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("128 bands");
        assert!((value - 1.0).abs() < 0.01);
        // 1 kHz is mel 15; the 130 band edges split 0..49.9 mel in steps of 0.387, so band 38
        // (low first, centre mel 15.07) holds it: column 127 - 38 = 89 after the flip.
        let band_low_first = 127 - loudest;
        assert!(
            (37..=39).contains(&band_low_first),
            "peak in band {band_low_first}"
        );
    }

    #[test]
    fn too_short_and_non_finite_input_are_errors() {
        let mut mel = MelExtractor::new();
        assert!(matches!(
            mel.extract(&[0.0; 100]),
            Err(MelError::TooShort { samples: 100, .. })
        ));
        let mut samples = tone(440.0, 0.5);
        samples[7] = f32::NAN;
        assert!(matches!(
            mel.extract(&samples),
            Err(MelError::NonFinite { index: 7, .. })
        ));
    }

    #[test]
    fn silence_is_uniform() {
        // librosa gives 0 dB everywhere for silence (the reference is the floor itself).
        let mut mel = MelExtractor::new();
        let out = mel.extract(&vec![0.0; 22050]).expect("long enough");
        assert!(out.as_flat().iter().all(|&v| v == 1.0));
    }
}
