//! Training the beat network: every piece with known beats (the synthetic dataset and the
//! rendered real scores), cut into windows, made to sound like other rooms and microphones,
//! and scored by how well the trackers follow the held-out split.
//!
//! Augmentation works on the features themselves (levels in dB below the reference), so that
//! one rendered piece serves many conditions: a tempo stretch (the frames resampled, the beats
//! moved alike), slower attacks (each band's rise smoothed, its fall kept), reverberation (each
//! band's power smeared by an exponential tail), a microphone's and a room's colour (a tilt and
//! a bump across the bands), background noise and a gain. The targets are Böck's: 1 on a beat's
//! frame, ½ on the frames either side; the loss is the binary cross-entropy of the beat and
//! (half weighted) the downbeat. Adam.
//!
//! A share of the windows (`no_beat_share`) is sound with no beat at all (noise, hum, held
//! chords: [`super::no_beat`]), every target 0.
//!
//! Every `eval_every` steps the network runs over each held-out piece whole and the causal and
//! offline trackers follow its activations; the mean of their F-measures (± 70 ms) picks the
//! best checkpoint (`beat_network.best.bpk`), among those whose trackers find at most
//! [`MOST_NO_BEAT_BEATS_PER_MIN`] beats a minute in held-out sound with no beat.

use std::path::PathBuf;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::augment::{self, FEATURE_RANGE_DB};
use super::no_beat::{NO_BEAT_CLIP_S, no_beat_pieces};
use super::run::{RunDir, read_json};
use super::{BEST_FILE, TrainError, load_trained, save_best, save_trained, step_seed};
use crate::beat_network::{BEAT_OUTPUTS, BeatNetwork, CHANNELS, OUTPUTS, WIDTHS, widened};
use crate::beats::tempo::{self, TEMPO_BINS};
use crate::beats::{self, Activation, Evidence, StateSpace};
use crate::contract::{MEL_FRAME_HZ, N_MELS};
use crate::dataset::Split;
use crate::metrics::align_ictus;

/// The network's checkpoint in a run folder.
pub const BEAT_NETWORK_FILE: &str = "beat_network.bpk";
/// The best network so far by held-out F.
pub const BEST_BEAT_NETWORK_FILE: &str = "beat_network.best.bpk";
/// Its optimiser's state.
const OPTIMIZER_FILE: &str = "beat_network.optim.bpk";
/// The weight of the downbeat's loss beside the beat's.
const DOWNBEAT_WEIGHT: f32 = 0.5;
/// The tempo belief's cross-entropy weighed against the beat's.
const TEMPO_LOSS_WEIGHT: f32 = 0.2;
/// Clips of sound with no beat trained on, and held out (other draws).
const NO_BEAT_CLIPS: usize = 32;
const HELD_OUT_NO_BEAT_CLIPS: usize = 8;
/// A checkpoint whose trackers find more beats than this a minute (online and offline
/// together) in the held-out sound with no beat is never the best: a conductor that beats
/// to a fan is worse than one a little less sure of the music.
pub const MOST_NO_BEAT_BEATS_PER_MIN: f64 = 5.0;

/// What a beat-network run is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeatConfig {
    /// Datasets (ConductorMotion100 layout) whose pieces have `beats.json`.
    pub data: Vec<PathBuf>,
    /// The split trained on.
    pub split: String,
    /// The held-out split evaluated on.
    pub eval_split: String,
    /// Training steps.
    pub steps: usize,
    /// Windows per batch.
    pub batch: usize,
    /// Window length, s.
    pub window_s: f64,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Seed of the weights and of every draw.
    pub seed: u64,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Steps between held-out evaluations.
    pub eval_every: usize,
    /// Weights to start from (a beat network's module file, such as an earlier run's best)
    /// instead of random ones; the optimiser starts afresh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// The share of windows (0–1) that are sound with no beat, every target 0. Runs written
    /// before it existed had none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub no_beat_share: f64,
    /// The network's hidden channels. An `init` network of fewer is widened to them
    /// ([`widened`]); runs written before it existed had [`CHANNELS`].
    #[serde(
        default = "default_channels",
        skip_serializing_if = "is_default_channels"
    )]
    pub channels: usize,
    /// Frames (90 Hz) of music after a beat that the network hears before it is asked about
    /// that beat: its activation for frame `t` comes out at frame `t + lookahead_frames`. 0 (the
    /// default, and every run written before it existed) is the causal network of the live
    /// path; more makes a network for whole files, which knows what follows each beat.
    #[serde(default, skip_serializing_if = "is_no_lookahead")]
    pub lookahead_frames: usize,
}

