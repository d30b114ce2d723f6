//! The contrastive stage: M²S-Net learns whether music and motion are in sync (paper eq. 1).
//!
//! Each step draws a batch of long windows, cuts two clips from each (easy negatives during the
//! first epoch, as the official training does, then the configured kind), and minimises the
//! binary cross-entropy of the four pairings' mean sync probabilities with Adam (PyTorch's
//! ε = 1e-8, not burn's default 1e-5).

use std::path::PathBuf;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Pieces;
use super::pairs::{Negatives, Pairs, build_pairs, window_seconds_needed};
use super::run::RunDir;
use super::{TrainError, load_trained, save_trained, step_seed};
use crate::m2snet::M2SNet;

/// What an M²S-Net run is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct M2SNetConfig {
    /// The datasets (ConductorMotion100 layout); their splits of the same name train together.
    #[serde(deserialize_with = "super::run::one_or_more_paths")]
    pub data: Vec<PathBuf>,
    /// The split trained on (`train`; `test` for the sync-error network).
    pub split: String,
    /// Training steps.
    pub steps: usize,
    /// Windows per batch (even: easy negatives pair the batch reversed).
    pub batch: usize,
    /// Window length, s (official: 30).
    pub window_s: usize,
    /// Clip length, s (official: 10).
    pub clip_s: usize,
    /// Adam's learning rate (official: 1e-3).
    pub learning_rate: f64,
    /// Negatives after the first epoch (official best: hard).
    pub negatives: Negatives,
    /// Seed of the weights and of every draw.
    pub seed: u64,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Make each window sound like another room and microphone (reverberation, colour, noise,
    /// gain; the beat network's augmentation).
    #[serde(default)]
    pub augment: bool,
}

/// What one step did.
#[derive(Debug, Clone, Serialize)]
pub struct M2SNetStep {
    /// Step number (from 1).
    pub step: usize,
    /// Steps in the run.
    pub steps: usize,
    /// The negatives drawn.
    pub negatives: Negatives,
    /// Its losses.
    #[serde(flatten)]
    pub losses: M2SNetLosses,
    /// Seconds this step took.
    pub seconds: f64,
}

/// The checkpoint of the M²S-Net in a run folder.
pub const M2SNET_FILE: &str = "m2snet.bpk";
/// Its optimiser's state.
const OPTIMIZER_FILE: &str = "m2snet.optim.bpk";

/// Binary cross-entropy of probabilities `p` against a constant `target` (0 or 1), mean over the
/// batch; log clamped as PyTorch's `BCELoss` does.
pub fn binary_cross_entropy(p: Tensor<1>, target: f32) -> Tensor<1> {
    let log = |t: Tensor<1>| t.log().clamp_min(-100.0);
    let one_minus = p.ones_like() - p.clone();
    (log(p) * (-target) + log(one_minus) * (target - 1.0)).mean()
}

/// Trains (or resumes) an M²S-Net; returns it in evaluation mode.
pub fn train_m2snet(
    config: &M2SNetConfig,
    run: &RunDir,
    resume_from: Option<usize>,
    report: &mut dyn FnMut(&M2SNetStep),
) -> Result<M2SNet, TrainError> {
    let needed = window_seconds_needed(config.negatives, config.clip_s);
    if (config.window_s as f64) < needed || config.clip_s == 0 {
        return Err(TrainError::Config(format!(
            "{} s windows are too short for {} s clips with {:?} negatives (need {needed} s)",
            config.window_s, config.clip_s, config.negatives
        )));
    }
    if config.batch < 2 || !config.batch.is_multiple_of(2) {
        return Err(TrainError::Config(format!(
            "the batch must be even and at least 2 (easy negatives pair it reversed), not {}",
            config.batch
        )));
    }
    let pieces = Pieces::load_all(&config.data, &config.split)?;
    if pieces.long_enough(config.window_s).is_empty() {
        return Err(TrainError::Config(format!(
            "no piece of split {} is {} s long",
            config.split, config.window_s
        )));
    }

    let device = Device::default().autodiff();
    device.seed(config.seed);
    let mut trainer = M2SNetTrainer::new(&device, config.learning_rate);
    let start = resume_from.unwrap_or(0);
    if start > 0 {
        trainer.load(run)?;
    }
    let steps_per_epoch = (pieces.mels.len() / config.batch).max(1);
    for step in start..config.steps {
        let began = std::time::Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, step));
        device.seed(step_seed(config.seed ^ 1, step));
        let negatives = if step < steps_per_epoch {
            Negatives::Easy
        } else {
            config.negatives
        };
        let batch = pieces
            .random_batch(
                &mut rng,
                config.batch,
                config.window_s,
                config.augment,
                &device,
            )
            .ok_or_else(|| TrainError::Config("no window long enough".into()))?;
        let pairs = build_pairs(&batch, negatives, config.window_s, config.clip_s, &mut rng);
        let losses = trainer.step(pairs).map_err(|value| TrainError::Diverged {
            step: step + 1,
            what: "M²S-Net loss",
            value,
        })?;
        let record = M2SNetStep {
            step: step + 1,
            steps: config.steps,
            negatives,
            losses,
            seconds: began.elapsed().as_secs_f64(),
        };
        run.log(&record)?;
        report(&record);
        if (step + 1) % config.checkpoint_every.max(1) == 0 || step + 1 == config.steps {
            trainer.save(run)?;
            run.save_state(step + 1)?;
        }
    }
    Ok(trainer.net.valid())
}

