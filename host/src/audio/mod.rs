//! Audio input.

mod file;
mod resample;

pub use file::{
    AudioError, DecodedAudio, decode_bytes, decode_file, load_for_features, to_feature_rate,
};
pub use resample::{StreamingResampler, resample_mono};
