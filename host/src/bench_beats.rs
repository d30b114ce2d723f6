//! `conductor bench --beats`: conductor's beat tracker, causal and offline, beside aubio's causal
//! tracker and librosa's offline one on the same pieces with known beats, every tracker scored
//! by mir_eval (`host/bench/beats_reference.py`); and the causal tracker's CPU time.

use std::path::Path;
use std::time::Instant;

use conductor_models::MelExtractor;
use conductor_models::beats::{track_offline, track_online};
use conductor_models::contract::{MEL_FRAME_HZ, SAMPLE_RATE_HZ};
use conductor_models::metrics::align_ictus;

use crate::bench_conduct::BenchPiece;

/// The trackers conductor brings.
pub const ONLINE: &str = "conductor (online)";
/// The offline pass.
pub const OFFLINE: &str = "conductor (offline)";

/// One tracker on one piece.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct TrackerScore {
    /// F-measure within ±70 ms (mir_eval).
    pub f: f64,
    /// Correct metrical level, total (mir_eval's CMLt).
    pub cmlt: f64,
    /// Any metrical level, total (mir_eval's AMLt).
    pub amlt: f64,
    /// Beats it reported.
    pub beats: usize,
    /// Its beat times, s.
    pub estimated: Vec<f64>,
}

/// One piece's scores, by tracker, in the order of [`trackers`].
#[derive(Clone, Debug)]
pub struct PieceScores {
    /// The piece.
    pub name: String,
    /// Its beats.
    pub reference: Vec<f64>,
    /// `(tracker, score)`.
    pub scores: Vec<(String, TrackerScore)>,
}

/// The whole benchmark.
#[derive(Clone, Debug)]
pub struct BeatsBench {
    /// Per piece.
    pub pieces: Vec<PieceScores>,
    /// CPU time of the causal tracker (activations and filtering) per 10 ms of audio, ms.
    pub online_ms_per_10ms: f64,
}

/// The trackers in the table's order.
pub fn trackers() -> [&'static str; 4] {
    [ONLINE, "aubio (online)", OFFLINE, "librosa (offline)"]
}

#[derive(serde::Deserialize)]
struct ReferenceOutput {
    pieces: Vec<ReferencePiece>,
}

