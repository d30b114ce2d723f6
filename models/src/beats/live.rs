//! The lock on live input: the network's recent strokes played onto the beats the causal
//! tracker predicts, ahead of the music heard, so that the hand arrives on the beat.
//!
//! Offline, [`lock_to_beats`](super::lock_to_beats) knows the whole piece; live, only the past
//! is known. So each beat interval, as it begins, takes a settled stroke cycle of the network's
//! recent motion (one ictus to the next, with [`SETTLED_S`] of motion past its end; the one that
//! fits best: nearest the beat's length, arriving as low as the network's strokes usually do,
//! recent) and plays it stretched or squeezed over the interval to the predicted beat. The
//! interval's end follows the tracker's prediction as it is refined, and the phase never goes back: what is left of the
//! cycle is spread over what is left of the interval. A new interval meets the pose where the
//! last one arrived by an offset that fades out over it (no jump, and the ictus, where the offset
//! is gone, stays on the beat). A stroke arriving on a downbeat is [`DOWNBEAT_GAIN`] deeper.
//! Where the network has no stroke of late, a soft one of [`SUPPLIED_DEPTH`] is supplied. When
//! the tracker says "no beat", the stroke under way ends on its beat and the hand waits: the
//! pose eases over [`WAIT_BLEND_S`] into the network's newest frame and follows it, until beats
//! come back and a preparatory stroke leads into the first.

use std::collections::VecDeque;

use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};
use crate::metrics::{ICTUS_MIN_DEPTH, ICTUS_MIN_SPACING_S};

use super::lock::{
    DOWNBEAT_GAIN, Frame, MAX_CYCLE_S, SUPPLIED_DEPTH, StrokeCycle, interpolate, smoothstep,
    stroke_cycles, wrist_y,
};
use super::online::BeatEstimate;

/// How much of the network's motion is kept, s: a played cycle ends at most [`FRESH_S`] before
/// the newest frame, lasts at most [`MAX_CYCLE_S`], and is played over at most as long again.
const KEPT_S: f64 = 12.0;
/// How far before the network's newest frame a cycle may end and still be played, s.
const FRESH_S: f64 = 4.0;
/// Motion past an ictus before it is sure, s (how far the metrics look for a stroke's depth).
pub const SETTLED_S: f64 = 0.5;
/// How long the hand takes to ease into the network's own motion when the beats stop, s.
pub const WAIT_BLEND_S: f64 = 1.0;
/// How much a cycle's age counts against it in choosing one, per s (against the log of its
/// length over the beat's: 0.1 is a cycle 10 % off the beat's length).
const AGE_COST_PER_S: f64 = 0.05;
/// How much a cycle arriving higher or lower than the network's strokes usually do (the median
/// of the motion kept) counts against it, per typical rise: the hand keeps its usual ictus,
/// rather than the deepest strokes (which are also the longest) being played on every beat.
const ARRIVAL_COST: f64 = 0.5;
/// Samples of a cycle averaged for its mean height.
const MEAN_SAMPLES: usize = 16;

/// The beats the tracker predicts: every period before and after the next one.
#[derive(Clone, Copy, Debug)]
struct BeatGrid {
    next_s: f64,
    period_s: f64,
    next_in_bar: Option<(usize, usize)>,
}

impl BeatGrid {
    /// The grid of a confident estimate; `None` for "no beat".
    fn of(estimate: &BeatEstimate) -> Option<Self> {
        let next_s = estimate.next_beat_s?;
        let period_s = 60.0 / estimate.tempo_bpm;
        (next_s.is_finite() && period_s.is_finite() && period_s > 0.0).then_some(Self {
            next_s,
            period_s,
            next_in_bar: estimate.next_beat_in_bar,
        })
    }

    /// The first beat at or after `t_s`, and whether it is a downbeat.
    fn beat_from(&self, t_s: f64) -> (f64, bool) {
        let k = ((t_s - self.next_s) / self.period_s).ceil();
        let downbeat = self
            .next_in_bar
            .is_some_and(|(place, n)| n > 0 && (place as i64 + k as i64).rem_euclid(n as i64) == 0);
        (self.next_s + k * self.period_s, downbeat)
    }
}

/// What a beat interval plays.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// The network's cycle from one ictus to the next, s of its motion.
    Cycle { from_s: f64, to_s: f64 },
    /// No recent stroke: this pose, with a soft stroke of the right hand.
    Supplied(Frame),
}

