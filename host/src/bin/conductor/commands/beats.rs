//! `conductor beats`: the beat tracker on a file (offline, or as the live path hears it) or on a
//! microphone.

use std::io::Write as _;
use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use conductor_host::audio::{Drained, MicSource, drain};
use conductor_host::beats::Tracker;
use conductor_models::beats::BeatTrack;
use conductor_models::contract::{MEL_FRAME_HZ, SAMPLE_RATE_HZ};
use conductor_models::{MelSpectrogram, Reference, StreamingMel};

use super::mel::features_of;
use crate::cli::BeatsArgs;

/// Tracks the beats, prints a summary and writes the JSON.
pub fn beats(args: &BeatsArgs) -> Result<()> {
    let tracker = args.tracker.load()?;
    let (mel, what) = match (&args.audio, &args.mic) {
        (_, Some(device)) => (
            listen(device.as_deref(), args.duration, &tracker)?,
            "the microphone".into(),
        ),
        (Some(path), None) => (features_of(path)?, path.display().to_string()),
        (None, None) => bail!("give an audio file or --mic [DEVICE]"),
    };
    let online = args.online || args.mic.is_some();
    let track = if online {
        tracker.online(&mel)?.0
    } else {
        tracker.offline(&mel)?
    };
    let duration_s = mel.frames() as f64 / f64::from(MEL_FRAME_HZ);
    if track.beats.is_empty() {
        bail!(
            "{what}: no beat found in {duration_s:.1} s ({} tracker): silence, noise, or music \
             without a beat it can hear",
            track.mode
        );
    }
    summarise(&what, &track, duration_s);
    let json = serde_json::to_string_pretty(&track).context("beats as JSON")?;
    match &args.output {
        Some(path) => write(path, &json)?,
        None => say!("{json}"),
    }
    Ok(())
}

fn summarise(what: &str, track: &BeatTrack, duration_s: f64) {
    eprintln!(
        "{what}: {} ({} downbeats) over {duration_s:.1} s ({} tracker)",
        track.summary(),
        track.downbeats.len(),
        track.mode,
    );
    if let Some(hint) = fast_beat_hint(track) {
        eprintln!("{hint}");
    }
}

/// Tracked beats at least this fast are likelier a subdivision than the beat one would
/// conduct, beats per minute: conductors beat in one or two above about 150.
const FAST_BEAT_BPM: f64 = 150.0;

/// For beats tracked at [`FAST_BEAT_BPM`] or faster, what to do if they are the music's
/// subdivisions: the bound that leaves the beat at half that tempo inside and them outside.
pub fn fast_beat_hint(track: &BeatTrack) -> Option<String> {
    let bpm = track.median_bpm().filter(|&bpm| bpm >= FAST_BEAT_BPM)?;
    Some(format!(
        "hint: {bpm:.0} BPM is fast for a conducted beat; if the music's beat is half of it, \
         --max-bpm {:.0} (sync.max_bpm) tracks that instead",
        0.7 * bpm
    ))
}

fn write(path: &Path, json: &str) -> Result<()> {
    std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))
}

/// Captures the microphone (the default input, or `device`) until Ctrl-C or `duration_s`,
/// printing each beat as `tracker`'s causal tracker hears it; returns the features heard (the
/// beats tracked again from them are the same: the tracker is causal and deterministic).
fn listen(
    device: Option<&str>,
    duration_s: Option<f64>,
    tracker: &Tracker,
) -> Result<MelSpectrogram> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone()).context("Ctrl-C handler")?;
    }
    let (mic, mut samples, mut resampler) = MicSource::open_resampled(device, 2.0, SAMPLE_RATE_HZ)?;
    eprintln!(
        "listening to {} ({} Hz, {} ch); Ctrl-C stops",
        mic.device, mic.rate_hz, mic.channels
    );
    let mut features = StreamingMel::new(Reference::default());
    let mut stream = tracker.stream()?;
    let (mut resampled, mut frames) = (Vec::new(), Vec::new());
    let mut heard: Vec<f32> = Vec::new();
    let started = Instant::now();
    let drained = drain(&mut samples, mic.stats(), &stop, |block| -> Result<_> {
        if duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            return Ok(ControlFlow::Break(()));
        }
        if let Some(fault) = mic.pace_fault() {
            bail!("{}: {fault}", mic.device);
        }
        resampled.clear();
        resampler
            .push(block, &mut resampled)
            .with_context(|| format!("{}: resampling", mic.device))?;
        features.push(&resampled, &mut frames);
        for frame in frames.drain(..) {
            heard.extend_from_slice(&frame.bands);
            let (_, estimate) = stream.push(&frame.bands)?;
            if estimate.beat {
                let place = estimate
                    .next_beat_in_bar
                    .map(|(k, n)| format!(", next {}/{n}", k + 1))
                    .unwrap_or_default();
                eprint!(
                    "\rbeat at {:7.2} s  {:5.1} BPM  confidence {:.2}{place}    ",
                    estimate.time_s, estimate.tempo_bpm, estimate.confidence
                );
                let _ = std::io::stderr().flush();
            }
        }
        Ok(ControlFlow::Continue(()))
    })?;
    if drained == Drained::Ended {
        bail!("{}: the input device stopped (unplugged?)", mic.device);
    }
    eprintln!();
    MelSpectrogram::from_flat(heard)
        .filter(|m| m.frames() > 0)
        .with_context(|| format!("{}: nothing was heard", mic.device))
}
