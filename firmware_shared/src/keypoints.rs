//! The 13 upper-body keypoints of a conductor, as ConductorMotion100 and M²S-GAN lay them out.
//!
//! They are the first 13 joints of the MS COCO layout. Coordinates are normalised image
//! coordinates: `x` in [0, 1] to the image right, `y` in [0, 1] downwards, with the mean shoulder
//! width scaled to 0.2 and the hip centre moved to (0.5, 0.75). The conductor faces the camera, so
//! the image's left is the conductor's right.

/// Number of keypoints in one frame.
pub const KEYPOINT_COUNT: usize = 13;

/// One keypoint of the COCO upper-body layout, in the order the network emits them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Joint {
    /// Nose.
    Nose = 0,
    /// The conductor's left eye.
    LeftEye = 1,
    /// The conductor's right eye.
    RightEye = 2,
    /// The conductor's left ear.
    LeftEar = 3,
    /// The conductor's right ear.
    RightEar = 4,
    /// The conductor's left shoulder.
    LeftShoulder = 5,
    /// The conductor's right shoulder.
    RightShoulder = 6,
    /// The conductor's left elbow.
    LeftElbow = 7,
    /// The conductor's right elbow.
    RightElbow = 8,
    /// The conductor's left wrist.
    LeftWrist = 9,
    /// The conductor's right wrist.
    RightWrist = 10,
    /// The conductor's left hip.
    LeftHip = 11,
    /// The conductor's right hip.
    RightHip = 12,
}

impl Joint {
    /// All joints in network order.
    pub const ALL: [Joint; KEYPOINT_COUNT] = [
        Joint::Nose,
        Joint::LeftEye,
        Joint::RightEye,
        Joint::LeftEar,
        Joint::RightEar,
        Joint::LeftShoulder,
        Joint::RightShoulder,
        Joint::LeftElbow,
        Joint::RightElbow,
        Joint::LeftWrist,
        Joint::RightWrist,
        Joint::LeftHip,
        Joint::RightHip,
    ];

    /// The joint's index in a frame.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The COCO name of the joint (`"left_wrist"`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            Joint::Nose => "nose",
            Joint::LeftEye => "left_eye",
            Joint::RightEye => "right_eye",
            Joint::LeftEar => "left_ear",
            Joint::RightEar => "right_ear",
            Joint::LeftShoulder => "left_shoulder",
            Joint::RightShoulder => "right_shoulder",
            Joint::LeftElbow => "left_elbow",
            Joint::RightElbow => "right_elbow",
            Joint::LeftWrist => "left_wrist",
            Joint::RightWrist => "right_wrist",
            Joint::LeftHip => "left_hip",
            Joint::RightHip => "right_hip",
        }
    }
}

/// One frame of keypoints: `(x, y)` per joint in normalised image coordinates (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeypointFrame {
    /// `(x, y)` of each joint, indexed by [`Joint::index`].
    pub xy: [[f32; 2]; KEYPOINT_COUNT],
}

impl KeypointFrame {
    /// Builds a frame from the network's flat layout: `x0, y0, x1, y1, ...`.
    ///
    /// Returns `None` when `flat` does not hold exactly 26 values.
    pub fn from_flat(flat: &[f32]) -> Option<Self> {
        if flat.len() != 2 * KEYPOINT_COUNT {
            return None;
        }
        let mut xy = [[0.0; 2]; KEYPOINT_COUNT];
        for (point, pair) in xy.iter_mut().zip(flat.chunks_exact(2)) {
            *point = [pair[0], pair[1]];
        }
        Some(Self { xy })
    }

    /// The position of one joint.
    pub fn joint(&self, joint: Joint) -> [f32; 2] {
        self.xy[joint.index()]
    }

    /// Whether every coordinate is finite (a network can emit NaN; such a frame must not be used).
    pub fn is_finite(&self) -> bool {
        self.xy.iter().flatten().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_indices_follow_coco_order() {
        for (i, joint) in Joint::ALL.iter().enumerate() {
            assert_eq!(joint.index(), i);
        }
        assert_eq!(Joint::RightWrist.index(), 10);
        assert_eq!(Joint::LeftHip.name(), "left_hip");
    }

    #[test]
    fn flat_layout_is_x_then_y_per_joint() {
        let flat: std::vec::Vec<f32> = (0..26).map(|i| i as f32).collect();
        let frame = KeypointFrame::from_flat(&flat).expect("26 values");
        assert_eq!(frame.joint(Joint::Nose), [0.0, 1.0]);
        assert_eq!(frame.joint(Joint::RightHip), [24.0, 25.0]);
        assert!(KeypointFrame::from_flat(&flat[..25]).is_none());
    }

    #[test]
    fn non_finite_frames_are_detected() {
        let mut frame = KeypointFrame {
            xy: [[0.5; 2]; KEYPOINT_COUNT],
        };
        assert!(frame.is_finite());
        frame.xy[3][1] = f32::NAN;
        assert!(!frame.is_finite());
    }
}
