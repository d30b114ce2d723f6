//! `conductor bench --listen`: the live pipeline from a file source in real time: per-frame
//! inference time of the pulsed generator (median and p99), the features' time per block, and
//! the audio-to-keypoint latency beyond the network's lookahead.

use std::ops::ControlFlow;
use std::sync::atomic::AtomicBool;

use conductor_models::Reference;

use super::bench_audio;
use conductor_host::audio::FileSource;
use conductor_host::inference::InferenceError;
use conductor_host::inference::model_file::ModelFile;
use conductor_host::inference::{Listener, PulsedGenerator, median_p99};
use conductor_host::runtime::listening::{latencies_s, listen_to};

/// Seconds of audio played.
pub const LISTEN_SECONDS: usize = 20;

/// What was measured, s.
#[derive(Clone, Debug)]
pub struct ListenBench {
    /// The network's lookahead.
    pub lookahead_s: f64,
    /// Inference per 30 Hz frame: median, p99.
    pub inference_s: (f64, f64),
    /// The same after the first second (plans warm, the first noise codes computed).
    pub steady_inference_s: (f64, f64),
    /// Features per block of samples: median, p99.
    pub features_s: (f64, f64),
    /// Audio-to-keypoint latency beyond the lookahead: median, p99.
    pub latency_s: (f64, f64),
    /// Keypoint frames out.
    pub frames: usize,
    /// Samples lost to a full ring.
    pub overruns: u64,
}

/// Plays [`LISTEN_SECONDS`] of the benchmark's music in real time through the pipeline.
pub fn run(model: ModelFile) -> Result<ListenBench, InferenceError> {
    let pulsed = PulsedGenerator::load(model)?;
    let lookahead_s = pulsed.delay_s();
    let audio = bench_audio(LISTEN_SECONDS);
    let total = audio.len();
    let mut listener = Listener::new(pulsed, Reference::default(), Some(total), 1);
    let (source, mut samples) = FileSource::play(audio, 2.0, 1.0);
    let (mut frames, _) = listen_to(
        &mut listener,
        source.stats(),
        &mut samples,
        &AtomicBool::new(false),
        |_, _| ControlFlow::Continue(()),
    )?;
    listener.finish(&mut frames)?;
    // The flushed tail after the end was not heard in real time: only frames before it count.
    let heard: Vec<_> = frames
        .iter()
        .filter(|f| f.needed_audio_s <= total as f64 / 22_050.0)
        .cloned()
        .collect();
    Ok(ListenBench {
        lookahead_s,
        inference_s: median_p99(&listener.inference_s),
        steady_inference_s: median_p99(listener.inference_s.get(30..).unwrap_or_default()),
        features_s: median_p99(&listener.features_s),
        latency_s: median_p99(&latencies_s(source.started(), &heard, 1.0)),
        frames: frames.len(),
        overruns: source
            .stats()
            .overrun_samples
            .load(std::sync::atomic::Ordering::Relaxed),
    })
}

/// Formats the figures beside their goals.
pub fn report(b: &ListenBench) -> String {
    format!(
        "live pipeline, {LISTEN_SECONDS} s of music in real time, {} keypoint frames, one thread:\n\
         inference per 30 Hz frame: median {:.2} ms, p99 {:.2} ms (goal p99 ≤ 2 ms)\n\
         after the first second:    median {:.2} ms, p99 {:.2} ms\n\
         features per block:       median {:.3} ms, p99 {:.3} ms\n\
         audio-to-keypoint latency beyond the {:.2} s lookahead: median {:.1} ms, p99 {:.1} ms (goal ≤ 30 ms)\n\
         overruns: {} samples\n",
        b.frames,
        b.inference_s.0 * 1e3,
        b.inference_s.1 * 1e3,
        b.steady_inference_s.0 * 1e3,
        b.steady_inference_s.1 * 1e3,
        b.features_s.0 * 1e3,
        b.features_s.1 * 1e3,
        b.lookahead_s,
        b.latency_s.0 * 1e3,
        b.latency_s.1 * 1e3,
        b.overruns
    )
}
