//! Beat tracking: where the beats of the music fall, its tempo and its bar, from the same mel
//! frames the generator hears.
//!
//! Three stages, each a file:
//! - [`activation`]: each 90 Hz frame's beat activation (log-band spectral flux with SuperFlux's
//!   maximum filter, normalised by a decaying peak), its bass accent, and whether it is silent;
//! - [`online`] and [`offline`]: the bar pointer of Krebs, Böck & Widmer (2015) — tempo and the
//!   position in the beat as one hidden state — filtered forward frame by frame (causal: the
//!   tempo, the next beat predicted ahead and a confidence at every frame; "no beat" when not
//!   confident or silent), or decoded whole by Viterbi for files;
//! - [`metre`]: which beat of the bar each beat is, from the beats' bass accents, harmony
//!   changes and levels.
//! - [`tempo`]: a beat network's tempo belief, and how the trackers weigh their tempi by it.
//!
//! On them, the lock of the network's strokes onto the beats: [`lock`] for a file (the whole
//! piece known) and [`live`] for a stream (the network's latest strokes onto the predicted
//! beats, ahead of the music heard).
//!
//! The trackers also follow the activations of a trained beat network ([`Evidence::Network`];
//! the network is `conductor-train`'s, run by the host with tract), whose activations count as
//! madmom counts its networks'. The runtime still tracks onsets: music whose beats are not
//! marked by onsets (a legato line, rubato) gives them weak evidence, which the confidence says.

pub mod activation;
pub mod live;
pub mod lock;
pub mod metre;
pub mod offline;
pub mod online;
pub mod piece_tempo;
mod rendered;
pub mod state_space;
pub mod tempo;

use serde::{Deserialize, Serialize};

use crate::MelSpectrogram;
use crate::contract::{MEL_FRAME_HZ, N_MELS};

pub use activation::{Activation, OnsetActivation};
pub use live::LiveLock;
pub use lock::{LOCK_HORIZON_S, lock_to_beats};
pub use online::{BeatEstimate, OnlineTracker};
pub use rendered::{render_beats, render_clicks, render_held_chord, render_noise};
pub use state_space::{Evidence, StateSpace, TempoRange, TempoRangeError};

/// How far past a beat the online confidence is looked at by the offline pass, s: the causal
/// confidence needs a few beats of music to rise.
const CONFIDENCE_LOOKAHEAD_S: f64 = 3.0;

/// A piece's tracked beats.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BeatTrack {
    /// Every beat, s from the start, ascending.
    pub beats: Vec<f64>,
    /// The first beat of every bar, s (a subset of `beats`; empty when the bar is not known).
    pub downbeats: Vec<f64>,
    /// Each beat's place in its bar (0: the downbeat); empty when the bar is not known.
    pub beats_in_bar: Vec<usize>,
    /// Beats per bar, when known.
    pub beats_per_bar: Option<usize>,
    /// `(time_s, bpm)`: the tempo at each beat, from the interval to the next (the last beat
    /// repeats the one before).
    pub tempo_curve: Vec<(f64, f64)>,
    /// Each beat's confidence, in [0, 1].
    pub confidence: Vec<f64>,
    /// `"offline"` (Viterbi over the whole piece) or `"online"` (causal, as heard).
    pub mode: String,
}

impl BeatTrack {
    fn from_beats(
        beats: Vec<f64>,
        confidence: Vec<f64>,
        mode: &str,
        in_bar: Option<(Vec<usize>, usize)>,
    ) -> Self {
        let mut tempo_curve: Vec<(f64, f64)> = beats
            .windows(2)
            .map(|w| (w[0], 60.0 / (w[1] - w[0])))
            .collect();
        if let (Some(&last), Some(&(_, bpm))) = (beats.last(), tempo_curve.last()) {
            tempo_curve.push((last, bpm));
        }
        let (beats_in_bar, beats_per_bar) = match in_bar {
            Some((in_bar, n)) => (in_bar, Some(n)),
            None => (Vec::new(), None),
        };
        let downbeats = beats
            .iter()
            .zip(&beats_in_bar)
            .filter(|(_, k)| **k == 0)
            .map(|(b, _)| *b)
            .collect();
        Self {
            beats,
            downbeats,
            beats_in_bar,
            beats_per_bar,
            tempo_curve,
            confidence,
            mode: mode.into(),
        }
    }

    /// The median tempo, beats per minute (`None` with fewer than two beats).
    pub fn median_bpm(&self) -> Option<f64> {
        let mut bpm: Vec<f64> = self.tempo_curve.iter().map(|(_, b)| *b).collect();
        if self.beats.len() < 2 {
            return None;
        }
        bpm.sort_by(f64::total_cmp);
        Some(bpm[bpm.len() / 2])
    }

    /// One line for people: `"156 beats at 120 BPM, 4 to the bar"` (the tempo when known; "no
    /// clear bar" where the metre names none).
    pub fn summary(&self) -> String {
        let tempo = self
            .median_bpm()
            .map(|bpm| format!(" at {bpm:.0} BPM"))
            .unwrap_or_default();
        let bar = match self.beats_per_bar {
            Some(n) => format!(", {n} to the bar"),
            // The metre names a bar only where its downbeats stand out.
            None if !self.beats.is_empty() => ", no clear bar".into(),
            None => String::new(),
        };
        format!("{} beats{tempo}{bar}", self.beats.len())
    }
}

/// Beat tracking of a stream, frame by frame: activations and the causal tracker together.
#[derive(Clone, Debug, Default)]
pub struct BeatStream {
    activation: OnsetActivation,
    tracker: OnlineTracker,
}

