//! The generative stage: the generator learns to satisfy the critic (Wasserstein loss with the
//! gradient penalty) and the frozen motion encoder (sync loss), paper eq. 2–3.
//!
//! The music encoder comes from the trained M²S-Net and stays frozen in evaluation mode; each
//! step encodes its batch's windows (the music, optionally made to sound like another room, and
//! the real motion) with the frozen encoders, so that hours of music need no precomputed codes.
//! Each step updates the critic `critic_iterations` times on one generated batch, then the
//! generator once; both with RMSprop as PyTorch defines it (no momentum, ε = 1e-8; burn's
//! defaults are momentum 0.9 and ε = 1e-5). Every `eval_every` steps the generator conducts the
//! held-out pieces whole; their beat F (± 70 ms) picks the best checkpoint
//! (`generator.best.bpk`).

use std::path::PathBuf;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Pieces;
use super::gradient_penalty::{penalty_of_scores, penalty_probes};
use super::run::{RunDir, read_json, write_json};
use super::{BEST_FILE, TrainError, load_trained, save_best, save_trained, step_seed};
use crate::contract::{MOTION_FRAME_HZ, NOISE_DIM};
use crate::dataset::{Split, Window, windows};
use crate::discriminator::Discriminator;
use crate::evaluate::{EvaluationError, Judges, evaluate};
use crate::generator::{
    FrozenEncoderError, FrozenMusicEncoder, Generator, GeneratorShape, MIN_SECONDS,
};
use crate::kernels::residual_conv::Unsupported;
use crate::m2snet::{M2SNet, MotionEncoder};

/// What a GAN run is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GanConfig {
    /// The datasets; their splits of the same name train together.
    #[serde(deserialize_with = "super::run::one_or_more_paths")]
    pub data: Vec<PathBuf>,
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
    /// Make each window's music sound like another room and microphone (reverberation, colour,
    /// noise, gain; the beat network's augmentation).
    #[serde(default)]
    pub augment: bool,
    /// The held-out split the generator conducts every `eval_every` steps.
    #[serde(default = "default_eval_split")]
    pub eval_split: String,
    /// Steps between held-out evaluations (0: none).
    #[serde(default)]
    pub eval_every: usize,
    /// The held-out pieces are conducted in windows of this many seconds (as
    /// `conductor-train eval --window-s`).
    #[serde(default = "default_eval_window_s")]
    pub eval_window_s: usize,
}

fn default_eval_split() -> String {
    "val".into()
}

fn default_eval_window_s() -> usize {
    30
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
    /// How the generator conducts the held-out pieces, on evaluation steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out: Option<GanHeldOut>,
}

/// How the generator conducts the held-out pieces: its right hand's strokes against their
/// beats, whole pieces window by window (as `conductor-train eval` measures them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GanHeldOut {
    /// Mean F-measure (± 70 ms) of the ictus against the beats.
    pub beat_f: f64,
    /// Median tempo ratio (1: one stroke per beat).
    pub tempo_ratio: Option<f64>,
    /// SD of the generated motion against the real one's, %.
    pub sdp: f64,
    /// Pieces conducted.
    pub pieces: usize,
}

/// The generator's checkpoint in a run folder.
pub const GENERATOR_FILE: &str = "generator.bpk";
/// The critic's checkpoint in a run folder.
pub const CRITIC_FILE: &str = "critic.bpk";
/// The generator's shape ([`GeneratorShape`]) beside its checkpoint.
pub const SHAPE_FILE: &str = "generator.json";
/// The best generator so far by held-out beat F.
pub const BEST_GENERATOR_FILE: &str = "generator.best.bpk";
const GENERATOR_OPTIMIZER: &str = "generator.optim.bpk";
const CRITIC_OPTIMIZER: &str = "critic.optim.bpk";

/// The frozen encoders of a run: M²S-Net's, and its music encoder packed for the direct 3×3
/// kernel where the CPU has one (the same codes up to summation order, in about half burn's
/// time; elsewhere burn's forward).
struct FrozenEncoders {
    net: M2SNet,
    music: Option<FrozenMusicEncoder>,
}

impl FrozenEncoders {
    fn new(net: M2SNet) -> Result<Self, TrainError> {
        let music = match FrozenMusicEncoder::new(&net.music_encoder) {
            Ok(music) => Some(music),
            Err(FrozenEncoderError::Unsupported(Unsupported::NoSimd)) => None,
            Err(other) => return Err(other.into()),
        };
        Ok(Self { net, music })
    }