fn is_zero(share: &f64) -> bool {
    *share == 0.0
}

fn is_no_lookahead(frames: &usize) -> bool {
    *frames == 0
}

fn default_channels() -> usize {
    CHANNELS
}

fn is_default_channels(channels: &usize) -> bool {
    *channels == CHANNELS
}

/// A piece's features and beats, in memory.
#[derive(Debug, Clone)]
pub struct BeatPiece {
    /// `(T, 128)` features, flat.
    pub mel: Vec<f32>,
    /// Beats, s.
    pub beats: Vec<f64>,
    /// Downbeats, s.
    pub downbeats: Vec<f64>,
}

impl BeatPiece {
    fn frames(&self) -> usize {
        self.mel.len() / N_MELS
    }
}

/// Every piece of `split` in each of `roots` that has beats (a root without that split adds
/// none).
pub fn load_beat_pieces(roots: &[PathBuf], split: &str) -> Result<Vec<BeatPiece>, TrainError> {
    let mut pieces = Vec::new();
    for root in roots.iter().filter(|r| r.join(split).is_dir()) {
        let split = Split::open(root, split)?;
        for i in 0..split.pieces.len() {
            let piece = split.piece(i)?;
            if let Some(beats) = piece.beats {
                pieces.push(BeatPiece {
                    mel: piece.mel.as_flat().to_vec(),
                    beats: beats.beats,
                    downbeats: beats.downbeats,
                });
            }
        }
    }
    Ok(pieces)
}

/// One step's record in the run's log.
#[derive(Debug, Clone, Serialize)]
pub struct BeatStep {
    /// Step number (from 1).
    pub step: usize,
    /// Steps in the run.
    pub steps: usize,
    /// The step's loss.
    pub loss: f32,
    /// Seconds the step took.
    pub seconds: f64,
    /// The held-out scores, on evaluation steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
}

/// How well the trackers follow the held-out pieces on the network's activations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// Mean F-measure (± 70 ms) of the causal tracker.
    pub online_f: f64,
    /// Mean F-measure of the offline tracker.
    pub offline_f: f64,
    /// Mean binary cross-entropy of the beat activation.
    pub loss: f64,
    /// Beats a minute the causal and offline trackers found, together, in held-out sound with
    /// no beat (noise, hum, held chords). Scores written before it was measured read 0.
    #[serde(default)]
    pub no_beat_beats_per_min: f64,
    /// The share of pieces the offline tracker follows at their tempo (tempo ratio 0.95–1.05:
    /// one beat per beat, not two or one and a half). Scores written before it was measured
    /// read 0.
    #[serde(default)]
    pub offline_at_tempo: f64,
}

impl HeldOut {
    /// What picks the best checkpoint: the mean F, or nothing for one that beats in noise.
    fn score(&self) -> Option<f64> {
        (self.no_beat_beats_per_min <= MOST_NO_BEAT_BEATS_PER_MIN)
            .then_some(0.5 * (self.online_f + self.offline_f))
    }
}

