//! Strokes locked to the beat: a motion's timing warped so that each ictus of the right hand
//! lands on a beat, one stroke per beat, the strokes keeping their shape, size and expression.
//!
//! The network's own strokes are cut at its ictus into cycles (one ictus to the next). Each beat
//! interval plays the cycle whose two ends lie nearest its two beats, stretched or squeezed to
//! fit: a network that beats twice per beat gives one of its two half-cycles to each beat; one
//! that skips a beat lends the nearest cycle to both. Where a cycle does not follow the one
//! before in the network's motion, the poses at the seam are met halfway by an offset that fades
//! in and out over the cycle (smoothstep: no jump, and the ictus stays at the seam). Where the
//! network has no stroke within [`MAX_SOURCE_DISTANCE_S`] of a beat, a soft stroke of
//! [`SUPPLIED_DEPTH`] is added to its motion on that beat. Downbeats are given
//! [`DOWNBEAT_GAIN`] times the stroke around them. The whole pose is taken from the chosen
//! cycle, so the body moves with its hand as the network made them together; outside the runs
//! of beats the body keeps the network's own timing and the right hand waits.

use firmware_shared::Joint;

use crate::Motion;
use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};
use crate::metrics::{ICTUS_MIN_SPACING_S, ictus_times_in};

/// The farthest a beat looks for a stroke of the network's to play, s.
pub const MAX_SOURCE_DISTANCE_S: f64 = 2.0;
/// The depth of a stroke supplied where the network has none, image units (a fifth of the
/// dataset's shoulder width: a soft beat).
pub const SUPPLIED_DEPTH: f32 = 0.04;
/// How much larger the stroke arriving on a downbeat is than the others.
pub const DOWNBEAT_GAIN: f32 = 1.2;
/// How far a lone beat's lead-in and lead-out lie from it, s (a beat at 100 BPM).
const LONE_BEAT_LEAD_S: f64 = 0.6;
/// Over how much of the network's motion either side a cycle's rise is compared, s.
const LOCAL_WINDOW_S: f64 = 5.0;
/// How far past a time the locked motion there depends on the network's, s: a frame's cycle ends
/// within `2·MAX_SOURCE_DISTANCE_S` of its beat interval (of at most [`MAX_CYCLE_S`]), the next
/// interval's likewise, each compared with the cycles [`LOCAL_WINDOW_S`] around it, and each
/// ictus found from half a second of motion past it. Frames this far behind the newest frame of
/// a growing motion are locked exactly as they will be once the whole motion is known.
pub const LOCK_HORIZON_S: f64 =
    2.0 * MAX_CYCLE_S + 2.0 * MAX_SOURCE_DISTANCE_S + LOCAL_WINDOW_S + MAX_CYCLE_S + 1.0;
/// A cycle whose rise is less than this share of the median one around it is not played.
const WEAK_STROKE_SHARE: f64 = 0.5;
/// The longest network cycle that counts as one stroke, s (a beat at 30 BPM).
pub(super) const MAX_CYCLE_S: f64 = 2.0;

/// Where each output frame's pose comes from.
#[derive(Clone, Copy, Debug)]
enum Segment {
    /// Beat interval `[start_s, end_s)` plays the network's cycle `[from_s, to_s]`.
    Cycle {
        start_s: f64,
        end_s: f64,
        from_s: f64,
        to_s: f64,
    },
    /// No stroke of the network's nearby: its own motion, with a supplied stroke.
    Supplied { start_s: f64, end_s: f64 },
}

impl Segment {
    fn span(&self) -> (f64, f64) {
        match *self {
            Segment::Cycle { start_s, end_s, .. } | Segment::Supplied { start_s, end_s } => {
                (start_s, end_s)
            }
        }
    }

    /// The unstitched pose at output time `t`.
    fn pose(&self, motion: &Motion, t: f64) -> Frame {
        match *self {
            Segment::Cycle {
                start_s,
                end_s,
                from_s,
                to_s,
            } => {
                let u = (t - start_s) / (end_s - start_s);
                pose_at(motion, from_s + u * (to_s - from_s))
            }
            Segment::Supplied { start_s, end_s } => {
                let u = ((t - start_s) / (end_s - start_s)).clamp(0.0, 1.0) as f32;
                let mut pose = pose_at(motion, t);
                // Lowest (y largest) on the beats, highest halfway.
                pose[wrist_y()] += SUPPLIED_DEPTH * (1.0 - 4.0 * u * (1.0 - u));
                pose
            }
        }
    }
}

