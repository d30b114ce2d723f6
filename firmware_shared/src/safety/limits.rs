//! The bounds of one joint.

/// Position range and motion bounds of one joint, in the joint's own frame (radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lowest position, rad.
    pub min_rad: f32,
    /// Highest position, rad.
    pub max_rad: f32,
    /// Largest speed, rad/s.
    pub max_velocity_rad_s: f32,
    /// Largest acceleration, rad/s².
    pub max_acceleration_rad_s2: f32,
}

/// Limits that cannot be enforced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimitsError {
    /// A bound is NaN or infinite.
    NotFinite,
    /// `min_rad` is not below `max_rad`.
    EmptyRange {
        /// The lower bound.
        min_rad: f32,
        /// The upper bound.
        max_rad: f32,
    },
    /// A velocity or acceleration bound is not positive.
    NotPositive,
}

impl core::fmt::Display for LimitsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "a joint limit is not a finite number"),
            Self::EmptyRange { min_rad, max_rad } => {
                write!(f, "position range [{min_rad}, {max_rad}] rad is empty")
            }
            Self::NotPositive => write!(f, "velocity and acceleration limits must be positive"),
        }
    }
}

impl core::error::Error for LimitsError {}

/// The highest speed toward a bound `distance_rad` away from which a joint can still stop
/// before it, decelerating at `acceleration`, after moving one more step of `dt`.
fn stopping_speed(distance_rad: f32, acceleration: f32, dt: f32) -> f32 {
    if distance_rad <= 0.0 {
        return 0.0;
    }
    // v·dt + v²/(2a) = d.
    acceleration * (libm::sqrtf(dt * dt + 2.0 * distance_rad / acceleration) - dt)
}

impl JointLimits {
    /// Checks that the limits can be enforced.
    pub fn validate(&self) -> Result<(), LimitsError> {
        let values = [
            self.min_rad,
            self.max_rad,
            self.max_velocity_rad_s,
            self.max_acceleration_rad_s2,
        ];
        if values.iter().any(|v| !v.is_finite()) {
            return Err(LimitsError::NotFinite);
        }
        if self.min_rad >= self.max_rad {
            return Err(LimitsError::EmptyRange {
                min_rad: self.min_rad,
                max_rad: self.max_rad,
            });
        }
        if self.max_velocity_rad_s <= 0.0 || self.max_acceleration_rad_s2 <= 0.0 {
            return Err(LimitsError::NotPositive);
        }
        Ok(())
    }

    /// The same limits with the velocity and acceleration bounds scaled by `fraction` (0 to 1):
    /// a planner that stays inside them leaves a margin to the limiter.
    pub fn with_motion_scaled(&self, fraction: f32) -> Self {
        Self {
            max_velocity_rad_s: self.max_velocity_rad_s * fraction,
            max_acceleration_rad_s2: self.max_acceleration_rad_s2 * fraction,
            ..*self
        }
    }

    /// The velocities (rad/s) the joint may take in the next step of `dt` s from
    /// `position_rad` moving at `velocity_rad_s`: within its speed bound, one step of
    /// acceleration from its present velocity, and slow enough to stop before either end of its
    /// range. Where these conflict (it is already too fast near an end), it brakes as hard as
    /// allowed.
    pub fn velocity_window(&self, position_rad: f32, velocity_rad_s: f32, dt: f32) -> (f32, f32) {
        let (a, v_max, v) = (
            self.max_acceleration_rad_s2,
            self.max_velocity_rad_s,
            velocity_rad_s,
        );
        let stop_high = stopping_speed(self.max_rad - position_rad, a, dt);
        let stop_low = -stopping_speed(position_rad - self.min_rad, a, dt);
        let low = (-v_max).max(v - a * dt).max(stop_low);
        let high = v_max.min(v + a * dt).min(stop_high);
        if low <= high {
            (low, high)
        } else {
            let braked = if v > high { v - a * dt } else { v + a * dt };
            let braked = braked.clamp(-v_max, v_max);
            (braked, braked)
        }
    }

    /// The velocity (rad/s) of the next step of `dt` s toward `target_rad` that follows a
    /// moving target as fast as the bounds allow without overshooting it: the target's own
    /// velocity (from `previous_target_rad`) plus a closing speed at which the joint can still
    /// stop on it, within [`velocity_window`](Self::velocity_window). A target the joint can
    /// follow is followed exactly.
    pub fn tracking_velocity(
        &self,
        position_rad: f32,
        velocity_rad_s: f32,
        previous_target_rad: f32,
        target_rad: f32,
        dt: f32,
    ) -> f32 {
        let (low, high) = self.velocity_window(position_rad, velocity_rad_s, dt);
        let v_max = self.max_velocity_rad_s;
        let target_velocity = ((target_rad - previous_target_rad) / dt).clamp(-v_max, v_max);
        let error = target_rad - position_rad;
        let brake = stopping_speed(error.abs(), self.max_acceleration_rad_s2, dt);
        let closing = (error / dt - target_velocity).clamp(-brake, brake);
        (target_velocity + closing).clamp(low, high)
    }

    /// `angle_rad` moved into the position range (NaN becomes the range's middle).
    pub fn clamp_position(&self, angle_rad: f32) -> f32 {
        if angle_rad.is_nan() {
            0.5 * (self.min_rad + self.max_rad)
        } else {
            angle_rad.clamp(self.min_rad, self.max_rad)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits {
        JointLimits {
            min_rad: -1.0,
            max_rad: 2.0,
            max_velocity_rad_s: 3.0,
            max_acceleration_rad_s2: 30.0,
        }
    }

    #[test]
    fn validation() {
        assert_eq!(limits().validate(), Ok(()));
        let empty = JointLimits {
            min_rad: 1.0,
            max_rad: 1.0,
            ..limits()
        };
        assert!(matches!(
            empty.validate(),
            Err(LimitsError::EmptyRange { .. })
        ));
        let nan = JointLimits {
            max_velocity_rad_s: f32::NAN,
            ..limits()
        };
        assert_eq!(nan.validate(), Err(LimitsError::NotFinite));
        let zero = JointLimits {
            max_acceleration_rad_s2: 0.0,
            ..limits()
        };
        assert_eq!(zero.validate(), Err(LimitsError::NotPositive));
    }

    #[test]
    fn clamping() {
        assert_eq!(limits().clamp_position(5.0), 2.0);
        assert_eq!(limits().clamp_position(-5.0), -1.0);
        assert_eq!(limits().clamp_position(f32::NAN), 0.5);
        assert_eq!(limits().clamp_position(0.3), 0.3);
    }
}
