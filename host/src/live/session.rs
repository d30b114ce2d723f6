//! One listening run: the reader's loop between a source's ring and a [`KeypointStream`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ringbuf::traits::{Consumer, Observer};

use super::listener::{KeypointStream, StampedKeypoints};
use super::source::{SampleReceiver, SourceStats};
use crate::audio::StreamingResampler;
use crate::inference::InferenceError;

/// Reads `samples` into `listener` (any [`KeypointStream`]) until the source has ended and
/// its ring is drained, or `stop` is set; calls `status` about once a second. Returns the
/// keypoint frames and whether the source ended (then [`KeypointStream::finish`] gives the
/// frames still held back, if the caller wants them).
pub fn listen_to<L: KeypointStream>(
    listener: &mut L,
    source: &SourceStats,
    samples: &mut SampleReceiver,
    stop: &AtomicBool,
    mut status: impl FnMut(&L, &[StampedKeypoints]),
) -> Result<(Vec<StampedKeypoints>, bool), InferenceError> {
    let mut block = vec![0.0f32; 4096];
    let mut frames = Vec::new();
    let mut last_status = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let n = samples.pop_slice(&mut block);
        if n > 0 {
            listener.feed(&block[..n], &mut frames)?;
        } else if source.ended.load(Ordering::Acquire) && samples.is_empty() {
            return Ok((frames, true));
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            status(listener, &frames);
        }
    }
    Ok((frames, false))
}

/// A [`KeypointStream`] fed at another sample rate: a microphone's samples resampled to the
/// feature rate on their way in.
pub struct Resampled<L> {
    resampler: StreamingResampler,
    inner: L,
    buffer: Vec<f32>,
}

impl<L> Resampled<L> {
    /// `inner` fed through `resampler`.
    pub fn new(resampler: StreamingResampler, inner: L) -> Self {
        Self {
            resampler,
            inner,
            buffer: Vec::new(),
        }
    }
}

impl<L: KeypointStream> KeypointStream for Resampled<L> {
    fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        self.buffer.clear();
        self.resampler
            .push(samples, &mut self.buffer)
            .map_err(InferenceError::Resample)?;
        self.inner.feed(&self.buffer, out)
    }
    fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        self.inner.finish(out)
    }
    fn lookahead_s(&self) -> f64 {
        self.inner.lookahead_s()
    }
    fn inference_s(&self) -> &[f64] {
        self.inner.inference_s()
    }
}

/// Audio-to-keypoint latency of each frame beyond the network's lookahead, s: from when the
/// audio it needed was played or captured (at `speed` × real time from `started`) to when the
/// frame was ready.
pub fn latencies_s(started: Instant, frames: &[StampedKeypoints], speed: f64) -> Vec<f64> {
    frames
        .iter()
        .map(|f| {
            let heard = started + Duration::from_secs_f64(f.needed_audio_s / speed);
            f.ready.saturating_duration_since(heard).as_secs_f64()
        })
        .collect()
}
