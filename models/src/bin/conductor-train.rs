//! `conductor-train`: the companion tool that imports, trains and exports the networks (burn).

use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};
use clap::{Parser, Subcommand};

use conductor_models::MelExtractor;
use conductor_models::generator::{self, onnx};
use conductor_models::synthetic::{Renderer, SyntheticPlan, write_synthetic_piece};
use conductor_models::train::{
    BEST_FILE, BeatConfig, GanConfig, HELD_OUT_COUNTS, M2SNetConfig, Negatives, RunDir,
    train_beat_network, train_gan, train_m2snet,
};
use conductor_models::{beat_network, checkpoint, m2snet};

/// Import, train and export conductor's networks.
#[derive(Debug, Parser)]
#[command(name = "conductor-train", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load an official checkpoint (PyTorch .pt): the M²S-GAN generator is written as ONNX for
    /// the runtime (checked: burn and tract must agree on a random input); an M²S-Net as burn's
    /// module file (.bpk), for training and for the sync error of `eval`.
    ImportOfficial {
        /// The official checkpoint (M2SGAN_official_pretrained.pt or M2SNet_*official_pretrained.pt).
        checkpoint: PathBuf,
        /// Output file: .onnx for a generator, .bpk for an M²S-Net.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Make a synthetic dataset in the ConductorMotion100 layout: composed pieces (2/4, 3/4,
    /// 4/4, 6/8; 50–180 BPM with tempo changes and dynamics) rendered with a General MIDI
    /// SoundFont, each with a rule-based conductor beating its known beats (motion.npy), its
    /// features (mel.npy), its beats (beats.json) and, for held-out splits, its audio.
    SynthDataset {
        /// The dataset's folder (ROOT/train/N/, ROOT/val/N/, ROOT/test/N/).
        #[arg(short, long)]
        output: PathBuf,
        /// Pieces in the training split.
        #[arg(long, default_value_t = 160)]
        train: usize,
        /// Pieces in the validation split.
        #[arg(long, default_value_t = 20)]
        val: usize,
        /// Pieces in the test split.
        #[arg(long, default_value_t = 20)]
        test: usize,
        /// Length of each piece, s.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Seed of the dataset.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// SoundFont (.sf2); default: the system's General MIDI font
        /// (Debian: timgm6mb-soundfont).
        #[arg(long)]
        soundfont: Option<PathBuf>,
        /// Real scores to add: a folder of NAME.mid with NAME.beats.json (tools/music21_scores.py
        /// exports music21's corpus so), each rendered and conducted on its beats.
        #[arg(long)]
        scores: Option<PathBuf>,
        /// The split the real scores join.
        #[arg(long, default_value = "train")]
        scores_split: String,
    },
    /// The contrastive stage: train M²S-Net to tell in-sync music and motion from out-of-sync
    /// (easy negatives for the first epoch, then --negatives). Adam, BCE.
    TrainM2snet(TrainM2snetArgs),
    /// The generative stage: train the generator and the critic with the M²S-Net's frozen
    /// encoders (Wasserstein loss with gradient penalty, sync loss). RMSprop.
    TrainGan(TrainGanArgs),
    /// Train the causal beat network on every piece with known beats (synthetic and real
    /// scores), augmented to sound like other rooms and microphones; the held-out split's
    /// tracker F picks the best checkpoint (beat_network.best.bpk). Adam, BCE.
    TrainBeats(TrainBeatsArgs),
    /// Write a trained beat network (a .bpk of a train-beats run) as ONNX for the runtime;
    /// checked: burn and tract must agree on a random input.
    ExportBeats {
        /// The network's module file.
        network: PathBuf,
        /// Output ONNX file.
        #[arg(short, long)]
        output: PathBuf,
        /// Frames (90 Hz) the network hears past each beat (train-beats --lookahead-frames);
        /// by default its run's, from the config.json beside the module file (0 without one).
        #[arg(long)]
        lookahead_frames: Option<usize>,
    },
    /// Write a trained generator (generator.bpk of a train-gan run) as ONNX for the runtime;
    /// checked: burn and tract must agree on a random input.
    Export {
        /// The generator's module file.
        generator: PathBuf,
        /// Output ONNX file.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Evaluate a generator on a held-out split: the paper's MSE, RDE, SCE, SD, SDP (and SE, W-dis
    /// with the networks that measure them) on windows, and the beat alignment of whole pieces.
    /// Prints JSON.
    Eval(EvalArgs),
    /// Time one training step of each stage against the same networks and step in PyTorch on
    /// CPU (models/bench/train_reference.py), with the same batch; prints windows/s and ratios.
    Bench(BenchArgs),
    /// A run's learning curves as PNG (every logged quantity, the held-out scores) and its
    /// held-out table; works on a run in progress.
    Report {
        /// The run's folder (of train-m2snet, train-gan or train-beats).
        run: PathBuf,
        /// The PNG to write; default RUN/curves.png.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

/// `conductor-train bench`.
#[derive(Debug, clap::Args)]
struct BenchArgs {
    /// Python interpreter with PyTorch.
    #[arg(long, default_value = "python3")]
    python: String,
    /// Timed steps per side (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// M²S-Net windows per batch (two clips each).
    #[arg(long, default_value_t = 4)]
    m2snet_batch: usize,
    /// M²S-Net clip length, s.
    #[arg(long, default_value_t = 5)]
    clip_s: usize,
    /// GAN windows per batch.
    #[arg(long, default_value_t = 8)]
    gan_batch: usize,
    /// GAN window length, s.
    #[arg(long, default_value_t = 10)]
    window_s: usize,
    /// Critic updates per generator update.
    #[arg(long, default_value_t = 5)]
    critic_iterations: usize,
    /// Rounds in which conductor's steps and PyTorch's alternate, so that a shared machine's
    /// changing load falls on both alike; each ratio is given over the rounds.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Time only this side, in this process, and print its steps as JSON (the bench runs
    /// itself so for each side).
    #[arg(long, value_enum, hide = true)]
    side: Option<BenchSide>,
}

/// A side of conductor's that `bench` times in a process of its own.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BenchSide {
    /// burn with conductor's kernels (on the path the CPU and `CONDUCTOR_SIMD` choose).
    Kernels,
    /// burn's own operations.
    BurnOwn,
}

impl BenchSide {
    /// Its name on the command line.
    fn name(self) -> &'static str {
        match self {
            BenchSide::Kernels => "kernels",
            BenchSide::BurnOwn => "burn-own",
        }
    }
}

/// `conductor-train train-gan`.
#[derive(Debug, clap::Args)]
struct TrainGanArgs {
    /// Datasets (ConductorMotion100 layout, e.g. from `synth-dataset`); their splits of the
    /// same name are trained on together.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// The trained M²S-Net (m2snet.bpk of a train-m2snet run).
    #[arg(long)]
    m2snet: PathBuf,
    /// The run's folder.
    #[arg(short, long)]
    output: PathBuf,
    /// The split to train on.
    #[arg(long, default_value = "train")]
    split: String,
    /// Generator steps.
    #[arg(long, default_value_t = 300)]
    steps: usize,
    /// Windows per batch.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Window length, s.
    #[arg(long, default_value_t = 10)]
    window_s: usize,
    /// Seconds between the starts of the windows cut from each piece.
    #[arg(long, default_value_t = 5)]
    stride_s: usize,
    /// Critic updates per generator update.
    #[arg(long, default_value_t = 5)]
    critic_iterations: usize,
    /// RMSprop's learning rate.
    #[arg(long, default_value_t = 5e-4)]
    learning_rate: f64,
    /// Weight of the adversarial loss.
    #[arg(long, default_value_t = 1.0)]
    adversarial_weight: f64,
    /// Weight of the sync loss.
    #[arg(long, default_value_t = 0.05)]
    sync_weight: f64,
    /// Weight of the gradient penalty.
    #[arg(long, default_value_t = 10.0)]
    penalty_weight: f64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 25)]
    checkpoint_every: usize,
    /// Train the streaming variant: its pose decoder looks at most this many 30 Hz frames
    /// ahead (zero padding, mostly in the past), for live conducting with a bounded latency.
    #[arg(long)]
    lookahead_frames: Option<usize>,
    /// Make each window's music sound like another room and microphone (reverberation,
    /// colour, noise, gain).
    #[arg(long)]
    augment: bool,
    /// The held-out split conducted every --eval-every steps (its beat F picks
    /// generator.best.bpk).
    #[arg(long, default_value = "val")]
    eval_split: String,
    /// Steps between held-out evaluations (0: none).
    #[arg(long, default_value_t = 0)]
    eval_every: usize,
    /// The held-out pieces are conducted in windows of this many seconds.
    #[arg(long, default_value_t = 30)]
    eval_window_s: usize,
    /// Continue the run in --output from its last checkpoint.
    #[arg(long)]
    resume: bool,
}

