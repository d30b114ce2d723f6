//! Audio input.

mod file;
mod resample;

pub use file::{AudioError, DecodedAudio, decode_file, load_for_features};
pub use resample::{StreamingResampler, resample_mono};
