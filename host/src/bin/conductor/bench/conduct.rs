//! `conductor bench --conduct`: whole conducting runs on the simulator (real time, the real
//! serial driver on a pseudo-terminal) over pieces with known beats: the latency budget stage
//! by stage, and where the robot's beats land against the music's.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use conductor_models::dataset::BeatTimes;
use conductor_sim::Scenario;

use conductor_host::audio::demo;
use conductor_host::audio::load_for_features;
use conductor_host::inference::median_p99;
use conductor_host::runtime::{
    ConductConfig, ConductInput, ConductReport, ConductRun, Playback, conduct,
};

/// A piece to conduct.
#[derive(Clone, Debug)]
pub struct BenchPiece {
    /// Its name.
    pub name: String,
    /// Its samples at the feature rate.
    pub samples: Arc<Vec<f32>>,
    /// Its beats, s.
    pub beats: Vec<f64>,
    /// Its downbeats, s (empty when its beats file has none).
    pub downbeats: Vec<f64>,
}

/// Why a piece could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum BenchConductError {
    /// A piece.
    #[error("{}: {message}", path.display())]
    Piece {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No pieces in the folder.
    #[error("{}: no pieces (NAME.wav with NAME.beats.json, or folders with audio.wav and beats.json)", .0.display())]
    Empty(PathBuf),
    /// A run.
    #[error(transparent)]
    Run(#[from] conductor_host::runtime::ConductError),
}

/// The bundled demo.
pub fn demo_piece() -> Result<BenchPiece, BenchConductError> {
    let (samples, beats) = demo::demo().map_err(|e| BenchConductError::Piece {
        path: PathBuf::from(demo::DEMO_NAME),
        message: conductor_host::error_chain(&e),
    })?;
    Ok(BenchPiece {
        name: "bach-bwv101.7 (demo)".into(),
        samples: Arc::new(samples),
        beats,
        downbeats: demo::demo_downbeats(),
    })
}

/// The pieces of `dir`: `NAME.{wav,flac,…}` with `NAME.beats.json`, or sub-folders holding
/// `audio.wav` and `beats.json` (the synthetic dataset's held-out layout), sorted by name.
pub fn pieces_in(dir: &Path) -> Result<Vec<BenchPiece>, BenchConductError> {
    let unreadable = |path: &Path, message: String| BenchConductError::Piece {
        path: path.to_path_buf(),
        message,
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| unreadable(dir, e.to_string()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    let mut pieces = Vec::new();
    for entry in entries {
        let (audio, beats) = if entry.is_dir() {
            (entry.join("audio.wav"), entry.join("beats.json"))
        } else if entry
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.ends_with(".beats.json"))
        {
            continue;
        } else {
            (entry.clone(), entry.with_extension("beats.json"))
        };
        if !(audio.is_file() && beats.is_file()) {
            continue;
        }
        let samples = load_for_features(&audio)
            .map_err(|e| unreadable(&audio, conductor_host::error_chain(&e)))?;
        let times = BeatTimes::read(&beats)
            .map_err(|e| unreadable(&beats, conductor_host::error_chain(&e)))?;
        pieces.push(BenchPiece {
            name: entry
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            samples: Arc::new(samples),
            beats: times.beats,
            downbeats: times.downbeats,
        });
    }
    if pieces.is_empty() {
        return Err(BenchConductError::Empty(dir.to_path_buf()));
    }
    Ok(pieces)
}

/// Conducts each piece on `config` (read from `config_origin`; with `faults` injected by the
/// simulator; `live`: played in real time through the live path); returns each run's report.
pub fn run(
    pieces: &[BenchPiece],
    config: &ConductConfig,
    config_origin: &Path,
    faults: Option<&Scenario>,
    live: bool,
    mut progress: impl FnMut(&str),
) -> Result<Vec<(String, ConductReport)>, BenchConductError> {
    let mut out = Vec::new();
    for piece in pieces {
        progress(&piece.name);
        let report = conduct(ConductRun {
            config,
            config_origin,
            input: ConductInput::File {
                samples: piece.samples.clone(),
                label: piece.name.clone(),
                beats: Some(piece.beats.clone()),
                live,
            },
            record: None,
            duration_s: None,
            status: Arc::default(),
            faults: faults.cloned(),
            stop: Arc::new(AtomicBool::new(false)),
            playback: Playback::Off,
        })?;
        out.push((piece.name.clone(), report));
    }
    Ok(out)
}

/// The control cycles and the robot's beat alignment of each piece, clean and under wire
/// faults, side by side (the goal under 1 % of each fault: ≤ 2 % of cycles late, the cycle count
/// within 1 % of the clean run's, the robot's beat F within 0.05).
pub fn faults_report(
    clean: &[(String, ConductReport)],
    faulted: &[(String, ConductReport)],
) -> String {
    let mut s = String::from(
        "under wire faults      cycles (clean / faulted / ratio)   late cycles % (clean / faulted)   periods skipped (clean / faulted)   reads missing servos / none, %   robot beat F (clean / faulted)   stop\n",
    );
    for ((name, c), (_, f)) in clean.iter().zip(faulted) {
        let (cc, fc) = (&c.outcome.counters, &f.outcome.counters);
        let percent = |n: u64, of: u64| 100.0 * n as f64 / of.max(1) as f64;
        let robot_f = |r: &ConductReport| {
            r.beats
                .as_ref()
                .and_then(|b| b.measured.as_ref())
                .map_or_else(|| "—".into(), |m| format!("{:.2}", m.f_measure))
        };
        s += &format!(
            "{:<22} {:>6} / {:>6} / {:>5.3}            {:>5.1} / {:<5.1}                   {:>5} / {:<5}                         {:>5.1} / {:<5.1}                      {:>4} / {:<4}                   {}\n",
            name.chars().take(22).collect::<String>(),
            cc.cycles,
            fc.cycles,
            fc.cycles as f64 / cc.cycles.max(1) as f64,
            percent(cc.overruns, cc.cycles),
            percent(fc.overruns, fc.cycles),
            cc.skipped_periods,
            fc.skipped_periods,
            percent(fc.partial_reads, fc.cycles),
            percent(fc.failed_reads, fc.cycles),
            robot_f(c),
            robot_f(f),
            f.outcome.stop,
        );
    }
    s
}

/// The robot's beat alignment of each piece through the file path and the live path, side by
/// side (the goal: the live path's F within 0.05 of the file path's).
pub fn live_report(file: &[(String, ConductReport)], live: &[(String, ConductReport)]) -> String {
    let measured = |r: &ConductReport| r.beats.as_ref().and_then(|b| b.measured.clone());
    let mut s = String::from(
        "live path              robot beat F (file / live / difference)   tempo ratio (file / live)   median ictus − beat, ms (file / live)\n",
    );
    for ((name, f), (_, l)) in file.iter().zip(live) {
        let (mf, ml) = (measured(f), measured(l));
        let fm = |m: &Option<conductor_models::metrics::BeatAlignment>| {
            m.as_ref()
                .map_or_else(|| "—".into(), |m| format!("{:.2}", m.f_measure))
        };
        let ratio = |m: &Option<conductor_models::metrics::BeatAlignment>| {
            m.as_ref()
                .and_then(|m| m.tempo_ratio)
                .map_or_else(|| "—".into(), |r| format!("{r:.2}"))
        };
        let difference = match (&mf, &ml) {
            (Some(a), Some(b)) => format!("{:+.2}", b.f_measure - a.f_measure),
            _ => "—".into(),
        };
        let offset = |m: &Option<conductor_models::metrics::BeatAlignment>| {
            ms(m.as_ref().and_then(|m| m.median_offset_s))
        };
        s += &format!(
            "{:<22} {:>5} / {:>5} / {:>5}                     {:>5} / {:<5}               {:>6} / {:<6}\n",
            name.chars().take(22).collect::<String>(),
            fm(&mf),
            fm(&ml),
            difference,
            ratio(&mf),
            ratio(&ml),
            offset(&mf),
            offset(&ml),
        );
    }
    s
}

fn ms(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), |v| format!("{:+.0}", v * 1e3))
}

