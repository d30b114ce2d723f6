//! Beat activations from the network's own mel frames: how likely each 90 Hz frame is to hold a
//! beat, from the rise of its band levels (spectral flux, as aubio's and Böck's onset functions
//! compute it), normalised by a decaying peak so that quiet and loud passages count alike.
//!
//! The levels are compressed amplitudes (amplitude^0.3, Stevens' loudness exponent) rather than
//! decibels: in decibels a soft note rising out of a quiet background counts as much as a full
//! chord, and the eighth notes of a melody would outvote the beats.
//!
//! The flux compares each band with the loudest of its neighbours one frame earlier (the
//! maximum filter of SuperFlux, Böck & Widmer 2013), so that vibrato and glides, which move
//! energy between neighbouring bands, do not read as onsets.

use super::tempo::TempoBelief;
use crate::contract::{MEL_FRAME_HZ, N_MELS};

/// Frames whose loudest band lies below this (on the features' [0, 1] scale of 80 dB: 60 dB
/// under the reference) are silence: their activation is 0. So are frames whose bands are all
/// equal: digital silence, which the features put at their reference when nothing louder was
/// heard (no sound has a perfectly flat mel spectrum).
pub const SILENCE_LEVEL: f32 = 0.25;
/// The lowest bands (the features put the highest band first) whose flux is the accent that
/// tells downbeats: bass notes and chord changes.
const ACCENT_BANDS: usize = 32;
/// Bands of [`Activation::harmony`]: the lowest 64 mel bands pooled in pairs.
pub const HARMONY_BANDS: usize = 32;
/// Time constant of the peak the flux is divided by, s.
const PEAK_DECAY_S: f32 = 5.0;
/// The least peak the flux is divided by: a tenth of a typical note onset's flux (a 10 dB rise
/// at −20 dB over half the bands), so that near-silence is not amplified into beats.
const PEAK_FLOOR: f32 = 0.005;
/// The loudness exponent applied to the bands' amplitudes.
const COMPRESSION: f32 = 0.3;

/// A band's compressed amplitude from its feature value (`x` in [0, 1] spans 80 dB below the
/// reference): `10^(80·(x − 1)/20 · 0.3)`.
fn level(x: f32) -> f32 {
    10f32.powf(4.0 * COMPRESSION * (x - 1.0))
}

/// One frame's activations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Activation {
    /// How much this frame looks like a beat, in [0, 1]: the larger of this frame's
    /// normalised flux and the one before (an onset spans the frames either side of its
    /// beat).
    pub beat: f32,
    /// The rise of the lowest bands (bass and chord changes), the features' units per band.
    pub accent: f32,
    /// Whether the frame is silent ([`SILENCE_LEVEL`]).
    pub silent: bool,
    /// The compressed amplitudes of the frame's lowest 64 bands, pooled in pairs (lowest
    /// last, as the features order them): the spectrum the metre compares across beats to
    /// hear the harmony change.
    pub harmony: [f32; HARMONY_BANDS],
    /// A beat network's tempo belief of the frame, when it has one (the onset function has
    /// none).
    pub tempo: Option<TempoBelief>,
}

impl Activation {
    /// A beat network's activations of a frame (`beat`, `downbeat` in [0, 1]; the downbeat is
    /// the accent; `tempo`, when the network has a tempo output, its
    /// [`TEMPO_BINS`](super::tempo::TEMPO_BINS) probabilities), with the frame's `bands` for silence and the harmony. Non-finite values
    /// count as 0; a tempo of any other length as none.
    pub fn from_network(beat: f32, downbeat: f32, tempo: &[f32], bands: &[f32]) -> Self {
        // Only the lowest bands' levels are needed (a band missing from `bands` counts as 0).
        let low: [f32; 2 * HARMONY_BANDS] = std::array::from_fn(|k| {
            bands
                .get(N_MELS - 2 * HARMONY_BANDS + k)
                .map_or(0.0, |b| level(unit(*b)))
        });
        Self {
            beat: unit(beat),
            accent: unit(downbeat),
            silent: is_silent(bands),
            harmony: harmony(&low),
            tempo: <TempoBelief>::try_from(tempo).ok().map(|t| t.map(unit)),
        }
    }
}

/// The levels of a frame's lowest 64 bands, pooled in pairs.
fn harmony(low: &[f32; 2 * HARMONY_BANDS]) -> [f32; HARMONY_BANDS] {
    std::array::from_fn(|k| 0.5 * (low[2 * k] + low[2 * k + 1]))
}

