//! Sound with no beat, for the beat network to hear between the pieces: noise of many colours,
//! noise that swells and fades over seconds, held chords and mains hum. Its windows train
//! towards no beat at all (every target 0), so that a network that has learnt to find the beat
//! in quiet strings does not find one in a fan, a hiss or an organ point. Rendered as audio
//! and put through the official features, so that they have the frame-to-frame scatter the
//! runtime's features of such sound have, then augmented like any piece.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::beat_stage::BeatPiece;
use crate::contract::SAMPLE_RATE_HZ;
use crate::features::{MelError, MelExtractor};

/// Length of each clip, s: long enough for a stretched training window (15 s × 1.25).
pub(super) const NO_BEAT_CLIP_S: f64 = 24.0;

/// `count` clips of sound with no beat (the four kinds in turn), each [`NO_BEAT_CLIP_S`] long,
/// drawn from `seed`: pieces without beats.
pub(super) fn no_beat_pieces(count: usize, seed: u64) -> Result<Vec<BeatPiece>, MelError> {
    let mut extractor = MelExtractor::new();
    (0..count)
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (0x6e6f_6265_6174 + k as u64));
            let audio = match k % 4 {
                0 => coloured_noise(&mut rng),
                1 => swelling_noise(&mut rng),
                2 => held_chord(&mut rng),
                _ => hum(&mut rng),
            };
            Ok(BeatPiece {
                mel: extractor.extract(&audio)?.into_flat(),
                beats: Vec::new(),
                downbeats: Vec::new(),
            })
        })
        .collect()
}

fn samples() -> usize {
    (NO_BEAT_CLIP_S * f64::from(SAMPLE_RATE_HZ)) as usize
}

/// Gaussian noise between white and brown: white mixed with its leaky integral (a corner of
/// 20–500 Hz), at a random balance and level.
fn coloured_noise(rng: &mut ChaCha8Rng) -> Vec<f32> {
    let corner_hz = rng.random_range(20.0f64..500.0);
    let keep = (-2.0 * std::f64::consts::PI * corner_hz / f64::from(SAMPLE_RATE_HZ)).exp();
    // The integral's gain rises as its corner falls; this puts both parts near unit level.
    let low_gain = rng.random_range(0.0f64..1.0) / (1.0 - keep).sqrt();
    let white_gain = rng.random_range(0.05f64..1.0);
    let level = rng.random_range(0.02f64..0.3);
    let mut low = 0.0;
    (0..samples())
        .map(|_| {
            let w: f64 = StandardNormal.sample(rng);
            low = keep * low + (1.0 - keep) * w;
            (level * (white_gain * w + low_gain * low)) as f32
        })
        .collect()
}

/// [`coloured_noise`] under a swell and fade of 3–12 s (a wind, a crowd, a passing car): slower
/// than any beat conducted.
fn swelling_noise(rng: &mut ChaCha8Rng) -> Vec<f32> {
    let period_s = rng.random_range(3.0f64..12.0);
    let depth = rng.random_range(0.3f64..0.95);
    let phase = rng.random_range(0.0f64..std::f64::consts::TAU);
    let rate = f64::from(SAMPLE_RATE_HZ);
    coloured_noise(rng)
        .into_iter()
        .enumerate()
        .map(|(n, s)| {
            let t = n as f64 / rate;
            let swell =
                1.0 - depth * 0.5 * (1.0 + (std::f64::consts::TAU * t / period_s + phase).cos());
            s * swell as f32
        })
        .collect()
}

/// A sine held at one frequency, turned one sample on at a time (no sine per sample).
struct Partial {
    /// Its phasor now.
    re: f64,
    im: f64,
    /// The turn of one sample.
    cos: f64,
    sin: f64,
    amplitude: f64,
}

impl Partial {
    fn next(&mut self) -> f64 {
        (self.re, self.im) = (
            self.re * self.cos - self.im * self.sin,
            self.re * self.sin + self.im * self.cos,
        );
        self.amplitude * self.im
    }

    /// Back onto the unit circle, so that rounding does not grow the phasor.
    fn renormalise(&mut self) {
        let norm = self.re.hypot(self.im);
        (self.re, self.im) = (self.re / norm, self.im / norm);
    }
}

