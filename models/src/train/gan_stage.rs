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
use burn::optim::{GradientsParams, RmsPropConfig};
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Pieces;
use super::gradient_penalty::gradient_penalty;
use super::run::RunDir;
use super::{TrainError, step_seed};
use crate::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, NOISE_DIM};
use crate::dataset::{Split, windows};
use crate::discriminator::Discriminator;
use crate::generator::{Generator, MIN_SECONDS};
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
}

/// What one step did.
#[derive(Debug, Clone, Serialize)]
pub struct GanStep {
    /// Step number (from 1).
    pub step: usize,
    /// Steps in the run.
    pub steps: usize,
    /// The critic's loss at its last update (−D(real) + D(fake) + w·penalty).
    pub critic_loss: f32,
    /// The gradient penalty at the critic's last update.
    pub penalty: f32,
    /// Wasserstein distance estimate, D(real) − D(fake).
    pub w_distance: f32,
    /// The generator's adversarial loss, −D(fake).
    pub adversarial: f32,
    /// The sync loss, L1 of motion codes.
    pub sync: f32,
    /// SD of the generated motion (the paper's SD).
    pub sd_generated: f32,
    /// SD of the real motion.
    pub sd_real: f32,
    /// Seconds this step took.
    pub seconds: f64,
}

/// The generator's checkpoint in a run folder.
pub const GENERATOR_FILE: &str = "generator.bpk";
/// The critic's checkpoint in a run folder.
pub const CRITIC_FILE: &str = "critic.bpk";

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
    if config.window_s < MIN_SECONDS.max(3) {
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
    let motion_encoder: MotionEncoder = m2snet.motion_encoder.freeze();
    let mut generator = Generator::new(&device);
    generator.music_encoder = m2snet.music_encoder.freeze();
    let mut critic = Discriminator::new(&device);
    let rmsprop = || {
        RmsPropConfig::new()
            .with_alpha(0.99)
            .with_momentum(0.0)
            .with_epsilon(1e-8)
            .init()
    };
    let (mut optim_g, mut optim_d) = (rmsprop(), rmsprop());
    let start = resume_from.unwrap_or(0);
    if start > 0 {
        let path = run.file(GENERATOR_FILE);
        generator = generator
            .try_load_file(&path)
            .map_err(|e| TrainError::checkpoint(&path, e))?;
        let path = run.file(CRITIC_FILE);
        critic = critic
            .try_load_file(&path)
            .map_err(|e| TrainError::checkpoint(&path, e))?;
        let path = run.file("generator.optim.bpk");
        optim_g = optim_g
            .load(&path)
            .map_err(|e| TrainError::checkpoint(&path, e))?;
        let path = run.file("critic.optim.bpk");
        optim_d = optim_d
            .load(&path)
            .map_err(|e| TrainError::checkpoint(&path, e))?;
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
        let music = tensor3(gather(&encoded.music), n, MOTION_CODES);
        let real_moves = tensor3(gather(&encoded.moves), n, MOTION_CODES);
        let real = Tensor::<4>::from_data(
            TensorData::new(gather(&encoded.motion), [n, frames, 13, 2]),
            &device,
        );
        let noise = Tensor::<3>::random(
            [n, config.window_s, NOISE_DIM],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        let fake = generator.forward_codes(music, noise);

        let (mut critic_loss, mut penalty_value, mut w_distance) = (0.0f32, 0.0f32, 0.0f32);
        for _ in 0..config.critic_iterations {
            let on_real = critic.forward(real.clone()).mean();
            let on_fake = critic.forward(fake.clone().detach()).mean();
            let penalty = gradient_penalty(&critic, real.clone(), fake.clone());
            let loss = on_fake.clone() - on_real.clone() + penalty.clone() * config.penalty_weight;
            critic_loss = loss.clone().into_scalar();
            penalty_value = penalty.into_scalar();
            w_distance = (on_real - on_fake).into_scalar();
            if !critic_loss.is_finite() {
                return Err(TrainError::Diverged {
                    step: step + 1,
                    what: "critic loss",
                    value: critic_loss,
                });
            }
            let grads = GradientsParams::from_grads(loss.backward(), &critic);
            critic = optim_d.step(config.learning_rate, critic, grads);
        }

        let adversarial = critic.forward(fake.clone()).mean().neg();
        let sync = (motion_encoder.forward(fake.clone()) - real_moves)
            .abs()
            .mean();
        let loss =
            adversarial.clone() * config.adversarial_weight + sync.clone() * config.sync_weight;
        let record = GanStep {
            step: step + 1,
            steps: config.steps,
            critic_loss,
            penalty: penalty_value,
            w_distance,
            adversarial: adversarial.into_scalar(),
            sync: sync.into_scalar(),
            sd_generated: batch_sd(&fake.clone().detach()),
            sd_real: batch_sd(&real),
            seconds: 0.0,
        };
        if !record.sync.is_finite() || !record.adversarial.is_finite() {
            return Err(TrainError::Diverged {
                step: step + 1,
                what: "generator loss",
                value: record.sync + record.adversarial,
            });
        }
        let grads = GradientsParams::from_grads(loss.backward(), &generator);
        generator = optim_g.step(config.learning_rate, generator, grads);
        let record = GanStep {
            seconds: began.elapsed().as_secs_f64(),
            ..record
        };
        run.log(&record)?;
        report(&record);
        if (step + 1) % config.checkpoint_every.max(1) == 0 || step + 1 == config.steps {
            for (module_path, save) in [
                (
                    GENERATOR_FILE,
                    generator.clone().save_file(run.file(GENERATOR_FILE)),
                ),
                (CRITIC_FILE, critic.clone().save_file(run.file(CRITIC_FILE))),
                (
                    "generator.optim.bpk",
                    optim_g.save(run.file("generator.optim.bpk")),
                ),
                (
                    "critic.optim.bpk",
                    optim_d.save(run.file("critic.optim.bpk")),
                ),
            ] {
                save.map_err(|e| TrainError::checkpoint(&run.file(module_path), e))?;
            }
            run.save_state(step + 1)?;
        }
    }
    Ok((generator.valid(), critic.valid()))
}