/// Trains (or resumes) a beat network; returns the best one by held-out F.
pub fn train_beat_network(
    config: &BeatConfig,
    run: &RunDir,
    resume_from: Option<usize>,
    report: &mut dyn FnMut(&BeatStep),
) -> Result<BeatNetwork, TrainError> {
    let window = (config.window_s * f64::from(MEL_FRAME_HZ)).round() as usize;
    if window < 2 * MEL_FRAME_HZ as usize || config.batch == 0 {
        return Err(TrainError::Config(format!(
            "windows of {} s and batches of {} cannot train (at least 2 s and 1)",
            config.window_s, config.batch
        )));
    }
    // What the configuration alone rules out is refused before any piece is read.
    if !WIDTHS.contains(&config.channels) {
        return Err(TrainError::Config(format!(
            "a network of {} channels cannot be trained (one of {WIDTHS:?})",
            config.channels
        )));
    }
    if !(0.0..1.0).contains(&config.no_beat_share) {
        return Err(TrainError::Config(format!(
            "a share of {} of the windows with no beat cannot train (0 to below 1)",
            config.no_beat_share
        )));
    }
    if config.window_s * 1.25 >= NO_BEAT_CLIP_S && config.no_beat_share > 0.0 {
        return Err(TrainError::Config(format!(
            "windows of {} s are too long for the {NO_BEAT_CLIP_S} s clips with no beat",
            config.window_s
        )));
    }
    let train = load_beat_pieces(&config.data, &config.split)?;
    let held_out = load_beat_pieces(&config.data, &config.eval_split)?;
    // A stretch makes a window of up to 1.25× its length from the piece.
    let usable: Vec<usize> = (0..train.len())
        .filter(|&i| train[i].frames() > window * 5 / 4 + 1)
        .collect();
    if usable.is_empty() {
        return Err(TrainError::Config(format!(
            "no piece with beats in split {} is longer than {:.1} s",
            config.split,
            config.window_s * 1.25
        )));
    }
    let no_beat_error = |e| TrainError::Config(format!("rendering sound with no beat: {e}"));
    // Rendered only for a run that trains on them; every run is measured on the held-out ones.
    let no_beat = if config.no_beat_share > 0.0 {
        no_beat_pieces(NO_BEAT_CLIPS, config.seed).map_err(no_beat_error)?
    } else {
        Vec::new()
    };
    let held_out_no_beat =
        no_beat_pieces(HELD_OUT_NO_BEAT_CLIPS, !config.seed).map_err(no_beat_error)?;
    let device = Device::default().autodiff();
    device.seed(config.seed);
    let mut trainer = BeatTrainer::new(&device, config.learning_rate, config.channels);
    let start = resume_from.unwrap_or(0);
    if start > 0 {
        trainer.load(run)?;
    } else if let Some(init) = &config.init {
        trainer.net = load_init(init, config.channels, &device)?;
    }
    let mut best: Option<HeldOut> = read_json(&run.file(BEST_FILE)).ok();
    for step in start..config.steps {
        let began = std::time::Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed(config.seed, step));
        device.seed(step_seed(config.seed ^ 1, step));
        let windows: Vec<Window> = (0..config.batch)
            .map(|_| {
                // No draw for a run without such windows, so that its draws stay as they were.
                let piece = if config.no_beat_share > 0.0 && rng.random_bool(config.no_beat_share) {
                    &no_beat[rng.random_range(0..no_beat.len())]
                } else {
                    &train[usable[rng.random_range(0..usable.len())]]
                };
                Window::draw(piece, window, config.lookahead_frames, &mut rng)
            })
            .collect();
        let loss = trainer
            .step(&windows, &device)
            .map_err(|value| TrainError::Diverged {
                step: step + 1,
                what: "beat loss",
                value,
            })?;
        let done = step + 1;
        let evaluate =
            !held_out.is_empty() && (done % config.eval_every.max(1) == 0 || done == config.steps);
        let scores = evaluate.then(|| {
            let net = trainer.net.valid();
            evaluate_beats(&net, config.lookahead_frames, &held_out, &held_out_no_beat)
        });
        let record = BeatStep {
            step: done,
            steps: config.steps,
            loss,
            seconds: began.elapsed().as_secs_f64(),
            held_out: scores,
        };
        run.log(&record)?;
        report(&record);
        if let Some(scores) = scores
            && let Some(score) = scores.score()
            && best.and_then(|b| b.score()).is_none_or(|b| score > b)
        {
            best = Some(scores);
            save_best(run, trainer.net.valid(), BEST_BEAT_NETWORK_FILE, &scores)?;
        }
        if done % config.checkpoint_every.max(1) == 0 || done == config.steps {
            trainer.save(run)?;
            run.save_state(done)?;
        }
    }
    let best_path = run.file(BEST_BEAT_NETWORK_FILE);
    if best_path.is_file() {
        BeatNetwork::with_channels(config.channels, &Device::default())
            .try_load_file(&best_path)
            .map_err(|e| TrainError::checkpoint(&best_path, e))
    } else {
        Ok(trainer.net.valid())
    }
}

/// The network in `init`, widened to `channels` if it has fewer. A network saved before the
/// tempo output was added loads too: its tempo head has fresh weights (every tensor of `init`
/// must still land in the network, so another network's file is refused).
fn load_init(
    init: &std::path::Path,
    channels: usize,
    device: &Device,
) -> Result<BeatNetwork, TrainError> {
    let net =
        BeatNetwork::load_file(init, true, device).map_err(|e| TrainError::checkpoint(init, e))?;
    if net.channels() == channels {
        return Ok(net);
    }
    widened(&net, channels, device)
        .map_err(|e| TrainError::Config(format!("{}: {e}", init.display())))
}

