//! The beat network's tempo belief, and how the trackers weigh it (after Böck, Davies & Knees'
//! multi-task TCN, 2019, whose tempo output steers its beat tracker to the right metrical
//! level).
//!
//! A beat network's beat activations alone often cannot say which level is the beat: in slow
//! music with running eighths the eighths fire too, and the bar pointer then beats twice per
//! beat (on the held-out pieces of the network bundled before, 26 of 84 were tracked at 1.5× to
//! 3× their tempo; none slower). So the network also says, at every frame, how likely each
//! tempo is: a distribution over [`TEMPO_BINS`] bins a twelfth of an octave apart from
//! [`SLOWEST_BIN_BPM`] up. The trackers weigh every state of beat interval τ, at every frame, by
//! the log of how much likelier the belief makes τ than a belief with no opinion would, times
//! [`TEMPO_WEIGHT`] / τ: once per beat in all, spread over its frames, so that the belief moves
//! the trackers' mass between tempi but never between the beat and the frames between beats
//! (weighing the beat's own states made noise look like beats: 22 false beats a minute in the
//! held-out sound with no beat, against 2).

use super::state_space::StateSpace;
use crate::contract::MEL_FRAME_HZ;

/// Bins of the tempo belief.
pub const TEMPO_BINS: usize = 27;
/// Bins per octave of tempo.
pub const BINS_PER_OCTAVE: f64 = 12.0;
/// The tempo of the first bin, beats per minute (the slowest the trackers follow); the last is
/// 40 · 2^(26/12) ≈ 180 BPM, the fastest they follow on a network.
pub const SLOWEST_BIN_BPM: f64 = super::state_space::MIN_BPM;
/// How strongly the belief counts at each beat (the exponent of its likelihood ratio): 1, its
/// odds once per beat. (Twice that gave the same held-out F to the sixth run's network, in a
/// harness that decodes as [`super::offline`] does: 0.817 against 0.819 at its step 2 000.)
pub const TEMPO_WEIGHT: f64 = 1.0;
/// The least probability a bin is believed to have: a network sure of the wrong tempo must not
/// rule the right one out for good.
const LEAST_BELIEF: f64 = 1e-3;
/// The spread of a training target around its tempo, bins (one standard deviation).
const TARGET_SPREAD_BINS: f64 = 1.0;

/// A frame's tempo belief: the probability of each bin (they sum to 1).
pub type TempoBelief = [f32; TEMPO_BINS];

/// The tempo at the centre of bin `k`, beats per minute.
pub fn bin_bpm(k: usize) -> f64 {
    SLOWEST_BIN_BPM * 2f64.powf(k as f64 / BINS_PER_OCTAVE)
}

/// Where `bpm` lies on the bins: a fractional bin index (0 at [`SLOWEST_BIN_BPM`]).
pub fn bin_position(bpm: f64) -> f64 {
    BINS_PER_OCTAVE * (bpm / SLOWEST_BIN_BPM).log2()
}

/// The training target of a frame whose beat is `bpm` long: a Gaussian over the bins around it
/// (normalised), or `None` when `bpm` lies outside the bins (it is not learned there).
pub fn target(bpm: f64) -> Option<TempoBelief> {
    let centre = bin_position(bpm);
    if !centre.is_finite() || !(-0.5..=TEMPO_BINS as f64 - 0.5).contains(&centre) {
        return None;
    }
    let weights: [f64; TEMPO_BINS] =
        std::array::from_fn(|k| (-0.5 * ((k as f64 - centre) / TARGET_SPREAD_BINS).powi(2)).exp());
    let total: f64 = weights.iter().sum();
    Some(weights.map(|w| (w / total) as f32))
}

/// Where each interval of a state space lies on the bins: the two bins either side, the weight
/// of the upper one, and the interval, frames.
#[derive(Clone, Debug)]
pub struct TempoEvidence {
    places: Vec<(usize, usize, f64, f64)>,
}

impl TempoEvidence {
    /// The places of `space`'s intervals on the bins.
    pub fn new(space: &StateSpace) -> Self {
        let fps = f64::from(MEL_FRAME_HZ);
        let places = space
            .intervals
            .iter()
            .map(|&tau| {
                let x = bin_position(60.0 * fps / tau as f64).clamp(0.0, (TEMPO_BINS - 1) as f64);
                let below = x.floor() as usize;
                let above = (below + 1).min(TEMPO_BINS - 1);
                (below, above, x - below as f64, tau as f64)
            })
            .collect();
        Self { places }
    }

    /// For each interval τ, the log weight of each of its states at a frame of `belief`, into
    /// `out`: the log of how much likelier `belief` makes τ than a belief with no opinion
    /// (uniform over the bins) would, times [`TEMPO_WEIGHT`] / τ. Non-finite or negative
    /// probabilities count as none.
    pub fn log_weights(&self, belief: &TempoBelief, out: &mut [f64]) {
        let belief = belief.map(|p| {
            if p.is_finite() {
                f64::from(p.max(0.0))
            } else {
                0.0
            }
        });
        let total: f64 = belief.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            out.fill(0.0);
            return;
        }
        for (slot, &(below, above, upper, tau)) in out.iter_mut().zip(&self.places) {
            let p = ((1.0 - upper) * belief[below] + upper * belief[above]) / total;
            *slot = TEMPO_WEIGHT * (p.max(LEAST_BELIEF) * TEMPO_BINS as f64).ln() / tau;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beats::Evidence;

    #[test]
    fn the_bins_span_the_network_trackers_tempi() {
        assert!((bin_bpm(0) - 40.0).abs() < 1e-9);
        assert!((bin_bpm(TEMPO_BINS - 1) - 179.6).abs() < 0.1);
        assert!((bin_position(80.0) - 12.0).abs() < 1e-9);
        let t = target(90.0).unwrap();
        assert!((t.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let peak = (0..TEMPO_BINS)
            .max_by(|&a, &b| t[a].total_cmp(&t[b]))
            .unwrap();
        assert_eq!(peak, 14); // 40 · 2^(14/12) = 89.8 BPM
        assert!(target(30.0).is_none() && target(200.0).is_none() && target(f64::NAN).is_none());
    }

    #[test]
    fn a_belief_favours_its_tempo_and_no_opinion_weighs_nothing() {
        let space = StateSpace::with_evidence(Evidence::Network);
        let evidence = TempoEvidence::new(&space);
        let mut out = vec![0.0; space.intervals.len()];
        evidence.log_weights(&[1.0 / TEMPO_BINS as f32; TEMPO_BINS], &mut out);
        assert!(out.iter().all(|w| w.abs() < 1e-6), "{out:?}");
        evidence.log_weights(&target(90.0).unwrap(), &mut out);
        // Per beat: the weight of a frame times the interval.
        let at = |bpm: f64| {
            let tau = (60.0 * 90.0 / bpm).round() as usize;
            out[space.intervals.iter().position(|&t| t == tau).unwrap()] * tau as f64
        };
        assert!(at(90.0) > 1.0, "{}", at(90.0));
        assert!(at(180.0) < -1.0 && at(45.0) < -1.0);
        // A belief with nothing in it is no opinion; one that is certain is bounded.
        evidence.log_weights(&[f32::NAN; TEMPO_BINS], &mut out);
        assert!(out.iter().all(|w| *w == 0.0));
        let mut certain = [0.0; TEMPO_BINS];
        certain[0] = 1.0;
        evidence.log_weights(&certain, &mut out);
        assert!(
            out.iter()
                .all(|w| w.is_finite() && *w >= (LEAST_BELIEF * 27.0).ln() - 1e-9)
        );
    }
}