#[derive(serde::Deserialize)]
struct ReferencePiece {
    name: String,
    scores: std::collections::BTreeMap<String, TrackerScore>,
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchBeatsError {
    /// A piece's audio is too short for features.
    #[error("{name}: {source}")]
    Features {
        /// The piece.
        name: String,
        /// Why.
        source: conductor_models::MelError,
    },
    /// Writing the inputs of the Python side.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The Python side failed.
    #[error("{script}: {message}")]
    Reference {
        /// The script.
        script: String,
        /// What it said.
        message: String,
    },
}

/// Runs conductor's trackers on every piece, then the references and the scoring.
pub fn run(
    pieces: &[BenchPiece],
    python: &str,
    script: &Path,
    work_dir: &Path,
) -> Result<BeatsBench, BenchBeatsError> {
    let mut inputs = Vec::new();
    let mut online_s = 0.0;
    let mut audio_s = 0.0;
    for (k, piece) in pieces.iter().enumerate() {
        let mel = MelExtractor::new()
            .extract(&piece.samples)
            .map_err(|source| BenchBeatsError::Features {
                name: piece.name.clone(),
                source,
            })?;
        let started = Instant::now();
        // The causal tracker frame by frame, as the live path runs it.
        let online = track_online(&mel).0.beats;
        online_s += started.elapsed().as_secs_f64();
        audio_s += mel.frames() as f64 / f64::from(MEL_FRAME_HZ);
        let offline = track_offline(&mel).beats;
        let path = work_dir.join(format!("piece-{k}.wav"));
        conductor_models::wav::write_pcm16(&path, &piece.samples, 1, SAMPLE_RATE_HZ).map_err(
            |source| BenchBeatsError::Write {
                path: path.display().to_string(),
                source,
            },
        )?;
        inputs.push(serde_json::json!({
            "name": piece.name,
            "audio": path,
            "reference": piece.beats,
            "estimates": { ONLINE: online, OFFLINE: offline },
        }));
    }
    let input = work_dir.join("pieces.json");
    std::fs::write(&input, serde_json::json!({ "pieces": inputs }).to_string()).map_err(
        |source| BenchBeatsError::Write {
            path: input.display().to_string(),
            source,
        },
    )?;
    let reference_error = |message: String| BenchBeatsError::Reference {
        script: script.display().to_string(),
        message,
    };
    let output = std::process::Command::new(python)
        .arg(script)
        .arg(&input)
        .output()
        .map_err(|e| reference_error(format!("cannot run {python}: {e}")))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        return Err(reference_error(
            stderr.lines().last().unwrap_or("failed").to_string(),
        ));
    }
    let parsed: ReferenceOutput = serde_json::from_slice(&output.stdout)
        .map_err(|e| reference_error(format!("unreadable output: {e}")))?;
    let pieces = parsed
        .pieces
        .into_iter()
        .zip(pieces)
        .map(|(mut scored, piece)| PieceScores {
            name: scored.name,
            reference: piece.beats.clone(),
            scores: trackers()
                .iter()
                .filter_map(|t| Some((t.to_string(), scored.scores.remove(*t)?)))
                .collect(),
        })
        .collect();
    Ok(BeatsBench {
        pieces,
        online_ms_per_10ms: if audio_s > 0.0 {
            online_s / audio_s * 10.0
        } else {
            0.0
        },
    })
}

/// The table: per piece and tracker F, CMLt, AMLt, tempo ratio and median offset; then the
/// medians over the pieces.
pub fn report(bench: &BeatsBench) -> String {
    let mut out = String::from(
        "| piece | tracker | F ±70 ms | CMLt | AMLt | tempo ratio | median offset |\n|---|---|---|---|---|---|---|\n",
    );
    let mut by_tracker: std::collections::BTreeMap<&str, Vec<[f64; 3]>> = Default::default();
    for piece in &bench.pieces {
        let span = piece.reference.last().copied().unwrap_or(0.0) + 1.0;
        for (tracker, score) in &piece.scores {
            let alignment = align_ictus(&score.estimated, span, &piece.reference);
            out.push_str(&format!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {} | {} |\n",
                piece.name,
                tracker,
                score.f,
                score.cmlt,
                score.amlt,
                alignment
                    .tempo_ratio
                    .map_or("–".into(), |r| format!("{r:.2}")),
                alignment
                    .median_offset_s
                    .map_or("–".into(), |o| format!("{:+.0} ms", o * 1e3)),
            ));
            by_tracker
                .entry(tracker)
                .or_default()
                .push([score.f, score.cmlt, score.amlt]);
        }
    }
    out.push_str(
        "\n| tracker | median F | median CMLt | median AMLt | pieces |\n|---|---|---|---|---|\n",
    );
    for tracker in trackers() {
        let Some(rows) = by_tracker.get(tracker) else {
            continue;
        };
        let median = |k: usize| {
            let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            v.sort_by(f64::total_cmp);
            let n = v.len();
            if n % 2 == 1 {
                v[n / 2]
            } else {
                0.5 * (v[n / 2 - 1] + v[n / 2])
            }
        };
        out.push_str(&format!(
            "| {tracker} | {:.2} | {:.2} | {:.2} | {} |\n",
            median(0),
            median(1),
            median(2),
            rows.len()
        ));
    }
    out.push_str(&format!(
        "\ncausal tracker (activations + filtering): {:.3} ms of CPU per 10 ms of audio (goal ≤ 1)\n",
        bench.online_ms_per_10ms
    ));
    out
}