    /// Music codes `(N, T30, 64)` of `(N, T, 128)` mel windows.
    fn music_codes(&self, mel: Tensor<3>) -> Result<TensorData, TrainError> {
        let Some(kernel) = &self.music else {
            return Ok(self.net.music_encoder.forward(mel).into_data());
        };
        let [n, frames, _] = mel.dims();
        let values = mel
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| FrozenEncoderError::Input(format!("mel windows: {e:?}")))?;
        let (codes, frames_out) = kernel.encode(&values, n, frames)?;
        let channels = codes.len() / (n * frames_out).max(1);
        Ok(TensorData::new(codes, [n, frames_out, channels]))
    }
}

/// One batch's windows encoded by the frozen encoders, as the generator's step takes them.
fn encode_batch(
    pieces: &Pieces,
    picks: &[&Window],
    frames: usize,
    room: Option<&mut ChaCha8Rng>,
    frozen: &FrozenEncoders,
    device: &Device,
    on: &Device,
) -> Result<(Tensor<3>, Tensor<3>, Tensor<4>), TrainError> {
    let starts: Vec<(usize, usize)> = picks
        .iter()
        .map(|w| (w.piece, w.motion_frames().start))
        .collect();
    let batch = pieces.batch(&starts, frames, room, device);
    let music = frozen.music_codes(batch.mel)?;
    let moves = frozen
        .net
        .motion_encoder
        .forward(batch.motion.clone())
        .into_data();
    Ok((
        Tensor::from_data(music, on),
        Tensor::from_data(moves, on),
        Tensor::from_data(batch.motion.into_data(), on),
    ))
}

