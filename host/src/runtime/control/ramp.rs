//! The soft start and the soft stop: from the pose the servos were found in into the music,
//! and from wherever the robot is to its rest pose, each along a smoothstep.

use std::time::Instant;

use crate::record::telemetry::Phase;

/// Settling time after the soft stop's ramp, before the torque goes off, s.
pub const SETTLE_S: f64 = 0.2;

/// How far a ramp of `duration_s` is after `elapsed_s`: 0 to 1 along a smoothstep (no jump
/// in speed at either end); a ramp of no duration is done at once.
pub fn ramp(elapsed_s: f64, duration_s: f64) -> f32 {
    if duration_s <= 0.0 {
        return 1.0;
    }
    let x = (elapsed_s / duration_s).clamp(0.0, 1.0);
    (x * x * (3.0 - 2.0 * x)) as f32
}

/// `out = from + w · (to − from)`, element by element.
fn blend(from: &[f32], to: &[f32], w: f32, out: &mut [f32]) {
    for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
        *o = a + w * (b - a);
    }
}

/// What a cycle's targets did to the phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RampStep {
    /// Nothing changed.
    Holding,
    /// The soft start has ended: the robot follows the music from now on.
    Running,
    /// The soft stop and its settling have ended: the loop is done.
    Rested,
}

/// The phase of the run and the ramps between phases, in servo order, rad.
#[derive(Clone, Debug)]
pub struct Ramps {
    phase: Phase,
    start_pose: Vec<f32>,
    stop_from: Vec<f32>,
    stop_start: Option<Instant>,
    soft_start_s: f64,
    soft_stop_s: f64,
}

impl Ramps {
    /// Starting from `start_pose` (where the servos were when the torque went on).
    pub fn new(start_pose: Vec<f32>, soft_start_s: f64, soft_stop_s: f64) -> Self {
        Self {
            stop_from: start_pose.clone(),
            start_pose,
            phase: Phase::Starting,
            stop_start: None,
            soft_start_s,
            soft_stop_s,
        }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Begins the soft stop at `now` from `commanded` (the pose last sent); false when it had
    /// already begun.
    pub fn begin_stop(&mut self, now: Instant, commanded: &[f32]) -> bool {
        if self.phase == Phase::Stopping {
            return false;
        }
        self.phase = Phase::Stopping;
        self.stop_start = Some(now);
        self.stop_from.copy_from_slice(commanded);
        true
    }

    /// This cycle's targets into `targets`: the start pose until the first frame
    /// (`ramp_start`), then blended into `follow` (the retargeted music) over the soft start;
    /// `follow` while running; blended from the stop's pose to `rest` over the soft stop.
    pub fn targets(
        &mut self,
        now: Instant,
        ramp_start: Option<Instant>,
        follow: &[f32],
        rest: &[f32],
        targets: &mut [f32],
    ) -> RampStep {
        let since = |t: Instant| now.saturating_duration_since(t).as_secs_f64();
        match self.phase {
            Phase::Starting => {
                let Some(ramp_start) = ramp_start else {
                    targets.copy_from_slice(&self.start_pose);
                    return RampStep::Holding;
                };
                let w = ramp(since(ramp_start), self.soft_start_s);
                blend(&self.start_pose, follow, w, targets);
                if w >= 1.0 {
                    self.phase = Phase::Running;
                    return RampStep::Running;
                }
                RampStep::Holding
            }
            Phase::Running => {
                targets.copy_from_slice(follow);
                RampStep::Holding
            }
            Phase::Stopping => {
                let elapsed = self.stop_start.map_or(0.0, since);
                blend(
                    &self.stop_from,
                    rest,
                    ramp(elapsed, self.soft_stop_s),
                    targets,
                );
                if elapsed >= self.soft_stop_s + SETTLE_S {
                    RampStep::Rested
                } else {
                    RampStep::Holding
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn the_smoothstep_starts_and_ends_at_rest_and_never_turns_back() {
        assert_eq!(ramp(0.0, 2.0), 0.0);
        assert_eq!(ramp(1.0, 2.0), 0.5);
        assert_eq!(ramp(2.0, 2.0), 1.0);
        assert_eq!(ramp(5.0, 2.0), 1.0);
        assert_eq!(ramp(-1.0, 2.0), 0.0);
        assert_eq!(ramp(0.0, 0.0), 1.0);
        let w: Vec<f32> = (0..=100).map(|i| ramp(f64::from(i) * 0.02, 2.0)).collect();
        assert!(w.windows(2).all(|p| p[1] >= p[0]));
        // No jump in speed at either end: the first and last steps are the smallest.
        let steps: Vec<f32> = w.windows(2).map(|p| p[1] - p[0]).collect();
        assert!(steps[0] < steps[50] / 25.0 && steps[99] < steps[50] / 25.0);
    }

    #[test]
    fn the_soft_start_holds_until_the_first_frame_then_blends_into_the_music() {
        let t0 = Instant::now();
        let mut ramps = Ramps::new(vec![1.0, -1.0], 2.0, 1.0);
        let (follow, rest, mut targets) = ([0.0, 0.0], [0.5, 0.5], [9.0; 2]);
        assert_eq!(
            ramps.targets(t0, None, &follow, &rest, &mut targets),
            RampStep::Holding
        );
        assert_eq!(targets, [1.0, -1.0]);
        let first = Some(t0 + 100 * MS);
        ramps.targets(t0 + 1_100 * MS, first, &follow, &rest, &mut targets);
        assert_eq!(targets, [0.5, -0.5], "halfway along the smoothstep");
        assert_eq!(ramps.phase(), Phase::Starting);
        assert_eq!(
            ramps.targets(t0 + 2_100 * MS, first, &follow, &rest, &mut targets),
            RampStep::Running
        );
        assert_eq!(ramps.phase(), Phase::Running);
        assert_eq!(targets, follow);
        let moved = [0.3, 0.2];
        ramps.targets(t0 + 3_000 * MS, first, &moved, &rest, &mut targets);
        assert_eq!(targets, moved);
    }

    #[test]
    fn the_soft_stop_goes_from_the_last_command_to_rest_then_settles() {
        let t0 = Instant::now();
        let mut ramps = Ramps::new(vec![0.0, 0.0], 0.0, 1.0);
        let (follow, rest, mut targets) = ([0.4, -0.4], [0.0, 1.0], [9.0; 2]);
        ramps.targets(t0, Some(t0), &follow, &rest, &mut targets);
        assert_eq!(
            ramps.phase(),
            Phase::Running,
            "no soft start: running at once"
        );
        assert!(ramps.begin_stop(t0, &[0.4, -0.4]));
        assert!(!ramps.begin_stop(t0 + 10 * MS, &[0.0, 0.0]), "stops once");
        ramps.targets(t0 + 500 * MS, Some(t0), &follow, &rest, &mut targets);
        assert!((targets[0] - 0.2).abs() < 1e-6 && (targets[1] - 0.3).abs() < 1e-6);
        assert_eq!(
            ramps.targets(t0 + 1_100 * MS, Some(t0), &follow, &rest, &mut targets),
            RampStep::Holding,
            "at rest, settling"
        );
        assert_eq!(targets, rest);
        assert_eq!(
            ramps.targets(t0 + 1_250 * MS, Some(t0), &follow, &rest, &mut targets),
            RampStep::Rested
        );
    }
}
