//! Sound in, and the music out.
//!
//! - decoding and resampling ([`decode_file`], [`load_for_features`], [`StreamingResampler`]);
//! - [`source`]: a file played in real time into a lock-free ring;
//! - [`mic`]: microphone capture with cpal into the same kind of ring, and [`pace`]: whether
//!   its device delivers in real time;
//! - [`playback`]: the music played through an output device with cpal, and the clock of what
//!   the audience hears;
//! - [`devices`]: the audio host's devices, listed and found by name;
//! - [`demo`]: the bundled demo piece.

pub mod demo;
pub mod devices;
mod file;
pub mod mic;
pub mod pace;
pub mod playback;
mod resample;
pub mod source;

pub use devices::AudioDevice;
pub use file::{
    AudioError, DecodedAudio, decode_bytes, decode_file, load_for_features, to_feature_rate,
};
pub use mic::{MicError, MicSource, input_devices};
pub use pace::PaceFault;
pub use playback::{PlaybackClock, PlaybackError, Player, output_devices};
pub use resample::{ResampleError, StreamingResampler, resample_mono};
pub use source::{Drained, FileSource, SampleReceiver, SourceStats, drain};