/// `conductor-train eval`.
#[derive(Debug, clap::Args)]
struct EvalArgs {
    /// The dataset.
    #[arg(long)]
    data: PathBuf,
    /// The split.
    #[arg(long, default_value = "test")]
    split: String,
    /// The generator: generator.bpk of a train-gan run, the official .pt checkpoint, or an
    /// exported .onnx (such as the bundled models/bundled/*.onnx), run by tract as the runtime
    /// runs it.
    #[arg(long)]
    generator: PathBuf,
    /// An M²S-Net trained on the test split, for the sync error (.bpk, or the official
    /// M2SNet_test_official_pretrained.pt).
    #[arg(long)]
    sync_net: Option<PathBuf>,
    /// A trained critic (critic.bpk of a train-gan run), for W-dis.
    #[arg(long)]
    critic: Option<PathBuf>,
    /// Window length, s.
    #[arg(long, default_value_t = 30)]
    window_s: usize,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// `conductor-train train-beats`.
#[derive(Debug, clap::Args)]
struct TrainBeatsArgs {
    /// Datasets (ConductorMotion100 layout with beats.json, e.g. from `synth-dataset`); their
    /// splits of the same name are trained on together, each piece drawn as often as any other,
    /// so a dataset named twice counts twice (a way to weigh it against the others).
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// The run's folder: config, log.jsonl, checkpoints.
    #[arg(short, long)]
    output: PathBuf,
    /// The split to train on.
    #[arg(long, default_value = "train")]
    split: String,
    /// The held-out split evaluated on.
    #[arg(long, default_value = "val")]
    eval_split: String,
    /// Training steps.
    #[arg(long, default_value_t = 3000)]
    steps: usize,
    /// Windows per batch.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Window length, s.
    #[arg(long, default_value_t = 15.0)]
    window_s: f64,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 2e-3)]
    learning_rate: f64,
    /// Seed of the weights and of every draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 50)]
    checkpoint_every: usize,
    /// Steps between held-out evaluations.
    #[arg(long, default_value_t = 200)]
    eval_every: usize,
    /// Start from these weights (a beat network's .bpk, such as an earlier run's
    /// beat_network.best.bpk) instead of random ones; the optimiser starts afresh.
    #[arg(long)]
    init: Option<PathBuf>,
    /// The share of windows (0 to below 1) that are sound with no beat (noise, hum, held
    /// chords, every target 0), so that the trackers do not beat to them.
    #[arg(long, default_value_t = 0.0)]
    no_beat_share: f64,
    /// The network's hidden channels (32, 48, 64, 96 or 128); an --init network of fewer is
    /// widened to them, computing what it did, its new channels learning from there.
    #[arg(long, default_value_t = beat_network::CHANNELS)]
    channels: usize,
    /// Frames (90 Hz) of music after each beat the network hears before it says where the beat
    /// was: 0 is the causal network of the live path; more makes one for whole files only.
    #[arg(long, default_value_t = 0)]
    lookahead_frames: usize,
    /// Continue the run in --output from its last checkpoint.
    #[arg(long)]
    resume: bool,
}

