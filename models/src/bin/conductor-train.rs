//! `conductor-train`: the companion tool that imports, trains and exports the networks (burn).

use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::tensor::{Device, Distribution, Tensor};
use clap::{Parser, Subcommand};

use conductor_models::generator::{self, onnx};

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