/// `v` clamped to [0, 1], non-finite as 0: how activations and bands are read.
fn unit(v: f32) -> f32 {
    if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Whether a frame (`bands` in [0, 1]) is silent: its loudest band under [`SILENCE_LEVEL`],
/// or every band equal (digital silence). Non-finite bands count as 0.
pub fn is_silent(bands: &[f32]) -> bool {
    let loudest = bands.iter().map(|b| unit(*b)).fold(0.0f32, f32::max);
    let quietest = bands.iter().map(|b| unit(*b)).fold(1.0f32, f32::min);
    loudest < SILENCE_LEVEL || loudest - quietest < 1e-4
}

/// Beat activations, one mel frame at a time (causal: each depends on the frames before it).
#[derive(Clone, Debug)]
pub struct OnsetActivation {
    previous: Option<[f32; N_MELS]>,
    previous_flux: f32,
    peak: f32,
    decay: f32,
}

impl Default for OnsetActivation {
    fn default() -> Self {
        Self::new()
    }
}

impl OnsetActivation {
    /// A fresh stream.
    pub fn new() -> Self {
        Self {
            previous: None,
            previous_flux: 0.0,
            peak: PEAK_FLOOR,
            decay: (-1.0 / (PEAK_DECAY_S * MEL_FRAME_HZ as f32)).exp(),
        }
    }

    /// The activations of the next frame (`bands`: [`N_MELS`] values in [0, 1], highest band
    /// first, as [`MelFrame`](crate::MelFrame) holds them). A non-finite band counts as 0.
    pub fn push(&mut self, bands: &[f32; N_MELS]) -> Activation {
        let bands = bands.map(unit);
        let silent = is_silent(&bands);
        let bands = bands.map(level);
        let harmony = harmony(&std::array::from_fn(|k| {
            bands[N_MELS - 2 * HARMONY_BANDS + k]
        }));
        let Some(previous) = self.previous.replace(bands) else {
            return Activation {
                beat: 0.0,
                accent: 0.0,
                silent,
                harmony,
                tempo: None,
            };
        };
        let mut flux = 0.0f32;
        let mut accent = 0.0f32;
        for b in 0..N_MELS {
            let neighbours = previous[b.saturating_sub(1)..(b + 2).min(N_MELS)]
                .iter()
                .copied()
                .fold(0.0f32, f32::max);
            let rise = (bands[b] - neighbours).max(0.0);
            flux += rise;
            if b >= N_MELS - ACCENT_BANDS {
                accent += rise;
            }
        }
        flux /= N_MELS as f32;
        accent /= ACCENT_BANDS as f32;
        if silent {
            self.peak = (self.peak * self.decay).max(PEAK_FLOOR);
            self.previous_flux = 0.0;
            return Activation {
                beat: 0.0,
                accent: 0.0,
                silent,
                harmony,
                tempo: None,
            };
        }
        self.peak = (self.peak * self.decay).max(flux).max(PEAK_FLOOR);
        let normalised = (flux / self.peak).clamp(0.0, 1.0);
        let beat = normalised.max(self.previous_flux);
        self.previous_flux = normalised;
        Activation {
            beat,
            accent,
            silent,
            harmony,
            tempo: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn onsets_rise_and_steady_sound_and_silence_do_not() {
        let mut activation = OnsetActivation::new();
        let quiet = [0.5f32; N_MELS];
        let mut loud = quiet;
        loud[40..100].iter_mut().for_each(|b| *b = 0.7);
        let rise = level(0.7) - level(0.5);
        let first = activation.push(&quiet);
        assert_eq!(first.beat, 0.0);
        assert_eq!(activation.push(&quiet).beat, 0.0);
        // An onset: the peak is its own flux, so it reads as 1.
        let onset = activation.push(&loud);
        assert!((onset.beat - 1.0).abs() < 1e-6, "{onset:?}");
        // Held: the onset still counts one frame on, then no rise.
        assert!((activation.push(&loud).beat - 1.0).abs() < 1e-6);
        assert_eq!(activation.push(&quiet).beat, 0.0);
        // A weaker onset reads as its share of the peak.
        let mut weaker = quiet;
        weaker[40..70].iter_mut().for_each(|b| *b = 0.7);
        assert!(60.0 * rise / N_MELS as f32 > PEAK_FLOOR);
        let half = activation.push(&weaker).beat;
        assert!((half - 0.5).abs() < 0.01, "{half}");
        // A band moving to its neighbour is no onset (the maximum filter): after the frame
        // that carries the weaker onset on, nothing.
        let mut moved = weaker;
        moved[39] = 0.7;
        moved[69] = 0.5;
        assert_eq!(activation.push(&moved).beat, half);
        moved[38] = 0.7;
        moved[68] = 0.5;
        assert_eq!(activation.push(&moved).beat, 0.0);
        // Silence and NaN.
        let silent = activation.push(&[0.1; N_MELS]);
        assert!(silent.silent && silent.beat == 0.0);
        let nan = activation.push(&[f32::NAN; N_MELS]);
        assert!(nan.silent && nan.beat == 0.0);
    }

    #[test]
    fn the_accent_is_the_lowest_bands_rise() {
        let mut activation = OnsetActivation::new();
        let base = [0.5f32; N_MELS];
        activation.push(&base);
        let mut bass = base;
        bass[N_MELS - 8..].iter_mut().for_each(|b| *b = 0.9);
        let a = activation.push(&bass);
        let rise = level(0.9) - level(0.5);
        assert!(
            (a.accent - 8.0 * rise / ACCENT_BANDS as f32).abs() < 1e-6,
            "{a:?}"
        );
        activation.push(&base);
        let mut treble = base;
        treble[..8].iter_mut().for_each(|b| *b = 0.9);
        assert_eq!(activation.push(&treble).accent, 0.0);
    }
}