/// Sums of partials held from the first sample to the last: `(frequency Hz, amplitude)`, at
/// random phases, with a little noise under them.
fn partials(tones: &[(f64, f64)], noise: f64, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let rate = f64::from(SAMPLE_RATE_HZ);
    let mut partials: Vec<Partial> = tones
        .iter()
        .filter(|(hz, _)| *hz < 0.45 * rate)
        .map(|&(hz, amplitude)| {
            let step = std::f64::consts::TAU * hz / rate;
            let start = rng.random_range(0.0f64..std::f64::consts::TAU);
            Partial {
                re: start.cos(),
                im: start.sin(),
                cos: step.cos(),
                sin: step.sin(),
                amplitude,
            }
        })
        .collect();
    (0..samples())
        .map(|n| {
            let sum: f64 = partials.iter_mut().map(Partial::next).sum();
            if n % 4096 == 0 {
                partials.iter_mut().for_each(Partial::renormalise);
            }
            let w: f64 = StandardNormal.sample(rng);
            (sum + noise * w) as f32
        })
        .collect()
}

/// One to four notes of 80–700 Hz, each with eight harmonics falling off at a random rate,
/// sounding throughout (an organ point, a drone, a sustained pad).
fn held_chord(rng: &mut ChaCha8Rng) -> Vec<f32> {
    let notes = rng.random_range(1..=4);
    let roll_off = rng.random_range(0.5f64..2.0);
    let mut tones = Vec::new();
    for _ in 0..notes {
        let f0 = 80.0 * (rng.random_range(0.0f64..1.0) * (700.0f64 / 80.0).ln()).exp();
        let gain = 0.15 / f64::from(notes);
        tones.extend((1..=8).map(|h| (f0 * f64::from(h), gain / f64::from(h).powf(roll_off))));
    }
    let noise = rng.random_range(0.0f64..0.01);
    partials(&tones, noise, rng)
}

/// Mains hum (50 or 60 Hz and ten harmonics of random strength) in a hiss of random level.
fn hum(rng: &mut ChaCha8Rng) -> Vec<f32> {
    let mains_hz = if rng.random_bool(0.5) { 50.0 } else { 60.0 };
    let tones: Vec<(f64, f64)> = (1..=10)
        .map(|h| (mains_hz * f64::from(h), rng.random_range(0.0f64..0.1)))
        .collect();
    let noise = rng.random_range(0.001f64..0.05);
    partials(&tones, noise, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::{MEL_FRAME_HZ, N_MELS};

    #[test]
    fn every_clip_is_long_enough_for_a_window_finite_and_without_beats() {
        let pieces = no_beat_pieces(8, 3).expect("features");
        assert_eq!(pieces.len(), 8);
        for (k, piece) in pieces.iter().enumerate() {
            let frames = piece.mel.len() / N_MELS;
            assert!(
                frames as f64 >= 0.99 * NO_BEAT_CLIP_S * f64::from(MEL_FRAME_HZ),
                "clip {k}: {frames} frames"
            );
            assert!(
                piece.mel.iter().all(|v| (0.0..=1.0).contains(v)),
                "clip {k}"
            );
            assert!(piece.beats.is_empty() && piece.downbeats.is_empty());
        }
        // The kinds differ, and the seed draws them anew.
        assert_ne!(pieces[0].mel, pieces[2].mel);
        assert_ne!(
            no_beat_pieces(1, 4).expect("features")[0].mel,
            pieces[0].mel
        );
    }

    #[test]
    fn a_held_chord_is_steady_after_its_first_frames() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mel = MelExtractor::new()
            .extract(&held_chord(&mut rng))
            .expect("features");
        // Frame to frame, no band of the chord moves by more than a few dB (a beat's onset
        // moves the loud bands by tens): 0.05 of the 80 dB scale is 4 dB.
        let loud: Vec<usize> = (0..N_MELS).filter(|&b| mel.frame(100)[b] > 0.6).collect();
        assert!(!loud.is_empty());
        for t in 100..mel.frames() - 100 {
            for &b in &loud {
                let change = (mel.frame(t + 1)[b] - mel.frame(t)[b]).abs();
                assert!(change < 0.05, "band {b} frame {t}: {change}");
            }
        }
    }
}
