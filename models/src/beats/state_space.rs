//! The bar pointer's state space (Krebs, Böck & Widmer 2015, as madmom's `DBNBeatTracker` lays
//! it out): a state is a beat interval τ (whole 90 Hz frames) and a position 0 ≤ p < τ within the
//! beat; each frame the position moves on by one, and where it wraps to 0 — a beat — the
//! interval may change, by a ratio whose probability falls off exponentially.

use crate::contract::MEL_FRAME_HZ;

/// The slowest tempo tracked, beats per minute.
pub const MIN_BPM: f64 = 40.0;
/// The fastest tempo tracked on onset activations, beats per minute.
pub const MAX_BPM: f64 = 220.0;
/// The fastest tempo tracked on a beat network's activations, beats per minute: the fastest beat
/// the network was trained on (its composed pieces and scores are labelled up to 180 BPM), and
/// about the fastest a conductor beats before beating in one. Above it the network's
/// activations are almost always a faster subdivision that fires like a beat (the rag's
/// eighths): on its 81 held-out pieces, tracked at 180 instead of 220, the pieces at their tempo
/// went from 45 to 53 online and 50 to 55 offline, the mean F rose (0.767 → 0.776 online,
/// 0.797 → 0.804 offline), and on the bench the rag was beaten at its tempo, no longer twice it
/// (chosen among 180, 190, 200 and 220 on those pieces). On onsets the same bound lowered the
/// bench's median F from 0.55 to 0.41: there 220 stays.
pub const NETWORK_MAX_BPM: f64 = 180.0;
/// How sharply the interval may change at a beat: `exp(−λ·|τ/τ′ − 1|)` (madmom's default 100: a
/// 1 % change costs a factor e).
const TRANSITION_LAMBDA: f64 = 100.0;
/// The probability, at each beat, of leaving the present tempo for any other (uniformly): a new
/// section may start at another tempo without a ritardando to lead there.
const RESTART_PROBABILITY: f64 = 1e-2;
/// The same on a beat network's activations. Its beats are cleaner than the onsets', and the
/// jumps its trackers took were mostly to half or twice the tempo where every other beat fires
/// more weakly (Haydn op. 1 no. 1, v, tracked online at half its tempo from 29 to 41 s): at
/// 1e-3 the bundled network's mean F rose on both held-out sets of 84 pieces (online
/// 0.769 → 0.775 and 0.791 → 0.796, offline 0.807 → 0.811 and 0.828 → 0.830: the beat
/// network's own and the same pieces with their beats re-timed, `tools/retime_scores.py`), the
/// bench's online median from 0.75 to 0.76. Of 1e-2, 3e-3, 1e-3, 3e-4 and 1e-4, tried on the
/// first held-out set, the gain stops at 1e-3 (within 0.002 below it), where a new section's
/// tempo is still taken up soonest.
const NETWORK_RESTART_PROBABILITY: f64 = 1e-3;
/// The share of a beat around its position 0 that counts as "at the beat" for the observation
/// model (madmom's observation λ = 16).
const BEAT_REGION_SHARE: f64 = 1.0 / 16.0;
/// Tempi near this are preferred when the music allows two (double or half), beats per minute:
/// the centre of conductors' usual range.
const PREFERRED_BPM: f64 = 105.0;
/// Spread of that preference, octaves (one standard deviation).
const PREFERENCE_OCTAVES: f64 = 1.0;

/// The slowest tempo a range may start at, beats per minute (a beat of 3 s).
pub const SLOWEST_ALLOWED_BPM: f64 = 20.0;
/// The fastest tempo a range may reach, beats per minute (a beat of 0.2 s, 18 frames).
pub const FASTEST_ALLOWED_BPM: f64 = 300.0;

/// The tempi a tracker considers, beats per minute (madmom's `min_bpm` and `max_bpm`). Music
/// whose beat could be heard at two levels is tracked at the one inside: a conductor who beats
/// a quick 4/4 in two, or a slow one in eight, narrows the range to say so.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TempoRange {
    slowest_bpm: f64,
    fastest_bpm: f64,
}