/// One beat interval being played.
#[derive(Clone, Copy, Debug)]
struct Stroke {
    start_s: f64,
    end_s: f64,
    /// How far through the interval the hand is, 0 to 1.
    phase: f64,
    /// The output time the phase is at, s.
    at_s: f64,
    source: Source,
    /// The pose where the last interval arrived less this one's start, faded out over it.
    offset: Frame,
    /// The source's mean height of the right wrist, about which downbeats deepen it.
    mean_y: f32,
    starts_on_downbeat: bool,
    ends_on_downbeat: bool,
}

#[derive(Clone, Copy, Debug)]
enum State {
    /// No beat: easing from `from` into the network's newest frame since `since_s`.
    Waiting {
        since_s: f64,
        from: Frame,
    },
    Beating(Stroke),
}

/// Locks a live stream's strokes to the predicted beats. Feed it the network's frames and the
/// tracker's estimates as they come, and ask for the poses up to a time ahead of the music
/// heard (at least the servos' lag and the control loop's latency).
#[derive(Clone, Debug, Default)]
pub struct LiveLock {
    /// The network's frames, the oldest first.
    motion: VecDeque<Frame>,
    /// The frame index (30 Hz) of `motion[0]`.
    first_index: usize,
    grid: Option<BeatGrid>,
    /// The next output frame's index.
    next_out: Option<usize>,
    state: Option<State>,
}

impl LiveLock {
    /// A lock that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The network's frame `index` (30 Hz, s × 30 of audio). Frames are taken in order: one
    /// older than the newest is ignored, a gap is filled with the newest, and a frame with a
    /// non-finite value repeats the newest (it is not a pose to play).
    pub fn push_frame(&mut self, index: usize, values: &Frame) {
        let finite = values.iter().all(|v| v.is_finite());
        let Some(&newest) = self.motion.back() else {
            if finite {
                self.first_index = index;
                self.motion.push_back(*values);
            }
            return;
        };
        let next = self.first_index + self.motion.len();
        if index < next {
            return;
        }
        for _ in next..index {
            self.motion.push_back(newest);
        }
        self.motion.push_back(if finite { *values } else { newest });
        let kept = (KEPT_S * f64::from(MOTION_FRAME_HZ)) as usize;
        while self.motion.len() > kept {
            self.motion.pop_front();
            self.first_index += 1;
        }
    }

    /// What the tracker knows now: its predicted beats (or "no beat").
    pub fn push_estimate(&mut self, estimate: &BeatEstimate) {
        self.grid = BeatGrid::of(estimate);
    }

    /// Whether the hand is beating (rather than waiting for beats).
    pub fn beating(&self) -> bool {
        matches!(self.state, Some(State::Beating(_)))
    }

    /// Appends `(index, pose)` for every output frame from the last one asked for up to
    /// `until_s` (s of audio; the first call gives the frame at `until_s` only). Nothing before
    /// the network's first frame.
    pub fn poses_until(&mut self, until_s: f64, out: &mut Vec<(usize, Frame)>) {
        if self.motion.is_empty() || until_s.is_nan() || until_s < 0.0 {
            return;
        }
        let until = (until_s * f64::from(MOTION_FRAME_HZ)).floor() as usize;
        let first = *self.next_out.get_or_insert(until);
        for index in first..=until {
            let pose = self.pose(index as f64 / f64::from(MOTION_FRAME_HZ));
            out.push((index, pose));
        }
        self.next_out = Some(first.max(until + 1));
    }

    /// The pose at output time `t_s` (called with rising times).
    fn pose(&mut self, t_s: f64) -> Frame {
        let mut state = self.state.take().unwrap_or(State::Waiting {
            since_s: t_s,
            from: self.newest(),
        });
        let pose = loop {
            match state {
                State::Waiting { since_s, from } => {
                    let w = smoothstep((t_s - since_s) / WAIT_BLEND_S);
                    let newest = self.newest();
                    let pose: Frame = std::array::from_fn(|i| from[i] + w * (newest[i] - from[i]));
                    match self.grid {
                        // A preparatory stroke from here into the first beat.
                        Some(grid) => state = State::Beating(self.begin(t_s, grid, pose, None)),
                        None => break pose,
                    }
                }
                State::Beating(mut stroke) => {
                    if let Some(grid) = self.grid {
                        stroke.follow(grid);
                    }
                    if t_s < stroke.end_s {
                        stroke.advance(t_s);
                        let pose = self.stroke_pose(&stroke, stroke.phase);
                        state = State::Beating(stroke);
                        break pose;
                    }
                    // On the beat: the next interval starts where this one arrived.
                    let arrived = self.stroke_pose(&stroke, 1.0);
                    state = match self.grid {
                        Some(grid) => {
                            State::Beating(self.begin(stroke.end_s, grid, arrived, Some(&stroke)))
                        }
                        None => State::Waiting {
                            since_s: stroke.end_s,
                            from: arrived,
                        },
                    };
                }
            }
        };
        self.state = Some(state);
        pose
    }

