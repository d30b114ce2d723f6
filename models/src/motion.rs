//! Keypoint sequences: what the network produces and what retargeting consumes.

use firmware_shared::{KEYPOINT_COUNT, KeypointFrame};

use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME};

/// A conductor's motion: keypoint frames at [`MOTION_FRAME_HZ`], stored as the network's flat
/// layout `(T, 13, 2)` in row-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    values: Vec<f32>,
}

impl Motion {
    /// Wraps flat `(T, 13, 2)` values. Returns `None` unless the length is a multiple of 26.
    pub fn from_flat(values: Vec<f32>) -> Option<Self> {
        values
            .len()
            .is_multiple_of(MOTION_VALUES_PER_FRAME)
            .then_some(Self { values })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.len() / MOTION_VALUES_PER_FRAME
    }

    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.frames() as f64 / MOTION_FRAME_HZ as f64
    }

    /// The flat `(T, 13, 2)` values.
    pub fn as_flat(&self) -> &[f32] {
        &self.values
    }

    /// Frame `t`, or `None` past the end.
    pub fn frame(&self, t: usize) -> Option<KeypointFrame> {
        let start = t.checked_mul(MOTION_VALUES_PER_FRAME)?;
        KeypointFrame::from_flat(self.values.get(start..start + MOTION_VALUES_PER_FRAME)?)
    }

    /// The array shape `[T, 13, 2]` of the `.npy` layout.
    pub fn shape(&self) -> [usize; 3] {
        [self.frames(), KEYPOINT_COUNT, 2]
    }
}
