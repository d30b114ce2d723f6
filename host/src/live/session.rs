//! One listening run: the reader's loop between a source's ring and a [`Listener`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ringbuf::traits::{Consumer, Observer};

use super::listener::{KeypointStream, StampedKeypoints};
use super::source::{FileSource, SampleReceiver};
use crate::inference::InferenceError;

/// Reads `samples` into `listener` (any [`KeypointStream`]) until the source ends (then flushes the lookahead) or
/// `stop` is set; calls `status` about once a second. Returns every keypoint frame.
pub fn listen_to<L: KeypointStream>(
    listener: &mut L,
    source: &FileSource,
    samples: &mut SampleReceiver,
    stop: &AtomicBool,
    mut status: impl FnMut(&L, &[StampedKeypoints]),
) -> Result<Vec<StampedKeypoints>, InferenceError> {
    let mut block = vec![0.0f32; 2048];
    let mut frames = Vec::new();
    let mut last_status = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let n = samples.pop_slice(&mut block);
        if n > 0 {
            listener.feed(&block[..n], &mut frames)?;
        } else if source.stats().ended.load(Ordering::Acquire) && samples.is_empty() {
            listener.finish(&mut frames)?;
            break;
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            status(listener, &frames);
        }
    }
    Ok(frames)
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
