//! Sound in, and the music out.
//!
//! - decoding and resampling ([`decode_file`], [`load_for_features`], [`StreamingResampler`]);
//! - [`source`]: a file played in real time into a lock-free ring;
//! - [`mic`]: microphone capture with cpal into the same kind of ring;
//! - [`playback`]: the music played through an output device with cpal, and the clock of what
//!   the audience hears;
//! - [`demo`]: the bundled demo piece.

pub mod demo;
mod file;
pub mod mic;
pub mod playback;
mod resample;
pub mod source;

pub use file::{
    AudioError, DecodedAudio, decode_bytes, decode_file, load_for_features, to_feature_rate,
};
pub use mic::{InputDevice, MicError, MicSource, input_devices};
pub use playback::{OutputDevice, PlaybackClock, PlaybackError, Player, output_devices};
pub use resample::{ResampleError, StreamingResampler, resample_mono};
pub use source::{Drained, FileSource, SampleReceiver, SourceStats, drain};