/// Conducts every held-out piece of the run's evaluation split and scores it.
fn evaluate_held_out(
    generator: &Generator,
    config: &GanConfig,
    device: &Device,
) -> Result<Option<GanHeldOut>, TrainError> {
    let (mut f, mut sd, mut sd_truth, mut pieces) = (0.0, 0.0, 0.0, 0usize);
    let mut tempo = Vec::new();
    let judges = Judges {
        sync: None,
        critic: None,
    };
    let name = &config.eval_split;
    for root in config.data.iter().filter(|r| r.join(name).is_dir()) {
        let split = Split::open(root, name)?;
        let window_s = config.eval_window_s;
        let report = match evaluate(generator, &split, window_s, config.seed, &judges, device) {
            Ok(report) => report,
            Err(EvaluationError::NoWindow { .. }) => continue,
            Err(e) => return Err(TrainError::Config(format!("held-out evaluation: {e}"))),
        };
        sd += report.metrics.sd * report.windows as f64;
        sd_truth += report.metrics.sd_truth * report.windows as f64;
        if let Some(beats) = report.beat_alignment {
            f += beats.f_measure * beats.pieces as f64;
            pieces += beats.pieces;
            tempo.extend(beats.tempo_ratio);
        }
    }
    if pieces == 0 {
        return Ok(None);
    }
    tempo.sort_by(f64::total_cmp);
    Ok(Some(GanHeldOut {
        beat_f: f / pieces as f64,
        tempo_ratio: tempo.get(tempo.len() / 2).copied(),
        sdp: 100.0 * sd / sd_truth.max(f64::MIN_POSITIVE),
        pieces,
    }))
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
    let pieces = Pieces::load_all(&config.data, &config.split)?;
    let lengths: Vec<usize> = (0..pieces.motions.len())
        .map(|i| pieces.frames(i))
        .collect();
    let all = windows(&lengths, config.window_s, config.stride_s.max(1));
    if all.is_empty() {
        return Err(TrainError::Config(format!(
            "no piece of split {} is {} s long",
            config.split, config.window_s
        )));
    }
    let plain = Device::default();
    let load = |device: &Device| {
        M2SNet::new(device)
            .try_load_file(&config.m2snet)
            .map_err(|e| TrainError::checkpoint(&config.m2snet, e))
    };
    let frozen = FrozenEncoders::new(load(&plain)?.valid())?;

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

    let mut best: Option<GanHeldOut> = read_json(&run.file(BEST_FILE)).ok();
    let frames = config.window_s * MOTION_FRAME_HZ as usize;
    for step in start..config.steps {
        let began = std::time::Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, step));
        device.seed(step_seed(config.seed ^ 1, step));
        let picks: Vec<&Window> = (0..config.batch)
            .map(|_| &all[rng.random_range(0..all.len())])
            .collect();
        let room = config.augment.then_some(&mut rng);
        let (music, real_moves, real) =
            encode_batch(&pieces, &picks, frames, room, &frozen, &plain, &device)?;
        let batch = GanBatch {
            music,
            real_moves,
            real,
            noise: Tensor::<3>::random(
                [picks.len(), config.window_s, NOISE_DIM],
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
        let done = step + 1;
        let held_out = if config.eval_every > 0
            && (done.is_multiple_of(config.eval_every) || done == config.steps)
        {
            let generator = trainer.generator.valid();
            evaluate_held_out(&generator, config, &plain)?
        } else {
            None
        };
        let record = GanStep {
            step: done,
            steps: config.steps,
            losses,
            seconds: began.elapsed().as_secs_f64(),
            held_out,
        };
        run.log(&record)?;
        report(&record);
        if let Some(scores) = held_out
            && best.is_none_or(|b| scores.beat_f > b.beat_f)
        {
            best = Some(scores);
            save_best(run, trainer.generator.valid(), BEST_GENERATOR_FILE, &scores)?;
        }
        if done % config.checkpoint_every.max(1) == 0 || done == config.steps {
            trainer.save(run)?;
            run.save_state(done)?;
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

/// The critic's objective's terms: its mean score on `real` and on `fake` (detached), and the
/// gradient penalty between them. The real, generated and penalty windows are scored as one
/// batch: the critic scores each window on its own, and one pass over 4N windows costs less than
/// four over N.
fn critic_terms(critic: &Discriminator, real: Tensor<4>, fake: Tensor<4>) -> [Tensor<1>; 3] {
    let [plus, minus] = penalty_probes(critic, real.clone(), fake.clone());
    let n = real.dims()[0];
    let scores = critic.forward(Tensor::cat(vec![real, fake.detach(), plus, minus], 0));
    let part = |k: usize| scores.clone().slice(k * n..(k + 1) * n);
    [
        part(0).mean(),
        part(1).mean(),
        penalty_of_scores(part(2), part(3)),
    ]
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
            let [on_real, on_fake, penalty] =
                critic_terms(&self.critic, real.clone(), fake.clone());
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
        // The critic is not trained here: only the gradient through it to the motion is wanted.
        let critic = self.critic.with_fixed_weights();
        let adversarial = critic.forward(fake.clone()).mean().neg();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::gradient_penalty::gradient_penalty;

    /// The batched terms equal the critic's three separate passes (and the penalty's own), in
    /// value and in every convolution's weight gradient, from the same random mixing: the
    /// scores' to 1e-5, the penalty's to 1e-2 (its directional difference divides the two
    /// passes' difference by 2h = 2e-3, so an order of summation moves it by ~1e-3).
    #[test]
    fn the_batched_critic_terms_equal_separate_passes() {
        let device = Device::default().autodiff();
        let critic = Discriminator::new(&device);
        let uniform = Distribution::Uniform(0.0, 1.0);
        let real = Tensor::<4>::random([3, 90, 13, 2], uniform, &device);
        let fake = Tensor::<4>::random([3, 90, 13, 2], uniform, &device);
        // burn backpropagates a graph once: each objective recomputes its terms.
        let batched = || {
            device.seed(3);
            critic_terms(&critic, real.clone(), fake.clone())
        };
        let separate = || {
            device.seed(3);
            [
                critic.forward(real.clone()).mean(),
                critic.forward(fake.clone().detach()).mean(),
                gradient_penalty(&critic, real.clone(), fake.clone()),
            ]
        };
        let weights = |loss: Tensor<1>| -> Vec<Vec<f32>> {
            let grads = loss.backward();
            let convs = critic.spatial.convs.iter().chain(&critic.joints.convs);
            convs
                .map(|c| {
                    let grad = c.weight.val().grad(&grads).unwrap();
                    grad.into_data().try_to_vec().unwrap()
                })
                .collect()
        };
        let scores = |[on_real, on_fake, _]: &[Tensor<1>; 3]| on_fake.clone() - on_real.clone();
        let penalty = |terms: &[Tensor<1>; 3]| terms[2].clone();
        for (what, objective, tolerance) in [
            (
                "scores",
                &scores as &dyn Fn(&[Tensor<1>; 3]) -> Tensor<1>,
                1e-5,
            ),
            ("penalty", &penalty, 1e-2),
        ] {
            let (a, b) = (objective(&batched()), objective(&separate()));
            let (va, vb): (f32, f32) = (a.clone().into_scalar(), b.clone().into_scalar());
            assert!(
                (va - vb).abs() <= 1e-5 * vb.abs().max(1.0),
                "{what}: {va} against {vb}"
            );
            for (i, (a, b)) in weights(a).iter().zip(&weights(b)).enumerate() {
                let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                let worst = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f32, f32::max);
                assert!(
                    scale > 0.0 && worst <= tolerance * scale,
                    "{what}, convolution {i}: differs by {worst} of {scale}"
                );
            }
        }
    }
}
