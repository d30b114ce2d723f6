//! Live listening: the generator streamed along time.
//!
//! - [`pulsable`]: the ONNX graph rewritten so that tract-pulse can stream it (zero padding in
//!   place of reflect padding along time, padded average pools split into pad + pool), and split
//!   at the noise branch. The rewritten network, run on a whole piece
//!   ([`GeneratorModel::load_pulsable`]), equals the official one within 1.3e-6 beyond its
//!   8.8 s lookahead of either end;
//! - [`source`]: audio sources behind a lock-free ring (a file played in real time);
//! - [`mic`]: microphone capture with cpal into the same kind of ring;
//! - [`session`]: the reader's loop from the ring to the listener, and the latency measure;
//! - [`bounded`]: a shorter lookahead: the offline network on a sliding window;
//! - [`listener`]: streaming features, noise drawn ahead, the pulsed generator, stamped frames;
//! - [`pulsed`]: the rewritten network pulsed by tract-pulse 0.23.10, one second a pulse, with its
//!   lookahead read from tract (264 frames, 8.80 s); its frames equal the same network's on the
//!   whole piece exactly, from the start to a lookahead before the end.
//!
//! The noise branch is not pulsed: tract-pulse 0.23.10 misstates the delay of its strided
//! transposed convolutions (the first reports 13 frames where its output is 1 late), which put
//! the noise codes out of step with the music codes by about 1e-2 of output. Noise is drawn ahead
//! from a seed anyway, so the branch runs on windows of noise that reach 3 s past the seconds
//! they give codes for, 30 s of codes at a time.
//!
//! [`GeneratorModel::load_pulsable`]: crate::inference::GeneratorModel::load_pulsable

pub mod bounded;
pub mod listener;
pub mod mic;
pub mod pulsable;
pub mod pulsed;
pub mod session;
pub mod source;

pub use bounded::BoundedListener;
pub use listener::{KeypointStream, Listener, StampedKeypoints, file_reference, median_p99};
pub use mic::{InputDevice, MicError, MicSource, input_devices};
pub use pulsable::{Rewrites, SplitGenerator, make_pulsable, split_noise_branch};
pub use pulsed::{CODES_BLOCK_S, NOISE_REACH_S, PulsedGenerator};
pub use session::{Resampled, latencies_s, listen_to};
pub use source::{FileSource, SampleReceiver, SourceStats};
