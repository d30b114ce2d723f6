//! `conductor bench --beats`: conductor's beat tracker, causal and offline, beside aubio's causal
//! tracker and librosa's offline one on the same pieces with known beats, every tracker scored
//! by mir_eval (`host/bench/beats_reference.py`); the bars conductor's trackers name, against
//! the scores' downbeats; and the causal tracker's CPU time.

use std::path::Path;
use std::time::Instant;

use conductor_models::MelExtractor;
use conductor_models::beats::{
    BeatTrack, track_offline as onset_offline, track_online as onset_online,
};
use conductor_models::contract::{MEL_FRAME_HZ, N_MELS, SAMPLE_RATE_HZ};
use conductor_models::metrics::align_ictus;

use super::conduct::BenchPiece;
use conductor_host::beats::{BeatNetworkError, Tracker};

/// The trackers conductor brings: the causal tracker on the onset function (the runtime's).
pub const ONLINE: &str = "conductor (online)";
/// The offline pass on the onset function.
pub const OFFLINE: &str = "conductor (offline)";
/// The causal tracker on the beat network's activations, the network streamed.
pub const NETWORK_ONLINE: &str = "conductor network (online)";
/// The offline pass on the beat network's activations.
pub const NETWORK_OFFLINE: &str = "conductor network (offline)";

/// One tracker on one piece.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct TrackerScore {
    /// F-measure within ±70 ms (mir_eval).
    pub f: f64,
    /// Correct metrical level, total (mir_eval's CMLt).
    pub cmlt: f64,
    /// Any metrical level, total (mir_eval's AMLt).
    pub amlt: f64,
    /// Its beat times, s.
    pub estimated: Vec<f64>,
}

/// The bar one of conductor's trackers names for a piece.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarScore {
    /// Beats per bar, when the tracker names a bar.
    pub beats_per_bar: Option<usize>,
    /// F-measure within ±70 ms of its downbeats against the score's (when it names a bar and
    /// the score has downbeats).
    pub downbeat_f: Option<f64>,
}

impl BarScore {
    fn of(track: &BeatTrack, piece: &BenchPiece) -> Self {
        let span = piece.beats.last().copied().unwrap_or(0.0) + 1.0;
        Self {
            beats_per_bar: track.beats_per_bar,
            downbeat_f: (track.beats_per_bar.is_some() && !piece.downbeats.is_empty())
                .then(|| align_ictus(&track.downbeats, span, &piece.downbeats).f_measure),
        }
    }
}