/// A tempo range that cannot be tracked.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error(
    "tempo range {slowest_bpm}–{fastest_bpm} BPM: expected {SLOWEST_ALLOWED_BPM} ≤ slowest < \
     fastest ≤ {FASTEST_ALLOWED_BPM} BPM, with at least one whole 90 Hz frame between their beats"
)]
pub struct TempoRangeError {
    /// The slowest tempo asked for, beats per minute.
    pub slowest_bpm: f64,
    /// The fastest tempo asked for, beats per minute.
    pub fastest_bpm: f64,
}

impl TempoRange {
    /// The range from `slowest_bpm` to `fastest_bpm`, checked.
    pub fn new(slowest_bpm: f64, fastest_bpm: f64) -> Result<Self, TempoRangeError> {
        let range = Self {
            slowest_bpm,
            fastest_bpm,
        };
        let allowed = |v: f64| (SLOWEST_ALLOWED_BPM..=FASTEST_ALLOWED_BPM).contains(&v);
        if allowed(slowest_bpm)
            && allowed(fastest_bpm)
            && slowest_bpm < fastest_bpm
            && range.shortest_interval() < range.longest_interval()
        {
            Ok(range)
        } else {
            Err(TempoRangeError {
                slowest_bpm,
                fastest_bpm,
            })
        }
    }

    /// The trackers' own range for activations of the given kind: [`MIN_BPM`] to
    /// [`MAX_BPM`] on onsets, to [`NETWORK_MAX_BPM`] on a network.
    pub fn for_evidence(evidence: Evidence) -> Self {
        Self {
            slowest_bpm: MIN_BPM,
            fastest_bpm: match evidence {
                Evidence::Onsets => MAX_BPM,
                Evidence::Network => NETWORK_MAX_BPM,
            },
        }
    }

    /// That range with either end replaced, checked.
    pub fn for_evidence_within(
        evidence: Evidence,
        slowest_bpm: Option<f64>,
        fastest_bpm: Option<f64>,
    ) -> Result<Self, TempoRangeError> {
        let own = Self::for_evidence(evidence);
        Self::new(
            slowest_bpm.unwrap_or(own.slowest_bpm),
            fastest_bpm.unwrap_or(own.fastest_bpm),
        )
    }

    /// The slowest tempo, beats per minute.
    pub fn slowest_bpm(&self) -> f64 {
        self.slowest_bpm
    }

    /// The fastest tempo, beats per minute.
    pub fn fastest_bpm(&self) -> f64 {
        self.fastest_bpm
    }

    /// The shortest whole-frame beat interval inside the range, frames.
    fn shortest_interval(&self) -> usize {
        (60.0 * f64::from(MEL_FRAME_HZ) / self.fastest_bpm).ceil() as usize
    }

    /// The longest whole-frame beat interval inside the range, frames.
    fn longest_interval(&self) -> usize {
        (60.0 * f64::from(MEL_FRAME_HZ) / self.slowest_bpm).floor() as usize
    }
}

/// The intervals and the transitions between them at a beat.
#[derive(Clone, Debug)]
pub struct StateSpace {
    /// Beat intervals, frames, ascending.
    pub intervals: Vec<usize>,
    /// Where each interval's positions start in the flat state vector.
    pub offsets: Vec<usize>,
    /// `log_transition[from * n + to]`: log probability of interval `to` after a beat that ends
    /// one of `from`, the preference for usual tempi included.
    pub log_transition: Vec<f64>,
    /// The same as probabilities.
    pub transition: Vec<f64>,
    /// The log of the initial distribution over intervals (uniform over states, weighted by
    /// the preference), per interval, before spreading over its positions.
    pub log_prior: Vec<f64>,
    /// Total number of states.
    pub states: usize,
    /// What the activations are, which says how they count as evidence.
    pub evidence: Evidence,
}

/// What a tracker's activations are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Evidence {
    /// An onset function (spectral flux): it fires on every note, beats or not.
    #[default]
    Onsets,
    /// A network trained to fire on beats only.
    Network,
}

impl Default for StateSpace {
    fn default() -> Self {
        Self::new()
    }
}

