//! Real scores: standard MIDI files with their beats (`NAME.mid` + `NAME.beats.json`, as
//! `tools/music21_scores.py` exports music21's corpus), rendered and conducted like the composed
//! pieces. The score's dynamics are read from the rendered audio: its loudness, in 0.25 s
//! frames, between the piece's own quiet (5th percentile) and loud (95th) ends.

use std::path::{Path, PathBuf};

use super::score::{Metre, Score};
use super::{RenderError, Renderer};
use crate::contract::SAMPLE_RATE_HZ;
use crate::dataset::{BeatTimes, DatasetError};

/// A MIDI file and its beats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScoreFile {
    /// `NAME.mid`.
    pub midi: PathBuf,
    /// `NAME.beats.json`.
    pub beats: PathBuf,
}

/// The `NAME.mid` files of `dir` that have a `NAME.beats.json` beside them, by name.
pub fn score_files(dir: &Path) -> Result<Vec<ScoreFile>, DatasetError> {
    let mut files: Vec<ScoreFile> = std::fs::read_dir(dir)
        .map_err(|source| DatasetError::Io {
            path: dir.to_path_buf(),
            source,
        })?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mid"))
        .filter_map(|midi| {
            let beats = midi.with_extension("beats.json");
            beats.is_file().then_some(ScoreFile { midi, beats })
        })
        .collect();
    files.sort_by(|a, b| a.midi.cmp(&b.midi));
    Ok(files)
}

/// Errors of a real score.
#[derive(Debug, thiserror::Error)]
pub enum ScoreError {
    /// The MIDI file cannot be rendered.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The beats cannot be read.
    #[error(transparent)]
    Beats(#[from] DatasetError),
    /// The beats do not describe the music.
    #[error("{path}: {reason}")]
    Mismatch {
        /// The beats file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Renders `file` and makes the [`Score`] its conductor follows: the file's beats and metre, the
/// audio's loudness as the dynamics. Returns the score and the audio.
pub fn render_score(
    file: &ScoreFile,
    renderer: &Renderer,
) -> Result<(Score, Vec<f32>), ScoreError> {
    let audio = renderer.render_midi(&file.midi)?;
    let beats = BeatTimes::read(&file.beats)?;
    let duration_s = audio.len() as f64 / f64::from(SAMPLE_RATE_HZ);
    let mismatch = |reason: String| ScoreError::Mismatch {
        path: file.beats.clone(),
        reason,
    };
    if beats.beats.len() < 2 {
        return Err(mismatch("fewer than two beats".into()));
    }
    if beats.beats.last().is_some_and(|b| *b > duration_s + 1.0) {
        return Err(mismatch(format!(
            "beats run past the music's {duration_s:.1} s"
        )));
    }
    let (numerator, denominator) = beats
        .time_signatures
        .first()
        .map_or((4, 4), |&(n, d, _)| (n, d));
    let compound = denominator == 8 && numerator % 3 == 0;
    let metre = Metre {
        numerator,
        denominator,
        beats_per_bar: if compound {
            numerator as usize / 3
        } else {
            numerator as usize
        },
        subdivision: if compound { 3 } else { 2 },
    };
    Ok((
        Score {
            metre,
            programs: Vec::new(),
            notes: Vec::new(),
            beats,
            dynamics: loudness_plan(&audio),
            duration_s,
        },
        audio,
    ))
}

/// The audio's loudness as a dynamics plan in [0.2, 1]: RMS in dB per 0.25 s, mapped linearly
/// from the 5th to the 95th percentile.
fn loudness_plan(audio: &[f32]) -> Vec<(f64, f64)> {
    let frame = SAMPLE_RATE_HZ as usize / 4;
    let db: Vec<f64> = audio
        .chunks(frame)
        .map(|c| {
            let power = c.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / c.len() as f64;
            10.0 * power.max(1e-12).log10()
        })
        .collect();
    let mut sorted = db.clone();
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (quiet, loud) = (at(0.05), at(0.95));
    db.iter()
        .enumerate()
        .map(|(i, d)| {
            let t = (i as f64 + 0.5) * frame as f64 / f64::from(SAMPLE_RATE_HZ);
            let x = if loud > quiet {
                ((d - quiet) / (loud - quiet)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            (t, 0.2 + 0.8 * x)
        })
        .collect()
}
