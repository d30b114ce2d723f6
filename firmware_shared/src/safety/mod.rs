//! The safety limiter every joint command passes through before it reaches a servo.
//!
//! - [`JointLimits`]: position range, velocity and acceleration bounds of one joint.
//! - [`SafetyLimiter`]: turns a stream of joint targets into commands that never leave the
//!   position range and never exceed the velocity and acceleration bounds, whatever the targets
//!   (NaN included). Two modes: [`LimiterMode::Delay`] follows the target as fast as the bounds
//!   allow (a stroke too fast for the servo arrives late), [`LimiterMode::PreserveBeat`] shrinks
//!   a stroke's amplitude about its slowly moving centre so that it arrives on time.

mod limiter;
mod limits;

pub use limiter::{JointMotion, LimitReport, LimiterError, LimiterMode, SafetyLimiter};
pub use limits::{JointLimits, LimitsError};
