//! The trajectory limiter: position, velocity and acceleration bounds, two ways of meeting them.

use heapless::Vec;

use super::{JointLimits, LimitsError};

/// How the limiter treats a target the joint cannot reach in time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimiterMode {
    /// Move toward the target as fast as the bounds allow, braking so as not to overshoot: a
    /// fast stroke keeps its amplitude and arrives late.
    Delay,
    /// Scale the stroke about its centre (the target's running mean) by the largest gain the
    /// bounds allow, so that its turning points stay on the beat and only its amplitude shrinks.
    /// The gain drops at once when a stroke is too fast and recovers slowly, so that the strokes
    /// of a phrase keep one size.
    PreserveBeat {
        /// Time constant of the running mean that is the strokes' centre, s.
        centre_time_constant_s: f32,
        /// Time the gain takes to recover from 0 to 1, s.
        recovery_time_s: f32,
    },
}

impl LimiterMode {
    /// [`PreserveBeat`](Self::PreserveBeat) with a 2 s centre and a 2 s recovery, suited to
    /// conducting strokes of 0.3–2 s: the centre follows a 2 Hz stroke by under 4 % of its
    /// amplitude, so the turning points stay within a few milliseconds of the target's.
    pub const fn preserve_beat() -> Self {
        Self::PreserveBeat {
            centre_time_constant_s: 2.0,
            recovery_time_s: 2.0,
        }
    }
}

/// Why the limiter refused a call; nothing is commanded when it does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimiterError {
    /// More joints than the limiter's capacity.
    TooManyJoints {
        /// Joints given.
        given: usize,
        /// Capacity.
        capacity: usize,
    },
    /// A joint's limits cannot be enforced.
    Limits {
        /// The joint's index.
        joint: usize,
        /// What is wrong.
        error: LimitsError,
    },
    /// A slice has the wrong number of joints.
    JointCount {
        /// Joints configured.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// [`SafetyLimiter::start`] has not been called with the present pose.
    NotStarted,
    /// A present position is NaN or infinite.
    NonFinitePresent {
        /// The joint's index.
        joint: usize,
    },
    /// The time step is not a positive finite number of seconds.
    BadTimeStep(f32),
}

impl core::fmt::Display for LimiterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooManyJoints { given, capacity } => {
                write!(f, "{given} joints, the limiter holds {capacity}")
            }
            Self::Limits { joint, error } => write!(f, "joint {joint}: {error}"),
            Self::JointCount { expected, got } => {
                write!(f, "{got} values for {expected} joints")
            }
            Self::NotStarted => write!(f, "the limiter has not been started from the present pose"),
            Self::NonFinitePresent { joint } => {
                write!(f, "present position of joint {joint} is not finite")
            }
            Self::BadTimeStep(dt) => write!(f, "time step {dt} s is not a positive finite number"),
        }
    }
}

impl core::error::Error for LimiterError {}

/// What the limiter changed in one step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct LimitReport {
    /// Joints whose target was outside the position range.
    pub position_limited: u8,
    /// Joints whose command differs from their (range-clamped) target because of the speed or
    /// acceleration bound.
    pub motion_limited: u8,
    /// Joints whose target was NaN or infinite (they hold their position).
    pub non_finite_targets: u8,
    /// Smallest stroke gain of [`LimiterMode::PreserveBeat`] (1 in [`LimiterMode::Delay`]).
    pub min_gain: f32,
}

/// One joint's motion as the limiter steps it: where it is, how fast it moves, and what
/// [`LimiterMode::PreserveBeat`] keeps of its strokes. A planner that must stay within the
/// bounds steps its own joints with it ([`step`](Self::step)), as the limiter would.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMotion {
    /// The last target, to estimate the target's velocity.
    target_rad: f32,
    position_rad: f32,
    velocity_rad_s: f32,
    centre_rad: f32,
    gain: f32,
}

