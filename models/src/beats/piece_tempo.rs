//! The tempo of a whole piece, heard before its beats are tracked: the beat interval at which
//! the beat network's activations repeat most, weighed by a listener's preference for beats
//! near 120 BPM (librosa's `beat.tempo`: the autocorrelation of the onset strength under a
//! log-normal prior, one octave wide). The offline tracker then searches only the tempi within
//! [`REACH_OCTAVES`] of it, so that it beats the piece at that level and not at twice or half
//! of it.
//!
//! Why: the trackers' own preference is weighed once per beat against the evidence of every
//! frame, so where a piece's subdivisions fire almost as its beats do (running eighths), the
//! path through them wins. The autocorrelation over the whole piece counts a strong beat with
//! the strong beat one interval on, so it is highest at the interval whose beats are alike,
//! and the preference, weighed once for the piece, chooses between levels that are.

use super::Activation;
use crate::contract::MEL_FRAME_HZ;

/// The tempo preferred where levels are alike, beats per minute (librosa's `start_bpm`).
pub const PREFERRED_BPM: f64 = 120.0;
/// The width of that preference (a log-normal's standard deviation), octaves.
pub const PREFERENCE_OCTAVES: f64 = 1.0;
/// How far from the piece's tempo the offline tracker searches, octaves either side: less
/// than one, so that half and twice the tempo are out of reach, and enough for a tempo change
/// or a ritardando of about a third.
pub const REACH_OCTAVES: f64 = 0.75;

/// The beat interval (90 Hz frames) among `intervals` at which the beat activations of
/// `activations` repeat most, weighed by the preference; `None` where they do not repeat at
/// any (silence, a held chord: no positive autocorrelation).
pub fn piece_interval(activations: &[Activation], intervals: &[usize]) -> Option<usize> {
    let n = activations.len();
    let mean = activations.iter().map(|a| f64::from(a.beat)).sum::<f64>() / n.max(1) as f64;
    let centred: Vec<f64> = activations
        .iter()
        .map(|a| f64::from(a.beat) - mean)
        .collect();
    let power = centred.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64;
    if power <= 0.0 {
        return None;
    }
    let fps = f64::from(MEL_FRAME_HZ);
    intervals
        .iter()
        .filter(|&&lag| lag > 0 && lag < n)
        .filter_map(|&lag| {
            let correlation = centred[..n - lag]
                .iter()
                .zip(&centred[lag..])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                / ((n - lag) as f64 * power);
            let octaves = (60.0 * fps / lag as f64 / PREFERRED_BPM).log2();
            let weight = (-0.5 * (octaves / PREFERENCE_OCTAVES).powi(2)).exp();
            (correlation > 0.0).then_some((lag, correlation * weight))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(lag, _)| lag)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Beat activations of a pulse every `period` frames (`strong`, its neighbours half of
    /// it), and one `weak` halfway between, over `frames` frames.
    fn pulses(period: usize, strong: f32, weak: f32, frames: usize) -> Vec<Activation> {
        (0..frames)
            .map(|t| {
                let p = t % period;
                let beat = match p {
                    0 => strong,
                    1 => strong / 2.0,
                    _ if p == period - 1 => strong / 2.0,
                    _ if p == period / 2 => weak,
                    _ => 0.02,
                };
                Activation::from_network(beat, 0.0, &[], &[])
            })
            .collect()
    }

    #[test]
    fn the_piece_is_beaten_where_its_beats_are_alike_and_near_120_bpm() {
        let intervals: Vec<usize> = (30..=135).collect();
        // 90 BPM (60 frames) with half-beats three quarters as strong: the beat, not the
        // half-beat, although 180 BPM lies as near 120 as 90 does.
        assert_eq!(
            piece_interval(&pulses(60, 0.4, 0.3, 5400), &intervals),
            Some(60)
        );
        // Even pulses at 120 BPM (45 frames): every multiple repeats too, and the preference
        // takes 120 rather than 60 BPM.
        assert_eq!(
            piece_interval(&pulses(45, 0.5, 0.02, 5400), &intervals),
            Some(45)
        );
        // Even pulses at 160 BPM (34 frames, a quick 6/8's dotted quarters): 160, not 80.
        assert_eq!(
            piece_interval(&pulses(34, 0.5, 0.02, 5400), &intervals),
            Some(34)
        );
        // Nothing repeats in a constant activation, or in none.
        let held = vec![Activation::from_network(0.3, 0.0, &[], &[]); 900];
        assert_eq!(piece_interval(&held, &intervals), None);
        assert_eq!(piece_interval(&[], &intervals), None);
    }

    #[test]
    fn the_tracker_searches_the_tempi_near_the_piece_s_only() {
        use crate::beats::{Evidence, StateSpace};
        let space = StateSpace::with_evidence(Evidence::Network);
        assert_eq!(space.intervals.first(), Some(&30)); // 180 BPM
        // 90 BPM (60 frames), 0.75 octave either side: 53.5–151.4 BPM.
        let near = space.around_interval(60, REACH_OCTAVES);
        assert_eq!(near.intervals.first(), Some(&36));
        assert_eq!(near.intervals.last(), Some(&100));
        assert!(!near.intervals.contains(&30) && !near.intervals.contains(&120));
        // Near the fastest tempo, the space's own end holds.
        let fast = space.around_interval(30, REACH_OCTAVES);
        assert_eq!(fast.intervals.first(), Some(&30));
        assert_eq!(fast.intervals.last(), Some(&50));
        assert_eq!(fast.evidence, Evidence::Network);
    }
}
