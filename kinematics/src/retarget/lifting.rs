//! From the conductor's 2D keypoints to 3D bone directions, in the robot's frame.
//!
//! The camera faces the conductor, so the image's left is the conductor's right: the
//! conductor's (and the robot's) left is the image's +x, up is the image's −y, and the depth
//! toward the camera (the robot's forward, +x) is what the image does not show. Scaled
//! orthographic lifting recovers it from foreshortening: a bone of known length `L` that
//! spans `d` in the image leans `±√(L² − d²)` toward or away from the camera (near the image
//! plane, along that curve's tangent: its slope is infinite there). Conducting
//! gestures happen in front of the body, so the bone leans forward, unless the previous frame
//! leaned back and the bone is still near the image plane (temporal continuity through the
//! ambiguous moment). Bone lengths are the longest spans seen so far, starting from
//! anthropometric proportions of the shoulder width.

use firmware_shared::{Joint, KeypointFrame};
use nalgebra::{Unit, Vector3};

/// Upper arm over shoulder width for an adult (≈ 0.30 m over 0.36 m).
pub const UPPER_ARM_PER_SHOULDER_WIDTH: f64 = 0.83;
/// Forearm (elbow to wrist) over shoulder width (≈ 0.25 m over 0.36 m).
pub const FOREARM_PER_SHOULDER_WIDTH: f64 = 0.70;
/// Below this fraction of its length out of the image plane, a bone keeps the previous frame's
/// sign of depth.
const AMBIGUOUS_DEPTH: f64 = 0.3;
/// Beyond this fraction of its length in the image, a bone's depth follows the tangent of
/// `√(L² − d²)` rather than the curve (see [`depth_fraction`]).
const TANGENT_FROM: f64 = 0.9;

/// Which arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The conductor's (and the robot's) right.
    Right,
    /// The conductor's (and the robot's) left.
    Left,
}

impl Side {
    /// Both sides.
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];

    /// `"right"` or `"left"`.
    pub const fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    fn joints(self) -> [Joint; 3] {
        match self {
            Side::Right => [Joint::RightShoulder, Joint::RightElbow, Joint::RightWrist],
            Side::Left => [Joint::LeftShoulder, Joint::LeftElbow, Joint::LeftWrist],
        }
    }
}

/// One arm's bones in 3D, in the robot's axes (x forward, y left, z up), image units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiftedArm {
    /// Shoulder to elbow, unit.
    pub upper: Unit<Vector3<f64>>,
    /// Elbow to wrist, unit.
    pub forearm: Unit<Vector3<f64>>,
    /// Shoulder to wrist, image units.
    pub reach: Vector3<f64>,
    /// The bone lengths used, image units.
    pub lengths: (f64, f64),
}

/// A frame's keypoint `joint` as a vector in the robot's axes, with no depth.
pub fn image_vector(frame: &KeypointFrame, from: Joint, to: Joint) -> Vector3<f64> {
    let [x0, y0] = frame.joint(from);
    let [x1, y1] = frame.joint(to);
    Vector3::new(0.0, f64::from(x1 - x0), -f64::from(y1 - y0))
}

/// The depth of a bone seen at `u` of its length, over its length: `√(1 − u²)` up to
/// [`TANGENT_FROM`], then along that curve's tangent. The curve's slope is infinite where the
/// bone lies in the image plane, so a forearm swinging through it (the top of a stroke) jerked
/// the elbow and the upper-arm yaw at 500 rad/s², five times what the servos can, and the
/// limiter then shrank the strokes for seconds (on the demo: 210–290 of the 2 500 cycles in the
/// middle of the piece held back, 26 with the tangent). The tangent's slope is 2.1, and a bone in
/// the image plane leans 13° toward the camera, where conducting gestures lean anyway (a
/// smooth curve into the plane needs a slope of 3 or more, and did not help).
fn depth_fraction(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    if u <= TANGENT_FROM {
        (1.0 - u * u).sqrt()
    } else {
        let at = (1.0 - TANGENT_FROM * TANGENT_FROM).sqrt();
        at - TANGENT_FROM / at * (u - TANGENT_FROM)
    }
}

/// Lifts frames one after another, keeping the bone lengths and the depth signs.
#[derive(Clone, Debug)]
pub struct Lifter {
    planar: bool,
    /// (upper, forearm) length per side.
    lengths: [(f64, f64); 2],
    /// Previous depth (x) of (upper, forearm) per side, image units.
    previous_depth: [(f64, f64); 2],
}

impl Lifter {
    /// A lifter; `planar` keeps every bone in the image plane (no depth).
    pub fn new(planar: bool) -> Self {
        Self {
            planar,
            lengths: [(0.0, 0.0); 2],
            previous_depth: [(0.0, 0.0); 2],
        }
    }

    fn lean(&self, span: Vector3<f64>, length: f64, previous: f64) -> Vector3<f64> {
        let depth = length * depth_fraction(span.norm() / length);
        let sign = if depth < AMBIGUOUS_DEPTH * length && previous < 0.0 {
            -1.0
        } else {
            1.0
        };
        Vector3::new(if self.planar { 0.0 } else { sign * depth }, span.y, span.z)
    }

