//! Sound in.
//!
//! - decoding and resampling ([`decode_file`], [`load_for_features`], [`StreamingResampler`]);
//! - [`source`]: a file played in real time into a lock-free ring;
//! - [`mic`]: microphone capture with cpal into the same kind of ring;
//! - [`demo`]: the bundled demo piece.

pub mod demo;
mod file;
pub mod mic;
mod resample;
pub mod source;

pub use file::{
    AudioError, DecodedAudio, decode_bytes, decode_file, load_for_features, to_feature_rate,
};
pub use mic::{InputDevice, MicError, MicSource, input_devices};
pub use resample::{ResampleError, StreamingResampler, resample_mono};
pub use source::{Drained, FileSource, SampleReceiver, SourceStats, drain};
