//! `conductor listen` (a file played in real time, or a microphone) and `conductor devices`.

use std::io::Write as _;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};

use std::time::Instant;

use conductor_host::audio::load_for_features;
use conductor_host::audio::{FileSource, MicSource, SourceStats};
use conductor_host::inference::GeneratorModel;
use conductor_host::inference::model_file::{Bundled, ModelFile};
use conductor_host::inference::{
    BoundedListener, KeypointStream, Listener, PulsedGenerator, StampedKeypoints, file_reference,
    median_p99,
};
use conductor_host::runtime::listening::{Resampled, latencies_s, listen_to};
use conductor_models::contract::{MOTION_VALUES_PER_FRAME, SAMPLE_RATE_HZ, mel_frames_for_samples};
use conductor_models::{Reference, npy};

use crate::cli::{ListenArgs, ReferenceArg};

/// Runs `conductor listen`.
pub fn listen(args: &ListenArgs) -> Result<()> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        bail!("--speed must be positive");
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the Ctrl-C handler")?;
    }
    match (&args.audio, &args.mic) {
        (Some(audio), None) => listen_file(args, audio, &stop),
        (None, Some(device)) => listen_mic(args, device.as_deref(), &stop),
        _ => bail!("give an audio file or --mic [DEVICE]"),
    }
}

fn load_generator(args: &ListenArgs) -> Result<PulsedGenerator> {
    let model = ModelFile::from_arg(args.model.as_deref(), Bundled::Streaming);
    let pulsed = PulsedGenerator::load(model.clone())?;
    eprintln!(
        "{}: pulsed, lookahead {} frames ({:.2} s)",
        model.label().display(),
        pulsed.delay_frames(),
        pulsed.delay_s()
    );
    Ok(pulsed)
}

/// A microphone, until Ctrl-C: resampled to the feature rate, peak-follower reference.
fn listen_mic(args: &ListenArgs, device: Option<&str>, stop: &AtomicBool) -> Result<()> {
    // The device first: a missing or busy microphone is said before the model loads.
    let (mic, mut samples, resampler) = MicSource::open_resampled(device, 2.0, SAMPLE_RATE_HZ)?;
    eprintln!(
        "listening to \"{}\" ({} Hz, {} ch); Ctrl-C to stop",
        mic.device, mic.rate_hz, mic.channels
    );
    let pulsed = load_generator(args)?;
    let mut listener = Resampled::new(
        resampler,
        Listener::new(pulsed, Reference::default(), None, args.seed),
    );
    let mut off_the_clock = None;
    let (frames, ended) = listen_to(&mut listener, mic.stats(), &mut samples, stop, |l, f| {
        status(mic.stats(), mic.started(), l, f, 1.0);
        // A device that delivers faster or slower than real time is not a microphone.
        off_the_clock = mic.pace_fault();
        if off_the_clock.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })?;
    if ended {
        eprintln!("\nthe input device stopped (unplugged?)");
    }
    eprintln!();
    summary(mic.stats(), mic.started(), &listener, &frames, 1.0);
    record(args, &frames)?;
    match off_the_clock {
        Some(fault) => bail!("\"{}\": {fault}", mic.device),
        None => Ok(()),
    }
}

fn record(args: &ListenArgs, frames: &[StampedKeypoints]) -> Result<()> {
    if let Some(path) = &args.record {
        let values: Vec<f32> = frames.iter().flat_map(|f| f.values).collect();
        npy::write_f32(path, &[frames.len() as u64, 13, 2], &values)?;
        eprintln!(
            "{} keypoint frames at 30 Hz → {}",
            frames.len(),
            path.display()
        );
    }
    Ok(())
}

/// A file played in real time.
fn listen_file(args: &ListenArgs, audio_path: &std::path::Path, stop: &AtomicBool) -> Result<()> {
    let audio = load_for_features(audio_path)?;
    let total = audio.len();
    let reference = match args.reference {
        ReferenceArg::File => file_reference(&audio),
        ReferenceArg::Follow => Reference::default(),
    };
    match args.lookahead_s {
        None => {
            let listener = Listener::new(load_generator(args)?, reference, Some(total), args.seed);
            play_file(args, listener, audio, stop)
        }
        Some(lookahead_s) => {
            let file = ModelFile::from_arg(args.model.as_deref(), Bundled::Offline);
            let model = GeneratorModel::load(file.clone())?;
            eprintln!(
                "{}: sliding {} s window, {lookahead_s} s lookahead",
                file.label().display(),
                args.window_s
            );
            let listener = BoundedListener::new(
                model,
                reference,
                Some(total),
                args.seed,
                args.window_s,
                lookahead_s,
            )?;
            play_file(args, listener, audio, stop)
        }
    }
}