/// One frame's keypoint values.
pub(super) type Frame = [f32; MOTION_VALUES_PER_FRAME];

/// The right wrist's height (downwards) among a frame's values.
pub(super) fn wrist_y() -> usize {
    2 * Joint::RightWrist.index() + 1
}

/// The motion at time `t` s, linear between frames, held beyond either end.
fn pose_at(motion: &Motion, t: f64) -> Frame {
    let values = motion.as_flat();
    interpolate(motion.frames(), t * f64::from(MOTION_FRAME_HZ), |k| {
        std::array::from_fn(|i| values[k * MOTION_VALUES_PER_FRAME + i])
    })
}

/// The pose at `position` (a fractional frame index) of `frames` frames, each got by `frame`:
/// linear between frames, held beyond either end; zeros when there are none.
pub(super) fn interpolate(frames: usize, position: f64, frame: impl Fn(usize) -> Frame) -> Frame {
    if frames == 0 {
        return [0.0; MOTION_VALUES_PER_FRAME];
    }
    let position = position.clamp(0.0, (frames - 1) as f64);
    let a = position.floor() as usize;
    let b = (a + 1).min(frames - 1);
    let w = (position - a as f64) as f32;
    let (fa, fb) = (frame(a), frame(b));
    std::array::from_fn(|i| fa[i] + w * (fb[i] - fa[i]))
}

pub(super) fn smoothstep(u: f64) -> f32 {
    let u = u.clamp(0.0, 1.0);
    (u * u * (3.0 - 2.0 * u)) as f32
}

/// The right hand's strokes of `motion` moved onto `beats_s` (s from the motion's first frame,
/// ascending). `beats_in_bar` gives each beat's place in its bar (0: the downbeat; empty when
/// unknown). Without beats the motion is left as it is.
///
/// Beats closer than [`MAX_CYCLE_S`] form runs; each run gains a preparatory beat before it and
/// one after it (so that its first and last beats are strokes that arrive and leave), and outside
/// the runs the right hand waits, moving only from one run's height to the next, while the rest
/// of the body keeps the network's motion.
pub fn lock_to_beats(motion: &Motion, beats_s: &[f64], beats_in_bar: &[usize]) -> Motion {
    let frames = motion.frames();
    let span = motion.duration_s();
    let known_bar = beats_in_bar.len() == beats_s.len();
    let (beats, in_bar): (Vec<f64>, Vec<usize>) = beats_s
        .iter()
        .enumerate()
        .filter(|(_, b)| b.is_finite() && (0.0..span).contains(*b))
        .map(|(j, b)| (*b, if known_bar { beats_in_bar[j] } else { 1 }))
        .unzip();
    if beats.is_empty() || frames < 2 {
        return motion.clone();
    }
    let y: Vec<f64> = motion
        .as_flat()
        .iter()
        .skip(wrist_y())
        .step_by(MOTION_VALUES_PER_FRAME)
        .map(|v| f64::from(*v))
        .collect();
    let cycles = stroke_cycles(&y);
    let (grid, grid_in_bar) = beat_grid(&beats, &in_bar, span);
    // Segments between neighbouring grid points of a run; `None` across a gap between runs.
    let segments: Vec<Option<Segment>> = grid
        .windows(2)
        .map(|w| {
            let ((start_s, run_a), (end_s, run_b)) = (w[0], w[1]);
            (run_a == run_b).then(|| choose(&cycles, start_s, end_s))
        })
        .collect();
    // The pose at each grid point: the segments meeting there, met halfway.
    let seams: Vec<Frame> = (0..grid.len())
        .map(|k| {
            let t = grid[k].0;
            let before = k
                .checked_sub(1)
                .and_then(|j| segments[j])
                .map(|s| s.pose(motion, t));
            let after = segments
                .get(k)
                .copied()
                .flatten()
                .map(|s| s.pose(motion, t));
            match (before, after) {
                (Some(a), Some(b)) => std::array::from_fn(|i| 0.5 * (a[i] + b[i])),
                (Some(a), None) => a,
                (None, Some(b)) => b,
                (None, None) => pose_at(motion, t),
            }
        })
        .collect();
    let mut out = Vec::with_capacity(frames * MOTION_VALUES_PER_FRAME);
    let mut k = 0;
    for f in 0..frames {
        let t = f as f64 / f64::from(MOTION_FRAME_HZ);
        while k < grid.len() && grid[k].0 <= t {
            k += 1;
        }
        // Grid points `k − 1` (at or before t) and `k` (after).
        let segment = k
            .checked_sub(1)
            .and_then(|j| segments.get(j).copied().flatten());
        let pose = match segment {
            Some(segment) => {
                let (start_s, end_s) = segment.span();
                let start = segment.pose(motion, start_s);
                let end = segment.pose(motion, end_s);
                let w = smoothstep((t - start_s) / (end_s - start_s));
                let mut pose = segment.pose(motion, t);
                for i in 0..MOTION_VALUES_PER_FRAME {
                    pose[i] +=
                        (1.0 - w) * (seams[k - 1][i] - start[i]) + w * (seams[k][i] - end[i]);
                }
                pose
            }
            None => waiting(motion, t, &grid, &seams, k),
        };
        out.extend_from_slice(&pose);
    }
    if known_bar {
        emphasise_downbeats(
            &mut out,
            &grid.iter().map(|g| g.0).collect::<Vec<_>>(),
            &grid_in_bar,
        );
    }
    Motion::from_flat(out).unwrap_or_else(|| motion.clone())
}

