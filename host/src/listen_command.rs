//! `conductor listen`: a file played in real time through the live pipeline.

use std::io::Write as _;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};

use conductor_host::audio::load_for_features;
use conductor_host::live::{
    FileSource, Listener, PulsedGenerator, StampedKeypoints, latencies_s, listen_to, median_p99,
};
use conductor_models::contract::{MOTION_VALUES_PER_FRAME, mel_frames_for_samples};
use conductor_models::{MelExtractor, Reference, npy};

use crate::cli::{ListenArgs, ReferenceArg};

/// Runs `conductor listen`.
pub fn listen(args: &ListenArgs) -> Result<()> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        bail!("--speed must be positive");
    }
    let pulsed = PulsedGenerator::load(&args.model)?;
    eprintln!(
        "{}: pulsed, lookahead {} frames ({:.2} s)",
        args.model.display(),
        pulsed.delay_frames(),
        pulsed.delay_s()
    );
    let audio = load_for_features(&args.audio)?;
    let total = audio.len();
    let reference = match args.reference {
        ReferenceArg::File => {
            let power = MelExtractor::new().power_spectrogram(&audio);
            Reference::Fixed(power.iter().copied().fold(0.0f32, f32::max))
        }
        ReferenceArg::Follow => Reference::default(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the Ctrl-C handler")?;
    }
    let mut listener = Listener::new(pulsed, reference, Some(total), args.seed);
    let (source, mut samples) = FileSource::play(audio, 2.0, args.speed);
    let mut frames = listen_to(&mut listener, &source, &mut samples, &stop, |l, f| {
        status(&source, l, f, args.speed)
    })?;
    if stop.load(Ordering::Relaxed) {
        eprintln!("\nstopped");
    }
    status(&source, &listener, &frames, args.speed);
    eprintln!();
    let keep = mel_frames_for_samples(total) / 3;
    frames.retain(|f| f.index < keep);
    summary(&source, &listener, &frames, args.speed);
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

fn status(source: &FileSource, listener: &Listener, frames: &[StampedKeypoints], speed: f64) {
    let played = source.stats().pushed_samples.load(Ordering::Relaxed) as f64 / 22_050.0;
    let (inference, inference_p99) = median_p99(&listener.inference_s);
    let recent = &frames[frames.len().saturating_sub(30)..];
    let (latency, _) = median_p99(&latencies_s(source, recent, speed));
    eprint!(
        "\r{played:7.1} s heard  {:6} frames  lookahead {:.2} s  inference {:.2} ms (p99 {:.2})  latency {:.1} ms  overruns {}   ",
        frames.len(),
        listener.generator().delay_s(),
        inference * 1e3,
        inference_p99 * 1e3,
        latency * 1e3,
        source.stats().overrun_samples.load(Ordering::Relaxed)
    );
    let _ = std::io::stderr().flush();
}

fn summary(source: &FileSource, listener: &Listener, frames: &[StampedKeypoints], speed: f64) {
    let (inference, inference_p99) = median_p99(&listener.inference_s);
    let (features, features_p99) = median_p99(&listener.features_s);
    let (latency, latency_p99) = median_p99(&latencies_s(source, frames, speed));
    eprintln!(
        "{} frames; per 30 Hz frame: inference {:.2} ms median, {:.2} ms p99; features per block {:.3} ms median, {:.3} ms p99; audio-to-keypoint latency beyond the {:.2} s lookahead {:.1} ms median, {:.1} ms p99; overruns {}",
        frames.len(),
        inference * 1e3,
        inference_p99 * 1e3,
        features * 1e3,
        features_p99 * 1e3,
        listener.generator().delay_s(),
        latency * 1e3,
        latency_p99 * 1e3,
        source.stats().overrun_samples.load(Ordering::Relaxed)
    );
    debug_assert!(
        frames
            .iter()
            .all(|f| f.values.len() == MOTION_VALUES_PER_FRAME)
    );
}