impl JointMotion {
    /// A joint at rest at `position_rad`.
    pub const fn at_rest(position_rad: f32) -> Self {
        Self {
            target_rad: position_rad,
            position_rad,
            velocity_rad_s: 0.0,
            centre_rad: position_rad,
            gain: 1.0,
        }
    }

    /// Where it is, rad.
    pub fn position_rad(&self) -> f32 {
        self.position_rad
    }

    /// How fast it moves, rad/s.
    pub fn velocity_rad_s(&self) -> f32 {
        self.velocity_rad_s
    }

    /// One step of `dt_s` toward `target_rad` (finite, within the range) in `mode`: returns
    /// the position it moves to, within `limits` (never further out of the range than it is).
    pub fn step(
        &mut self,
        limits: &JointLimits,
        mode: LimiterMode,
        target_rad: f32,
        dt_s: f32,
    ) -> f32 {
        let velocity = match mode {
            LimiterMode::Delay => delay_step(self, limits, target_rad, dt_s),
            LimiterMode::PreserveBeat {
                centre_time_constant_s,
                recovery_time_s,
            } => beat_step(
                self,
                limits,
                target_rad,
                dt_s,
                centre_time_constant_s,
                recovery_time_s,
            ),
        };
        let low = limits.min_rad.min(self.position_rad);
        let high = limits.max_rad.max(self.position_rad);
        let next = (self.position_rad + velocity * dt_s).clamp(low, high);
        self.velocity_rad_s = (next - self.position_rad) / dt_s;
        self.position_rad = next;
        next
    }

    /// Puts the joint at `position_rad` moving at `velocity_rad_s` in place of where the last
    /// step put it (a planner that moved it elsewhere within that step's reach).
    pub fn moved_to(&mut self, position_rad: f32, velocity_rad_s: f32) {
        self.position_rad = position_rad;
        self.velocity_rad_s = velocity_rad_s;
    }
}

/// Commands for up to `N` joints that never break their [`JointLimits`].
///
/// Start it from the measured pose ([`start`](Self::start)), then call
/// [`limit`](Self::limit) once per control cycle. A joint that starts outside its range is
/// brought back at the bounded speed and never commanded further out.
#[derive(Clone, Debug)]
pub struct SafetyLimiter<const N: usize> {
    limits: Vec<JointLimits, N>,
    state: Vec<JointMotion, N>,
    mode: LimiterMode,
}

impl<const N: usize> SafetyLimiter<N> {
    /// A limiter for joints with these limits.
    pub fn new(limits: &[JointLimits], mode: LimiterMode) -> Result<Self, LimiterError> {
        let mut stored = Vec::new();
        for (joint, l) in limits.iter().enumerate() {
            l.validate()
                .map_err(|error| LimiterError::Limits { joint, error })?;
            stored.push(*l).map_err(|_| LimiterError::TooManyJoints {
                given: limits.len(),
                capacity: N,
            })?;
        }
        Ok(Self {
            limits: stored,
            state: Vec::new(),
            mode,
        })
    }

    /// The joints' limits.
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// The mode.
    pub fn mode(&self) -> LimiterMode {
        self.mode
    }

    /// Changes the mode, carrying on from the present motion (each joint's position and speed
    /// kept): a switch mid-stroke never asks a joint to stop at once.
    pub fn set_mode(&mut self, mode: LimiterMode) {
        self.mode = mode;
    }

    /// (Re)starts from the measured pose, at rest.
    pub fn start(&mut self, present_rad: &[f32]) -> Result<(), LimiterError> {
        self.check_len(present_rad.len())?;
        if let Some(joint) = present_rad.iter().position(|p| !p.is_finite()) {
            return Err(LimiterError::NonFinitePresent { joint });
        }
        self.state.clear();
        for &p in present_rad {
            // Capacity checked in `new` and by `check_len`.
            let _ = self.state.push(JointMotion::at_rest(p));
        }
        Ok(())
    }