/// One stroke of the hand: from an ictus to the next.
#[derive(Clone, Copy, Debug)]
pub(super) struct StrokeCycle {
    /// Its first ictus, s from the motion's first frame.
    pub from_s: f64,
    /// The next ictus, s.
    pub to_s: f64,
    /// How far the hand rose between them, image units.
    pub rise: f64,
}

/// The network's strokes as cycles from one ictus to the next (none inside), each at least
/// [`WEAK_STROKE_SHARE`] as high as the median cycle within [`LOCAL_WINDOW_S`] of it: the hand's
/// rise between its two ictus. A shallow dip between two strokes is a wiggle of the hand, not a
/// beat; stretched over a whole beat it would give no ictus at all.
pub(super) fn stroke_cycles(y: &[f64]) -> Vec<StrokeCycle> {
    let fps = f64::from(MOTION_FRAME_HZ);
    let ictus = ictus_times_in(y, fps);
    let at = |t: f64| ((t * fps).round() as usize).min(y.len().saturating_sub(1));
    let cycles: Vec<(f64, f64, f64)> = ictus
        .windows(2)
        .filter(|w| w[1] - w[0] <= MAX_CYCLE_S && w[1] - w[0] >= ICTUS_MIN_SPACING_S)
        .map(|w| {
            let (a, b) = (at(w[0]), at(w[1]));
            let top = y[a..=b].iter().copied().fold(f64::MAX, f64::min);
            (w[0], w[1], y[a].min(y[b]) - top)
        })
        .collect();
    // Cycles are in time order: the neighbours of each lie in a window that slides along.
    let (mut from, mut to) = (0, 0);
    let mut kept = Vec::new();
    for &(a, b, rise) in &cycles {
        while cycles[from].0 < a - LOCAL_WINDOW_S {
            from += 1;
        }
        while to < cycles.len() && cycles[to].0 <= a + LOCAL_WINDOW_S {
            to += 1;
        }
        let mut rises: Vec<f64> = cycles[from..to].iter().map(|c| c.2).collect();
        rises.sort_by(f64::total_cmp);
        if rise >= WEAK_STROKE_SHARE * rises[rises.len() / 2] {
            kept.push(StrokeCycle {
                from_s: a,
                to_s: b,
                rise,
            });
        }
    }
    kept
}

