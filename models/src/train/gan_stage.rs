//! The generative stage: the generator learns to satisfy the critic (Wasserstein loss with the
//! gradient penalty) and the frozen motion encoder (sync loss), paper eq. 2–3.
//!
//! The music encoder comes from the trained M²S-Net and stays frozen in evaluation mode, so its
//! codes of every training window are computed once, as are the motion encoder's codes of the
//! real motion. Each step updates the critic `critic_iterations` times on one generated batch,
//! then the generator once; both with RMSprop as PyTorch defines it (no momentum, ε = 1e-8; burn's
//! defaults are momentum 0.9 and ε = 1e-5).

use std::path::PathBuf;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Pieces;
use super::gradient_penalty::gradient_penalty;
use super::run::{RunDir, write_json};
use super::{TrainError, load_trained, save_trained, step_seed};
use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, NOISE_DIM};
use crate::dataset::{Split, windows};
use crate::discriminator::Discriminator;
use crate::generator::{Generator, GeneratorShape, MIN_SECONDS};
use crate::m2snet::{M2SNet, MOTION_CODES, MotionEncoder};

/// What a GAN run is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GanConfig {
    /// The dataset.
    pub data: PathBuf,
    /// The split trained on.
    pub split: String,
    /// The trained M²S-Net (`m2snet.bpk` of a `train-m2snet` run).
    pub m2snet: PathBuf,
    /// Generator steps.
    pub steps: usize,
    /// Windows per batch (official: 20).
    pub batch: usize,
    /// Window length, s (official: 30).
    pub window_s: usize,
    /// Seconds between the starts of the training windows cut from each piece.
    pub stride_s: usize,
    /// Critic updates per generator update (official: 5).
    pub critic_iterations: usize,
    /// RMSprop's learning rate for both networks (official: 5e-4).
    pub learning_rate: f64,
    /// Weight of the adversarial loss (official: 1).
    pub adversarial_weight: f64,
    /// Weight of the sync loss (official: 0.05).
    pub sync_weight: f64,
    /// Weight of the gradient penalty (official: 10).
    pub penalty_weight: f64,
    /// Seed.
    pub seed: u64,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Train the streaming variant, whose pose decoder looks at most this many 30 Hz frames
    /// ahead; `None`: the official generator.
    #[serde(default)]
    pub lookahead_frames: Option<usize>,
}

/// What one step did.
#[derive(Debug, Clone, Serialize)]
pub struct GanStep {
    /// Step number (from 1).
    pub step: usize,
    /// Steps in the run.
    pub steps: usize,
    /// Its losses.
    #[serde(flatten)]
    pub losses: GanLosses,
    /// Seconds this step took.
    pub seconds: f64,
}

/// The generator's checkpoint in a run folder.
pub const GENERATOR_FILE: &str = "generator.bpk";
/// The critic's checkpoint in a run folder.
pub const CRITIC_FILE: &str = "critic.bpk";
/// The generator's shape ([`GeneratorShape`]) beside its checkpoint.
pub const SHAPE_FILE: &str = "generator.json";
const GENERATOR_OPTIMIZER: &str = "generator.optim.bpk";
const CRITIC_OPTIMIZER: &str = "critic.optim.bpk";

/// The training windows with the frozen encoders' codes.
struct EncodedWindows {
    /// `(T, 64)` music codes per window.
    music: Vec<Vec<f32>>,
    /// `(T, 64)` motion codes of the real motion per window.
    moves: Vec<Vec<f32>>,
    /// `(T, 13, 2)` real motion per window.
    motion: Vec<Vec<f32>>,
    /// 30 Hz frames per window.
    frames: usize,
}

fn encode_windows(
    pieces: &Pieces,
    net: &M2SNet,
    window_s: usize,
    stride_s: usize,
    device: &Device,
) -> EncodedWindows {
    let lengths: Vec<usize> = (0..pieces.motions.len())
        .map(|i| pieces.frames(i))
        .collect();
    let all = windows(&lengths, window_s, stride_s);
    let frames = window_s * MOTION_FRAME_HZ as usize;
    let mut encoded = EncodedWindows {
        music: Vec::new(),
        moves: Vec::new(),
        motion: Vec::new(),
        frames,
    };
    for chunk in all.chunks(8) {
        let picks: Vec<(usize, usize)> = chunk
            .iter()
            .map(|w| (w.piece, w.motion_frames().start))
            .collect();
        let batch = pieces.batch(&picks, frames, device);
        let music: Vec<f32> = to_vec(net.music_encoder.forward(batch.mel));
        let moves: Vec<f32> = to_vec(net.motion_encoder.forward(batch.motion.clone()));
        let motion: Vec<f32> = to_vec(batch.motion);
        let per = frames * MOTION_CODES;
        for k in 0..chunk.len() {
            encoded.music.push(music[k * per..(k + 1) * per].to_vec());
            encoded.moves.push(moves[k * per..(k + 1) * per].to_vec());
            let m = frames * MOTION_VALUES_PER_FRAME;
            encoded.motion.push(motion[k * m..(k + 1) * m].to_vec());
        }
    }
    encoded
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec()
        .unwrap_or_default()
}