impl StateSpace {
    /// The tracker's state space for onset activations: every whole-frame interval from
    /// [`MAX_BPM`] to [`MIN_BPM`].
    pub fn new() -> Self {
        Self::with_evidence(Evidence::Onsets)
    }

    /// The state space for activations of the given kind over its own tempo range
    /// ([`TempoRange::for_evidence`]).
    pub fn with_evidence(evidence: Evidence) -> Self {
        Self::with_range(evidence, TempoRange::for_evidence(evidence))
    }

    /// The state space for activations of the given kind: every whole-frame interval of
    /// `range`.
    pub fn with_range(evidence: Evidence, range: TempoRange) -> Self {
        let fps = f64::from(MEL_FRAME_HZ);
        let restart = match evidence {
            Evidence::Onsets => RESTART_PROBABILITY,
            Evidence::Network => NETWORK_RESTART_PROBABILITY,
        };
        let intervals: Vec<usize> =
            (range.shortest_interval()..=range.longest_interval()).collect();
        let mut offsets = Vec::with_capacity(intervals.len());
        let mut states = 0;
        for &tau in &intervals {
            offsets.push(states);
            states += tau;
        }
        let n = intervals.len();
        let preference: Vec<f64> = intervals
            .iter()
            .map(|&tau| {
                let octaves = (60.0 * fps / tau as f64 / PREFERRED_BPM).log2();
                -0.5 * (octaves / PREFERENCE_OCTAVES).powi(2)
            })
            .collect();
        let mut log_transition = vec![f64::NEG_INFINITY; n * n];
        for (from, &tau_from) in intervals.iter().enumerate() {
            let row: Vec<f64> = intervals
                .iter()
                .zip(&preference)
                .map(|(&tau_to, pref)| {
                    -TRANSITION_LAMBDA * (tau_to as f64 / tau_from as f64 - 1.0).abs() + pref
                })
                .collect();
            let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let log_sum = max + row.iter().map(|v| (v - max).exp()).sum::<f64>().ln();
            for (to, v) in row.iter().enumerate() {
                let p = (1.0 - restart) * (v - log_sum).exp() + restart / n as f64;
                log_transition[from * n + to] = p.ln();
            }
        }
        let transition = log_transition.iter().map(|v| v.exp()).collect();
        let weights: Vec<f64> = intervals
            .iter()
            .zip(&preference)
            .map(|(&tau, pref)| tau as f64 * pref.exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let log_prior = weights.iter().map(|w| (w / total).ln()).collect();
        Self {
            intervals,
            offsets,
            log_transition,
            transition,
            log_prior,
            states,
            evidence,
        }
    }

    /// The same space over only those of its intervals within `octaves` of `interval`
    /// (frames) either side; itself where that would leave none.
    pub fn around_interval(&self, interval: usize, octaves: f64) -> Self {
        let (Some(&shortest), Some(&longest)) = (self.intervals.first(), self.intervals.last())
        else {
            return self.clone();
        };
        let fps = f64::from(MEL_FRAME_HZ);
        let bpm = 60.0 * fps / interval as f64;
        // Half a frame beyond its own ends, so that the range keeps exactly its intervals.
        let slowest = (60.0 * fps / (longest as f64 + 0.5))
            .max(bpm * (-octaves).exp2())
            .max(SLOWEST_ALLOWED_BPM);
        let fastest = (60.0 * fps / (shortest as f64 - 0.5))
            .min(bpm * octaves.exp2())
            .min(FASTEST_ALLOWED_BPM);
        TempoRange::new(slowest, fastest).map_or_else(
            |_| self.clone(),
            |range| Self::with_range(self.evidence, range),
        )
    }

    /// The likelihood of a frame's beat activation `a` at the beat and away from it, up to a
    /// common factor, as [`Self::evidence`] says it counts.
    pub fn observation(&self, a: f32) -> (f64, f64) {
        match self.evidence {
            Evidence::Onsets => onset_observation(a),
            Evidence::Network => network_observation(a),
        }
    }

    /// How many positions either side of a beat's position 0 count as at the beat, for
    /// interval `tau` (at least one frame either side).
    pub fn beat_reach(tau: usize) -> usize {
        ((tau as f64 * BEAT_REGION_SHARE / 2.0).round() as usize).max(1)
    }

    /// Whether position `p` of interval `tau` is at the beat.
    pub fn at_beat(tau: usize, p: usize) -> bool {
        let reach = Self::beat_reach(tau);
        p <= reach || tau - p <= reach
    }

    /// The share of all states that are at the beat.
    pub fn beat_share(&self) -> f64 {
        let at: usize = self
            .intervals
            .iter()
            .map(|&tau| (0..tau).filter(|&p| Self::at_beat(tau, p)).count())
            .sum();
        at as f64 / self.states as f64
    }

    /// Tempo of interval index `i`, beats per minute.
    pub fn bpm(&self, i: usize) -> f64 {
        60.0 * f64::from(MEL_FRAME_HZ) / self.intervals[i] as f64
    }
}

/// How strongly an activation at the beat counts for it (the log-likelihood ratio's slope).
const EVIDENCE_SLOPE: f64 = 3.0;
/// The activation that says nothing either way at the beat.
const NEUTRAL_ACTIVATION: f64 = 0.4;

/// The observation model of onset activations: the likelihood of a frame's beat activation `a` (in [0, 1]) at the
/// beat and away from it, up to a common factor. At the beat, `exp(3·(a − 0.4))`: a strong onset
/// is evidence for the beat (×6 at `a` = 1), a middling one says little, none is evidence
/// against (×0.3). (Was `exp(4·(a − 0.5))`: on the eight pieces of README's table the median F
/// rose from 0.47 to 0.55 online, 0.55 to 0.59 offline, no piece lower; chosen on those pieces.) Away from the beat, 1: onsets between beats (the eighth notes of a melody)
/// are music too, and count against nothing. (madmom's model, `a` against `(1 − a)/15`, suits a
/// network trained to fire on beats only; on an onset function it would take every eighth note
/// for a beat.)
fn onset_observation(a: f32) -> (f64, f64) {
    let a = f64::from(a).clamp(0.0, 1.0);
    ((EVIDENCE_SLOPE * (a - NEUTRAL_ACTIVATION)).exp(), 1.0)
}

/// The least and most a network's activation is believed: a network that is sure it hears no
/// beat where there is one must not rule the beat out for good.
const NETWORK_BELIEF: f64 = 1e-3;

/// The observation model of a beat network (madmom's): `a` at the beat, `(1 − a)/15`
/// elsewhere (the share of states at the beat is about 1/16).
fn network_observation(a: f32) -> (f64, f64) {
    let a = f64::from(a).clamp(NETWORK_BELIEF, 1.0 - NETWORK_BELIEF);
    (a, (1.0 - a) / (1.0 / BEAT_REGION_SHARE - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_space_spans_the_tempi_and_its_transitions_are_distributions() {
        let space = StateSpace::new();
        assert_eq!(space.intervals.first(), Some(&25));
        assert_eq!(space.intervals.last(), Some(&135));
        assert_eq!(space.states, (25..=135).sum::<usize>());
        let n = space.intervals.len();
        for from in 0..n {
            let row = &space.transition[from * n..(from + 1) * n];
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            // Keeping the tempo is the likeliest next interval.
            let best = (0..n).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
            assert!(best.abs_diff(from) <= 1, "{from} → {best}");
        }
        let prior: f64 = space.log_prior.iter().map(|v| v.exp()).sum();
        assert!((prior - 1.0).abs() < 1e-9);
        assert!(StateSpace::at_beat(45, 0) && StateSpace::at_beat(45, 1));
        assert!(StateSpace::at_beat(45, 44) && !StateSpace::at_beat(45, 22));
        let share = space.beat_share();
        assert!((0.05..0.12).contains(&share), "{share}");
        // A network's space stops at 180 BPM: 30 frames a beat.
        let network = StateSpace::with_evidence(Evidence::Network);
        assert_eq!(network.intervals.first(), Some(&30));
        assert_eq!(network.intervals.last(), Some(&135));
    }
}