/// The beats in runs (each point with its run's number), each run led in and out by one beat
/// of its own interval, kept within the motion and clear of the neighbouring runs; beside them,
/// each point's place in its bar (`in_bar`'s for the beats, 1 — no downbeat — for the leads).
fn beat_grid(beats: &[f64], in_bar: &[usize], span_s: f64) -> (Vec<(f64, usize)>, Vec<usize>) {
    let mut runs: Vec<Vec<f64>> = Vec::new();
    let mut run_places: Vec<Vec<usize>> = Vec::new();
    for (&b, &place) in beats.iter().zip(in_bar) {
        match (runs.last_mut(), run_places.last_mut()) {
            (Some(run), Some(places)) if b - run[run.len() - 1] <= MAX_CYCLE_S => {
                run.push(b);
                places.push(place);
            }
            _ => {
                runs.push(vec![b]);
                run_places.push(vec![place]);
            }
        }
    }
    let (mut grid, mut places) = (Vec::new(), Vec::new());
    for (r, run) in runs.iter().enumerate() {
        let first_interval = if run.len() > 1 {
            run[1] - run[0]
        } else {
            LONE_BEAT_LEAD_S
        };
        let last_interval = if run.len() > 1 {
            run[run.len() - 1] - run[run.len() - 2]
        } else {
            LONE_BEAT_LEAD_S
        };
        // Not before the motion or the middle of the gap to the run before.
        let earliest = match r.checked_sub(1) {
            Some(p) => 0.5 * (runs[p][runs[p].len() - 1] + run[0]),
            None => 0.0,
        };
        let latest = match runs.get(r + 1) {
            Some(next) => 0.5 * (run[run.len() - 1] + next[0]),
            None => span_s,
        };
        let lead_in = run[0] - first_interval;
        if lead_in >= earliest {
            grid.push((lead_in, r));
            places.push(1);
        }
        grid.extend(run.iter().map(|b| (*b, r)));
        places.extend_from_slice(&run_places[r]);
        let lead_out = run[run.len() - 1] + last_interval;
        if lead_out < latest {
            grid.push((lead_out, r));
            places.push(1);
        }
    }
    (grid, places)
}

/// The segment for the beat interval `[start_s, end_s)`: the network's cycle whose ends lie
/// nearest the two beats, or a supplied stroke where none lies within reach.
fn choose(cycles: &[StrokeCycle], start_s: f64, end_s: f64) -> Segment {
    cycles
        .iter()
        .map(|c| {
            let cost = (c.from_s - start_s).abs() + (c.to_s - end_s).abs();
            (cost, c.from_s, c.to_s)
        })
        .filter(|(cost, _, _)| *cost <= 2.0 * MAX_SOURCE_DISTANCE_S)
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(Segment::Supplied { start_s, end_s }, |(_, from_s, to_s)| {
            Segment::Cycle {
                start_s,
                end_s,
                from_s,
                to_s,
            }
        })
}

/// The pose outside the runs: the network's, offset as the seams either side offset it, with
/// the right hand's height moving smoothly from one seam's to the next (so it strikes nothing).
fn waiting(motion: &Motion, t: f64, grid: &[(f64, usize)], seams: &[Frame], k: usize) -> Frame {
    let mut pose = pose_at(motion, t);
    let side = |j: usize| {
        let own = pose_at(motion, grid[j].0);
        let correction: Frame = std::array::from_fn(|i| seams[j][i] - own[i]);
        (grid[j].0, correction, seams[j][wrist_y()])
    };
    let left = k.checked_sub(1).map(side);
    let right = (k < grid.len()).then(|| side(k));
    let (correction, height) = match (left, right) {
        (Some((a, ca, ha)), Some((b, cb, hb))) => {
            let w = smoothstep((t - a) / (b - a));
            let c: Frame = std::array::from_fn(|i| (1.0 - w) * ca[i] + w * cb[i]);
            (c, (1.0 - w) * ha + w * hb)
        }
        (Some((_, c, h)), None) | (None, Some((_, c, h))) => (c, h),
        (None, None) => return pose,
    };
    for i in 0..MOTION_VALUES_PER_FRAME {
        pose[i] += correction[i];
    }
    pose[wrist_y()] = height;
    pose
}

