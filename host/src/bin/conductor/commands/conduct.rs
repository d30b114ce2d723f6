//! `conductor conduct`, `conductor config show` and `conductor render`.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};

use conductor_host::audio::demo;
use conductor_host::audio::load_for_features;
use conductor_host::render;
use conductor_host::runtime::config::{BusChoice, ModelChoice};
use conductor_host::runtime::control::LiveStatus;
use conductor_host::runtime::{
    ConductConfig, ConductInput, ConductReport, ConductRun, Playback, conduct,
    config::ConductConfigError,
};
use conductor_models::dataset::BeatTimes;

use crate::cli::{ConductArgs, ConfigCommand, ConfigOverrides, RenderArgs};

/// The configuration: defaults, then the file, then the flags; checked.
fn effective_config(settings: &ConfigOverrides) -> Result<(ConductConfig, PathBuf)> {
    let (mut config, origin) = ConductConfig::load_or_default(settings.config.as_deref())?;
    let overridden = settings.robot.is_some()
        || settings.map.is_some()
        || settings.bus.is_some()
        || settings.baud.is_some()
        || settings.model.is_some()
        || settings.method.is_some()
        || settings.control_hz.is_some()
        || settings.servo_lag_s.is_some()
        || settings.sync.is_some()
        || settings.tracker.is_some()
        || settings.beat_network.is_some()
        || settings.min_bpm.is_some()
        || settings.max_bpm.is_some()
        || settings.seed.is_some();
    if let Some(v) = &settings.robot {
        config.robot.clone_from(v);
    }
    if let Some(v) = &settings.map {
        config.map = Some(v.clone());
    }
    if let Some(v) = &settings.bus {
        config.bus = BusChoice::from(v.clone());
    }
    if let Some(v) = settings.baud {
        config.baud = Some(v);
    }
    if let Some(v) = &settings.model {
        config.model = ModelChoice::from(v.display().to_string());
    }
    if let Some(v) = settings.method {
        config.method = v;
    }
    if let Some(v) = settings.control_hz {
        config.rates.control_hz = v;
    }
    if let Some(v) = settings.servo_lag_s {
        config.sync.servo_lag_s = v;
    }
    if let Some(v) = settings.sync {
        config.sync.mode = v;
    }
    if let Some(v) = settings.tracker {
        config.sync.tracker = v;
    }
    if let Some(v) = &settings.beat_network {
        config.sync.beat_network = Some(v.clone());
    }
    if let Some(v) = settings.min_bpm {
        config.sync.min_bpm = Some(v);
    }
    if let Some(v) = settings.max_bpm {
        config.sync.max_bpm = Some(v);
    }
    if let Some(v) = settings.seed {
        config.seed = v;
    }
    let origin = if overridden {
        PathBuf::from(format!(
            "{} with the command line's flags",
            origin.display()
        ))
    } else {
        origin
    };
    config
        .validate(&origin)
        .map_err(|e: ConductConfigError| anyhow::anyhow!(e))?;
    Ok((config, origin))
}

/// Runs `conductor config …`.
pub fn config(command: &ConfigCommand) -> Result<()> {
    match command {
        ConfigCommand::Show(settings) => {
            let (config, origin) = effective_config(settings)?;
            say!("# the effective configuration: {}", origin.display());
            say_raw!("{}", config.to_toml());
            Ok(())
        }
    }
}

/// The beats beside an audio file: NAME.beats.json, or beats.json in its folder.
fn beats_beside(audio: &Path) -> Option<PathBuf> {
    let named = audio.with_extension("beats.json");
    let folder = audio.with_file_name("beats.json");
    [named, folder].into_iter().find(|p| p.exists())
}

/// `conductor-recording`, or the first of `-2`, `-3` … not taken.
fn fresh_recording_dir() -> PathBuf {
    let base = PathBuf::from("conductor-recording");
    if !base.exists() {
        return base;
    }
    (2..)
        .map(|i| PathBuf::from(format!("conductor-recording-{i}")))
        .find(|p| !p.exists())
        .unwrap_or(base)
}

