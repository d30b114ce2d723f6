//! One listening run: the reader's loop between a source's ring and a [`KeypointStream`].

use std::ops::ControlFlow;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use crate::audio::{Drained, SampleReceiver, SourceStats, StreamingResampler, drain};
use crate::inference::InferenceError;
use crate::inference::listener::{KeypointStream, StampedKeypoints};

/// Reads `samples` into `listener` (any [`KeypointStream`]) until the source has ended and
/// its ring is drained, `stop` is set, or `status` (called about once a second) breaks.
/// Returns the keypoint frames and whether the source ended (then [`KeypointStream::finish`]
/// gives the frames still held back, if the caller wants them).
pub fn listen_to<L: KeypointStream>(
    listener: &mut L,
    source: &SourceStats,
    samples: &mut SampleReceiver,
    stop: &AtomicBool,
    mut status: impl FnMut(&L, &[StampedKeypoints]) -> ControlFlow<()>,
) -> Result<(Vec<StampedKeypoints>, bool), InferenceError> {
    let mut frames = Vec::new();
    let mut last_status = Instant::now();
    let drained = drain(samples, source, stop, |block| {
        listener.feed(block, &mut frames)?;
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            return Ok(status(listener, &frames));
        }
        Ok::<_, InferenceError>(ControlFlow::Continue(()))
    })?;
    Ok((frames, drained == Drained::Ended))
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
        self.resampler.push(samples, &mut self.buffer)?;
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