/// One piece's scores, by tracker, in the order of [`trackers`].
#[derive(Clone, Debug)]
pub struct PieceScores {
    /// The piece.
    pub name: String,
    /// Its beats.
    pub reference: Vec<f64>,
    /// Its score's beats per bar (from its second bar), when its downbeats are known.
    pub reference_bar: Option<usize>,
    /// `(tracker, score)`.
    pub scores: Vec<(String, TrackerScore)>,
    /// `(tracker, bar)` for conductor's trackers, in the order of [`CONDUCTOR_TRACKERS`].
    pub bars: Vec<(&'static str, BarScore)>,
}

/// Conductor's trackers, which also name the bar.
pub const CONDUCTOR_TRACKERS: [&str; 4] = [ONLINE, NETWORK_ONLINE, OFFLINE, NETWORK_OFFLINE];

/// The beats per bar of a score: how many beats lie from its second downbeat to its third
/// (the first bar may be a pickup).
fn score_bar(beats: &[f64], downbeats: &[f64]) -> Option<usize> {
    let (from, to) = (*downbeats.get(1)?, *downbeats.get(2)?);
    let n = beats
        .iter()
        .filter(|b| **b >= from - 1e-3 && **b < to - 1e-3)
        .count();
    (n > 0).then_some(n)
}

/// The whole benchmark.
#[derive(Clone, Debug)]
pub struct BeatsBench {
    /// Per piece.
    pub pieces: Vec<PieceScores>,
    /// CPU time of the causal tracker on onsets per 10 ms of audio, ms.
    pub online_ms_per_10ms: f64,
    /// CPU time of the causal tracker on the network (streamed frame by frame) per 10 ms of
    /// audio, ms.
    pub network_ms_per_10ms: f64,
}

/// The trackers in the table's order.
pub fn trackers() -> [&'static str; 6] {
    [
        ONLINE,
        NETWORK_ONLINE,
        "aubio (online)",
        OFFLINE,
        NETWORK_OFFLINE,
        "librosa (offline)",
    ]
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
    #[error("{name}")]
    Features {
        /// The piece.
        name: String,
        /// Why.
        source: conductor_models::MelError,
    },
    /// The beat network cannot be loaded or run.
    #[error(transparent)]
    Network(#[from] BeatNetworkError),
    /// Writing the inputs of the Python side.
    #[error("writing {path}")]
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

/// Runs conductor's trackers (the onset function's and those of `network`, the beat
/// networks' trackers at their own tempo range) on every piece, then the references and the
/// scoring.
pub fn run(
    pieces: &[BenchPiece],
    python: &str,
    script: &Path,
    work_dir: &Path,
    network: &Tracker,
) -> Result<BeatsBench, BenchBeatsError> {
    let mut inputs = Vec::new();
    let mut bars = Vec::new();
    let mut online_s = 0.0;
    let mut network_s = 0.0;
    let mut audio_s = 0.0;
    for (k, piece) in pieces.iter().enumerate() {
        let mel = MelExtractor::new()
            .extract(&piece.samples)
            .map_err(|source| BenchBeatsError::Features {
                name: piece.name.clone(),
                source,
            })?;
        // The causal tracker frame by frame, as the live path runs it.
        let started = Instant::now();
        let online = onset_online(&mel).0;
        online_s += started.elapsed().as_secs_f64();
        // The same on the network's activations, the network streamed.
        let mut stream = network.stream()?;
        let started = Instant::now();
        let mut network_online = Vec::new();
        for t in 0..mel.frames() {
            let bands: &[f32; N_MELS] = mel.frame(t).try_into().unwrap_or(&[0.0; N_MELS]);
            let (_, estimate) = stream.push(bands)?;
            if estimate.beat {
                network_online.push(estimate.time_s);
            }
        }
        network_s += started.elapsed().as_secs_f64();
        audio_s += mel.frames() as f64 / f64::from(MEL_FRAME_HZ);
        let offline = onset_offline(&mel);
        // The networks run over the whole piece for the offline pass and for the bar of the
        // streamed tracker, which its causal twin on these activations gives (equal, tested).
        let network_offline = network.offline(&mel)?;
        let network_online_bar = BarScore::of(&network.online(&mel)?.0, piece);
        bars.push(vec![
            (ONLINE, BarScore::of(&online, piece)),
            (NETWORK_ONLINE, network_online_bar),
            (OFFLINE, BarScore::of(&offline, piece)),
            (NETWORK_OFFLINE, BarScore::of(&network_offline, piece)),
        ]);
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
            "estimates": {
                ONLINE: online.beats,
                OFFLINE: offline.beats,
                NETWORK_ONLINE: network_online,
                NETWORK_OFFLINE: network_offline.beats,
            },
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
        .zip(bars)
        .map(|((mut scored, piece), bars)| PieceScores {
            name: scored.name,
            reference: piece.beats.clone(),
            reference_bar: score_bar(&piece.beats, &piece.downbeats),
            scores: trackers()
                .iter()
                .filter_map(|t| Some((t.to_string(), scored.scores.remove(*t)?)))
                .collect(),
            bars,
        })
        .collect();
    Ok(BeatsBench {
        pieces,
        online_ms_per_10ms: per_10ms(online_s, audio_s),
        network_ms_per_10ms: per_10ms(network_s, audio_s),
    })
}

/// CPU seconds over audio seconds, as ms per 10 ms.
fn per_10ms(cpu_s: f64, audio_s: f64) -> f64 {
    if audio_s > 0.0 {
        cpu_s / audio_s * 10.0
    } else {
        0.0
    }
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
        let median = |k: usize| median(rows.iter().map(|r| r[k]).collect()).unwrap_or(0.0);
        out.push_str(&format!(
            "| {tracker} | {:.2} | {:.2} | {:.2} | {} |\n",
            median(0),
            median(1),
            median(2),
            rows.len()
        ));
    }
    out.push_str(&bars_report(bench));
    out.push_str(&format!(
        "\ncausal tracker (activations + filtering), ms of CPU per 10 ms of audio (goal ≤ 1): onsets {:.3}, network streamed {:.3}\n",
        bench.online_ms_per_10ms, bench.network_ms_per_10ms
    ));
    out
}

/// The median (of the middle two for an even count); `None` when empty.
fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some(0.5 * (values[n / 2 - 1] + values[n / 2])),
    }
}

/// The bars conductor's trackers name (aubio's and librosa's trackers name none): per piece
/// the beats per bar and the downbeats' F (±70 ms) against the score's, "–" where no bar is
/// named; then, per tracker, how many bars it named, how many of them have the score's length,
/// and the median downbeat F over the pieces it named one for.
fn bars_report(bench: &BeatsBench) -> String {
    let mut out = String::from("\n| piece | score's bar |");
    for t in CONDUCTOR_TRACKERS {
        out.push_str(&format!(" {t}: bar · downbeat F |"));
    }
    out.push_str(&format!(
        "\n|---|---|{}\n",
        "---|".repeat(CONDUCTOR_TRACKERS.len())
    ));
    for piece in &bench.pieces {
        out.push_str(&format!(
            "| {} | {} |",
            piece.name,
            piece.reference_bar.map_or("–".into(), |n| n.to_string())
        ));
        for (_, bar) in &piece.bars {
            out.push_str(&match (bar.beats_per_bar, bar.downbeat_f) {
                (Some(n), Some(f)) => format!(" {n} · {f:.2} |"),
                (Some(n), None) => format!(" {n} |"),
                _ => " – |".into(),
            });
        }
        out.push('\n');
    }
    out.push_str(
        "\n| tracker | bars named | of the score's length | median downbeat F where named |\n|---|---|---|---|\n",
    );
    for (k, tracker) in CONDUCTOR_TRACKERS.iter().enumerate() {
        let named: Vec<(&PieceScores, &BarScore)> = bench
            .pieces
            .iter()
            .filter_map(|p| Some((p, &p.bars.get(k)?.1)))
            .filter(|(_, b)| b.beats_per_bar.is_some())
            .collect();
        let right = named
            .iter()
            .filter(|(p, b)| p.reference_bar.is_some() && b.beats_per_bar == p.reference_bar)
            .count();
        let median = median(named.iter().filter_map(|(_, b)| b.downbeat_f).collect())
            .map_or("–".to_string(), |f| format!("{f:.2}"));
        out.push_str(&format!(
            "| {tracker} | {} of {} | {right} | {median} |\n",
            named.len(),
            bench.pieces.len()
        ));
    }
    out
}