/// `net`'s activations over `piece` whole, each frame's read `lookahead` frames after it (the
/// piece followed by that much silence, so that its last beats are heard too).
fn activations(net: &BeatNetwork, lookahead: usize, piece: &BeatPiece) -> Vec<Activation> {
    let frames = piece.frames();
    let mut mel = piece.mel.clone();
    mel.resize((frames + lookahead) * N_MELS, 0.0);
    let mel = Tensor::<3>::from_data(
        TensorData::new(mel, [1, frames + lookahead, N_MELS]),
        &Device::default(),
    );
    let out = net
        .forward(mel)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_default();
    (0..frames)
        .map(|t| {
            let at = t + lookahead;
            let o = out.get(OUTPUTS * at..OUTPUTS * (at + 1)).unwrap_or(&[]);
            Activation::from_network(
                o.first().copied().unwrap_or(0.0),
                o.get(1).copied().unwrap_or(0.0),
                o.get(BEAT_OUTPUTS..).unwrap_or(&[]),
                &piece.mel[t * N_MELS..(t + 1) * N_MELS],
            )
        })
        .collect()
}

/// Runs `net` (hearing `lookahead` frames past each beat: [`BeatConfig::lookahead_frames`])
/// over each piece whole and scores the trackers on its activations, and counts the beats they
/// find in `without_beat` (sound with no beat).
pub fn evaluate_beats(
    net: &BeatNetwork,
    lookahead: usize,
    pieces: &[BeatPiece],
    without_beat: &[BeatPiece],
) -> HeldOut {
    let space = StateSpace::with_evidence(Evidence::Network);
    let (mut false_beats, mut minutes) = (0usize, 0.0);
    for piece in without_beat {
        let activations = activations(net, lookahead, piece);
        let (online, _) = beats::track_online_activations(&activations, &space);
        let offline = beats::track_offline_activations(&activations, &space);
        false_beats += online.beats.len() + offline.beats.len();
        minutes += piece.frames() as f64 / f64::from(MEL_FRAME_HZ) / 60.0;
    }
    let (mut online, mut offline, mut loss, mut at_tempo) = (0.0, 0.0, 0.0, 0.0);
    for piece in pieces {
        let frames = piece.frames();
        let activations = activations(net, lookahead, piece);
        let span = frames as f64 / f64::from(MEL_FRAME_HZ);
        let (track, _) = beats::track_online_activations(&activations, &space);
        online += align_ictus(&track.beats, span, &piece.beats).f_measure;
        let track = beats::track_offline_activations(&activations, &space);
        let alignment = align_ictus(&track.beats, span, &piece.beats);
        offline += alignment.f_measure;
        if alignment
            .tempo_ratio
            .is_some_and(|r| (0.95..=1.05).contains(&r))
        {
            at_tempo += 1.0;
        }
        let target = targets(&piece.beats, 0.0, 1.0, frames);
        loss += target
            .iter()
            .zip(&activations)
            .map(|(y, a)| {
                let p = f64::from(a.beat).clamp(1e-7, 1.0 - 1e-7);
                -(f64::from(*y) * p.ln() + (1.0 - f64::from(*y)) * (1.0 - p).ln())
            })
            .sum::<f64>()
            / frames.max(1) as f64;
    }
    let n = pieces.len().max(1) as f64;
    HeldOut {
        online_f: online / n,
        offline_f: offline / n,
        loss: loss / n,
        offline_at_tempo: at_tempo / n,
        no_beat_beats_per_min: if minutes > 0.0 {
            false_beats as f64 / minutes
        } else {
            0.0
        },
    }
}

/// Frame targets of `times_s` (s in the piece) in a window from `start_s` whose frames are
/// `stretch` piece frames apart: 1 on the nearest frame, ½ on its neighbours.
fn targets(times_s: &[f64], start_s: f64, stretch: f64, frames: usize) -> Vec<f32> {
    let fps = f64::from(MEL_FRAME_HZ);
    let mut target = vec![0.0f32; frames];
    for t in times_s {
        let frame = ((t - start_s) * fps / stretch).round();
        if frame < -1.0 || frame > frames as f64 {
            continue;
        }
        let frame = frame as i64;
        for (offset, value) in [(-1, 0.5), (0, 1.0), (1, 0.5)] {
            let k = frame + offset;
            if (0..frames as i64).contains(&k) {
                let slot = &mut target[k as usize];
                *slot = slot.max(value);
            }
        }
    }
    target
}

