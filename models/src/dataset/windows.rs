//! Cutting pieces into the fixed-length windows the networks train and evaluate on.

use crate::contract::{MEL_FRAME_HZ, MOTION_FRAME_HZ};

/// A window of a split: piece `piece`, `seconds` long from `start_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Index of the piece in its split.
    pub piece: usize,
    /// Start, in whole seconds from the piece's start.
    pub start_s: usize,
    /// Length, in whole seconds.
    pub seconds: usize,
}

impl Window {
    /// The window's 90 Hz mel frames.
    pub fn mel_frames(&self) -> std::ops::Range<usize> {
        let hz = MEL_FRAME_HZ as usize;
        self.start_s * hz..(self.start_s + self.seconds) * hz
    }

    /// The window's 30 Hz motion frames.
    pub fn motion_frames(&self) -> std::ops::Range<usize> {
        let hz = MOTION_FRAME_HZ as usize;
        self.start_s * hz..(self.start_s + self.seconds) * hz
    }
}

/// Consecutive windows of `seconds` every `stride_s` seconds over pieces of the given motion
/// lengths (30 Hz frames); a piece's tail shorter than a window is left out, as a piece shorter
/// than one window is.
pub fn windows(motion_frames: &[usize], seconds: usize, stride_s: usize) -> Vec<Window> {
    let hz = MOTION_FRAME_HZ as usize;
    let stride_s = stride_s.max(1);
    motion_frames
        .iter()
        .enumerate()
        .flat_map(|(piece, &frames)| {
            let whole_s = frames / hz;
            (0..)
                .map(move |k| k * stride_s)
                .take_while(move |start| start + seconds <= whole_s)
                .map(move |start_s| Window {
                    piece,
                    start_s,
                    seconds,
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_whole_seconds_only() {
        let w = windows(&[30 * 65, 30 * 20, 30 * 31 + 29], 30, 30);
        assert_eq!(w.len(), 3);
        assert_eq!(
            (w[0].piece, w[0].start_s, w[1].start_s, w[2].piece),
            (0, 0, 30, 2)
        );
        assert_eq!(w[1].mel_frames(), 2700..5400);
        assert_eq!(w[1].motion_frames(), 900..1800);
        assert_eq!(windows(&[30 * 40], 30, 5).len(), 3);
    }
}