/// `conductor-train train-m2snet`.
#[derive(Debug, clap::Args)]
struct TrainM2snetArgs {
    /// Datasets (ConductorMotion100 layout, e.g. from `synth-dataset`); their splits of the
    /// same name are trained on together.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// The run's folder: config, log.jsonl, checkpoints.
    #[arg(short, long)]
    output: PathBuf,
    /// The split to train on (`test` makes the network that measures the sync error).
    #[arg(long, default_value = "train")]
    split: String,
    /// Training steps.
    #[arg(long, default_value_t = 400)]
    steps: usize,
    /// Windows per batch (even).
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Window length, s.
    #[arg(long, default_value_t = 30)]
    window_s: usize,
    /// Clip length, s.
    #[arg(long, default_value_t = 10)]
    clip_s: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-3)]
    learning_rate: f64,
    /// Negatives after the first epoch.
    #[arg(long, value_enum, default_value_t = NegativesArg::Hard)]
    negatives: NegativesArg,
    /// Seed of the weights and of every draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 25)]
    checkpoint_every: usize,
    /// Make each window's music sound like another room and microphone (reverberation,
    /// colour, noise, gain).
    #[arg(long)]
    augment: bool,
    /// Continue the run in --output from its last checkpoint.
    #[arg(long)]
    resume: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum NegativesArg {
    Easy,
    Hard,
    SuperHard,
}

impl From<NegativesArg> for Negatives {
    fn from(n: NegativesArg) -> Self {
        match n {
            NegativesArg::Easy => Negatives::Easy,
            NegativesArg::Hard => Negatives::Hard,
            NegativesArg::SuperHard => Negatives::SuperHard,
        }
    }
}

/// Seconds of random input the export checks run.
const CHECK_SECONDS: usize = 5;

fn main() -> std::process::ExitCode {
    // Only speed depends on it: where the allocator refuses, tensors are page-faulted afresh.
    conductor_models::heap::keep_large_allocations();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::ImportOfficial { checkpoint, output } => import_official(&checkpoint, &output),
        Command::SynthDataset {
            output,
            train,
            val,
            test,
            seconds,
            seed,
            soundfont,
            scores,
            scores_split,
        } => {
            let plan = SyntheticPlan {
                splits: vec![
                    ("train".into(), train),
                    ("val".into(), val),
                    ("test".into(), test),
                ],
                seconds,
                seed,
                audio_splits: vec!["val".into(), "test".into()],
            };
            let scores = scores.map(|dir| (dir, scores_split));
            synth_dataset(&output, &plan, soundfont.as_deref(), scores.as_ref())
        }
        Command::TrainM2snet(args) => train_m2snet_command(&args),
        Command::TrainGan(args) => train_gan_command(&args),
        Command::TrainBeats(args) => train_beats_command(&args),
        Command::ExportBeats {
            network,
            output,
            lookahead_frames,
        } => export_beats(&network, &output, lookahead_frames),
        Command::Export { generator, output } => export(&generator, &output),
        Command::Eval(args) => eval(&args),
        Command::Bench(args) => bench(&args),
        Command::Report { run, output } => report(&run, output),
    }
}