/// The losses of one M²S-Net step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct M2SNetLosses {
    /// The BCE of the four pairings.
    pub loss: f32,
    /// Frames classified right: in-sync above 0.5, out-of-sync below.
    pub accuracy: f32,
    /// Mean in-sync probability of positive pairs.
    pub positive: f32,
    /// Mean in-sync probability of negative pairs.
    pub negative: f32,
}

/// An M²S-Net and its optimiser: one training step at a time.
pub struct M2SNetTrainer {
    /// The network being trained.
    pub net: M2SNet,
    optim: ModuleOptimizer,
    learning_rate: f64,
}

impl M2SNetTrainer {
    /// A fresh network on `device` (an autodiff device) with Adam at `learning_rate`.
    pub fn new(device: &Device, learning_rate: f64) -> Self {
        Self {
            net: M2SNet::new(device),
            optim: AdamConfig::new().with_epsilon(1e-8).init(),
            learning_rate,
        }
    }

    /// One step on `pairs`: `(music₁, motion₁)` and `(music₂, motion₂)` in sync, the crossed
    /// pairings not. Returns the losses, or the loss when it is not finite (nothing updated).
    pub fn step(&mut self, pairs: Pairs) -> Result<M2SNetLosses, f32> {
        let (loss, losses) = self.loss(pairs);
        if !losses.loss.is_finite() {
            return Err(losses.loss);
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.net);
        self.net = self.optim.step(self.learning_rate, self.net.clone(), grads);
        Ok(losses)
    }

    /// The step's loss on `pairs` (to differentiate) and its figures.
    pub fn loss(&self, pairs: Pairs) -> (Tensor<1>, M2SNetLosses) {
        let net = &self.net;
        let music_1 = net.music_encoder.forward(pairs.first.mel);
        let music_2 = net.music_encoder.forward(pairs.second.mel);
        let moves_1 = net.motion_encoder.forward(pairs.first.motion);
        let moves_2 = net.motion_encoder.forward(pairs.second.motion);
        let p11 = net.fuse(music_1.clone(), moves_1.clone());
        let p12 = net.fuse(music_1, moves_2.clone());
        let p22 = net.fuse(music_2.clone(), moves_2);
        let p21 = net.fuse(music_2, moves_1);
        let mean = |p: &Tensor<2>| {
            let [n, _] = p.dims();
            p.clone().mean_dim(1).reshape([n])
        };
        let loss = binary_cross_entropy(mean(&p11), 1.0)
            + binary_cross_entropy(mean(&p12), 0.0)
            + binary_cross_entropy(mean(&p22), 1.0)
            + binary_cross_entropy(mean(&p21), 0.0);
        let accuracy = (p11.clone().greater_elem(0.5).float().mean()
            + p12.clone().lower_elem(0.5).float().mean())
            / 2.0;
        let losses = M2SNetLosses {
            loss: loss.clone().into_scalar(),
            accuracy: accuracy.into_scalar(),
            positive: ((p11.mean() + p22.mean()) / 2.0).into_scalar(),
            negative: ((p12.mean() + p21.mean()) / 2.0).into_scalar(),
        };
        (loss, losses)
    }

    /// Writes the network and the optimiser's state into the run's folder.
    pub fn save(&self, run: &RunDir) -> Result<(), TrainError> {
        save_trained(run, &self.net, M2SNET_FILE, &self.optim, OPTIMIZER_FILE)
    }

    /// Reads them back.
    pub fn load(&mut self, run: &RunDir) -> Result<(), TrainError> {
        let fresh = AdamConfig::new().init();
        let (net, optim) = (&mut self.net, &mut self.optim);
        load_trained(run, net, M2SNET_FILE, optim, OPTIMIZER_FILE, fresh)
    }
}
