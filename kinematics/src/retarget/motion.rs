//! The servos' speed and acceleration bounds inside the retargeter: each step of its output
//! is one the servos can follow, so that the limiter after it has nothing to shape.
//!
//! Each bounded joint follows the unbounded solution by the limiter's own tracking rule
//! ([`JointLimits::tracking_velocity`]) with a margin; where that holds a joint back, the arm
//! is solved again with the held joints fixed and the others kept within what one step can
//! reach, so that they take over the task as far as they can (a straight arm's upper-arm yaw
//! turning late is made up by the shoulder, not left as an error of the whole arm).

use firmware_shared::safety::JointLimits;

/// Part of the servos' speed and acceleration bounds the retargeter uses: the rest is the
/// margin that keeps rounding and the control period's jitter from reaching the limiter.
pub const MOTION_MARGIN: f32 = 0.95;

/// Per joint of the model: its bounds (scaled by [`MOTION_MARGIN`]) and where the output was.
pub(super) struct MotionBounds {
    limits: Vec<Option<JointLimits>>,
    position_rad: Vec<f64>,
    velocity_rad_s: Vec<f64>,
    previous_target_rad: Vec<f64>,
    /// What the next step can reach, (low, high) rad; the joint's range where unbounded.
    reach: Vec<(f64, f64)>,
    /// Whether the last step held the joint back from the unbounded solution.
    held: Vec<bool>,
}

impl MotionBounds {
    /// Bounds for the joints of a model (`None`: unbounded), starting at rest at `q`.
    pub(super) fn new(limits: Vec<Option<JointLimits>>, q: &[f64]) -> Self {
        let limits = limits
            .into_iter()
            .map(|l| l.map(|l| l.with_motion_scaled(MOTION_MARGIN)))
            .collect();
        Self {
            limits,
            position_rad: q.to_vec(),
            velocity_rad_s: vec![0.0; q.len()],
            previous_target_rad: q.to_vec(),
            reach: vec![(f64::NEG_INFINITY, f64::INFINITY); q.len()],
            held: vec![false; q.len()],
        }
    }

    /// The step toward `target` (the unbounded solution) that each joint can take in `dt_s`,
    /// into `next`; where a joint is held back, `bounds` gets (next, next), else what the step
    /// can reach (or `range` for an unbounded joint). Returns the joints held back.
    pub(super) fn step(
        &mut self,
        target: &[f64],
        range: impl Fn(usize) -> (f64, f64),
        dt_s: f64,
        next: &mut [f64],
    ) -> usize {
        let dt = dt_s as f32;
        let mut held = 0;
        for (h, limits) in self.limits.iter().enumerate() {
            self.held[h] = false;
            let Some(limits) = limits else {
                next[h] = target[h];
                self.reach[h] = range(h);
                continue;
            };
            let (p, v) = (self.position_rad[h] as f32, self.velocity_rad_s[h] as f32);
            let velocity = limits.tracking_velocity(
                p,
                v,
                self.previous_target_rad[h] as f32,
                target[h] as f32,
                dt,
            );
            let (low, high) = limits.velocity_window(p, v, dt);
            let (p, dt) = (self.position_rad[h], dt_s);
            let (r_low, r_high) = range(h);
            let (r_low, r_high) = (
                r_low.max(f64::from(limits.min_rad)),
                r_high.min(f64::from(limits.max_rad)),
            );
            let stepped = (p + f64::from(velocity) * dt).clamp(r_low, r_high);
            // Within the limiter's own tolerance (f32 rounding of a followed target) counts as followed.
            if (stepped - target[h]).abs() > 1e-6 {
                next[h] = stepped;
                self.reach[h] = (stepped, stepped);
                self.held[h] = true;
                held += 1;
            } else {
                next[h] = target[h];
                self.reach[h] = (
                    (p + f64::from(low) * dt).max(r_low),
                    (p + f64::from(high) * dt).min(r_high),
                );
            }
        }
        held
    }

    /// What the last [`step`](Self::step) let each joint reach, (low, high) rad.
    pub(super) fn reach(&self) -> &[(f64, f64)] {
        &self.reach
    }

    /// Whether joint `h` was held back by the last step.
    pub(super) fn held(&self, h: usize) -> bool {
        self.held[h]
    }

    /// The step taken: the output `q` for the unbounded `target`, `dt_s` after the last.
    pub(super) fn commit(&mut self, target: &[f64], q: &[f64], dt_s: f64) {
        for h in 0..q.len() {
            self.velocity_rad_s[h] = (q[h] - self.position_rad[h]) / dt_s;
            self.position_rad[h] = q[h];
            self.previous_target_rad[h] = target[h];
        }
    }
}