/// Runs `conductor conduct`.
pub fn conduct_command(args: &ConductArgs) -> Result<()> {
    let (config, origin) = effective_config(&args.settings)?;
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration must be positive");
    }
    let faults = args
        .faults
        .as_deref()
        .map(super::sim::read_checked_scenario)
        .transpose()?;
    let input = match (&args.audio, &args.mic) {
        (_, Some(device)) => ConductInput::Mic {
            device: device.clone(),
        },
        (Some(path), None) => {
            let samples = load_for_features(path)?;
            let beats_file = args.beats.clone().or_else(|| beats_beside(path));
            let beats = beats_file
                .map(|p| BeatTimes::read(&p).map(|b| b.beats))
                .transpose()?;
            ConductInput::File {
                samples: Arc::new(samples),
                label: path.display().to_string(),
                beats,
                live: args.live,
            }
        }
        (None, None) => {
            let (samples, beats) = demo::demo().context("the bundled demo")?;
            ConductInput::File {
                samples: Arc::new(samples),
                label: demo::DEMO_NAME.to_string(),
                beats: Some(beats),
                live: args.live,
            }
        }
    };
    let record = if args.no_record {
        None
    } else {
        Some(args.record.clone().unwrap_or_else(fresh_recording_dir))
    };
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the Ctrl-C handler")?;
    }
    let length_s = match &input {
        ConductInput::File { samples, .. } => {
            Some(samples.len() as f64 / f64::from(conductor_models::contract::SAMPLE_RATE_HZ))
        }
        ConductInput::Mic { .. } => None,
    };
    if let ConductInput::File { label, .. } = &input {
        eprintln!(
            "conducting {label} on {} over {} (Ctrl-C stops softly)",
            config.robot, config.bus
        );
    }
    let status = Arc::new(LiveStatus::default());
    let printer = std::io::stderr()
        .is_terminal()
        .then(|| spawn_status_line(status.clone(), length_s))
        .flatten();
    let report = conduct(ConductRun {
        config: &config,
        config_origin: &origin,
        input,
        record: record.as_deref(),
        duration_s: args.duration,
        status: status.clone(),
        faults,
        stop,
        playback: match (&args.output, args.no_play) {
            (_, true) => Playback::Off,
            (Some(device), false) => Playback::Device(device.clone()),
            (None, false) => Playback::Default,
        },
    });
    status.done.store(true, Ordering::Relaxed);
    if let Some(printer) = printer {
        let _ = printer.join();
    }
    let report = report?;
    summary(&report);
    if let Some(dir) = &record {
        if let Some(e) = &report.recording_error {
            eprintln!("warning: the recording is incomplete: {e}");
        }
        let page = dir.join("view.html");
        match render::render(dir, &page) {
            Ok(written) => eprintln!(
                "recording in {}; open {} in a browser{}",
                dir.display(),
                page.display(),
                written
                    .plot
                    .map_or_else(String::new, |p| format!(" (beat plot: {})", p.display()))
            ),
            Err(e) => eprintln!("warning: the page could not be written: {e:#}"),
        }
    }
    if report.outcome.stop.is_fault() {
        bail!("the run stopped softly on a fault: {}", report.outcome.stop);
    }
    Ok(())
}

/// A status line on stderr, twice a second, until the loop is done.
fn spawn_status_line(
    status: Arc<LiveStatus>,
    length_s: Option<f64>,
) -> Option<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("status".into())
        .spawn(move || {
            while !status.done.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_millis(500));
                let at = status.audio_ms.load(Ordering::Relaxed) as f64 / 1e3;
                let of = length_s.map_or_else(String::new, |l| format!(" / {l:.1} s"));
                eprint!(
                    "\r{at:7.1} s{of}  {} cycles  {} late  {} frames rejected   ",
                    status.cycles.load(Ordering::Relaxed),
                    status.overruns.load(Ordering::Relaxed),
                    status.rejected.load(Ordering::Relaxed)
                );
            }
            eprintln!();
        })
        .ok()
}

