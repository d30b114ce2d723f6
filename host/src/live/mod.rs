//! Live listening: the generator streamed along time.
//!
//! - [`pulsable`]: the ONNX graph rewritten so that tract-pulse can stream it (zero padding in
//!   place of reflect padding along time, padded average pools split into pad + pool). The
//!   rewritten network, run on a whole piece ([`GeneratorModel::load_pulsable`]), equals the
//!   official one within 1.3e-6 beyond its 8.8 s lookahead of either end;
//! - [`pulsed`]: the rewritten network pulsed by tract-pulse 0.23.10, one second a pulse, with its
//!   lookahead read from tract (265 frames, 8.83 s).
//!
//! Known gap: the pulsed network's output differs from the same network run on the whole
//! sequence by about 1e-2 throughout (also with constant mel input, and with zero noise), so
//! streamed keypoints do not yet equal offline ones. The rewrite is not the cause (see above);
//! the suspects are the strided operations' phase under pulsing (the stride-3 max pool on the
//! 90 Hz mel frames, the stride-30 transposed convolution of the noise). The test
//! `the_pulsed_generator_streams_the_offline_motion_on_interior_frames` (ignored) measures it.
//!
//! [`GeneratorModel::load_pulsable`]: crate::inference::GeneratorModel::load_pulsable

pub mod pulsable;
pub mod pulsed;

pub use pulsable::{Rewrites, make_pulsable};
pub use pulsed::PulsedGenerator;
