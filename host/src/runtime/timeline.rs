//! The keypoint frames the control loop plays from: checked on arrival (a NaN or a wild frame
//! is rejected and the last good one held), then interpolated to any audio time.

use std::collections::VecDeque;

use conductor_models::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};

use crate::record::telemetry::{KeypointValues, Rejection};

/// Checks each arriving frame against the last good one.
#[derive(Clone, Debug)]
pub struct FrameGate {
    max_step: f32,
    last_good: Option<(usize, KeypointValues)>,
}

impl FrameGate {
    /// A gate allowing `max_step` image units of motion per 30 Hz frame.
    pub fn new(max_step: f64) -> Self {
        Self {
            max_step: max_step as f32,
            last_good: None,
        }
    }

    /// Accepts frame `index`, or says why not. The step allowed grows with the frames since the
    /// last good one, so that a stream that really moved is followed again.
    pub fn check(&mut self, index: usize, values: &KeypointValues) -> Result<(), Rejection> {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Rejection::NotFinite);
        }
        if values.iter().any(|v| !(-0.5..=1.5).contains(v)) {
            return Err(Rejection::OutOfImage);
        }
        if let Some((last_index, last)) = &self.last_good {
            let frames = index.saturating_sub(*last_index).max(1) as f32;
            let allowed = self.max_step * frames;
            let jumped = values
                .chunks_exact(2)
                .zip(last.chunks_exact(2))
                .any(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]) > allowed);
            if jumped {
                return Err(Rejection::Jump);
            }
        }
        self.last_good = Some((index, *values));
        Ok(())
    }
}

/// The accepted frames, by index at 30 Hz, smoothed and interpolated to any time.
#[derive(Clone, Debug, Default)]
pub struct KeypointTimeline {
    frames: VecDeque<(usize, KeypointValues)>,
    ended: bool,
    /// Gaussian smoothing's standard deviation, frames (0: none).
    sigma_frames: f64,
}

/// Frames kept behind the newest one asked for, s.
const KEEP_S: f64 = 2.0;
/// How far past the newest frame the motion is carried on before it is held, s.
pub const MAX_EXTRAPOLATION_S: f64 = 0.1;

impl KeypointTimeline {
    /// A timeline that smooths the frames with a centred Gaussian of `sigma_s` seconds (the
    /// network's frame-to-frame jitter would otherwise become accelerations the limiter must
    /// cut). Centred, it shifts no stroke in time; it needs [`reach_s`](Self::reach_s) of
    /// frames past the time asked for.
    pub fn with_smoothing(sigma_s: f64) -> Self {
        Self {
            sigma_frames: (sigma_s * f64::from(MOTION_FRAME_HZ)).max(0.0),
            ..Self::default()
        }
    }

    /// How far past a time the smoothing looks, s.
    pub fn reach_s(&self) -> f64 {
        self.reach_frames() as f64 / f64::from(MOTION_FRAME_HZ)
    }

    fn reach_frames(&self) -> usize {
        (2.0 * self.sigma_frames).ceil() as usize
    }

    /// Frame `k` of the deque, smoothed over its neighbours within the reach.
    fn smoothed(&self, k: usize) -> KeypointValues {
        let (centre, values) = self.frames[k];
        let reach = self.reach_frames();
        if reach == 0 {
            return values;
        }
        let mut sum = [0.0f32; MOTION_VALUES_PER_FRAME];
        let mut total = 0.0f32;
        let from = k.saturating_sub(reach);
        let to = (k + reach + 1).min(self.frames.len());
        for (index, v) in self.frames.range(from..to) {
            let d = index.abs_diff(centre);
            if d > reach {
                continue;
            }
            let w = (-0.5 * (d as f64 / self.sigma_frames).powi(2)).exp() as f32;
            for (s, x) in sum.iter_mut().zip(v) {
                *s += w * x;
            }
            total += w;
        }
        sum.map(|s| s / total)
    }

    /// Adds an accepted frame (indices ascending).
    pub fn push(&mut self, index: usize, values: KeypointValues) {
        if self.frames.back().is_none_or(|(last, _)| index > *last) {
            self.frames.push_back((index, values));
        }
    }

    /// Marks the stream as ended: no frame will come after the newest.
    pub fn end(&mut self) {
        self.ended = true;
    }

    /// Whether the stream has ended.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// The time of the newest frame, s (`None` before the first).
    pub fn newest_s(&self) -> Option<f64> {
        self.frames
            .back()
            .map(|(i, _)| *i as f64 / f64::from(MOTION_FRAME_HZ))
    }