impl BeatStream {
    /// A stream that has heard nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// A stream whose tracker searches `space` (onset activations) that has heard nothing.
    pub fn with_space(space: StateSpace) -> Self {
        Self {
            activation: OnsetActivation::new(),
            tracker: OnlineTracker::with_space(space),
        }
    }

    /// The states its tracker searches.
    pub fn space(&self) -> &StateSpace {
        self.tracker.space()
    }

    /// The next 90 Hz frame's bands ([`N_MELS`], highest first): the activation of the frame
    /// and what the tracker knows after it.
    pub fn push(&mut self, bands: &[f32; N_MELS]) -> (Activation, BeatEstimate) {
        let activation = self.activation.push(bands);
        (activation, self.tracker.push(activation))
    }
}

/// Runs the causal tracker over a whole spectrogram: the beats as it reported them, frame by
/// frame, and its estimate after every frame.
pub fn track_online(mel: &MelSpectrogram) -> (BeatTrack, Vec<BeatEstimate>) {
    track_online_activations(&onset_activations(mel), &StateSpace::new())
}

/// Runs the causal tracker over given activations (one per 90 Hz frame) in `space` (which
/// says what the activations are, and the tempi searched).
pub fn track_online_activations(
    activations: &[Activation],
    space: &StateSpace,
) -> (BeatTrack, Vec<BeatEstimate>) {
    follow(activations, space.clone())
}

/// Every frame's onset activation.
pub fn onset_activations(mel: &MelSpectrogram) -> Vec<Activation> {
    let mut activation = OnsetActivation::new();
    (0..mel.frames())
        .map(|t| {
            let bands: &[f32; N_MELS] = mel.frame(t).try_into().unwrap_or(&[0.0; N_MELS]);
            activation.push(bands)
        })
        .collect()
}

/// The causal tracker over given activations (what [`BeatStream`] does frame by frame).
fn follow(activations: &[Activation], space: StateSpace) -> (BeatTrack, Vec<BeatEstimate>) {
    let mut tracker = OnlineTracker::with_space(space);
    let mut estimates = Vec::with_capacity(activations.len());
    let mut beats = Vec::new();
    let mut confidence = Vec::new();
    let mut frames = Vec::new();
    let mut in_bar = Vec::new();
    let mut bar_length = None;
    let mut last_next_in_bar = None;
    for (t, &activation) in activations.iter().enumerate() {
        let estimate = tracker.push(activation);
        if estimate.beat {
            frames.push(t);
            beats.push(estimate.time_s);
            confidence.push(estimate.confidence);
            // The bar as predicted before this beat.
            if let Some((k, n)) = last_next_in_bar {
                in_bar.push(k);
                bar_length = Some(n);
            } else {
                in_bar.push(metre::UNKNOWN_PLACE);
            }
        }
        if estimate.next_beat_s.is_some() {
            last_next_in_bar = estimate.next_beat_in_bar;
        }
        estimates.push(estimate);
    }
    let bar = bar_length.and_then(|n| {
        metre::fill_places(&mut in_bar, &metre::beat_counts(&frames), n).then_some((in_bar, n))
    });
    let track = BeatTrack::from_beats(beats, confidence, "online", bar);
    (track, estimates)
}

/// Tracks a whole piece offline: the Viterbi path of the bar pointer, kept where the causal
/// tracker is confident (its median confidence over [`CONFIDENCE_LOOKAHEAD_S`] after each beat)
/// and the music is not silent, and the bar from the cues of the whole piece's beats.
pub fn track_offline(mel: &MelSpectrogram) -> BeatTrack {
    track_offline_activations(&onset_activations(mel), &StateSpace::new())
}

/// Tracks a whole piece offline (as [`track_offline`]) from given activations in `space`
/// (which says what the activations are, and the tempi searched). On a beat network's
/// activations, only the tempi near the whole piece's are searched
/// ([`piece_tempo::piece_interval`], within [`piece_tempo::REACH_OCTAVES`]).
pub fn track_offline_activations(activations: &[Activation], space: &StateSpace) -> BeatTrack {
    let narrowed = match space.evidence {
        Evidence::Network => piece_tempo::piece_interval(activations, &space.intervals)
            .map(|tau| space.around_interval(tau, piece_tempo::REACH_OCTAVES)),
        Evidence::Onsets => None,
    };
    let space = narrowed.as_ref().unwrap_or(space);
    let (_, estimates) = follow(activations, space.clone());
    let fps = f64::from(MEL_FRAME_HZ);
    let lookahead = (CONFIDENCE_LOOKAHEAD_S * fps) as usize;
    let mut frames = Vec::new();
    let mut confidence = Vec::new();
    for (frame, _) in offline::viterbi_beats(space, activations) {
        let mut reach: Vec<f64> = estimates[frame..(frame + lookahead).min(estimates.len())]
            .iter()
            .map(|e| e.confidence)
            .collect();
        reach.sort_by(f64::total_cmp);
        let sure = reach.get(reach.len() / 2).copied().unwrap_or(0.0);
        let silent = activations[frame.saturating_sub(45)..(frame + 45).min(activations.len())]
            .iter()
            .all(|a| a.silent);
        if sure >= online::CONFIDENT && !silent {
            frames.push(frame);
            confidence.push(sure);
        }
    }
    let bar = metre::beats_in_bar(
        &metre::beat_cues(activations, &frames),
        &metre::beat_counts(&frames),
    );
    let beats = frames.iter().map(|&f| f as f64 / fps).collect();
    BeatTrack::from_beats(beats, confidence, "offline", bar)
}