/// Deepens the stroke on each downbeat by [`DOWNBEAT_GAIN`]: the right hand's height about its
/// mean over the beat either side, scaled by a raised cosine that is the gain on the downbeat and
/// 1 a beat either side.
fn emphasise_downbeats(out: &mut [f32], beats: &[f64], beats_in_bar: &[usize]) {
    if beats_in_bar.len() != beats.len() {
        return;
    }
    let fps = f64::from(MOTION_FRAME_HZ);
    let frames = out.len() / MOTION_VALUES_PER_FRAME;
    let i = wrist_y();
    for (j, &beat) in beats.iter().enumerate() {
        if beats_in_bar[j] != 0 || j == 0 || j + 1 == beats.len() {
            continue;
        }
        let (from_s, to_s) = (beats[j - 1], beats[j + 1]);
        let from = ((from_s * fps).ceil() as usize).min(frames);
        let to = ((to_s * fps).floor() as usize + 1).min(frames);
        if to <= from {
            continue;
        }
        let reference = (from..to)
            .map(|f| out[f * MOTION_VALUES_PER_FRAME + i])
            .sum::<f32>()
            / (to - from) as f32;
        for f in from..to {
            let t = f as f64 / fps;
            let reach = if t < beat { beat - from_s } else { to_s - beat };
            let d = ((t - beat).abs() / reach).min(1.0);
            let w = (0.5 * (1.0 + (std::f64::consts::PI * d).cos())) as f32;
            let g = 1.0 + (DOWNBEAT_GAIN - 1.0) * w;
            let y = &mut out[f * MOTION_VALUES_PER_FRAME + i];
            *y = reference + g * (*y - reference);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{align_ictus, ictus_times_s};

    const SECONDS: f64 = 20.0;

    /// A still conductor whose right hand bounces with `depth`, its lowest point every
    /// `period_s` from `phase_s`.
    fn bouncing(period_s: f64, phase_s: f64, depth: f32) -> Motion {
        let frames = (SECONDS * f64::from(MOTION_FRAME_HZ)) as usize;
        let mut values = Vec::with_capacity(frames * MOTION_VALUES_PER_FRAME);
        for f in 0..frames {
            let t = f as f64 / f64::from(MOTION_FRAME_HZ);
            let mut pose = [0.5f32; MOTION_VALUES_PER_FRAME];
            let bounce = 1.0
                - (std::f64::consts::PI * (t - phase_s) / period_s)
                    .sin()
                    .abs();
            pose[wrist_y()] = 0.6 + depth * bounce as f32;
            values.extend_from_slice(&pose);
        }
        Motion::from_flat(values).unwrap()
    }

    fn beats(bpm: f64, from_s: f64) -> Vec<f64> {
        let mut beats = Vec::new();
        let mut b = from_s;
        while b < SECONDS - 0.5 {
            beats.push(b);
            b += 60.0 / bpm;
        }
        beats
    }

    /// The wrist's height range over each beat interval, skipping the first and last.
    fn depths(motion: &Motion, beats: &[f64]) -> Vec<f32> {
        let y: Vec<f32> = motion
            .as_flat()
            .iter()
            .skip(wrist_y())
            .step_by(MOTION_VALUES_PER_FRAME)
            .copied()
            .collect();
        beats[1..beats.len() - 1]
            .windows(2)
            .map(|w| {
                let span = &y[(w[0] * 30.0) as usize..(w[1] * 30.0) as usize];
                let (lo, hi) = span
                    .iter()
                    .fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
                hi - lo
            })
            .collect()
    }

    #[test]
    fn doubled_and_late_strokes_land_one_per_beat_keeping_their_size() {
        // The network beats twice per beat, 0.12 s late; the beats are at 90 BPM.
        let network = bouncing(1.0 / 3.0, 0.45, 0.08);
        let beats = beats(90.0, 0.33);
        let before = align_ictus(&ictus_times_s(&network), SECONDS, &beats);
        assert!(before.tempo_ratio.unwrap() > 1.9, "{before:?}");
        let locked = lock_to_beats(&network, &beats, &[]);
        let after = align_ictus(&ictus_times_s(&locked), SECONDS, &beats);
        assert!(after.f_measure >= 0.97, "{after:?}");
        let ratio = after.tempo_ratio.unwrap();
        assert!((ratio - 1.0).abs() < 0.02, "{after:?}");
        // Within half a 30 Hz frame (the ictus is refined between frames).
        assert!(after.median_offset_s.unwrap().abs() < 0.017, "{after:?}");
        // Each stroke keeps the network's depth (as its 30 Hz frames have it) within 5 %: a
        // cycle is stretched, not scaled.
        let own = depths(&network, &beats).into_iter().fold(0.0, f32::max);
        for d in depths(&locked, &beats) {
            assert!((d / own - 1.0).abs() < 0.05, "depth {d} against {own}");
        }
        // The rest of the body (still here) keeps its pose: only the seams offset it.
        assert!(
            locked
                .as_flat()
                .chunks_exact(MOTION_VALUES_PER_FRAME)
                .all(|f| f
                    .iter()
                    .enumerate()
                    .all(|(i, v)| i == wrist_y() || *v == 0.5))
        );
    }

    #[test]
    fn slow_strokes_are_lent_to_every_beat_and_a_still_hand_is_given_soft_ones() {
        // The network beats every other beat.
        let network = bouncing(1.2, 0.2, 0.06);
        let beats = beats(100.0, 0.5);
        let locked = lock_to_beats(&network, &beats, &[]);
        let after = align_ictus(&ictus_times_s(&locked), SECONDS, &beats);
        assert!(after.f_measure >= 0.97, "{after:?}");

        let still = bouncing(1.0, 0.0, 0.0);
        let locked = lock_to_beats(&still, &beats, &[]);
        let after = align_ictus(&ictus_times_s(&locked), SECONDS, &beats);
        assert!(after.f_measure >= 0.97, "{after:?}");
        for d in depths(&locked, &beats) {
            assert!((d - SUPPLIED_DEPTH).abs() < 0.005, "depth {d}");
        }
    }

    #[test]
    fn a_growing_motion_is_locked_as_the_whole_one_behind_the_horizon() {
        // Uneven strokes, so that cycles differ and some are skipped.
        // Twice as long as the other motions, so that a good part of it is settled.
        let frames = (2.0 * SECONDS * f64::from(MOTION_FRAME_HZ)) as usize;
        let mut values = Vec::new();
        for f in 0..frames {
            let t = f as f64 / f64::from(MOTION_FRAME_HZ);
            let mut pose = [0.5f32; MOTION_VALUES_PER_FRAME];
            let bounce = 1.0 - (std::f64::consts::PI * t / 0.45).sin().abs();
            pose[wrist_y()] = 0.6 + (0.03 + 0.02 * (0.7 * t).sin()) as f32 * bounce as f32;
            pose[0] = 0.5 + 0.05 * (0.3 * t).sin() as f32;
            values.extend_from_slice(&pose);
        }
        let whole = Motion::from_flat(values).unwrap();
        let beats: Vec<f64> = (0..50).map(|k| 0.4 + 0.75 * f64::from(k)).collect();
        let in_bar: Vec<usize> = (0..beats.len()).map(|j| j % 4).collect();
        let locked = lock_to_beats(&whole, &beats, &in_bar);
        let prefix_frames = frames - 30;
        let prefix =
            Motion::from_flat(whole.as_flat()[..prefix_frames * MOTION_VALUES_PER_FRAME].to_vec())
                .unwrap();
        let early = lock_to_beats(&prefix, &beats, &in_bar);
        let settled = ((prefix_frames as f64 / 30.0 - LOCK_HORIZON_S) * 30.0) as usize;
        assert!(settled >= 600, "{settled} frames settled");
        let n = settled * MOTION_VALUES_PER_FRAME;
        assert_eq!(early.as_flat()[..n], locked.as_flat()[..n]);
    }

    #[test]
    fn downbeats_are_deeper_and_too_few_beats_change_nothing() {
        let network = bouncing(0.6, 0.0, 0.05);
        let beats = beats(100.0, 0.6);
        let in_bar: Vec<usize> = (0..beats.len()).map(|j| j % 3).collect();
        let locked = lock_to_beats(&network, &beats, &in_bar);
        let after = align_ictus(&ictus_times_s(&locked), SECONDS, &beats);
        assert!(after.f_measure >= 0.97, "{after:?}");
        let y = |m: &Motion, t: f64| {
            m.as_flat()[(t * 30.0).round() as usize * MOTION_VALUES_PER_FRAME + wrist_y()]
        };
        // The hand goes lower (y larger) on downbeats than on the other beats.
        for j in 3..beats.len() - 3 {
            let (on, plain) = (y(&locked, beats[j]), y(&locked, beats[j + 1]));
            if in_bar[j] == 0 {
                assert!(on > plain + 0.004, "beat {j}: {on} vs {plain}");
            }
        }
        assert!(lock_to_beats(&network, &[], &[]) == network);
        assert!(lock_to_beats(&network, &[f64::NAN, 30.0], &[]) == network);
    }
}
