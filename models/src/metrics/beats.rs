//! Beat alignment: do the motion's beats (the ictus of the right hand) land on the music's?
//!
//! The ictus is where the beat is given: the lowest point of the conducting hand's stroke,
//! where it turns back up. Image `y` grows downwards, so an ictus is a local maximum of the right
//! wrist's `y`, at least [`ICTUS_MIN_DEPTH`] deeper than the motion on either side within half a
//! second, and at least [`ICTUS_MIN_SPACING_S`] after the previous one; its time is refined
//! between frames by a parabola through the three frames around it.

use firmware_shared::Joint;

use crate::Motion;
use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};

/// Tolerance for an ictus to count as on a beat, in seconds (± 70 ms).
pub const ICTUS_TOLERANCE_S: f64 = 0.070;
/// The least depth of a stroke below the motion around it, in normalised image units (5 % of
/// the dataset's shoulder width of 0.2).
pub const ICTUS_MIN_DEPTH: f64 = 0.01;
/// The least time between two ictus, in seconds (a beat at 300 BPM).
pub const ICTUS_MIN_SPACING_S: f64 = 0.2;
/// How far either side a stroke's depth is measured, in seconds.
const DEPTH_REACH_S: f64 = 0.5;

/// How the motion's ictus align with the music's beats.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BeatAlignment {
    /// F-measure of ictus against beats within ± [`ICTUS_TOLERANCE_S`] (one ictus per beat).
    pub f_measure: f64,
    /// Matched ictus over all ictus.
    pub precision: f64,
    /// Matched beats over all beats within the motion's span.
    pub recall: f64,
    /// Ictus found in the motion.
    pub ictus: usize,
    /// Beats within the motion's span.
    pub beats: usize,
    /// The motion's tempo over the music's: the median beat interval over the median ictus
    /// interval (1 when the conductor beats every beat, 0.5 every other beat). `None` with fewer
    /// than two ictus or beats.
    pub tempo_ratio: Option<f64>,
    /// The median of (ictus − nearest beat) over beats that have an ictus within half the median
    /// beat interval, in seconds: positive when the hand is late. `None` when none has.
    pub median_offset_s: Option<f64>,
}

/// The ictus times of a motion, in seconds from its first frame (see the module docs).
pub fn ictus_times_s(motion: &Motion) -> Vec<f64> {
    let y_index = 2 * Joint::RightWrist.index() + 1;
    let y: Vec<f64> = motion
        .as_flat()
        .iter()
        .skip(y_index)
        .step_by(MOTION_VALUES_PER_FRAME)
        .map(|v| f64::from(*v))
        .collect();
    ictus_times_in(&y, f64::from(MOTION_FRAME_HZ))
}

/// The ictus times, s from the first sample, of any conducting hand's downward coordinate `y`
/// sampled at `rate_hz`, in the image's units (a robot's hand height scaled so that its
/// shoulders are 0.2 apart, as the dataset's are): the lowest points of its strokes.
pub fn ictus_times_in(y: &[f64], rate_hz: f64) -> Vec<f64> {
    let rate = rate_hz;
    let reach = (DEPTH_REACH_S * rate).round() as usize;
    let spacing = ICTUS_MIN_SPACING_S * rate;
    let mut ictus: Vec<(f64, f64)> = Vec::new(); // (frame, y)
    for t in 1..y.len().saturating_sub(1) {
        if !(y[t] > y[t - 1] && y[t] >= y[t + 1]) {
            continue;
        }
        let before = y[t.saturating_sub(reach)..t]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let after = y[t + 1..(t + 1 + reach).min(y.len())]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if y[t] - before.max(after) < ICTUS_MIN_DEPTH {
            continue;
        }
        // Parabolic refinement between frames.
        let (a, b, c) = (y[t - 1], y[t], y[t + 1]);
        let curvature = a - 2.0 * b + c;
        let shift = if curvature < 0.0 {
            0.5 * (a - c) / curvature
        } else {
            0.0
        };
        let frame = t as f64 + shift.clamp(-0.5, 0.5);
        match ictus.last_mut() {
            Some(last) if frame - last.0 < spacing => {
                if b > last.1 {
                    *last = (frame, b);
                }
            }
            _ => ictus.push((frame, b)),
        }
    }
    ictus.into_iter().map(|(frame, _)| frame / rate).collect()
}

/// Aligns the motion's ictus with `beats_s` (beat times in seconds from the motion's first frame,
/// ascending); beats outside the motion's span are ignored.
pub fn beat_alignment(motion: &Motion, beats_s: &[f64]) -> BeatAlignment {
    align_ictus(&ictus_times_s(motion), motion.duration_s(), beats_s)
}

/// Aligns ictus times with `beats_s` (both in seconds, ascending) over a span of `span_s` from
/// 0; beats outside the span are ignored.
pub fn align_ictus(ictus: &[f64], span_s: f64, beats_s: &[f64]) -> BeatAlignment {
    let ictus = ictus.to_vec();
    let span = span_s;
    let beats: Vec<f64> = beats_s
        .iter()
        .copied()
        .filter(|b| (0.0..=span).contains(b))
        .collect();
    let matched = count_matches(&ictus, &beats, ICTUS_TOLERANCE_S);
    let precision = ratio(matched, ictus.len());
    let recall = ratio(matched, beats.len());
    let f_measure = if matched == 0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    };
    let beat_interval = median_interval(&beats);
    let tempo_ratio = beat_interval
        .zip(median_interval(&ictus))
        .map(|(b, i)| b / i);
    let median_offset_s = beat_interval.and_then(|interval| {
        let offsets: Vec<f64> = beats
            .iter()
            .filter_map(|b| {
                let nearest = ictus
                    .iter()
                    .map(|i| i - b)
                    .min_by(|x, y| x.abs().total_cmp(&y.abs()))?;
                (nearest.abs() <= interval / 2.0).then_some(nearest)
            })
            .collect();
        median(offsets)
    });
    BeatAlignment {
        f_measure,
        precision,
        recall,
        ictus: ictus.len(),
        beats: beats.len(),
        tempo_ratio,
        median_offset_s,
    }
}