    /// The keypoints at `time_s`: a Catmull-Rom spline through the (smoothed) frames around it;
    /// before the first frame, the first; past the newest, its last motion carried on for up
    /// to [`MAX_EXTRAPOLATION_S`], then held. Drops frames long past. `None` before any frame.
    pub fn sample(&mut self, time_s: f64, out: &mut KeypointValues) -> Option<()> {
        let position = time_s * f64::from(MOTION_FRAME_HZ);
        let keep_from = position - KEEP_S * f64::from(MOTION_FRAME_HZ);
        while self.frames.len() > 2 && self.frames.get(1).is_some_and(|f| (f.0 as f64) < keep_from)
        {
            self.frames.pop_front();
        }
        let first = self.frames.front()?;
        if position <= first.0 as f64 {
            *out = self.smoothed(0);
            return Some(());
        }
        // The first frame after `position`; the one before it is where interpolation starts.
        let after = self
            .frames
            .partition_point(|(i, _)| (*i as f64) <= position);
        if after == self.frames.len() {
            // Past the newest frame: on along its last motion for a little (live input asks
            // for the servo lag ahead of what has come), then held.
            let last = self.smoothed(after - 1);
            *out = last;
            if after >= 2 {
                let (i_last, i_prev) = (self.frames[after - 1].0, self.frames[after - 2].0);
                let prev = self.smoothed(after - 2);
                let ahead = (position - i_last as f64)
                    .min(MAX_EXTRAPOLATION_S * f64::from(MOTION_FRAME_HZ));
                let w = (ahead / (i_last - i_prev) as f64) as f32;
                for ((o, l), p) in out.iter_mut().zip(&last).zip(&prev) {
                    *o = l + w * (l - p);
                }
            }
            return Some(());
        }
        let (a_index, b_index) = (self.frames[after - 1].0, self.frames[after].0);
        let w = ((position - a_index as f64) / (b_index - a_index) as f64) as f32;
        let (a, b) = (self.smoothed(after - 1), self.smoothed(after));
        // Catmull-Rom through the frames either side: the velocity is continuous across
        // frames, so the 30 Hz steps do not become acceleration spikes at the control rate.
        let before = if after >= 2 {
            self.smoothed(after - 2)
        } else {
            a
        };
        let beyond = if after + 1 < self.frames.len() {
            self.smoothed(after + 1)
        } else {
            b
        };
        let (w2, w3) = (w * w, w * w * w);
        for (i, o) in out.iter_mut().enumerate() {
            let (p0, p1, p2, p3) = (before[i], a[i], b[i], beyond[i]);
            *o = 0.5
                * (2.0 * p1
                    + (p2 - p0) * w
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * w2
                    + (3.0 * p1 - p0 - 3.0 * p2 + p3) * w3);
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(v: f32) -> KeypointValues {
        [v; MOTION_VALUES_PER_FRAME]
    }

    #[test]
    fn interpolates_between_frames_and_holds_at_the_ends() {
        let mut timeline = KeypointTimeline::default();
        let mut out = frame(0.0);
        assert!(timeline.sample(0.0, &mut out).is_none());
        timeline.push(0, frame(0.2));
        timeline.push(1, frame(0.5));
        // A rejected frame 2 leaves a gap that 1 → 3 bridges.
        timeline.push(3, frame(0.9));
        timeline.sample(-1.0, &mut out).expect("some");
        assert_eq!(out[0], 0.2);
        // On the frames exactly; between them, within the neighbours' span.
        timeline.sample(1.0 / 30.0, &mut out).expect("some");
        assert!((out[0] - 0.5).abs() < 1e-6);
        timeline.sample(0.5 / 30.0, &mut out).expect("some");
        assert!(out[0] > 0.2 && out[0] < 0.5, "{}", out[0]);
        timeline.sample(2.0 / 30.0, &mut out).expect("some");
        assert!(out[5] > 0.5 && out[5] < 0.9, "{}", out[5]);
        // A straight line stays straight.
        let mut line = KeypointTimeline::default();
        for i in 0..5 {
            line.push(i, frame(0.1 * i as f32));
        }
        line.sample(1.7 / 30.0, &mut out).expect("some");
        assert!((out[3] - 0.17).abs() < 1e-6, "{}", out[3]);
        // Past the newest frame: on along the last motion (0.5 → 0.9 over two frames) for
        // 0.1 s at most, then held.
        timeline.sample(0.1 + 1.0 / 30.0, &mut out).expect("some");
        assert!((out[0] - 1.1).abs() < 1e-5, "{}", out[0]);
        timeline.sample(10.0, &mut out).expect("some");
        assert!((out[0] - (0.9 + 0.2 * 3.0)).abs() < 1e-4, "{}", out[0]);
        assert_eq!(timeline.newest_s(), Some(0.1));
    }

    #[test]
    fn the_gate_rejects_nan_wild_and_jumping_frames_and_follows_a_real_move() {
        let mut gate = FrameGate::new(0.1);
        assert_eq!(gate.check(0, &frame(0.5)), Ok(()));
        let mut nan = frame(0.5);
        nan[7] = f32::NAN;
        assert_eq!(gate.check(1, &nan), Err(Rejection::NotFinite));
        assert_eq!(gate.check(1, &frame(7.0)), Err(Rejection::OutOfImage));
        assert_eq!(gate.check(1, &frame(0.75)), Err(Rejection::Jump));
        // Four frames on, a move of 0.35 is within 4 × 0.1 of the last good frame.
        assert_eq!(gate.check(4, &frame(0.75)), Ok(()));
        assert_eq!(gate.check(5, &frame(0.8)), Ok(()));
    }
}