fn play_file<L: KeypointStream>(
    args: &ListenArgs,
    mut listener: L,
    audio: Vec<f32>,
    stop: &AtomicBool,
) -> Result<()> {
    let total = audio.len();
    let (source, mut samples) = FileSource::play(audio, 2.0, args.speed);
    let (mut frames, ended) =
        listen_to(&mut listener, source.stats(), &mut samples, stop, |l, f| {
            status(source.stats(), source.started(), l, f, args.speed);
            ControlFlow::Continue(())
        })?;
    if ended {
        listener.finish(&mut frames)?;
    }
    if stop.load(Ordering::Relaxed) {
        eprintln!("\nstopped");
    }
    status(
        source.stats(),
        source.started(),
        &listener,
        &frames,
        args.speed,
    );
    eprintln!();
    let keep = mel_frames_for_samples(total) / 3;
    frames.retain(|f| f.index < keep);
    summary(
        source.stats(),
        source.started(),
        &listener,
        &frames,
        args.speed,
    );
    record(args, &frames)
}

fn status(
    stats: &SourceStats,
    started: Instant,
    listener: &dyn KeypointStream,
    frames: &[StampedKeypoints],
    speed: f64,
) {
    let played = started.elapsed().as_secs_f64() * speed;
    let (inference, inference_p99) = median_p99(listener.inference_s());
    let recent = &frames[frames.len().saturating_sub(90)..];
    let (latency, _) = median_p99(&latencies_s(started, recent, speed));
    // Frames per second over the last three seconds' frames (of audio time, at `speed`).
    let rate = match (recent.first(), recent.last()) {
        (Some(a), Some(b)) if b.ready > a.ready => {
            (recent.len() - 1) as f64 / b.ready.duration_since(a.ready).as_secs_f64() / speed
        }
        _ => 0.0,
    };
    eprint!(
        "\r{played:7.1} s heard  {:6} frames ({rate:4.1}/s)  lookahead {:.2} s  inference {:.2} ms (p99 {:.2})  latency {:.1} ms  overruns {}   ",
        frames.len(),
        listener.lookahead_s(),
        inference * 1e3,
        inference_p99 * 1e3,
        latency * 1e3,
        stats.overrun_samples.load(Ordering::Relaxed)
    );
    let _ = std::io::stderr().flush();
}

fn summary(
    stats: &SourceStats,
    started: Instant,
    listener: &dyn KeypointStream,
    frames: &[StampedKeypoints],
    speed: f64,
) {
    let (inference, inference_p99) = median_p99(listener.inference_s());
    let (latency, latency_p99) = median_p99(&latencies_s(started, frames, speed));
    eprintln!(
        "{} frames; inference {:.2} ms median, {:.2} ms p99 per run; audio-to-keypoint latency beyond the {:.2} s lookahead {:.1} ms median, {:.1} ms p99; overruns {}",
        frames.len(),
        inference * 1e3,
        inference_p99 * 1e3,
        listener.lookahead_s(),
        latency * 1e3,
        latency_p99 * 1e3,
        stats.overrun_samples.load(Ordering::Relaxed)
    );
    debug_assert!(
        frames
            .iter()
            .all(|f| f.values.len() == MOTION_VALUES_PER_FRAME)
    );
}

/// `conductor devices`: the input devices (what `--mic` takes), then the output devices (what
/// `conduct --output` takes).
pub fn devices() -> Result<()> {
    let inputs: Vec<_> = conductor_host::audio::input_devices()?
        .into_iter()
        .map(|d| (d.id, d.default, d.name, d.config))
        .collect();
    let outputs: Vec<_> = conductor_host::audio::output_devices()?
        .into_iter()
        .map(|d| (d.id, d.default, d.name, d.config))
        .collect();
    for (what, devices) in [("input", inputs), ("output", outputs)] {
        say!("{what} devices:");
        if devices.is_empty() {
            say!("  none");
        }
        for (id, default, name, config) in devices {
            say!(
                "  {id}{}  {name}  ({config})",
                if default { " [default]" } else { "" }
            );
        }
    }
    Ok(())
}