fn report(run: &std::path::Path, output: Option<PathBuf>) -> Result<()> {
    let log = conductor_models::train::read_log(run)?;
    let png = output.unwrap_or_else(|| run.join("curves.png"));
    conductor_models::train::draw_curves(&log.curves, &png).map_err(anyhow::Error::msg)?;
    println!(
        "{}: {} steps, {:.0} s of steps ({:.2} s a step){}",
        run.display(),
        log.steps,
        log.seconds,
        log.seconds / log.steps as f64,
        if log.unreadable_lines > 0 {
            format!(", {} unreadable log lines skipped", log.unreadable_lines)
        } else {
            String::new()
        }
    );
    println!("learning curves: {}", png.display());
    if let Some((_, first)) = log.held_out.first() {
        let names: Vec<&String> = first.keys().collect();
        println!();
        println!(
            "| step | {} |",
            names
                .iter()
                .map(|n| n.as_str())
                .collect::<Vec<_>>()
                .join(" | ")
        );
        println!("|---|{}", "---|".repeat(names.len()));
        for (step, scores) in &log.held_out {
            let cells: Vec<String> = names
                .iter()
                .map(|n| match scores.get(*n) {
                    Some(v) if HELD_OUT_COUNTS.contains(&n.as_str()) => format!("{v}"),
                    Some(v) => format!("{v:.3}"),
                    None => "-".into(),
                })
                .collect();
            println!("| {step} | {} |", cells.join(" | "));
        }
    }
    let best = run.join(BEST_FILE);
    if best.is_file() {
        let text = std::fs::read_to_string(&best)
            .with_context(|| format!("reading {}", best.display()))?;
        println!("\nbest checkpoint (best.json): {}", text.trim());
    }
    Ok(())
}

