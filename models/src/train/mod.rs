//! Training on CPU with burn (paper section 4, Algorithm 1): the contrastive stage trains
//! M²S-Net, the generative stage trains the generator against the critic with the frozen
//! encoders. Runs are seeded, checkpointed and resumable, with a JSON-lines log.

mod augment;
mod beat_stage;
mod data;
mod gan_stage;
mod gradient_penalty;
mod m2snet_stage;
mod no_beat;
mod pairs;
mod report;
mod run;

pub use beat_stage::{
    BEAT_NETWORK_FILE, BEST_BEAT_NETWORK_FILE, BeatConfig, BeatPiece, BeatStep, HeldOut,
    MOST_NO_BEAT_BEATS_PER_MIN, evaluate_beats, load_beat_pieces, train_beat_network,
};
pub use data::{Batch, Pieces};
pub use gan_stage::{
    BEST_GENERATOR_FILE, CRITIC_FILE, GENERATOR_FILE, GanBatch, GanConfig, GanHeldOut, GanLosses,
    GanStep, GanTrainer, GanWeights, SHAPE_FILE, train_gan,
};
pub use gradient_penalty::{
    PENALTY_STEP, directional_slope, directional_slope_with_step, gradient_penalty,
};
pub use m2snet_stage::{
    M2SNET_FILE, M2SNetConfig, M2SNetLosses, M2SNetStep, M2SNetTrainer, binary_cross_entropy,
    train_m2snet,
};
pub use pairs::{
    HARD_GAP_S, Negatives, Pairs, SUPER_HARD_SHIFT_S, build_pairs, window_seconds_needed,
};
pub use report::{Curve, HELD_OUT_COUNTS, RunLog, draw_curves, read_log};
pub use run::{RunDir, RunError, RunState, read_json, write_json};

use std::path::{Path, PathBuf};

use crate::dataset::DatasetError;

/// Errors of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The options cannot work.
    #[error("{0}")]
    Config(String),
    /// The dataset cannot be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The run's folder cannot be used.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A checkpoint cannot be saved or loaded.
    #[error("{path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// burn's message.
        reason: String,
    },
    /// The frozen music encoder's kernels failed.
    #[error(transparent)]
    Encoder(#[from] crate::generator::FrozenEncoderError),
    /// The network produced NaN or infinity.
    #[error(
        "step {step}: the {what} is not finite ({value}); lower the learning rate or resume from the last checkpoint"
    )]
    Diverged {
        /// The step.
        step: usize,
        /// The quantity.
        what: &'static str,
        /// Its value.
        value: f32,
    },
}

impl TrainError {
    fn checkpoint(path: &Path, error: impl std::fmt::Display) -> Self {
        TrainError::Checkpoint {
            path: path.to_path_buf(),
            reason: error.to_string(),
        }
    }
}

/// Writes a network to `net_file` and its optimiser's state to `optim_file` in the run's folder.
fn save_trained<M: burn::module::Module + Clone>(
    run: &RunDir,
    net: &M,
    net_file: &str,
    optim: &burn::optim::ModuleOptimizer,
    optim_file: &str,
) -> Result<(), TrainError> {
    let path = run.file(net_file);
    net.clone()
        .save_file(&path)
        .map_err(|e| TrainError::checkpoint(&path, e))?;
    let path = run.file(optim_file);
    optim
        .save(&path)
        .map_err(|e| TrainError::checkpoint(&path, e))
}

/// The file of a run's held-out scores at its best checkpoint.
pub const BEST_FILE: &str = "best.json";

/// Writes the run's best network so far to `net_file` and its held-out scores to
/// [`BEST_FILE`].
fn save_best<M: burn::module::Module>(
    run: &RunDir,
    net: M,
    net_file: &str,
    scores: &impl serde::Serialize,
) -> Result<(), TrainError> {
    let path = run.file(net_file);
    net.save_file(&path)
        .map_err(|e| TrainError::checkpoint(&path, e))?;
    write_json(&run.file(BEST_FILE), scores)?;
    Ok(())
}

/// Reads back what [`save_trained`] wrote; `fresh` holds the optimiser's place while it loads.
fn load_trained<M: burn::module::Module + Clone>(
    run: &RunDir,
    net: &mut M,
    net_file: &str,
    optim: &mut burn::optim::ModuleOptimizer,
    optim_file: &str,
    fresh: burn::optim::ModuleOptimizer,
) -> Result<(), TrainError> {
    let path = run.file(net_file);
    *net = net
        .clone()
        .try_load_file(&path)
        .map_err(|e| TrainError::checkpoint(&path, e))?;
    let path = run.file(optim_file);
    *optim = std::mem::replace(optim, fresh)
        .load(&path)
        .map_err(|e| TrainError::checkpoint(&path, e))?;
    Ok(())
}

/// The seed of step `step` of a run seeded `seed`: every step draws afresh, so a resumed run
/// draws what the uninterrupted one would have.
pub fn step_seed(seed: u64, step: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (step as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9)
}