/// The tempo targets of a window's frames (as [`targets`] places them): each frame's
/// [`tempo::target`] of the beat interval it lies in, `(frames, TEMPO_BINS)` flat, and whether
/// it has one (a frame before the first beat, after the last, or of a tempo outside the bins
/// has none).
fn tempo_targets(beats: &[f64], start_s: f64, stretch: f64, frames: usize) -> (Vec<f32>, Vec<f32>) {
    let fps = f64::from(MEL_FRAME_HZ);
    let mut target = vec![0.0f32; frames * TEMPO_BINS];
    let mut known = vec![0.0f32; frames];
    for j in 0..frames {
        let s = start_s + j as f64 * stretch / fps;
        let next = beats.partition_point(|&b| b <= s);
        if next == 0 || next == beats.len() {
            continue;
        }
        let interval_s = (beats[next] - beats[next - 1]) / stretch;
        if let Some(t) = (interval_s > 0.0)
            .then(|| tempo::target(60.0 / interval_s))
            .flatten()
        {
            target[j * TEMPO_BINS..(j + 1) * TEMPO_BINS].copy_from_slice(&t);
            known[j] = 1.0;
        }
    }
    (target, known)
}

/// One training window: its augmented features and targets.
struct Window {
    mel: Vec<f32>,
    beat: Vec<f32>,
    downbeat: Vec<f32>,
    /// `(frames, TEMPO_BINS)`: each frame's tempo target.
    tempo: Vec<f32>,
    /// Whether each frame has a tempo target (1) or not (0).
    tempo_known: Vec<f32>,
}

impl Window {
    /// A window of `frames` frames from a random place of `piece`, at a random tempo, in a random
    /// room.
    /// Its targets are `lookahead` frames late: each frame is asked about the frame that many
    /// before it.
    fn draw(piece: &BeatPiece, frames: usize, lookahead: usize, rng: &mut ChaCha8Rng) -> Self {
        let fps = f64::from(MEL_FRAME_HZ);
        // Played 0.8–1.25× as fast: each window frame is `stretch` piece frames on.
        let stretch = (rng.random_range(-1.0f64..1.0) * 1.25f64.ln()).exp();
        let reach = (frames as f64 * stretch).ceil() as usize + 1;
        let start = rng.random_range(0..piece.frames().saturating_sub(reach).max(1));
        let mut db = vec![0.0f32; frames * N_MELS];
        for j in 0..frames {
            let x = start as f64 + j as f64 * stretch;
            let (i, w) = (x.floor() as usize, (x - x.floor()) as f32);
            let next = (i + 1).min(piece.frames() - 1);
            for b in 0..N_MELS {
                let v = (1.0 - w) * piece.mel[i * N_MELS + b] + w * piece.mel[next * N_MELS + b];
                db[j * N_MELS + b] = FEATURE_RANGE_DB * (v - 1.0);
            }
        }
        augment::slow_attacks(&mut db, frames, rng);
        augment::room(&mut db, frames, rng);
        let mel = db
            .iter()
            .map(|d| (d / FEATURE_RANGE_DB + 1.0).clamp(0.0, 1.0))
            .collect();
        // The window's frame `j` is asked about the piece's time at its frame `j − lookahead`.
        let start_s = (start as f64 - lookahead as f64 * stretch) / fps;
        let (tempo, tempo_known) = tempo_targets(&piece.beats, start_s, stretch, frames);
        Self {
            mel,
            beat: targets(&piece.beats, start_s, stretch, frames),
            downbeat: targets(&piece.downbeats, start_s, stretch, frames),
            tempo,
            tempo_known,
        }
    }
}

/// Binary cross-entropy of `logits` against `target` (same shape), mean: written on the logits,
/// `max(z, 0) − z·y + ln(1 + e^−|z|)`, so that it stays finite however sure the network is.
fn bce_with_logits(logits: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let softplus = (logits.clone().abs().neg().exp() + 1.0).log();
    (relu(logits.clone()) - logits * target + softplus).mean()
}