/// The figures as text: one row a piece, then the latency budget of the first.
pub fn report(results: &[(String, ConductReport)]) -> String {
    let mut s = String::new();
    s += "piece                          servo lag  beat F (keypoints / robot)  robot tempo ratio  median ictus − beat, ms (keypoints / commanded, when due / robot)\n";
    let mut robot_offsets = Vec::new();
    for (name, r) in results {
        let b = r.beats.as_ref();
        let f = |a: Option<&conductor_models::metrics::BeatAlignment>| {
            a.map_or_else(|| "—".into(), |a| format!("{:.2}", a.f_measure))
        };
        let offset = |a: Option<&conductor_models::metrics::BeatAlignment>| {
            ms(a.and_then(|a| a.median_offset_s))
        };
        let measured = b.and_then(|b| b.measured.as_ref());
        if let Some(o) = measured.and_then(|m| m.median_offset_s) {
            robot_offsets.push(o.abs());
        }
        s += &format!(
            "{:<30} {:>6} ms  {:>10} / {:<13}  {:>17}  {:>6} / {:>6} / {:>6}\n",
            name.chars().take(30).collect::<String>(),
            r.tracking
                .as_ref()
                .map_or_else(|| "—".into(), |t| format!("{:.0}", t.servo_lag_s * 1e3)),
            f(b.map(|b| &b.keypoints)),
            f(measured),
            measured
                .and_then(|m| m.tempo_ratio)
                .map_or_else(|| "—".into(), |r| format!("{r:.2}")),
            offset(b.map(|b| &b.keypoints)),
            offset(b.and_then(|b| b.commanded.as_ref())),
            offset(measured),
        );
    }
    let (median_abs, _) = median_p99(&robot_offsets);
    s += &format!(
        "median |ictus − beat| of the robot's hand over {} pieces: {:.0} ms (goal ≤ 50 ms)\n",
        robot_offsets.len(),
        median_abs * 1e3
    );
    if let Some((_, r)) = results.first() {
        let l = &r.latency;
        s += "\nlatency budget (first piece), ms:\n";
        for (stage, value) in [
            ("features (STFT half window)", Some(l.features_window_s)),
            ("model lookahead", Some(l.model_lookahead_s)),
            ("inference per frame, median", Some(l.inference_s)),
            ("inference per frame, p99", Some(l.inference_p99_s)),
            ("control cycle's work, median", Some(l.control_work_s)),
            ("control cycle's work, p99", Some(l.control_work_p99_s)),
            ("servo response (measured lag)", l.servo_lag_s),
            ("total, sound to motion", Some(l.total_s)),
            (
                "compensated (file: runs ahead of play-out, leads by the servo lag)",
                Some(l.compensated_s),
            ),
            ("left", Some(l.residual_s)),
        ] {
            s += &format!(
                "  {stage:<66} {}\n",
                value.map_or_else(|| "—".into(), |v| format!("{:7.1}", v * 1e3))
            );
        }
    }
    s
}
