//! `conductor-train`: the companion tool that imports, trains and exports the networks (burn).

use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::tensor::{Device, Distribution, Tensor};
use clap::{Parser, Subcommand};

use conductor_models::MelExtractor;
use conductor_models::generator::{self, onnx};
use conductor_models::synthetic::{Renderer, SyntheticPlan, write_synthetic_piece};

/// Import, train and export conductor's networks.
#[derive(Debug, Parser)]
#[command(name = "conductor-train", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load the official M²S-GAN generator checkpoint (PyTorch .pt) and write it as ONNX for the
    /// runtime. The export is checked: burn and tract must agree on a random input.
    ImportOfficial {
        /// The official checkpoint (M2SGAN_official_pretrained.pt).
        checkpoint: PathBuf,
        /// Output ONNX file.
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
    },
}

/// Seconds of random input the export check runs.
const CHECK_SECONDS: usize = 5;

fn main() -> std::process::ExitCode {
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
            synth_dataset(&output, &plan, soundfont.as_deref())
        }
    }
}

fn import_official(checkpoint: &std::path::Path, output: &std::path::Path) -> Result<()> {
    let device = Device::default();
    let generator = generator::load_official(checkpoint, &device)?;
    onnx::write_onnx(&generator, output)?;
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
    let worst = onnx::max_difference_with_tract(&generator, output, mel, noise)
        .with_context(|| format!("checking {} with tract", output.display()))?;
    eprintln!(
        "{} → {} (checked: burn and tract agree within {worst:.1e} on {CHECK_SECONDS} s of random input)",
        checkpoint.display(),
        output.display()
    );
    anyhow::ensure!(
        worst < 1e-4,
        "the exported model differs from burn by {worst:.2e}"
    );
    Ok(())
}

fn synth_dataset(
    root: &std::path::Path,
    plan: &SyntheticPlan,
    soundfont: Option<&std::path::Path>,
) -> Result<()> {
    anyhow::ensure!(
        plan.seconds >= 10.0,
        "pieces of {} s are too short: the networks train on 10 s clips",
        plan.seconds
    );
    let renderer = Renderer::open(soundfont)?;
    let total: usize = plan.splits.iter().map(|(_, n)| n).sum();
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
    bar.finish_and_clear();
    eprintln!(
        "{total} pieces of {} s in {} (rendered with {}) in {:.0} s",
        plan.seconds,
        root.display(),
        renderer.path().display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