    /// The 3D bones of both arms of one frame (`None` for a frame with NaN, or degenerate).
    pub fn lift(&mut self, frame: &KeypointFrame) -> Option<[LiftedArm; 2]> {
        if !frame.is_finite() {
            return None;
        }
        let shoulder_width = image_vector(frame, Joint::RightShoulder, Joint::LeftShoulder).norm();
        if shoulder_width < 1e-6 {
            return None;
        }
        let mut arms = [None; 2];
        for (k, side) in Side::BOTH.into_iter().enumerate() {
            let [shoulder, elbow, wrist] = side.joints();
            let upper_span = image_vector(frame, shoulder, elbow);
            let fore_span = image_vector(frame, elbow, wrist);
            let (upper_len, fore_len) = &mut self.lengths[k];
            *upper_len = upper_len
                .max(UPPER_ARM_PER_SHOULDER_WIDTH * shoulder_width)
                .max(upper_span.norm());
            *fore_len = fore_len
                .max(FOREARM_PER_SHOULDER_WIDTH * shoulder_width)
                .max(fore_span.norm());
            let (upper_len, fore_len) = (*upper_len, *fore_len);
            let (previous_upper, previous_fore) = self.previous_depth[k];
            let upper = self.lean(upper_span, upper_len, previous_upper);
            let fore = self.lean(fore_span, fore_len, previous_fore);
            self.previous_depth[k] = (upper.x, fore.x);
            arms[k] = Some(LiftedArm {
                upper: Unit::try_new(upper, 1e-12)?,
                forearm: Unit::try_new(fore, 1e-12)?,
                reach: upper + fore,
                lengths: (upper_len, fore_len),
            });
        }
        Some([arms[0]?, arms[1]?])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame with shoulders 0.2 apart at y = 0.5, the right arm given by image offsets.
    fn frame(right_elbow: [f32; 2], right_wrist: [f32; 2]) -> KeypointFrame {
        let mut f = KeypointFrame {
            xy: [[0.5, 0.4]; 13],
        };
        f.xy[Joint::RightShoulder.index()] = [0.4, 0.5];
        f.xy[Joint::LeftShoulder.index()] = [0.6, 0.5];
        f.xy[Joint::RightElbow.index()] = [0.4 + right_elbow[0], 0.5 + right_elbow[1]];
        f.xy[Joint::RightWrist.index()] = [0.4 + right_wrist[0], 0.5 + right_wrist[1]];
        f.xy[Joint::LeftElbow.index()] = [0.6, 0.666];
        f.xy[Joint::LeftWrist.index()] = [0.6, 0.806];
        f
    }

    #[test]
    fn a_hanging_arm_leans_a_little_forward_and_a_short_one_more() {
        let mut lifter = Lifter::new(false);
        // Upper arm straight down, full length (0.166 = 0.83 × 0.2): in the image plane, so
        // 13° toward the camera (see `depth_fraction`).
        let [right, _] = lifter
            .lift(&frame([0.0, 0.166], [0.0, 0.306]))
            .expect("finite");
        let lean = right.upper.x.atan2(-right.upper.z).to_degrees();
        assert!((lean - 12.9).abs() < 0.2, "{lean}");
        assert!(right.upper.y.abs() < 1e-9);
        // Upper arm seen at half its length: it leans 60° toward the camera.
        let [right, _] = lifter
            .lift(&frame([0.0, 0.083], [0.0, 0.223]))
            .expect("finite");
        let angle = right.upper.x.atan2(-right.upper.z).to_degrees();
        assert!((angle - 60.0).abs() < 1.0, "{angle}");
        // The image's right (+x) is the conductor's left (+y).
        let [right, _] = lifter
            .lift(&frame([0.166, 0.0], [0.306, 0.0]))
            .expect("finite");
        assert!(right.upper.y > 0.97, "{:?}", right.upper);
    }

    #[test]
    fn the_depth_is_the_orthographic_one_until_it_turns_steep_then_its_tangent() {
        assert_eq!(depth_fraction(0.0), 1.0);
        assert!((depth_fraction(0.6) - 0.8).abs() < 1e-12);
        // Continuous where the tangent takes over, its slope bounded from there on.
        let at = depth_fraction(TANGENT_FROM);
        assert!((depth_fraction(TANGENT_FROM + 1e-9) - at).abs() < 1e-8);
        let mut u = TANGENT_FROM;
        while u < 1.0 {
            let slope = (depth_fraction(u + 1e-4) - depth_fraction(u)) / 1e-4;
            assert!((-2.1..0.0).contains(&slope), "slope {slope} at {u}");
            u += 1e-3;
        }
        // A bone in the image plane leans 13° toward the camera.
        let lean = depth_fraction(1.0).atan().to_degrees();
        assert!((lean - 12.9).abs() < 0.1, "{lean}");
    }

    #[test]
    fn nan_frames_are_refused_and_planar_mode_has_no_depth() {
        let mut lifter = Lifter::new(true);
        let mut bad = frame([0.0, 0.1], [0.0, 0.2]);
        bad.xy[3][0] = f32::NAN;
        assert!(lifter.lift(&bad).is_none());
        let [right, left] = lifter
            .lift(&frame([0.0, 0.083], [0.0, 0.223]))
            .expect("finite");
        assert_eq!(right.upper.x, 0.0);
        assert_eq!(left.forearm.x, 0.0);
    }
}