fn import_official(path: &std::path::Path, output: &std::path::Path) -> Result<()> {
    let device = Device::default();
    let generator = match generator::load_official(path, &device) {
        Ok(generator) => generator,
        Err(checkpoint::ImportError::WrongNetwork { .. }) => {
            // An M²S-Net, or nothing we know: the M²S-Net loader says which.
            let net = m2snet::load_official(path, &device)?;
            anyhow::ensure!(
                output.extension().is_some_and(|e| e == "bpk"),
                "{} is an M²S-Net: its output is burn's module file, name it .bpk",
                path.display()
            );
            net.save_file(output)
                .map_err(|e| anyhow::anyhow!("{}: {e}", output.display()))?;
            eprintln!("{} → {} (M²S-Net)", path.display(), output.display());
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    write_checked_onnx(&generator, output)?;
    eprintln!("{} → {}", path.display(), output.display());
    Ok(())
}

/// Writes `generator` as ONNX and checks that tract runs it like burn.
fn write_checked_onnx(generator: &generator::Generator, output: &std::path::Path) -> Result<()> {
    let device = Device::default();
    onnx::write_onnx(generator, output)?;
    let mel = Tensor::<3>::random(
        [1, CHECK_SECONDS * 90, 128],
        Distribution::Uniform(0.0, 1.0),
        &device,
    );
    let noise = Tensor::<3>::random(
        [1, CHECK_SECONDS, 8],
        Distribution::Normal(0.0, 1.0),
        &device,
    );
    let worst = onnx::max_difference_with_tract(generator, output, mel, noise)
        .with_context(|| format!("checking {} with tract", output.display()))?;
    eprintln!(
        "checked: burn and tract agree within {worst:.1e} on {CHECK_SECONDS} s of random input"
    );
    anyhow::ensure!(
        worst < 1e-4,
        "the exported model differs from burn by {worst:.2e}"
    );
    Ok(())
}

fn export(path: &std::path::Path, output: &std::path::Path) -> Result<()> {
    let generator = load_generator(path, &Device::default())?;
    write_checked_onnx(&generator, output)?;
    eprintln!("{} → {}", path.display(), output.display());
    Ok(())
}

/// A generator from a run's module file (its shape from `generator.json` beside it) or the
/// official checkpoint.
fn load_generator(path: &std::path::Path, device: &Device) -> Result<generator::Generator> {
    if path.extension().is_some_and(|e| e == "pt") {
        return Ok(generator::load_official(path, device)?);
    }
    let shape_file = path.with_file_name(conductor_models::train::SHAPE_FILE);
    let shape = if shape_file.is_file() {
        conductor_models::train::read_json(&shape_file)?
    } else {
        generator::GeneratorShape::default()
    };
    generator::Generator::with_shape(device, shape)
        .try_load_file(path)
        .map_err(|e| anyhow::anyhow!("{}: not a generator module file: {e}", path.display()))
}

fn load_m2snet(path: &std::path::Path, device: &Device) -> Result<m2snet::M2SNet> {
    if path.extension().is_some_and(|e| e == "pt") {
        return Ok(m2snet::load_official(path, device)?);
    }
    m2snet::M2SNet::new(device)
        .try_load_file(path)
        .map_err(|e| anyhow::anyhow!("{}: not an M²S-Net module file: {e}", path.display()))
}

fn eval(args: &EvalArgs) -> Result<()> {
    use burn::module::Module as _;
    let device = Device::default();
    let generator: Box<dyn conductor_models::evaluate::MotionSource> =
        if args.generator.extension().is_some_and(|e| e == "onnx") {
            Box::new(conductor_models::evaluate::OnnxGenerator::open(
                &args.generator,
                args.window_s,
            )?)
        } else {
            Box::new(load_generator(&args.generator, &device)?.valid())
        };
    let sync = args
        .sync_net
        .as_deref()
        .map(|p| load_m2snet(p, &device).map(|n| n.valid().motion_encoder))
        .transpose()?;
    let critic = args
        .critic
        .as_deref()
        .map(|p| {
            conductor_models::discriminator::Discriminator::new(&device)
                .try_load_file(p)
                .map_err(|e| anyhow::anyhow!("{}: not a critic module file: {e}", p.display()))
        })
        .transpose()?;
    let split = conductor_models::dataset::Split::open(&args.data, &args.split)?;
    let judges = conductor_models::evaluate::Judges {
        sync: sync.as_ref(),
        critic: critic.as_ref(),
    };
    let report = conductor_models::evaluate::evaluate(
        generator.as_ref(),
        &split,
        args.window_s,
        args.seed,
        &judges,
        &device,
    )?;
    let json = serde_json::json!({
        "generator": args.generator,
        "data": args.data,
        "split": args.split,
        "seed": args.seed,
        "report": report,
    });
    println!("{}", serde_json::to_string_pretty(&json)?);
    Ok(())
}

fn train_gan_command(args: &TrainGanArgs) -> Result<()> {
    let config = GanConfig {
        data: args.data.clone(),
        split: args.split.clone(),
        m2snet: args.m2snet.clone(),
        steps: args.steps,
        batch: args.batch,
        window_s: args.window_s,
        stride_s: args.stride_s,
        critic_iterations: args.critic_iterations,
        learning_rate: args.learning_rate,
        adversarial_weight: args.adversarial_weight,
        sync_weight: args.sync_weight,
        penalty_weight: args.penalty_weight,
        seed: args.seed,
        checkpoint_every: args.checkpoint_every,
        lookahead_frames: args.lookahead_frames,
        augment: args.augment,
        eval_split: args.eval_split.clone(),
        eval_every: args.eval_every,
        eval_window_s: args.eval_window_s,
    };
    let (run, state) = RunDir::open(&args.output, &config, args.resume)?;
    let done = state.map_or(0, |s| s.step);
    let bar = step_bar(config.steps, done);
    let started = std::time::Instant::now();
    let mut held_out = String::new();
    train_gan(&config, &run, Some(done), &mut |s| {
        bar.set_position(s.step as u64);
        if let Some(h) = s.held_out {
            held_out = format!(
                ", held out beat F {:.3}, tempo ratio {}, SDP {:.0} %",
                h.beat_f,
                h.tempo_ratio.map_or("-".into(), |r| format!("{r:.2}")),
                h.sdp
            );
            bar.println(format!("step {}{held_out}", s.step));
        }
        bar.set_message(format!(
            "W {:.4} GP {:.4} sync {:.4} SD {:.4}/{:.4} {:.1} s/step{held_out}",
            s.losses.w_distance,
            s.losses.penalty,
            s.losses.sync,
            s.losses.sd_generated,
            s.losses.sd_real,
            s.seconds
        ));
    })?;
    bar.finish();
    eprintln!(
        "M²S-GAN: {} steps in {:.0} s → {}",
        config.steps - done,
        started.elapsed().as_secs_f64(),
        run.file(conductor_models::train::GENERATOR_FILE).display()
    );
    Ok(())
}

fn synth_dataset(
    root: &std::path::Path,
    plan: &SyntheticPlan,
    soundfont: Option<&std::path::Path>,
    scores: Option<&(PathBuf, String)>,
) -> Result<()> {
    anyhow::ensure!(
        plan.seconds >= 10.0,
        "pieces of {} s are too short: the networks train on 10 s clips",
        plan.seconds
    );
    let renderer = Renderer::open(soundfont)?;
    let score_files = match scores {
        Some((dir, _)) => {
            let files = conductor_models::synthetic::score_files(dir)?;
            anyhow::ensure!(
                !files.is_empty(),
                "{}: no NAME.mid with a NAME.beats.json beside it (make them with tools/music21_scores.py)",
                dir.display()
            );
            files
        }
        None => Vec::new(),
    };
    let total: usize = plan.splits.iter().map(|(_, n)| n).sum::<usize>() + score_files.len();
    let bar = indicatif::ProgressBar::new(total as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>6} [{bar:40}] {pos}/{len} pieces, {eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut extractor = MelExtractor::new();
    let started = std::time::Instant::now();
    for (split, count) in &plan.splits {
        bar.set_message(split.clone());
        for index in 0..*count {
            write_synthetic_piece(root, split, index, plan, &renderer, &mut extractor)
                .with_context(|| format!("making {split} piece {index}"))?;
            bar.inc(1);
        }
    }
    if let Some((_, split)) = scores {
        bar.set_message(format!("{split} (scores)"));
        let composed = plan
            .splits
            .iter()
            .find(|(s, _)| s == split)
            .map_or(0, |(_, n)| *n);
        for (k, file) in score_files.iter().enumerate() {
            conductor_models::synthetic::write_score_piece(
                root,
                split,
                composed + k,
                file,
                plan,
                &renderer,
                &mut extractor,
            )
            .with_context(|| format!("making a piece of {}", file.midi.display()))?;
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    eprintln!(
        "{total} piece{} ({} composed of {} s, {} real scores) in {} (rendered with {}) in {:.0} s",
        if total == 1 { "" } else { "s" },
        total - score_files.len(),
        plan.seconds,
        score_files.len(),
        root.display(),
        renderer.path().display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// A progress bar over training steps, its message the latest losses.
fn step_bar(steps: usize, done: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(steps as u64).with_style(
        indicatif::ProgressStyle::with_template("[{bar:30}] {pos}/{len} steps, {eta} left | {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_position(done as u64);
    bar
}

fn train_m2snet_command(args: &TrainM2snetArgs) -> Result<()> {
    let config = M2SNetConfig {
        data: args.data.clone(),
        split: args.split.clone(),
        steps: args.steps,
        batch: args.batch,
        window_s: args.window_s,
        clip_s: args.clip_s,
        learning_rate: args.learning_rate,
        negatives: args.negatives.into(),
        seed: args.seed,
        checkpoint_every: args.checkpoint_every,
        augment: args.augment,
    };
    let (run, state) = RunDir::open(&args.output, &config, args.resume)?;
    let done = state.map_or(0, |s| s.step);
    let bar = step_bar(config.steps, done);
    let started = std::time::Instant::now();
    train_m2snet(&config, &run, Some(done), &mut |s| {
        bar.set_position(s.step as u64);
        bar.set_message(format!(
            "{:?} loss {:.4} acc {:.3} (in sync {:.3}, not {:.3}) {:.1} s/step",
            s.negatives,
            s.losses.loss,
            s.losses.accuracy,
            s.losses.positive,
            s.losses.negative,
            s.seconds
        ));
    })?;
    bar.finish();
    eprintln!(
        "M²S-Net: {} steps in {:.0} s → {}",
        config.steps - done,
        started.elapsed().as_secs_f64(),
        run.file(conductor_models::train::M2SNET_FILE).display()
    );
    Ok(())
}

fn train_beats_command(args: &TrainBeatsArgs) -> Result<()> {
    let config = BeatConfig {
        data: args.data.clone(),
        split: args.split.clone(),
        eval_split: args.eval_split.clone(),
        steps: args.steps,
        batch: args.batch,
        window_s: args.window_s,
        learning_rate: args.learning_rate,
        seed: args.seed,
        checkpoint_every: args.checkpoint_every,
        eval_every: args.eval_every,
        init: args.init.clone(),
        no_beat_share: args.no_beat_share,
        channels: args.channels,
        lookahead_frames: args.lookahead_frames,
    };
    let (run, state) = RunDir::open(&args.output, &config, args.resume)?;
    let done = state.map_or(0, |s| s.step);
    let bar = step_bar(config.steps, done);
    let started = std::time::Instant::now();
    let mut held_out = String::new();
    train_beat_network(&config, &run, Some(done), &mut |s| {
        bar.set_position(s.step as u64);
        if let Some(h) = s.held_out {
            held_out = format!(
                ", held out F {:.3} online / {:.3} offline, {:.0} % at tempo offline, {:.1} beats/min in no beat",
                h.online_f,
                h.offline_f,
                100.0 * h.offline_at_tempo,
                h.no_beat_beats_per_min
            );
            bar.println(format!("step {}{held_out}", s.step));
        }
        bar.set_message(format!(
            "loss {:.4} {:.2} s/step{held_out}",
            s.loss, s.seconds
        ));
    })?;
    bar.finish();
    eprintln!(
        "beat network: {} steps in {:.0} s → {}",
        config.steps - done,
        started.elapsed().as_secs_f64(),
        run.file(conductor_models::train::BEST_BEAT_NETWORK_FILE)
            .display()
    );
    Ok(())
}

/// The lookahead of the beat network in the module file `path`: that of the run whose
/// `config.json` lies beside it, or 0 where none does.
fn run_lookahead_frames(path: &std::path::Path) -> Result<usize> {
    let config = path.with_file_name("config.json");
    if !config.is_file() {
        return Ok(0);
    }
    let run: BeatConfig = conductor_models::train::read_json(&config)
        .context("not a train-beats run's configuration (give --lookahead-frames)")?;
    Ok(run.lookahead_frames)
}

fn export_beats(
    path: &std::path::Path,
    output: &std::path::Path,
    lookahead_frames: Option<usize>,
) -> Result<()> {
    let device = Device::default();
    let net = beat_network::BeatNetwork::load_file(path, false, &device)
        .map_err(|e| anyhow::anyhow!("{}: not a beat network module file: {e}", path.display()))?;
    let lookahead_frames = match lookahead_frames {
        Some(frames) => frames,
        None => run_lookahead_frames(path)?,
    };
    beat_network::onnx::write_onnx(&net, lookahead_frames, output)?;
    let mel: Vec<f32> = Tensor::<2>::random(
        [
            CHECK_SECONDS * conductor_models::contract::MEL_FRAME_HZ as usize,
            conductor_models::contract::N_MELS,
        ],
        Distribution::Uniform(0.0, 1.0),
        &device,
    )
    .into_data()
    .try_to_vec()
    .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let worst = beat_network::onnx::max_difference_with_tract(&net, output, &mel)
        .context("checking the export with tract")?;
    anyhow::ensure!(
        worst < 1e-4,
        "burn and tract disagree by {worst} on the exported beat network"
    );
    eprintln!(
        "{} → {} (burn and tract agree within {worst:.1e})",
        path.display(),
        output.display()
    );
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Times `step` `runs` times after one warm-up.
fn time_steps(runs: usize, mut step: impl FnMut() -> Result<()>) -> Result<Vec<f64>> {
    step()?;
    (0..runs)
        .map(|_| {
            let started = std::time::Instant::now();
            step()?;
            Ok(started.elapsed().as_secs_f64())
        })
        .collect()
}

/// One side of the bench in a process of its own: its step times, printed as JSON as the
/// PyTorch reference prints its own.
fn bench_side(args: &BenchArgs, side: BenchSide) -> Result<()> {
    use conductor_models::kernels::flex_ops::use_own_kernels;
    use conductor_models::train::{Batch, GanBatch, GanTrainer, GanWeights, M2SNetTrainer, Pairs};
    use_own_kernels(matches!(side, BenchSide::Kernels));
    let device = Device::default().autodiff();
    device.seed(1);
    let uniform = Distribution::Uniform(0.0, 1.0);
    let (b, c) = (args.m2snet_batch, args.clip_s);
    let clip = || Batch {
        mel: Tensor::<3>::random([b, 90 * c, 128], uniform, &device),
        motion: Tensor::<4>::random([b, 30 * c, 13, 2], uniform, &device),
    };
    let pairs = Pairs {
        first: clip(),
        second: clip(),
    };
    let mut m2snet = M2SNetTrainer::new(&device, 1e-3);
    let m2snet_s = time_steps(args.runs, || {
        m2snet
            .step(pairs.clone())
            .map(|_| ())
            .map_err(|v| anyhow::anyhow!("M²S-Net loss {v}"))
    })?;
    drop((m2snet, pairs));
    let weights = GanWeights {
        critic_iterations: args.critic_iterations,
        learning_rate: 5e-4,
        adversarial: 1.0,
        sync: 0.05,
        penalty: 10.0,
    };
    let (n, w) = (args.gan_batch, args.window_s);
    let batch = GanBatch {
        music: Tensor::<3>::random([n, 30 * w, 64], uniform, &device),
        real_moves: Tensor::<3>::random([n, 30 * w, 64], uniform, &device),
        real: Tensor::<4>::random([n, 30 * w, 13, 2], uniform, &device),
        noise: Tensor::<3>::random([n, w, 8], Distribution::Normal(0.0, 1.0), &device),
    };
    let shape = generator::GeneratorShape::default();
    let mut gan = GanTrainer::new(&device, m2snet::M2SNet::new(&device), shape, weights);
    let gan_s = time_steps(args.runs, || {
        gan.step(batch.clone())
            .map(|_| ())
            .map_err(|(what, v)| anyhow::anyhow!("{what} {v}"))
    })?;
    println!(
        "{}",
        serde_json::json!({ "m2snet_step_s": m2snet_s, "gan_step_s": gan_s })
    );
    Ok(())
}

/// The bench's figures, each side timed in a fresh process of its own (conductor's, then
/// PyTorch's, round after round) so that no side runs beside memory another has kept.
fn bench(args: &BenchArgs) -> Result<()> {
    use conductor_models::kernels::Simd;
    if let Some(side) = args.side {
        return bench_side(args, side);
    }
    // burn's CPU backend runs on rayon's pool of every core; PyTorch gets as many threads.
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let ours = |side: BenchSide, avx2: bool| -> Result<(f64, f64, String)> {
        let exe = std::env::current_exe().context("finding conductor-train itself")?;
        let mut command = std::process::Command::new(exe);
        command
            .arg("bench")
            .args(["--side", side.name()])
            .args(shape_args(args));
        if avx2 {
            command.env(conductor_models::kernels::SIMD_VARIABLE, Simd::Avx2.name());
        }
        step_medians(command, "conductor-train bench --side")
    };
    let (c, w) = (args.clip_s, args.window_s);
    // burn's own operations, once: far slower, and only for scale.
    let burn_own = ours(BenchSide::BurnOwn, false)?;
    // The kernels' best path on this CPU and, where that is AVX-512's, the AVX2 path beside it
    // (`CONDUCTOR_SIMD=avx2`), compared with PyTorch kept to AVX2 too: a CPU without AVX-512
    // runs both so.
    let avx512 = Simd::chosen() == Some(Simd::Avx512);
    let paths: &[bool] = if avx512 { &[false, true] } else { &[false] };
    // Per round: [M²S-Net, GAN] × (each path of ours, then PyTorch on each), medians of `runs`.
    let mut rounds: Vec<[Vec<f64>; 2]> = Vec::new();
    let mut torch_version = String::new();
    for _ in 0..args.rounds.max(1) {
        let mut round = [Vec::new(), Vec::new()];
        for &avx2 in paths {
            let (m2snet_s, gan_s, _) = ours(BenchSide::Kernels, avx2)?;
            round[0].push(m2snet_s);
            round[1].push(gan_s);
        }
        for &avx2 in paths {
            let (m2snet_s, gan_s, version) = torch_steps(args, threads, avx2)?;
            round[0].push(m2snet_s);
            round[1].push(gan_s);
            torch_version = version;
        }
        rounds.push(round);
    }
    println!(
        "training step, {threads} threads each, median of {} steps, {} rounds alternating (PyTorch {torch_version})",
        args.runs,
        rounds.len(),
    );
    let label = |avx2: bool| match (avx2, avx512) {
        (true, _) => "avx2, forced",
        (false, true) => "avx512",
        (false, false) => "avx2",
    };
    let ours_columns: Vec<String> = paths
        .iter()
        .map(|&avx2| format!("burn (flex, conductor's kernels: {}) | ratio", label(avx2)))
        .collect();
    let torch_columns: Vec<String> = paths
        .iter()
        .map(|&avx2| match avx2 {
            true => "PyTorch (avx2, forced)".to_string(),
            false => "PyTorch".to_string(),
        })
        .collect();
    println!(
        "| step | batch | {} | {} | burn (flex's own operations) | ratio |",
        ours_columns.join(" | "),
        torch_columns.join(" | ")
    );
    println!("|---|---|{}---|---|", "---|---|---|".repeat(paths.len()));
    let names = [
        (
            format!("M²S-Net (Adam, 2 × {c} s clips per window)"),
            args.m2snet_batch,
        ),
        (
            format!(
                "M²S-GAN ({} critic updates + generator, {w} s windows)",
                args.critic_iterations
            ),
            args.gan_batch,
        ),
    ];
    for (stage, (name, batch)) in names.iter().enumerate() {
        let per_window = |s: f64| format!("{s:.2} s = {:.2} windows/s", *batch as f64 / s);
        let column = |k: usize| median(rounds.iter().map(|r| r[stage][k]).collect());
        let mut cells = Vec::new();
        for k in 0..paths.len() {
            // Each path against PyTorch on the same instructions, round by round.
            let torch_k = paths.len() + k;
            let ratios: Vec<f64> = rounds
                .iter()
                .map(|r| r[stage][torch_k] / r[stage][k])
                .collect();
            let (lo, hi) = ratios.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            });
            cells.push(format!(
                "{} | {:.2}× ({lo:.2}–{hi:.2}×)",
                per_window(column(k)),
                median(ratios)
            ));
        }
        let torch: Vec<String> = (0..paths.len())
            .map(|k| per_window(column(paths.len() + k)))
            .collect();
        let own = if stage == 0 { burn_own.0 } else { burn_own.1 };
        println!(
            "| {name} | {batch} | {} | {} | {} | {:.2}× |",
            cells.join(" | "),
            torch.join(" | "),
            per_window(own),
            column(paths.len()) / own
        );
    }
    Ok(())
}

/// PyTorch's switches that keep its CPU kernels to AVX2: ATen's own, MKL's (its matrix
/// products) and oneDNN's.
const TORCH_AVX2: [(&str, &str); 3] = [
    ("ATEN_CPU_CAPABILITY", "avx2"),
    ("MKL_ENABLE_INSTRUCTIONS", "AVX2"),
    ("ONEDNN_MAX_CPU_ISA", "AVX2"),
];

/// One run of the PyTorch reference: its median M²S-Net and GAN steps, s, and its version; with
/// `avx2`, its kernels kept to AVX2 ([`TORCH_AVX2`]).
fn torch_steps(args: &BenchArgs, threads: usize, avx2: bool) -> Result<(f64, f64, String)> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/train_reference.py");
    let mut command = std::process::Command::new(&args.python);
    if avx2 {
        command.envs(TORCH_AVX2);
    }
    command
        .arg(&script)
        .args(["--threads", &threads.to_string()])
        .args(shape_args(args));
    step_medians(command, &format!("{} {}", args.python, script.display()))
        .context("the PyTorch reference (pip install torch)")
}

/// The steps' shape, as both sides of the bench take it.
fn shape_args(args: &BenchArgs) -> Vec<String> {
    [
        ("--runs", args.runs),
        ("--m2snet-batch", args.m2snet_batch),
        ("--clip-s", args.clip_s),
        ("--gan-batch", args.gan_batch),
        ("--window-s", args.window_s),
        ("--critic-iterations", args.critic_iterations),
    ]
    .into_iter()
    .flat_map(|(flag, value)| [flag.to_string(), value.to_string()])
    .collect()
}

/// Runs one side of the bench and reads its JSON: the median M²S-Net and GAN steps, s, and its
/// `torch` version where it gives one.
fn step_medians(mut command: std::process::Command, what: &str) -> Result<(f64, f64, String)> {
    let out = command
        .output()
        .with_context(|| format!("running {what}"))?;
    anyhow::ensure!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let steps: serde_json::Value =
        serde_json::from_slice(&out.stdout).with_context(|| format!("reading {what}'s output"))?;
    let seconds = |key: &str| -> Vec<f64> {
        steps[key]
            .as_array()
            .map(|a| a.iter().filter_map(|v| v.as_f64()).collect())
            .unwrap_or_default()
    };
    Ok((
        median(seconds("m2snet_step_s")),
        median(seconds("gan_step_s")),
        steps["torch"].as_str().unwrap_or("?").to_string(),
    ))
}