    /// The interval from `start_s` to the beat the grid has next (at least half a beat on),
    /// playing the settled cycle that fits best, met from `from`; after `previous`, if any.
    fn begin(
        &self,
        start_s: f64,
        grid: BeatGrid,
        from: Frame,
        previous: Option<&Stroke>,
    ) -> Stroke {
        let source = self
            .fitting_cycle(grid.period_s)
            .map_or(Source::Supplied(self.newest()), |(from_s, to_s)| {
                Source::Cycle { from_s, to_s }
            });
        let mut stroke = Stroke {
            start_s,
            end_s: start_s,
            phase: 0.0,
            at_s: start_s,
            source,
            offset: [0.0; MOTION_VALUES_PER_FRAME],
            mean_y: 0.0,
            starts_on_downbeat: previous.is_some_and(|p| p.ends_on_downbeat),
            ends_on_downbeat: false,
        };
        stroke.follow(grid);
        stroke.mean_y = (0..MEAN_SAMPLES)
            .map(|k| self.source_pose(&source, k as f64 / (MEAN_SAMPLES - 1) as f64)[wrist_y()])
            .sum::<f32>()
            / MEAN_SAMPLES as f32;
        let start = self.shaped(&stroke, 0.0);
        stroke.offset = std::array::from_fn(|i| from[i] - start[i]);
        stroke
    }

    /// The network's stroke cycle, of those that ended at least [`SETTLED_S`] and at most
    /// [`FRESH_S`] before its newest frame, that fits `period_s` best: the nearest in length on
    /// a log scale (the network's own stroke at this tempo, rather than a half-beat stretched or
    /// two beats squeezed), arriving as low as the network's strokes usually do
    /// ([`ARRIVAL_COST`] per typical rise off), and recent ([`AGE_COST_PER_S`]); s of its
    /// motion.
    fn fitting_cycle(&self, period_s: f64) -> Option<(f64, f64)> {
        let fps = f64::from(MOTION_FRAME_HZ);
        let y: Vec<f64> = self
            .motion
            .iter()
            .map(|f| f64::from(f[wrist_y()]))
            .collect();
        let first_s = self.first_index as f64 / fps;
        let newest_s = (y.len().saturating_sub(1)) as f64 / fps;
        let at = |t: f64| ((t * fps).round() as usize).min(y.len().saturating_sub(1));
        let cycles = stroke_cycles(&y);
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied()
        };
        let typical_rise = median(cycles.iter().map(|c| c.rise).collect())?;
        let arrival = median(cycles.iter().map(|c| y[at(c.to_s)]).collect())?;
        let cost = |c: &StrokeCycle| {
            ((c.to_s - c.from_s) / period_s).ln().abs()
                + ARRIVAL_COST * (y[at(c.to_s)] - arrival).abs() / typical_rise.max(ICTUS_MIN_DEPTH)
                + AGE_COST_PER_S * (newest_s - c.to_s)
        };
        cycles
            .into_iter()
            .filter(|c| (SETTLED_S..=FRESH_S).contains(&(newest_s - c.to_s)))
            .min_by(|x, y| cost(x).total_cmp(&cost(y)))
            .map(|c| (first_s + c.from_s, first_s + c.to_s))
    }

    /// The pose of `stroke` at `phase`, its offset faded in.
    fn stroke_pose(&self, stroke: &Stroke, phase: f64) -> Frame {
        let mut pose = self.shaped(stroke, phase);
        let fade = 1.0 - smoothstep(phase);
        for (p, o) in pose.iter_mut().zip(&stroke.offset) {
            *p += fade * o;
        }
        pose
    }

    /// The source's pose at `phase`, deepened towards a downbeat at either end.
    fn shaped(&self, stroke: &Stroke, phase: f64) -> Frame {
        let mut pose = self.source_pose(&stroke.source, phase);
        let near = |d: f64| (0.5 * (1.0 + (std::f64::consts::PI * d).cos())) as f32;
        let mut w: f32 = 0.0;
        if stroke.ends_on_downbeat {
            w = w.max(near(1.0 - phase));
        }
        if stroke.starts_on_downbeat {
            w = w.max(near(phase));
        }
        let gain = 1.0 + (DOWNBEAT_GAIN - 1.0) * w;
        let y = &mut pose[wrist_y()];
        *y = stroke.mean_y + gain * (*y - stroke.mean_y);
        pose
    }

    fn source_pose(&self, source: &Source, phase: f64) -> Frame {
        match *source {
            Source::Cycle { from_s, to_s } => self.network_at(from_s + phase * (to_s - from_s)),
            Source::Supplied(mut pose) => {
                let u = phase.clamp(0.0, 1.0) as f32;
                // Lowest (y largest) on the beats, highest halfway.
                pose[wrist_y()] += SUPPLIED_DEPTH * (1.0 - 4.0 * u * (1.0 - u));
                pose
            }
        }
    }

    /// The network's motion at `t_s`, linear between frames, held beyond either end.
    fn network_at(&self, t_s: f64) -> Frame {
        let position = t_s * f64::from(MOTION_FRAME_HZ) - self.first_index as f64;
        interpolate(self.motion.len(), position, |k| self.motion[k])
    }

    fn newest(&self) -> Frame {
        self.motion
            .back()
            .copied()
            .unwrap_or([0.0; MOTION_VALUES_PER_FRAME])
    }
}