    fn check_len(&self, got: usize) -> Result<(), LimiterError> {
        if got == self.limits.len() {
            Ok(())
        } else {
            Err(LimiterError::JointCount {
                expected: self.limits.len(),
                got,
            })
        }
    }

    /// One control step of `dt_s` seconds: writes into `commands_rad` the positions to command
    /// for `targets_rad`.
    pub fn limit(
        &mut self,
        targets_rad: &[f32],
        dt_s: f32,
        commands_rad: &mut [f32],
    ) -> Result<LimitReport, LimiterError> {
        if self.state.is_empty() && !self.limits.is_empty() {
            return Err(LimiterError::NotStarted);
        }
        self.check_len(targets_rad.len())?;
        self.check_len(commands_rad.len())?;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(LimiterError::BadTimeStep(dt_s));
        }
        let mut report = LimitReport {
            min_gain: 1.0,
            ..LimitReport::default()
        };
        let mode = self.mode;
        for ((state, limits), (&target, command)) in self
            .state
            .iter_mut()
            .zip(&self.limits)
            .zip(targets_rad.iter().zip(commands_rad.iter_mut()))
        {
            let target = if target.is_finite() {
                if target < limits.min_rad || target > limits.max_rad {
                    report.position_limited += 1;
                }
                limits.clamp_position(target)
            } else {
                report.non_finite_targets += 1;
                state.position_rad
            };
            let next = state.step(limits, mode, target, dt_s);
            report.min_gain = report.min_gain.min(state.gain);
            if (next - target).abs() > 1e-6 {
                report.motion_limited += 1;
            }
            *command = next;
        }
        Ok(report)
    }
}

fn delay_step(state: &mut JointMotion, limits: &JointLimits, target: f32, dt: f32) -> f32 {
    let velocity = limits.tracking_velocity(
        state.position_rad,
        state.velocity_rad_s,
        state.target_rad,
        target,
        dt,
    );
    state.target_rad = target;
    state.centre_rad = target;
    state.gain = 1.0;
    velocity
}