/// Cross-entropy of the softmax of `logits` `(N, K, T)` against the distributions `target`
/// (same shape), averaged over the frames where `known` `(N, T)` is 1 (0 when none is).
fn masked_cross_entropy(logits: Tensor<3>, target: Tensor<3>, known: Tensor<2>) -> Tensor<1> {
    let per_frame = (log_softmax(logits, 1) * target)
        .sum_dim(1)
        .squeeze_dim::<2>(1)
        .neg();
    let frames = known.clone().sum().clamp_min(1.0);
    (per_frame * known).sum() / frames
}

/// A beat network and its optimiser: one training step at a time.
struct BeatTrainer {
    net: BeatNetwork,
    optim: ModuleOptimizer,
    learning_rate: f64,
}

impl BeatTrainer {
    fn new(device: &Device, learning_rate: f64, channels: usize) -> Self {
        Self {
            net: BeatNetwork::with_channels(channels, device),
            optim: AdamConfig::new().with_epsilon(1e-8).init(),
            learning_rate,
        }
    }

    /// One step on `windows`; returns the loss, or the loss when it is not finite (nothing
    /// updated).
    fn step(&mut self, windows: &[Window], device: &Device) -> Result<f32, f32> {
        let n = windows.len();
        let frames = windows[0].beat.len();
        let mel: Vec<f32> = windows.iter().flat_map(|w| w.mel.iter().copied()).collect();
        let mel = Tensor::<3>::from_data(TensorData::new(mel, [n, frames, N_MELS]), device);
        let target = |pick: fn(&Window) -> &Vec<f32>| {
            let values: Vec<f32> = windows
                .iter()
                .flat_map(|w| pick(w).iter().copied())
                .collect();
            Tensor::<2>::from_data(TensorData::new(values, [n, frames]), device)
        };
        let logits = self.net.logits(mel);
        let beat = logits.clone().narrow(1, 0, 1).reshape([n, frames]);
        let downbeat = logits.clone().narrow(1, 1, 1).reshape([n, frames]);
        let tempo = logits.narrow(1, BEAT_OUTPUTS, TEMPO_BINS);
        let tempo_target: Vec<f32> = windows
            .iter()
            .flat_map(|w| w.tempo.iter().copied())
            .collect();
        let tempo_target = Tensor::<3>::from_data(
            TensorData::new(tempo_target, [n, frames, TEMPO_BINS]),
            device,
        )
        .swap_dims(1, 2);
        let loss = bce_with_logits(beat, target(|w| &w.beat))
            + bce_with_logits(downbeat, target(|w| &w.downbeat)) * DOWNBEAT_WEIGHT
            + masked_cross_entropy(tempo, tempo_target, target(|w| &w.tempo_known))
                * TEMPO_LOSS_WEIGHT;
        let value: f32 = loss.clone().into_scalar();
        if !value.is_finite() {
            return Err(value);
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.net);
        self.net = self.optim.step(self.learning_rate, self.net.clone(), grads);
        Ok(value)
    }

    fn save(&self, run: &RunDir) -> Result<(), TrainError> {
        save_trained(
            run,
            &self.net,
            BEAT_NETWORK_FILE,
            &self.optim,
            OPTIMIZER_FILE,
        )
    }