impl Stroke {
    /// Moves the interval's end to the grid's beat at least half a beat past its start (and
    /// not before the present, nor past the longest cycle).
    fn follow(&mut self, grid: BeatGrid) {
        let (end_s, downbeat) = grid.beat_from(self.start_s + 0.5 * grid.period_s);
        let earliest = (self.start_s + ICTUS_MIN_SPACING_S).max(self.at_s);
        self.end_s = end_s.clamp(earliest, self.start_s + MAX_CYCLE_S);
        self.ends_on_downbeat = downbeat;
    }

    /// Advances the phase to output time `t_s`: what is left of the cycle over what is left of
    /// the interval, so that a moved end never sends the hand back.
    fn advance(&mut self, t_s: f64) {
        if t_s <= self.at_s {
            return;
        }
        let left_s = self.end_s - self.at_s;
        let step = if left_s > 0.0 {
            ((t_s - self.at_s) / left_s).min(1.0)
        } else {
            1.0
        };
        self.phase += (1.0 - self.phase) * step;
        self.at_s = t_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Motion;
    use crate::contract::MEL_FRAME_HZ;
    use crate::metrics::{align_ictus, ictus_times_s};

    /// The network's frames come this long after their audio (the streaming model's lookahead
    /// and its inference).
    const NETWORK_LATENCY_S: f64 = 0.55;
    /// How far ahead of the heard audio the poses are asked for.
    const LEAD_S: f64 = 0.25;
    const SECONDS: f64 = 30.0;

    /// The network's frame at `t`: still, its right hand bouncing with `depth`, lowest every
    /// `period_s` from `phase_s`.
    fn network(t: f64, period_s: f64, phase_s: f64, depth: f32) -> Frame {
        let mut pose = [0.5f32; MOTION_VALUES_PER_FRAME];
        let bounce = 1.0
            - (std::f64::consts::PI * (t - phase_s) / period_s)
                .sin()
                .abs();
        pose[wrist_y()] = 0.6 + depth * bounce as f32;
        pose[0] = 0.5 + 0.02 * (0.4 * t).sin() as f32;
        pose
    }

    /// A tracker that knows the beats: at heard time `h`, the next of `beats` (when `sure`).
    fn estimate(h: f64, beats: &[f64], per_bar: usize, sure: bool) -> BeatEstimate {
        let next = beats.iter().position(|&b| b > h);
        let (next_beat_s, tempo_bpm, in_bar) = match next {
            Some(j) if sure && j > 0 => (
                Some(beats[j]),
                60.0 / (beats[j] - beats[j - 1]),
                Some((j % per_bar, per_bar)),
            ),
            _ => (None, 100.0, None),
        };
        BeatEstimate {
            time_s: h,
            beat: false,
            next_beat_s,
            tempo_bpm,
            confidence: if next_beat_s.is_some() { 0.9 } else { 0.1 },
            next_beat_in_bar: in_bar,
        }
    }

    /// Runs the lock as the live stage does, heard frame by heard frame; the output motion from
    /// its first frame, and that frame's time.
    fn run(
        net: impl Fn(f64) -> Frame,
        beats: &[f64],
        per_bar: usize,
        sure: impl Fn(f64) -> bool,
    ) -> (Motion, f64) {
        let mut lock = LiveLock::new();
        let mut out = Vec::new();
        let mut pushed = 0usize;
        let steps = (SECONDS * f64::from(MEL_FRAME_HZ)) as usize;
        for step in 0..steps {
            let h = step as f64 / f64::from(MEL_FRAME_HZ);
            while (pushed as f64 / 30.0) <= h - NETWORK_LATENCY_S {
                lock.push_frame(pushed, &net(pushed as f64 / 30.0));
                pushed += 1;
            }
            lock.push_estimate(&estimate(h, beats, per_bar, sure(h)));
            lock.poses_until(h + LEAD_S, &mut out);
        }
        let first = out[0].0;
        for (k, (index, _)) in out.iter().enumerate() {
            assert_eq!(*index, first + k, "frames in order, none missing");
        }
        let values: Vec<f32> = out.iter().flat_map(|(_, pose)| *pose).collect();
        (Motion::from_flat(values).unwrap(), first as f64 / 30.0)
    }

    fn grid(bpm: f64, from_s: f64, to_s: f64) -> Vec<f64> {
        let mut beats = Vec::new();
        let mut b = from_s;
        while b < to_s {
            beats.push(b);
            b += 60.0 / bpm;
        }
        beats
    }

    /// The ictus of `motion` (starting at `start_s`) within `[from_s, to_s)`, aligned with the
    /// beats there.
    fn aligned(
        motion: &Motion,
        start_s: f64,
        beats: &[f64],
        from_s: f64,
        to_s: f64,
    ) -> crate::metrics::BeatAlignment {
        let ictus: Vec<f64> = ictus_times_s(motion)
            .into_iter()
            .map(|t| t + start_s)
            .filter(|t| (from_s..to_s).contains(t))
            .map(|t| t - from_s)
            .collect();
        let beats: Vec<f64> = beats
            .iter()
            .filter(|b| (from_s..to_s).contains(*b))
            .map(|b| b - from_s)
            .collect();
        align_ictus(&ictus, to_s - from_s, &beats)
    }

    /// The largest change of any value from one frame to the next.
    fn largest_step(motion: &Motion) -> f32 {
        let frames: Vec<&[f32]> = motion
            .as_flat()
            .chunks_exact(MOTION_VALUES_PER_FRAME)
            .collect();
        frames
            .windows(2)
            .flat_map(|w| w[0].iter().zip(w[1]).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f32::max)
    }

    fn wrist(motion: &Motion, start_s: f64, t: f64) -> f32 {
        let f = ((t - start_s) * 30.0).round() as usize;
        motion.as_flat()[f * MOTION_VALUES_PER_FRAME + wrist_y()]
    }

    #[test]
    fn doubled_late_strokes_arrive_one_per_predicted_beat_keeping_their_depth() {
        // The network beats twice per beat, 0.1 s late; the music is at 90 BPM.
        let beats = grid(90.0, 0.5, SECONDS);
        let (motion, start) = run(|t| network(t, 1.0 / 3.0, 0.6, 0.08), &beats, 4, |_| true);
        let after = aligned(&motion, start, &beats, 4.0, SECONDS - 1.0);
        assert!(after.f_measure >= 0.97, "{after:?}");
        let ratio = after.tempo_ratio.expect("strokes");
        assert!((ratio - 1.0).abs() < 0.03, "{after:?}");
        // Within half a 30 Hz frame.
        assert!(
            after.median_offset_s.expect("strokes").abs() < 0.017,
            "{after:?}"
        );
        // Each stroke as deep as the network's (0.08), or 1.2× about its mean on a downbeat.
        for pair in beats
            .windows(2)
            .filter(|w| w[0] > 4.0 && w[1] < SECONDS - 1.0)
        {
            let (lo, hi) = (0..=10)
                .map(|k| {
                    wrist(
                        &motion,
                        start,
                        pair[0] + (pair[1] - pair[0]) * f64::from(k) / 10.0,
                    )
                })
                .fold((f32::MAX, f32::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
            let depth = hi - lo;
            assert!(
                (0.07..0.105).contains(&depth),
                "depth {depth} over {pair:?}"
            );
        }
        assert!(largest_step(&motion) < 0.03, "{}", largest_step(&motion));
    }

    #[test]
    fn downbeats_are_deeper() {
        let beats = grid(100.0, 0.6, SECONDS);
        let (motion, start) = run(|t| network(t, 0.6, 0.0, 0.05), &beats, 3, |_| true);
        for (j, &b) in beats
            .iter()
            .enumerate()
            .filter(|(_, b)| (5.0..28.0).contains(*b))
        {
            let (on, plain) = (
                wrist(&motion, start, b),
                wrist(&motion, start, beats[j + 1]),
            );
            if j % 3 == 0 {
                assert!(on > plain + 0.004, "beat {j}: {on} vs {plain}");
            }
        }
    }

    #[test]
    fn without_beats_the_hand_waits_smoothly_and_strokes_come_back_with_the_beats() {
        // A still network: every stroke is the lock's own (supplied). Beats stop at 10 s
        // (silence: "no beat") and come back at 18 s.
        let beats = grid(100.0, 0.6, SECONDS);
        let sure = |h: f64| !(10.0..18.0).contains(&h);
        let (motion, start) = run(|t| network(t, 1.0, 0.0, 0.0), &beats, 4, sure);
        let before = aligned(&motion, start, &beats, 4.0, 10.0);
        assert!(before.f_measure >= 0.95, "{before:?}");
        let y = |t| wrist(&motion, start, t);
        // The stroke under way arrives, then the hand waits: no stroke while there is no beat.
        let waiting: Vec<f64> = ictus_times_s(&motion)
            .into_iter()
            .map(|t| t + start)
            .filter(|t| (11.0..18.0).contains(t))
            .collect();
        assert!(waiting.is_empty(), "strokes while waiting: {waiting:?}");
        // It has eased into the network's still pose.
        assert!((y(14.0) - 0.6).abs() < 1e-4, "{}", y(14.0));
        // Beats heard again at 18 s: the lead gives strokes on the beats a few beats on.
        let again = aligned(&motion, start, &beats, 20.0, SECONDS - 1.0);
        assert!(again.f_measure >= 0.95, "{again:?}");
        assert!(largest_step(&motion) < 0.02, "{}", largest_step(&motion));
    }

    #[test]
    fn a_tempo_change_is_followed() {
        // 90 BPM to 12 s, then 120 BPM.
        let mut beats = grid(90.0, 0.5, 12.0);
        let last = *beats.last().expect("beats");
        beats.extend(grid(120.0, last + 0.5, SECONDS));
        let (motion, start) = run(|t| network(t, 0.55, 0.1, 0.06), &beats, 4, |_| true);
        let after = aligned(&motion, start, &beats, 14.0, SECONDS - 1.0);
        assert!(after.f_measure >= 0.95, "{after:?}");
        assert!(
            (after.tempo_ratio.expect("strokes") - 1.0).abs() < 0.05,
            "{after:?}"
        );
    }

    #[test]
    fn bad_frames_are_not_played_and_nothing_comes_before_the_network() {
        let mut lock = LiveLock::new();
        let mut out = Vec::new();
        lock.poses_until(1.0, &mut out);
        assert!(out.is_empty());
        lock.push_frame(0, &[f32::NAN; MOTION_VALUES_PER_FRAME]);
        lock.poses_until(1.0, &mut out);
        assert!(out.is_empty(), "a non-finite first frame is not a pose");
        lock.push_frame(1, &[0.5; MOTION_VALUES_PER_FRAME]);
        lock.push_frame(2, &[f32::INFINITY; MOTION_VALUES_PER_FRAME]);
        lock.push_frame(5, &[0.6; MOTION_VALUES_PER_FRAME]);
        lock.poses_until(1.0, &mut out);
        lock.poses_until(1.21, &mut out);
        let indices: Vec<usize> = out.iter().map(|(i, _)| *i).collect();
        assert_eq!(indices, (30..=36).collect::<Vec<_>>());
        assert!(out.iter().all(|(_, p)| p.iter().all(|v| v.is_finite())));
        assert!(!lock.beating());
    }
}
