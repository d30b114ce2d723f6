//! `conductor generate`: a whole piece's keypoints, from its audio or its mel features.

use std::path::Path;

use anyhow::{Context, Result, bail};

use conductor_host::inference::{
    Bundled, GeneratorModel, ModelFile, draw_noise, generate_motion, noise_seconds_for,
};
use conductor_host::runtime::config::SyncMode;
use conductor_models::MelSpectrogram;
use conductor_models::beats::lock_to_beats;
use conductor_models::contract::{N_MELS, NOISE_DIM};
use conductor_models::npy;

use super::mel::features_of;
use crate::cli::GenerateArgs;

/// Reads a `(T, C)` or `(1, T, C)` array of finite values.
fn read_sequence(path: &Path, columns: u64) -> Result<Vec<f32>> {
    let array = npy::read_f32(path)?;
    let shape = if array.shape.len() == 3 {
        [Some(1), None, Some(columns)].to_vec()
    } else {
        vec![None, Some(columns)]
    };
    let values = array.expect_shape(path, &shape)?.values;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let columns = columns as usize;
        bail!(
            "{}: row {}, column {} is {} (the network needs finite values)",
            path.display(),
            i / columns,
            i % columns,
            values[i]
        );
    }
    Ok(values)
}

/// `conductor generate`: the offline generator over the whole piece, its strokes locked to
/// the tracked beats unless `--sync none`.
pub fn generate(args: GenerateArgs) -> Result<()> {
    let model_file = ModelFile::from_arg(args.model.as_deref(), Bundled::Offline);
    let mel = match (&args.mel, &args.audio) {
        // read_sequence checked the 128 columns.
        (Some(path), _) => MelSpectrogram::from_flat(read_sequence(path, N_MELS as u64)?)
            .context("mel features of 128 bands")?,
        (None, Some(path)) => features_of(path)?,
        (None, None) => bail!("give an audio file or --mel"),
    };
    let track = match args.sync {
        SyncMode::Beats => Some(args.tracker.load()?.offline(&mel)?),
        SyncMode::None => None,
    };
    let frames = mel.frames();
    let noise = match &args.noise {
        Some(path) => read_sequence(path, NOISE_DIM as u64)?,
        None => {
            let seed = args.seed.unwrap_or_else(rand::random);
            if args.seed.is_none() {
                eprintln!("noise seed {seed} (pass --seed {seed} to repeat this motion)");
            }
            draw_noise(noise_seconds_for(frames), seed)
        }
    };
    let mut model = GeneratorModel::load(model_file)?;
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} windows")
            .context("progress bar template")?,
    );
    bar.set_message("generating");
    let motion = generate_motion(&mut model, mel.as_flat(), &noise, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let motion = match &track {
        Some(track) => {
            eprintln!(
                "beats tracked: {}; strokes locked to them (--sync none keeps the network's timing)",
                track.summary()
            );
            if let Some(hint) = super::beats::fast_beat_hint(track) {
                eprintln!("{hint}");
            }
            lock_to_beats(&motion, &track.beats, &track.beats_in_bar)
        }
        None => motion,
    };
    let shape = motion.shape().map(|d| d as u64);
    npy::write_f32(&args.output, &shape, motion.as_flat())?;
    eprintln!(
        "{} keypoint frames at 30 Hz ({:.2} s) → {}",
        motion.frames(),
        motion.duration_s(),
        args.output.display()
    );
    Ok(())
}
