//! `conductor mel`: an audio file's mel features as a `.npy` array.

use std::path::Path;

use anyhow::Result;

use conductor_host::audio::{self, load_for_features};
use conductor_models::contract::N_MELS;
use conductor_models::npy;
use conductor_models::{MelExtractor, MelSpectrogram};

use crate::cli::MelArgs;

/// An audio file's mel features (decoded, mixed down and resampled first).
pub fn features_of(path: &Path) -> Result<MelSpectrogram> {
    let samples = load_for_features(path)?;
    MelExtractor::new().extract(&samples).map_err(|source| {
        audio::AudioError::TooShort {
            path: path.to_path_buf(),
            source,
        }
        .into()
    })
}

/// `conductor mel AUDIO -o MEL.npy`.
pub fn mel(args: MelArgs) -> Result<()> {
    let mel = features_of(&args.audio)?;
    npy::write_f32(
        &args.output,
        &[mel.frames() as u64, N_MELS as u64],
        mel.as_flat(),
    )?;
    eprintln!(
        "{}: {} mel frames at 90 Hz → {}",
        args.audio.display(),
        mel.frames(),
        args.output.display()
    );
    Ok(())
}