/// The paper's SD of a `(N, T, 13, 2)` batch: standard deviation over time, averaged.
fn batch_sd(motion: &Tensor<4>) -> f32 {
    let [n, t, j, c] = motion.dims();
    let flat = motion.clone().reshape([n, t, j * c]);
    let mean = flat.clone().mean_dim(1);
    let var = (flat - mean).powi_scalar(2).sum_dim(1) / (t.saturating_sub(1).max(1) as f64);
    var.sqrt().mean().into_scalar()
}

/// Trains (or resumes) the generator and the critic; returns both in evaluation mode.
pub fn train_gan(
    config: &GanConfig,
    run: &RunDir,
    resume_from: Option<usize>,
    report: &mut dyn FnMut(&GanStep),
) -> Result<(Generator, Discriminator), TrainError> {
    if config.window_s < MIN_SECONDS {
        return Err(TrainError::Config(format!(
            "{} s windows are too short: the generator needs {MIN_SECONDS} s and the critic 2 s",
            config.window_s
        )));
    }
    if config.batch == 0 || config.critic_iterations == 0 {
        return Err(TrainError::Config(
            "batch and critic iterations must be at least 1".into(),
        ));
    }
    let split = Split::open(&config.data, &config.split)?;
    let pieces = Pieces::load(&split)?;

    let plain = Device::default();
    let load = |device: &Device| {
        M2SNet::new(device)
            .try_load_file(&config.m2snet)
            .map_err(|e| TrainError::checkpoint(&config.m2snet, e))
    };
    let frozen = load(&plain)?.valid();
    let encoded = encode_windows(
        &pieces,
        &frozen,
        config.window_s,
        config.stride_s.max(1),
        &plain,
    );
    if encoded.music.is_empty() {
        return Err(TrainError::Config(format!(
            "no piece of {} is {} s long",
            split.dir.display(),
            config.window_s
        )));
    }

    let device = Device::default().autodiff();
    device.seed(config.seed);
    let m2snet = load(&device)?;
    let shape = GeneratorShape {
        lookahead_frames: config.lookahead_frames,
    };
    write_json(&run.file(SHAPE_FILE), &shape)?;
    let mut trainer = GanTrainer::new(&device, m2snet, shape, GanWeights::of(config));
    let start = resume_from.unwrap_or(0);
    if start > 0 {
        trainer.load(run)?;
    }

    let frames = encoded.frames;
    let tensor3 = |rows: Vec<f32>, n: usize, width: usize| {
        Tensor::<3>::from_data(TensorData::new(rows, [n, frames, width]), &device)
    };
    for step in start..config.steps {
        let began = std::time::Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, step));
        device.seed(step_seed(config.seed ^ 1, step));
        let picks: Vec<usize> = (0..config.batch)
            .map(|_| rng.random_range(0..encoded.music.len()))
            .collect();
        let gather = |all: &[Vec<f32>]| -> Vec<f32> {
            picks.iter().flat_map(|&i| all[i].iter().copied()).collect()
        };
        let n = picks.len();
        let batch = GanBatch {
            music: tensor3(gather(&encoded.music), n, MOTION_CODES),
            real_moves: tensor3(gather(&encoded.moves), n, MOTION_CODES),
            real: Tensor::<4>::from_data(
                TensorData::new(gather(&encoded.motion), [n, frames, 13, 2]),
                &device,
            ),
            noise: Tensor::<3>::random(
                [n, config.window_s, NOISE_DIM],
                Distribution::Normal(0.0, 1.0),
                &device,
            ),
        };
        let losses = trainer
            .step(batch)
            .map_err(|(what, value)| TrainError::Diverged {
                step: step + 1,
                what,
                value,
            })?;
        let record = GanStep {
            step: step + 1,
            steps: config.steps,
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
    Ok((trainer.generator.valid(), trainer.critic.valid()))
}

/// The loss weights of the generative stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GanWeights {
    /// Critic updates per generator update.
    pub critic_iterations: usize,
    /// RMSprop's learning rate.
    pub learning_rate: f64,
    /// Weight of the adversarial loss.
    pub adversarial: f64,
    /// Weight of the sync loss.
    pub sync: f64,
    /// Weight of the gradient penalty.
    pub penalty: f64,
}

impl GanWeights {
    /// The weights of a run's configuration.
    pub fn of(config: &GanConfig) -> Self {
        Self {
            critic_iterations: config.critic_iterations,
            learning_rate: config.learning_rate,
            adversarial: config.adversarial_weight,
            sync: config.sync_weight,
            penalty: config.penalty_weight,
        }
    }
}

/// One batch of the generative stage.
#[derive(Debug, Clone)]
pub struct GanBatch {
    /// The frozen music encoder's codes `(N, T, 64)`.
    pub music: Tensor<3>,
    /// The frozen motion encoder's codes of the real motion `(N, T, 64)`.
    pub real_moves: Tensor<3>,
    /// The real motion `(N, T, 13, 2)`.
    pub real: Tensor<4>,
    /// Noise `(N, T / 30, 8)`.
    pub noise: Tensor<3>,
}

