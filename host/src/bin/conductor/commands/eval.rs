//! `conductor eval`: the model-free metrics of a generated motion, as JSON.

use anyhow::{Context, Result};

use conductor_models::dataset::BeatTimes;
use conductor_models::metrics::{beat_alignment, motion_metrics};
use conductor_models::npy;

use crate::cli::EvalArgs;

pub fn eval(args: &EvalArgs) -> Result<()> {
    let predicted = npy::read_motion(&args.predicted)?;
    let truth = npy::read_motion(&args.truth)?;
    let metrics = motion_metrics(&predicted, &truth).with_context(|| {
        format!(
            "comparing {} with {}",
            args.predicted.display(),
            args.truth.display()
        )
    })?;
    let mut report = serde_json::json!({
        "frames": predicted.frames(),
        "metrics": metrics,
    });
    if let Some(path) = &args.beats {
        let beats = BeatTimes::read(path)?;
        report["beat_alignment"] = serde_json::to_value(beat_alignment(&predicted, &beats.beats))?;
        report["truth_beat_alignment"] =
            serde_json::to_value(beat_alignment(&truth, &beats.beats))?;
    }
    say!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