/// The most one-to-one pairs of `a` and `b` (both ascending) closer than `tolerance`: the
/// two-pointer sweep is optimal for points on a line.
fn count_matches(a: &[f64], b: &[f64], tolerance: f64) -> usize {
    let (mut i, mut j, mut matched) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        if (a[i] - b[j]).abs() <= tolerance {
            matched += 1;
            i += 1;
            j += 1;
        } else if a[i] < b[j] {
            i += 1;
        } else {
            j += 1;
        }
    }
    matched
}

fn ratio(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

fn median_interval(times: &[f64]) -> Option<f64> {
    median(times.windows(2).map(|w| w[1] - w[0]).collect())
}

fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    Some(if values.len().is_multiple_of(2) {
        0.5 * (values[mid - 1] + values[mid])
    } else {
        values[mid]
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::motion;
    use super::*;

    /// A right hand that bounces with its lowest points at `beats_s` (a |sin| stroke per beat).
    fn bouncing(frames: usize, period_s: f64, phase_s: f64) -> Motion {
        let y_index = 2 * Joint::RightWrist.index() + 1;
        motion(frames, |t, j| {
            if j != y_index {
                return 0.5;
            }
            let s = (t as f64 / 30.0 - phase_s) / period_s;
            // Lowest (largest y) at whole s, rising to 0.1 above between beats.
            0.6 - 0.1 * (std::f64::consts::PI * s).sin().abs()
        })
    }

    #[test]
    fn ictus_are_found_between_frames() {
        // 100 BPM (0.6 s) with beats at 0.31 + k · 0.6 s: not on the 30 Hz grid.
        let m = bouncing(300, 0.6, 0.31);
        let ictus = ictus_times_s(&m);
        let expected: Vec<f64> = (0..17)
            .map(|k| 0.31 + 0.6 * k as f64)
            .filter(|t| *t < 9.95)
            .collect();
        assert_eq!(ictus.len(), expected.len(), "{ictus:?}");
        for (i, e) in ictus.iter().zip(&expected) {
            assert!((i - e).abs() < 0.012, "{i} vs {e}");
        }
    }

    #[test]
    fn alignment_by_hand() {
        let m = bouncing(600, 0.5, 0.25); // ictus at 0.25, 0.75, ... 19.75: 40 of them
        let on_beat: Vec<f64> = (0..40).map(|k| 0.25 + 0.5 * k as f64).collect();
        let a = beat_alignment(&m, &on_beat);
        assert_eq!((a.ictus, a.beats), (40, 40));
        assert!((a.f_measure - 1.0).abs() < 1e-12);
        assert!((a.tempo_ratio.unwrap() - 1.0).abs() < 0.01);
        assert!(a.median_offset_s.unwrap().abs() < 0.012);

        // Beats twice as fast: every ictus is on a beat, half the beats are missed.
        let double: Vec<f64> = (0..80)
            .map(|k| 0.25 + 0.25 * k as f64)
            .filter(|b| *b <= 20.0)
            .collect();
        let a = beat_alignment(&m, &double);
        assert!((a.precision - 1.0).abs() < 1e-12);
        assert!((a.recall - 40.0 / a.beats as f64).abs() < 1e-12);
        assert!((a.f_measure - 2.0 * a.recall / (1.0 + a.recall)).abs() < 1e-12);
        assert!((a.tempo_ratio.unwrap() - 0.5).abs() < 0.01);

        // 100 ms late: outside the tolerance, but the offset says by how much.
        let early: Vec<f64> = on_beat.iter().map(|b| b - 0.1).collect();
        let a = beat_alignment(&m, &early);
        assert_eq!(a.f_measure, 0.0);
        assert!((a.median_offset_s.unwrap() - 0.1).abs() < 0.012);
    }

    #[test]
    fn a_still_or_trembling_hand_gives_no_ictus() {
        assert!(ictus_times_s(&motion(300, |_, _| 0.5)).is_empty());
        let tremor = motion(300, |t, _| 0.5 + 0.002 * (t as f64).sin());
        assert!(ictus_times_s(&tremor).is_empty());
        let a = beat_alignment(&motion(300, |_, _| 0.5), &[1.0, 2.0]);
        assert_eq!(
            (a.f_measure, a.tempo_ratio, a.median_offset_s),
            (0.0, None, None)
        );
    }

    #[test]
    fn matching_is_one_to_one() {
        assert_eq!(count_matches(&[1.0, 1.05], &[1.02], 0.07), 1);
        assert_eq!(count_matches(&[1.0, 2.0, 3.0], &[1.06, 1.9, 3.2], 0.07), 1);
        assert_eq!(count_matches(&[], &[1.0], 0.07), 0);
    }
}
