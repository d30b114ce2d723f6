//! Offline resampling of whole clips with rubato's FFT (synchronous, band-limited) resampler.

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Resampler, WindowFunction};

/// Why audio cannot be resampled.
#[derive(Debug, thiserror::Error)]
pub enum ResampleError {
    /// A rate of 0 Hz.
    #[error("invalid sample rates {from_hz} Hz → {to_hz} Hz")]
    InvalidRates {
        /// The input's rate, Hz.
        from_hz: u32,
        /// The rate asked for, Hz.
        to_hz: u32,
    },
    /// rubato refused the rates or the buffers.
    #[error("{0}")]
    Rubato(String),
}

impl ResampleError {
    fn rubato(error: impl std::fmt::Display) -> Self {
        Self::Rubato(error.to_string())
    }
}

/// Frames per resampler chunk; larger chunks give a steeper anti-aliasing filter.
const CHUNK_FRAMES: usize = 4096;

/// Resamples mono `samples` from `from_hz` to `to_hz`. The output has
/// `ceil(len · to_hz / from_hz)` samples and no added delay.
pub fn resample_mono(samples: &[f32], from_hz: u32, to_hz: u32) -> Result<Vec<f32>, ResampleError> {
    if from_hz == to_hz {
        return Ok(samples.to_vec());
    }
    if from_hz == 0 || to_hz == 0 {
        return Err(ResampleError::InvalidRates { from_hz, to_hz });
    }
    let mut resampler = Fft::<f32>::new_custom(
        from_hz as usize,
        to_hz as usize,
        CHUNK_FRAMES,
        1,
        1,
        WindowFunction::BlackmanHarris2,
        FixedSync::Both,
    )
    .map_err(ResampleError::rubato)?;
    let input = InterleavedSlice::new(samples, 1, samples.len()).map_err(ResampleError::rubato)?;
    let output = resampler
        .process_all(&input, samples.len(), None)
        .map_err(ResampleError::rubato)?;
    Ok(output.take_data())
}

/// Resampling of a stream, chunk by chunk, with the same FFT resampler: for a microphone at
/// its own rate. The resampler's delay is dropped from the start of the output, so that output
/// sample `n` is at time `n / to_hz` of the input.
pub struct StreamingResampler {
    inner: Option<Fft<f32>>,
    pending: Vec<f32>,
    skip: usize,
}

/// Input frames per streaming chunk: 10.7 ms at 48 kHz.
const STREAM_CHUNK_FRAMES: usize = 512;

impl StreamingResampler {
    /// A resampler from `from_hz` to `to_hz` (a pass-through when they are equal).
    pub fn new(from_hz: u32, to_hz: u32) -> Result<Self, ResampleError> {
        if from_hz == 0 || to_hz == 0 {
            return Err(ResampleError::InvalidRates { from_hz, to_hz });
        }
        let inner = if from_hz == to_hz {
            None
        } else {
            Some(
                Fft::<f32>::new(
                    from_hz as usize,
                    to_hz as usize,
                    STREAM_CHUNK_FRAMES,
                    1,
                    FixedSync::Input,
                )
                .map_err(ResampleError::rubato)?,
            )
        };
        let skip = inner.as_ref().map_or(0, |r| r.output_delay());
        Ok(Self {
            inner,
            pending: Vec::new(),
            skip,
        })
    }

    /// Adds input samples; appends the output samples they complete. A sample that is not a
    /// number (NaN, ±∞) is taken as silence: in the FFT it would poison the whole chunk (and
    /// rubato's inverse transform panics on it).
    pub fn push(&mut self, input: &[f32], out: &mut Vec<f32>) -> Result<(), ResampleError> {
        let Some(resampler) = self.inner.as_mut() else {
            out.extend(input.iter().map(|&v| silent_if_not_finite(v)));
            return Ok(());
        };
        self.pending
            .extend(input.iter().map(|&v| silent_if_not_finite(v)));
        loop {
            let need = resampler.input_frames_next();
            if self.pending.len() < need {
                return Ok(());
            }
            let chunk = InterleavedSlice::new(&self.pending[..need], 1, need)
                .map_err(ResampleError::rubato)?;
            let output = resampler
                .process(&chunk, None)
                .map_err(ResampleError::rubato)?;
            let data = output.take_data();
            let drop = self.skip.min(data.len());
            self.skip -= drop;
            out.extend_from_slice(&data[drop..]);
            self.pending.drain(..need);
        }
    }
}

/// `sample`, or silence where it is not a number.
fn silent_if_not_finite(sample: f32) -> f32 {
    if sample.is_finite() { sample } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_that_are_not_numbers_become_silence_not_a_panic() {
        for (from_hz, to_hz) in [(48_000, 22_050), (22_050, 22_050)] {
            let mut resampler = StreamingResampler::new(from_hz, to_hz).expect("rates");
            let mut tone = sine(440.0, from_hz, 1.0);
            for (i, v) in tone.iter_mut().enumerate().skip(1000).step_by(97) {
                *v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][i % 3];
            }
            let mut out = Vec::new();
            for block in tone.chunks(480) {
                resampler.push(block, &mut out).expect("resampled");
            }
            assert!(out.len() > to_hz as usize * 9 / 10, "{} samples", out.len());
            assert!(
                out.iter().all(|v| v.is_finite() && v.abs() <= 1.1),
                "{from_hz} Hz"
            );
        }
    }

    fn sine(freq_hz: f64, rate_hz: u32, seconds: f64) -> Vec<f32> {
        let n = (seconds * rate_hz as f64) as usize;
        (0..n)
            .map(|i| {
                (2.0 * std::f64::consts::PI * freq_hz * i as f64 / rate_hz as f64).sin() as f32
            })
            .collect()
    }

    #[test]
    fn the_streaming_resampler_matches_the_whole_clip_one() {
        let input = sine(440.0, 48_000, 1.0);
        let whole = resample_mono(&input, 48_000, 22_050).expect("resample");
        let mut streaming = StreamingResampler::new(48_000, 22_050).expect("rates");
        let mut out = Vec::new();
        for chunk in input.chunks(333) {
            streaming.push(chunk, &mut out).expect("push");
        }
        // Same rate and phase: the tone lines up with the offline one away from the ends.
        assert!(out.len() > 20_000, "{}", out.len());
        let worst = out[2000..19000]
            .iter()
            .zip(&whole[2000..19000])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 2e-3, "{worst}");
    }

    #[test]
    fn a_sine_keeps_its_frequency_amplitude_and_phase() {
        let out = resample_mono(&sine(440.0, 44_100, 1.0), 44_100, 22_050).expect("resample");
        assert!(
            (out.len() as i64 - 22_050).abs() <= 1,
            "{} samples",
            out.len()
        );
        let expected = sine(440.0, 22_050, 1.0);
        // Away from the ends, the band-limited resampler reproduces the tone closely.
        let worst = out[2000..20000]
            .iter()
            .zip(&expected[2000..20000])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-3, "max error {worst}");
    }

    #[test]
    fn content_above_the_new_nyquist_is_removed() {
        // 15 kHz cannot be represented at 22.05 kHz; it must be filtered out, not aliased to 7 kHz.
        let out = resample_mono(&sine(15_000.0, 48_000, 1.0), 48_000, 22_050).expect("resample");
        let rms = (out[2000..20000].iter().map(|v| v * v).sum::<f32>() / 18000.0).sqrt();
        assert!(rms < 1e-3, "rms {rms}");
    }
}
