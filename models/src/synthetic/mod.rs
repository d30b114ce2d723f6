//! The project's synthetic dataset: procedurally composed pieces and real scores (MIDI with
//! their beats) rendered with a SoundFont, paired with a rule-based conductor that beats their
//! known beats, written in the
//! ConductorMotion100 layout (plus `beats.json` and the audio) so that the same training and
//! evaluation read it.

mod conductor;
mod dataset;
mod render;
mod score;
mod scores;

pub use conductor::{Style, conduct};
pub use dataset::{SyntheticError, SyntheticPlan, write_score_piece, write_synthetic_piece};
pub use render::{RenderError, Renderer, SYSTEM_SOUNDFONTS};
pub use score::{METRES, Metre, Note, Score, TEMPO_RANGE_BPM, compose, piecewise_linear};
pub use scores::{ScoreError, ScoreFile, render_score, score_files};
