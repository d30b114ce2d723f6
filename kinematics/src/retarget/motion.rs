//! The servos' speed and acceleration bounds inside the retargeter: each step of its output
//! is one the servos can follow, so that the limiter after it has nothing to shape.
//!
//! Each bounded joint follows the unbounded solution as the limiter's [`LimiterMode::Delay`]
//! follows a target ([`JointMotion::step`]: as fast as its bounds allow, braking so as not to
//! overshoot), with a margin; where that holds a joint back, the arm is solved again with the
//! held joints fixed and the others kept within what one step can reach, so that they take over
//! the task as far as they can (a straight arm's upper-arm yaw turning late is made up by the
//! shoulder, not left as an error of the whole arm). Stepping the held joints as
//! [`LimiterMode::PreserveBeat`] does instead (each stroke shrunk about its own joint's centre)
//! measured worse on the official Bach motion: bones 7.4° off against 1.2°, 12 of 38 strokes'
//! low points moved by more than one period against 1.

use firmware_shared::safety::{JointLimits, JointMotion, LimiterMode};

/// Part of the servos' speed and acceleration bounds the retargeter uses: the rest is the
/// margin that keeps rounding and the control period's jitter from reaching the limiter.
pub const MOTION_MARGIN: f32 = 0.95;

/// Per joint of the model: its bounds (scaled by [`MOTION_MARGIN`]) and its motion.
pub(super) struct MotionBounds {
    /// Each bounded joint's limits and motion, stepped as the limiter steps its joints.
    joints: Vec<Option<(JointLimits, JointMotion)>>,
    /// What the next step can reach, (low, high) rad; the joint's range where unbounded.
    reach: Vec<(f64, f64)>,
    /// Whether the last step held the joint back from the unbounded solution.
    held: Vec<bool>,
    /// The last output, rad: where each joint is.
    output: Vec<f64>,
}

impl MotionBounds {
    /// Bounds for the joints of a model (`None`: unbounded), starting at rest at `q`.
    pub(super) fn new(limits: Vec<Option<JointLimits>>, q: &[f64]) -> Self {
        let joints = limits
            .into_iter()
            .zip(q)
            .map(|(l, &q)| {
                l.map(|l| {
                    let l = l.with_motion_scaled(MOTION_MARGIN);
                    (l, JointMotion::at_rest(l.clamp_position(q as f32)))
                })
            })
            .collect();
        Self {
            joints,
            reach: vec![(f64::NEG_INFINITY, f64::INFINITY); q.len()],
            held: vec![false; q.len()],
            output: q.to_vec(),
        }
    }

    /// The step toward `target` (the unbounded solution) that each joint can take in `dt_s`,
    /// into `next`; where a joint is held back, its reach is that one value, else what the
    /// step can reach (or `range` for an unbounded joint). Returns the joints held back.
    pub(super) fn step(
        &mut self,
        target: &[f64],
        range: impl Fn(usize) -> (f64, f64),
        dt_s: f64,
        next: &mut [f64],
    ) -> usize {
        let dt = dt_s as f32;
        let mut held = 0;
        for (h, joint) in self.joints.iter_mut().enumerate() {
            self.held[h] = false;
            let Some((limits, motion)) = joint else {
                next[h] = target[h];
                self.reach[h] = range(h);
                continue;
            };
            let (p, v) = (motion.position_rad(), motion.velocity_rad_s());
            let (low, high) = limits.velocity_window(p, v, dt);
            let (r_low, r_high) = range(h);
            let (r_low, r_high) = (
                r_low.max(f64::from(limits.min_rad)),
                r_high.min(f64::from(limits.max_rad)),
            );
            let goal = target[h].clamp(r_low, r_high) as f32;
            let stepped = f64::from(motion.step(limits, LimiterMode::Delay, goal, dt));
            // Within the limiter's own tolerance (f32 rounding of a followed target) counts as
            // followed.
            if (stepped - target[h]).abs() > 1e-6 {
                next[h] = stepped;
                self.reach[h] = (stepped, stepped);
                self.held[h] = true;
                held += 1;
            } else {
                next[h] = target[h];
                let p = f64::from(p);
                self.reach[h] = (
                    (p + f64::from(low) * dt_s).max(r_low),
                    (p + f64::from(high) * dt_s).min(r_high),
                );
            }
        }
        held
    }

    /// Puts every bounded joint of `q` where the last output put it.
    pub(super) fn hold(&self, q: &mut [f64]) {
        for ((q, joint), &last) in q.iter_mut().zip(&self.joints).zip(&self.output) {
            if joint.is_some() {
                *q = last;
            }
        }
    }

    /// What the last [`step`](Self::step) let each joint reach, (low, high) rad.
    pub(super) fn reach(&self) -> &[(f64, f64)] {
        &self.reach
    }

    /// Whether joint `h` was held back by the last step.
    pub(super) fn held(&self, h: usize) -> bool {
        self.held[h]
    }

    /// The output `q` of the last step, `dt_s` after the one before: a joint the arm's second
    /// solve moved elsewhere within its reach carries on from there.
    pub(super) fn commit(&mut self, q: &[f64], dt_s: f64) {
        for ((joint, &q), last) in self.joints.iter_mut().zip(q).zip(&mut self.output) {
            if let Some((_, motion)) = joint
                && f64::from(motion.position_rad()) != q
            {
                motion.moved_to(q as f32, ((q - *last) / dt_s) as f32);
            }
            *last = q;
        }
    }
}
