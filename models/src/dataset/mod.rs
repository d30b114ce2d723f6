//! Datasets in the ConductorMotion100 layout: `ROOT/SPLIT/N/mel.npy` (`(T90, 128)` features at
//! 90 Hz) and `ROOT/SPLIT/N/motion.npy` (`(T30, 13, 2)` keypoints at 30 Hz), one folder per
//! piece. The project's synthetic pieces add `beats.json` (the beats of the score, as the
//! reference data's `NAME.beats.json`), which the beat-alignment metric needs.

mod beats;
mod layout;
mod windows;

pub use beats::BeatTimes;
pub use layout::{DatasetError, Piece, Split, write_piece};
pub use windows::{Window, windows};