    fn load(&mut self, run: &RunDir) -> Result<(), TrainError> {
        let fresh = AdamConfig::new().init();
        let (net, optim) = (&mut self.net, &mut self.optim);
        load_trained(run, net, BEAT_NETWORK_FILE, optim, OPTIMIZER_FILE, fresh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_mark_the_beat_frame_and_its_neighbours_in_the_stretched_window() {
        // Beats at 1 s and 2 s in the piece; the window starts at 0.5 s and plays 2× as fast.
        let t = targets(&[1.0, 2.0], 0.5, 2.0, 90);
        // 1 s is 0.5 s in → 45 piece frames → 22.5 window frames, rounded to 23; 2 s → 68.
        for (k, v) in t.iter().enumerate() {
            let expected = match k {
                23 | 68 => 1.0,
                22 | 24 | 67 | 69 => 0.5,
                _ => 0.0,
            };
            assert_eq!(*v, expected, "frame {k}");
        }
    }

    #[test]
    fn augmentation_keeps_the_levels_finite_and_the_window_in_range() {
        let piece = BeatPiece {
            mel: (0..900 * N_MELS).map(|i| (i % 7) as f32 / 7.0).collect(),
            // A beat every half second of the 10 s piece: every 5 s window holds some.
            beats: (1..20).map(|k| f64::from(k) * 0.5).collect(),
            downbeats: vec![1.0],
        };
        for seed in 0..8 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let w = Window::draw(&piece, 450, 0, &mut rng);
            assert_eq!(w.mel.len(), 450 * N_MELS);
            assert!(w.mel.iter().all(|v| (0.0..=1.0).contains(v)));
            assert!(w.beat.contains(&1.0));
        }
    }

    #[test]
    fn a_lookahead_asks_each_frame_about_the_frame_that_many_before_it() {
        let piece = BeatPiece {
            mel: (0..900 * N_MELS).map(|i| (i % 5) as f32 / 5.0).collect(),
            beats: (1..20).map(|k| f64::from(k) * 0.5).collect(),
            downbeats: (0..5).map(|k| 0.5 + 2.0 * f64::from(k)).collect(),
        };
        let lookahead = 45;
        for seed in 0..4 {
            // The same draws (place, stretch, room), so the same features.
            let now = Window::draw(&piece, 450, 0, &mut ChaCha8Rng::seed_from_u64(seed));
            let late = Window::draw(&piece, 450, lookahead, &mut ChaCha8Rng::seed_from_u64(seed));
            assert_eq!(now.mel, late.mel);
            assert_eq!(now.beat[..450 - lookahead], late.beat[lookahead..]);
            assert_eq!(now.downbeat[..450 - lookahead], late.downbeat[lookahead..]);
            assert_eq!(
                now.tempo_known[..450 - lookahead],
                late.tempo_known[lookahead..]
            );
            assert!(now.beat[..450 - lookahead].contains(&1.0));
        }
    }

    #[test]
    fn a_window_of_sound_with_no_beat_has_no_target() {
        let pieces = no_beat_pieces(4, 1).expect("features");
        for (k, piece) in pieces.iter().enumerate() {
            let w = Window::draw(
                piece,
                15 * MEL_FRAME_HZ as usize,
                0,
                &mut ChaCha8Rng::seed_from_u64(7),
            );
            assert!(w.mel.iter().all(|v| (0.0..=1.0).contains(v)), "clip {k}");
            assert!(
                w.beat.iter().chain(&w.downbeat).all(|&y| y == 0.0),
                "clip {k}"
            );
        }
    }

    #[test]
    fn tempo_targets_are_the_tempo_of_each_frames_beat_in_the_stretched_window() {
        // Beats 1 s apart, then 0.5 s apart from 3 s; the window starts at 0.5 s and plays
        // 1.25× as fast (60 → 75 BPM, 120 → 150 BPM).
        let beats = [1.0, 2.0, 3.0, 3.5, 4.0, 4.5];
        let (target, known) = tempo_targets(&beats, 0.5, 1.25, 360);
        let peak = |j: usize| {
            let t = &target[j * TEMPO_BINS..(j + 1) * TEMPO_BINS];
            assert!((t.iter().sum::<f32>() - 1.0).abs() < 1e-5, "frame {j}");
            tempo::bin_bpm(
                (0..TEMPO_BINS)
                    .max_by(|&a, &b| t[a].total_cmp(&t[b]))
                    .unwrap(),
            )
        };
        // Window frame j is piece time 0.5 + 1.25·j/90 s: frames 36 (1 s) to 287 (4.49 s) lie
        // between beats.
        assert!(known[..36].iter().chain(&known[288..]).all(|&k| k == 0.0));
        assert!(known[36..288].iter().all(|&k| k == 1.0));
        assert!((peak(50) / 75.0 - 1.0).abs() < 0.03, "{}", peak(50)); // 1.19 s
        assert!((peak(200) / 150.0 - 1.0).abs() < 0.03, "{}", peak(200)); // 3.28 s
        // No beats, no tempo.
        assert!(tempo_targets(&[], 0.0, 1.0, 90).1.iter().all(|&k| k == 0.0));
    }

    #[test]
    fn a_checkpoint_that_beats_in_noise_is_never_the_best() {
        let scores = |no_beat_beats_per_min| HeldOut {
            online_f: 0.75,
            offline_f: 0.25,
            loss: 0.1,
            no_beat_beats_per_min,
            offline_at_tempo: 0.5,
        };
        assert_eq!(scores(0.0).score(), Some(0.5));
        assert_eq!(scores(MOST_NO_BEAT_BEATS_PER_MIN).score(), Some(0.5));
        assert_eq!(scores(2.0 * MOST_NO_BEAT_BEATS_PER_MIN).score(), None);
        // Scores written before the measure read none.
        let old: HeldOut =
            serde_json::from_str(r#"{"online_f": 0.7, "offline_f": 0.8, "loss": 0.1}"#).unwrap();
        assert_eq!(
            (old.no_beat_beats_per_min, old.offline_at_tempo),
            (0.0, 0.0)
        );
    }

    #[test]
    fn the_loss_on_logits_is_the_cross_entropy_and_stays_finite() {
        let device = Device::default();
        let z = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 200.0, -200.0], [1, 3]),
            &device,
        );
        let y = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 0.0, 0.0], [1, 3]), &device);
        let loss: f32 = bce_with_logits(z, y).into_scalar();
        // ln 2 for z = 0; 200 for a sure wrong answer; 0 for a sure right one.
        let expected = (std::f32::consts::LN_2 + 200.0) / 3.0;
        assert!((loss - expected).abs() < 1e-3, "{loss} vs {expected}");
    }

    #[test]
    fn the_tempo_loss_is_the_cross_entropy_of_the_known_frames() {
        let device = Device::default();
        // Two bins, three frames: logits (0, 0), (2, 0), (0, 50); the last frame unknown.
        let logits = Tensor::<3>::from_data(
            TensorData::new(vec![0.0f32, 2.0, 0.0, 0.0, 0.0, 50.0], [1, 2, 3]),
            &device,
        );
        let target = Tensor::<3>::from_data(
            TensorData::new(vec![1.0f32, 0.5, 1.0, 0.0, 0.5, 0.0], [1, 2, 3]),
            &device,
        );
        let known =
            Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 1.0, 0.0], [1, 3]), &device);
        let loss: f32 = masked_cross_entropy(logits, target, known).into_scalar();
        // ln 2 for the first frame; −(½ ln σ(2) + ½ ln σ(−2)) for the second.
        let sigmoid = |z: f32| 1.0 / (1.0 + (-z).exp());
        let second = -0.5 * (sigmoid(2.0).ln() + sigmoid(-2.0).ln());
        let expected = (std::f32::consts::LN_2 + second) / 2.0;
        assert!((loss - expected).abs() < 1e-5, "{loss} vs {expected}");
    }

    #[test]
    fn a_network_saved_before_the_tempo_output_starts_from_its_weights_at_any_width() {
        let device = Device::default();
        let old = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("runs/beat-network-no-beat/beat_network.best.bpk");
        let fresh = BeatNetwork::new(&device);
        assert!(fresh.clone().try_load_file(&old).is_err());
        let loaded = load_init(&old, CHANNELS, &device).expect("loads");
        let values = |t: Tensor<3>| t.into_data().try_to_vec::<f32>().unwrap();
        // The trunk and the beat head are the file's.
        let record = burn::store::ModuleRecord::load(&old)
            .unwrap()
            .allow_partial(true);
        let direct = fresh.clone().try_load_record(record).unwrap();
        for (a, b) in [
            (&loaded.input, &direct.input),
            (&loaded.blocks[7], &direct.blocks[7]),
            (&loaded.output, &direct.output),
        ] {
            assert_eq!(values(a.weight.val()), values(b.weight.val()));
        }
        assert_ne!(
            values(loaded.input.weight.val()),
            values(fresh.input.weight.val())
        );
        // Widened, it beats as it did: the beat and downbeat logits are the narrow network's.
        let wide = load_init(&old, 64, &device).expect("widens");
        assert_eq!(wide.channels(), 64);
        let mel = Tensor::<3>::random(
            [1, 400, N_MELS],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &device,
        );
        let beat_logits =
            |net: &BeatNetwork| values(net.logits(mel.clone()).narrow(1, 0, BEAT_OUTPUTS));
        let (narrow, widened) = (beat_logits(&loaded), beat_logits(&wide));
        let worst = narrow
            .iter()
            .zip(&widened)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "widening moved the beat logits by {worst}");
        // Not narrower, and a file that is not a beat network is refused.
        assert!(matches!(
            load_init(&old, 16, &device),
            Err(TrainError::Config(_))
        ));
        let dir = tempfile::tempdir().unwrap();
        let junk = dir.path().join("junk.bpk");
        std::fs::write(&junk, b"not a record").unwrap();
        assert!(load_init(&junk, CHANNELS, &device).is_err());
    }
}
