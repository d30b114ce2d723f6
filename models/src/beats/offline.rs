//! The offline pass, for files: the likeliest path of the bar pointer through the whole piece
//! (Viterbi, as madmom's `DBNBeatTracker`), each beat then moved to the strongest activation
//! within its reach.
//!
//! Positions advance deterministically, so only the intervals chosen at each beat need
//! back-pointers: one byte per interval per frame. Where the activations hold a tempo belief,
//! each interval's states are weighed by it ([`TempoEvidence`]).

use super::activation::Activation;
use super::state_space::StateSpace;
use super::tempo::TempoEvidence;

/// The beat frames of the likeliest path through `activations` (one per 90 Hz frame), with
/// each beat's interval index in `space`.
pub fn viterbi_beats(space: &StateSpace, activations: &[Activation]) -> Vec<(usize, usize)> {
    let n = space.intervals.len();
    let frames = activations.len();
    if frames == 0 {
        return Vec::new();
    }
    let tempo = TempoEvidence::new(space);
    let mut tempo_weights = vec![0.0; n];
    // delta[state]: the best log probability of a path ending there.
    let mut delta = vec![f64::NEG_INFINITY; space.states];
    let mut next = vec![f64::NEG_INFINITY; space.states];
    // For each frame and interval: which interval the path came from when it was at position 0.
    let mut came_from = vec![0u8; frames * n];
    let (first_beat, first_elsewhere) = space.observation(activations[0].beat);
    for (i, &tau) in space.intervals.iter().enumerate() {
        let start = space.offsets[i];
        let prior = space.log_prior[i] - (tau as f64).ln();
        for p in 0..tau {
            let o = if StateSpace::at_beat(tau, p) {
                first_beat
            } else {
                first_elsewhere
            };
            delta[start + p] = prior + o.ln();
        }
    }
    for (t, a) in activations.iter().enumerate().skip(1) {
        let (at_beat, elsewhere) = space.observation(a.beat);
        match &a.tempo {
            Some(belief) => tempo.log_weights(belief, &mut tempo_weights),
            None => tempo_weights.fill(0.0),
        }
        let (log_at, log_elsewhere) = (at_beat.ln(), elsewhere.ln());
        for (i, &tau) in space.intervals.iter().enumerate() {
            let start = space.offsets[i];
            // Position 0: the best interval to come from.
            let (from, best) = (0..n)
                .map(|j| {
                    let last = delta[space.offsets[j] + space.intervals[j] - 1];
                    (j, last + space.log_transition[j * n + i])
                })
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, f64::NEG_INFINITY));
            came_from[t * n + i] = from as u8;
            let weight = tempo_weights[i];
            next[start] = best + weight + log_at;
            for p in 1..tau {
                let o = if StateSpace::at_beat(tau, p) {
                    log_at
                } else {
                    log_elsewhere
                };
                next[start + p] = delta[start + p - 1] + o + weight;
            }
        }
        std::mem::swap(&mut delta, &mut next);
    }
    // Back along the path from the best final state.
    let (state, _) = delta
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap_or((0, &0.0));
    let mut interval = space.offsets.partition_point(|&o| o <= state) - 1;
    let mut position = state - space.offsets[interval];
    let mut beats = Vec::new();
    for t in (0..frames).rev() {
        if position == 0 {
            beats.push((t, interval));
            if t > 0 {
                interval = usize::from(came_from[t * n + interval]);
                position = space.intervals[interval] - 1;
            }
        } else {
            position -= 1;
        }
    }
    beats.reverse();
    // Each beat onto the strongest activation within its reach (madmom's correction).
    for (frame, interval) in &mut beats {
        let reach = StateSpace::beat_reach(space.intervals[*interval]);
        let from = frame.saturating_sub(reach);
        let to = (*frame + reach + 1).min(frames);
        if let Some((best, _)) = activations[from..to]
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.beat.total_cmp(&b.1.beat))
        {
            *frame = from + best;
        }
    }
    beats
}
