//! `conductor beats`: the beat tracker on a file, offline or as the live path hears it.

use anyhow::{Context, Result, bail};

use conductor_models::beats::{track_offline, track_online};

use crate::cli::BeatsArgs;
use crate::features_of;

/// Tracks the file's beats, prints a summary and writes the JSON.
pub fn beats(args: &BeatsArgs) -> Result<()> {
    let mel = features_of(&args.audio)?;
    let track = if args.online {
        track_online(&mel).0
    } else {
        track_offline(&mel)
    };
    let duration_s = mel.frames() as f64 / f64::from(conductor_models::contract::MEL_FRAME_HZ);
    if track.beats.is_empty() {
        bail!(
            "{}: no beat found in {duration_s:.1} s ({} tracker): silence, noise, or music without \
             a beat the onsets show",
            args.audio.display(),
            track.mode
        );
    }
    let bar = track
        .beats_per_bar
        .map(|n| {
            format!(
                ", {n} beats to the bar ({} downbeats)",
                track.downbeats.len()
            )
        })
        .unwrap_or_else(|| ", bar not found".into());
    eprintln!(
        "{}: {} beats over {duration_s:.1} s ({} tracker), median tempo {:.1} BPM{bar}",
        args.audio.display(),
        track.beats.len(),
        track.mode,
        track.median_bpm().unwrap_or(0.0),
    );
    let json = serde_json::to_string_pretty(&track).context("beats as JSON")?;
    match &args.output {
        Some(path) => {
            std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?
        }
        None => say!("{json}"),
    }
    Ok(())
}