/// The losses of one generative step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GanLosses {
    /// The critic's loss at its last update (−D(real) + D(fake) + w·penalty).
    pub critic_loss: f32,
    /// The gradient penalty at its last update.
    pub penalty: f32,
    /// Wasserstein distance estimate at its last update, D(real) − D(fake).
    pub w_distance: f32,
    /// The generator's adversarial loss, −D(fake).
    pub adversarial: f32,
    /// The sync loss, L1 of motion codes.
    pub sync: f32,
    /// SD of the generated batch (the paper's SD).
    pub sd_generated: f32,
    /// SD of the real batch.
    pub sd_real: f32,
}

/// The generator, the critic, the frozen motion encoder and their optimisers.
pub struct GanTrainer {
    /// The generator being trained (its music encoder frozen).
    pub generator: Generator,
    /// The critic being trained.
    pub critic: Discriminator,
    motion_encoder: MotionEncoder,
    optim_g: ModuleOptimizer,
    optim_d: ModuleOptimizer,
    weights: GanWeights,
}

/// RMSprop as PyTorch defines it.
fn rmsprop() -> ModuleOptimizer {
    RmsPropConfig::new()
        .with_alpha(0.99)
        .with_momentum(0.0)
        .with_epsilon(1e-8)
        .init()
}

impl GanTrainer {
    /// A fresh generator of `shape` and critic on `device` (autodiff), with the encoders of
    /// `m2snet` frozen.
    pub fn new(
        device: &Device,
        m2snet: M2SNet,
        shape: GeneratorShape,
        weights: GanWeights,
    ) -> Self {
        let mut generator = Generator::with_shape(device, shape);
        generator.music_encoder = m2snet.music_encoder.freeze();
        Self {
            generator,
            critic: Discriminator::new(device),
            motion_encoder: m2snet.motion_encoder.freeze(),
            optim_g: rmsprop(),
            optim_d: rmsprop(),
            weights,
        }
    }

    /// One step: the critic `critic_iterations` times on one generated batch, then the
    /// generator once. Fails with the quantity that is not finite (nothing more updated).
    pub fn step(&mut self, batch: GanBatch) -> Result<GanLosses, (&'static str, f32)> {
        let w = self.weights;
        let fake = self.generator.forward_codes(batch.music, batch.noise);
        let real = batch.real;
        let (mut critic_loss, mut penalty_value, mut w_distance) = (0.0f32, 0.0f32, 0.0f32);
        for _ in 0..w.critic_iterations {
            let on_real = self.critic.forward(real.clone()).mean();
            let on_fake = self.critic.forward(fake.clone().detach()).mean();
            let penalty = gradient_penalty(&self.critic, real.clone(), fake.clone());
            let loss = on_fake.clone() - on_real.clone() + penalty.clone() * w.penalty;
            critic_loss = loss.clone().into_scalar();
            penalty_value = penalty.into_scalar();
            w_distance = (on_real - on_fake).into_scalar();
            if !critic_loss.is_finite() {
                return Err(("critic loss", critic_loss));
            }
            let grads = GradientsParams::from_grads(loss.backward(), &self.critic);
            self.critic = self
                .optim_d
                .step(w.learning_rate, self.critic.clone(), grads);
        }
        let adversarial = self.critic.forward(fake.clone()).mean().neg();
        let sync = (self.motion_encoder.forward(fake.clone()) - batch.real_moves)
            .abs()
            .mean();
        let loss = adversarial.clone() * w.adversarial + sync.clone() * w.sync;
        let losses = GanLosses {
            critic_loss,
            penalty: penalty_value,
            w_distance,
            adversarial: adversarial.into_scalar(),
            sync: sync.into_scalar(),
            sd_generated: batch_sd(&fake.clone().detach()),
            sd_real: batch_sd(&real),
        };
        if !(losses.sync + losses.adversarial).is_finite() {
            return Err(("generator loss", losses.sync + losses.adversarial));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.generator);
        self.generator = self
            .optim_g
            .step(w.learning_rate, self.generator.clone(), grads);
        Ok(losses)
    }

    /// Writes the networks and the optimisers' states into the run's folder.
    pub fn save(&self, run: &RunDir) -> Result<(), TrainError> {
        save_trained(
            run,
            &self.generator,
            GENERATOR_FILE,
            &self.optim_g,
            GENERATOR_OPTIMIZER,
        )?;
        save_trained(
            run,
            &self.critic,
            CRITIC_FILE,
            &self.optim_d,
            CRITIC_OPTIMIZER,
        )
    }

    /// Reads them back.
    pub fn load(&mut self, run: &RunDir) -> Result<(), TrainError> {
        let (generator, optim_g) = (&mut self.generator, &mut self.optim_g);
        load_trained(
            run,
            generator,
            GENERATOR_FILE,
            optim_g,
            GENERATOR_OPTIMIZER,
            rmsprop(),
        )?;
        let (critic, optim_d) = (&mut self.critic, &mut self.optim_d);
        load_trained(
            run,
            critic,
            CRITIC_FILE,
            optim_d,
            CRITIC_OPTIMIZER,
            rmsprop(),
        )
    }
}