fn beat_step(
    state: &mut JointMotion,
    limits: &JointLimits,
    target: f32,
    dt: f32,
    centre_time_constant_s: f32,
    recovery_time_s: f32,
) -> f32 {
    state.target_rad = target;
    let follow = 1.0 - libm::expf(-dt / centre_time_constant_s.max(dt));
    state.centre_rad += (target - state.centre_rad) * follow;
    let stroke = target - state.centre_rad;
    let gain_allowed = (state.gain + dt / recovery_time_s.max(dt)).min(1.0);
    let (low, high) = limits.velocity_window(state.position_rad, state.velocity_rad_s, dt);
    // The command's velocity is linear in the gain: v(g) = v0 + g·k.
    let v0 = (state.centre_rad - state.position_rad) / dt;
    let k = stroke / dt;
    let gain = if k.abs() < f32::EPSILON {
        gain_allowed
    } else {
        let (g_a, g_b) = ((low - v0) / k, (high - v0) / k);
        let (g_low, g_high) = if g_a <= g_b { (g_a, g_b) } else { (g_b, g_a) };
        gain_allowed
            .min(g_high)
            .max(g_low.max(0.0))
            .clamp(0.0, gain_allowed)
    };
    state.gain = gain;
    (v0 + gain * k).clamp(low, high)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::TAU;

    const DT: f32 = 0.01;

    fn joint() -> JointLimits {
        JointLimits {
            min_rad: -1.0,
            max_rad: 1.0,
            max_velocity_rad_s: 3.0,
            max_acceleration_rad_s2: 40.0,
        }
    }

    /// Runs one joint over `targets`, checking every bound on every step; returns the commands.
    fn run(mode: LimiterMode, start: f32, targets: &[f32]) -> std::vec::Vec<f32> {
        let l = joint();
        let mut limiter = SafetyLimiter::<4>::new(&[l], mode).expect("valid");
        limiter.start(&[start]).expect("finite");
        let (mut p, mut v) = (start, 0.0f32);
        let mut out = std::vec::Vec::new();
        for &t in targets {
            let mut c = [0.0];
            limiter.limit(&[t], DT, &mut c).expect("ok");
            let c = c[0];
            assert!(c.is_finite());
            // Inside the range, or no further out than where it started.
            assert!(c >= l.min_rad.min(start) - 1e-6 && c <= l.max_rad.max(start) + 1e-6);
            let v_next = (c - p) / DT;
            assert!(
                v_next.abs() <= l.max_velocity_rad_s * 1.0001 + 1e-4,
                "speed {v_next}"
            );
            // Hard acceleration bound, except where an end of the range forces a stop.
            let near_end = c <= l.min_rad + 1e-4 || c >= l.max_rad - 1e-4;
            if !near_end {
                let a = (v_next - v) / DT;
                assert!(
                    a.abs() <= l.max_acceleration_rad_s2 * 1.001 + 0.1,
                    "accel {a}"
                );
            }
            p = c;
            v = v_next;
            out.push(c);
        }
        out
    }

    fn sine(freq_hz: f32, amplitude: f32, seconds: f32) -> std::vec::Vec<f32> {
        (0..(seconds / DT) as usize)
            .map(|i| amplitude * libm::sinf(TAU * freq_hz * i as f32 * DT))
            .collect()
    }

    /// The delay, in steps from 0 to `max_lag`, that best aligns `x` with `reference` over
    /// their last `tail` samples (the peak of their cross-correlation).
    fn lag_steps(x: &[f32], reference: &[f32], tail: usize, max_lag: usize) -> usize {
        let start = x.len() - tail;
        (0..=max_lag)
            .max_by(|&a, &b| {
                let score = |lag: usize| -> f32 {
                    (start..x.len()).map(|i| x[i] * reference[i - lag]).sum()
                };
                score(a).total_cmp(&score(b))
            })
            .unwrap_or(0)
    }

    #[test]
    fn a_reachable_slow_motion_is_followed_exactly_in_both_modes() {
        // Starting at rest, as the joint does: 0.4·(1 − cos ωt).
        let targets: std::vec::Vec<f32> = (0..500)
            .map(|i| 0.4 * (1.0 - libm::cosf(TAU * 0.2 * i as f32 * DT)))
            .collect();
        for mode in [LimiterMode::Delay, LimiterMode::preserve_beat()] {
            let commands = run(mode, 0.0, &targets);
            let worst = commands
                .iter()
                .zip(&targets)
                .skip(10)
                .map(|(c, t)| (c - t).abs())
                .fold(0.0, f32::max);
            // PreserveBeat tracks c + g·(t − c) with g = 1: exactly the target.
            assert!(worst < 1e-3, "{mode:?}: {worst}");
        }
    }

    #[test]
    fn targets_beyond_the_range_and_nan_are_never_commanded() {
        // Held for 3 s each, long enough for the beat mode's centre to settle too.
        let mut targets = std::vec![5.0; 300];
        targets.extend([f32::NAN, f32::INFINITY, -7.0, f32::NEG_INFINITY]);
        targets.extend(std::vec![-5.0; 300]);
        for (mode, tolerance) in [
            (LimiterMode::Delay, 1e-4),
            (LimiterMode::preserve_beat(), 0.06),
        ] {
            let commands = run(mode, 0.0, &targets);
            assert!(
                (commands[299] - 1.0).abs() < tolerance,
                "{mode:?}: {}",
                commands[299]
            );
            let last = commands.last().copied().unwrap_or(0.0);
            assert!((last + 1.0).abs() < tolerance, "{mode:?}: {last}");
        }
    }

    #[test]
    fn a_joint_starting_outside_its_range_comes_back_at_bounded_speed() {
        let commands = run(LimiterMode::Delay, 1.5, &std::vec![1.5; 100]);
        assert!(commands.windows(2).all(|w| w[1] <= w[0] + 1e-6));
        assert!((commands[99] - 1.0).abs() < 1e-4);
    }

    #[test]
    fn a_stroke_too_fast_is_late_in_delay_mode_and_on_time_when_preserving_the_beat() {
        // 2 Hz strokes of ±0.8 rad need 10 rad/s; the joint manages 3.
        let targets = sine(2.0, 0.8, 6.0);
        let tail = 200;
        let delay = run(LimiterMode::Delay, 0.0, &targets);
        let beat = run(LimiterMode::preserve_beat(), 0.0, &targets);
        let amplitude = |c: &[f32]| c[c.len() - tail..].iter().fold(0.0f32, |m, v| m.max(*v));
        // Delay keeps more of the amplitude but arrives over 60 ms late; the beat mode is on
        // time within two control periods, and smaller.
        let delay_lag = lag_steps(&delay, &targets, tail, 50);
        let beat_lag = lag_steps(&beat, &targets, tail, 50);
        assert!(delay_lag as f32 * DT > 0.06, "delay lag {delay_lag} steps");
        assert!(beat_lag <= 2, "beat lag {beat_lag} steps");
        assert!(amplitude(&beat) < amplitude(&delay));
        assert!(amplitude(&beat) > 0.1);
    }

    #[test]
    fn bad_calls_are_errors() {
        let mut limiter =
            SafetyLimiter::<2>::new(&[joint(), joint()], LimiterMode::Delay).expect("valid");
        let mut out = [0.0; 2];
        assert_eq!(
            limiter.limit(&[0.0, 0.0], DT, &mut out),
            Err(LimiterError::NotStarted)
        );
        assert_eq!(
            limiter.start(&[0.0, f32::NAN]),
            Err(LimiterError::NonFinitePresent { joint: 1 })
        );
        limiter.start(&[0.0, 0.0]).expect("finite");
        assert_eq!(
            limiter.limit(&[0.0], DT, &mut out),
            Err(LimiterError::JointCount {
                expected: 2,
                got: 1
            })
        );
        assert!(matches!(
            limiter.limit(&[0.0, 0.0], 0.0, &mut out),
            Err(LimiterError::BadTimeStep(_))
        ));
        assert!(matches!(
            SafetyLimiter::<1>::new(&[joint(), joint()], LimiterMode::Delay),
            Err(LimiterError::TooManyJoints {
                given: 2,
                capacity: 1
            })
        ));
        let bad = JointLimits {
            min_rad: 2.0,
            ..joint()
        };
        assert!(matches!(
            SafetyLimiter::<2>::new(&[joint(), bad], LimiterMode::Delay),
            Err(LimiterError::Limits { joint: 1, .. })
        ));
    }

    #[test]
    fn a_switch_to_delay_mid_stroke_keeps_the_speed_and_then_reaches_the_target() {
        let l = joint();
        let mut limiter = SafetyLimiter::<4>::new(&[l], LimiterMode::preserve_beat()).expect("ok");
        limiter.start(&[0.0]).expect("finite");
        // A stroke that is too fast (the beat mode shrinks it), then a stop at 0.5 in Delay.
        let mut c = [0.0];
        let (mut p, mut v) = (0.0f32, 0.0f32);
        for k in 0..150 {
            if k == 100 {
                limiter.set_mode(LimiterMode::Delay);
            }
            let t = if k < 100 {
                0.8 * libm::sinf(TAU * 2.5 * k as f32 * DT)
            } else {
                0.5
            };
            limiter.limit(&[t], DT, &mut c).expect("ok");
            let v_next = (c[0] - p) / DT;
            let a = (v_next - v) / DT;
            assert!(
                a.abs() <= l.max_acceleration_rad_s2 * 1.001 + 0.1,
                "step {k}: accel {a}"
            );
            (p, v) = (c[0], v_next);
        }
        assert!((c[0] - 0.5).abs() < 1e-5, "{}", c[0]);
    }
}