fn summary(report: &ConductReport) {
    let c = &report.outcome.counters;
    eprintln!(
        "stopped: {} (soft stop {}, torque {})",
        report.outcome.stop,
        if report.outcome.soft_stopped {
            "completed"
        } else {
            "cut short"
        },
        if report.outcome.torque_off {
            "off"
        } else {
            "NOT confirmed off"
        }
    );
    eprintln!(
        "{} cycles ({} overruns), {} keypoint frames ({} rejected), {} reads with servos missing, {} cycles without a read, {} telemetry messages dropped; the retargeter kept {} cycles within the servos' speed, the limiter held back {}, ranges clipped {}",
        c.cycles,
        c.overruns,
        c.frames,
        c.rejected(),
        c.partial_reads,
        c.failed_reads,
        report.telemetry_dropped,
        c.retarget_bounded_cycles,
        c.motion_limited_cycles,
        c.position_limited_cycles
    );
    if let Some(p) = &report.playback {
        match (&p.device, &p.silent_because) {
            (Some(device), _) => eprintln!(
                "music played on {device}{}{}{}",
                p.latency_s.map_or_else(String::new, |l| format!(
                    ", {:.0} ms output latency",
                    l * 1e3
                )),
                match p.underruns {
                    0 => String::new(),
                    n => format!(", {n} underruns (the sound missed a moment)"),
                },
                if p.failed {
                    "; the device failed during the run (the loop ran on by the wall clock)"
                } else {
                    ""
                }
            ),
            (None, Some(why)) => eprintln!(
                "warning: the music was not played: {why} (--no-play conducts in silence without \
                 this warning)"
            ),
            (None, None) => {}
        }
    }
    if let Some(t) = &report.tracking {
        eprintln!(
            "servo lag {:.1} ms; tracking error {:.4} rad RMS over a motion of {:.3} rad RMS",
            t.servo_lag_s * 1e3,
            t.rms_error_rad,
            t.rms_motion_rad
        );
    }
    if let Some(load) = &report.simulated_load
        && let Some(worst) = load
            .iter()
            .filter_map(|l| l.max_torque_nm.map(|m| (l, l.peak_torque_nm / m)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    {
        eprintln!(
            "simulated load: peak torque {:.0} % of the motor's limit ({}, {:.2} N·m)",
            worst.1 * 100.0,
            worst.0.joint,
            worst.0.peak_torque_nm
        );
    }
    if let Some(track) = &report.tracked_beats {
        eprintln!("beats tracked: {}; strokes locked to them", track.summary());
        if let Some(hint) = super::beats::fast_beat_hint(track) {
            eprintln!("{hint}");
        }
    }
    if let Some(b) = &report.beats {
        let against = match report.beats_reference.as_deref() {
            Some("tracked") => " (against the tracked beats: no beats.json beside the file)",
            _ => "",
        };
        let offset = |a: &conductor_models::metrics::BeatAlignment| {
            a.median_offset_s
                .map_or_else(|| "—".into(), |o| format!("{:+.0} ms", o * 1e3))
        };
        eprint!(
            "beats: keypoints F {:.2} (offset {})",
            b.keypoints.f_measure,
            offset(&b.keypoints)
        );
        if let Some(m) = &b.measured {
            eprint!(
                "; the robot's hand F {:.2}, median ictus-to-beat offset {}",
                m.f_measure,
                offset(m)
            );
        }
        eprintln!("{against}");
    }
    let l = &report.latency;
    eprintln!(
        "latency: {:.0} ms from sound to motion ({:.0} ms compensated, {:+.0} ms left)",
        l.total_s * 1e3,
        l.compensated_s * 1e3,
        l.residual_s * 1e3
    );
}

/// Runs `conductor render`.
pub fn render_command(args: &RenderArgs) -> Result<()> {
    let page = args
        .output
        .clone()
        .unwrap_or_else(|| args.recording.join("view.html"));
    let written = render::render(&args.recording, &page)?;
    eprintln!("{}", page.display());
    if let Some(plot) = written.plot {
        eprintln!("{}", plot.display());
    }
    Ok(())
}
