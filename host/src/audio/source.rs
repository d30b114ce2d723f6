//! Audio sources behind one single-producer/single-consumer ring: whatever captures or plays
//! the audio pushes samples into it, the DSP thread pops them. Nothing in the producer allocates,
//! locks or logs per block; samples that do not fit are counted as overruns, never dropped
//! silently.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ringbuf::HeapRb;
use ringbuf::traits::{Consumer, Observer, Producer, Split};

use conductor_models::contract::SAMPLE_RATE_HZ;

/// The consumer side of a source's ring.
pub type SampleReceiver = ringbuf::HeapCons<f32>;

/// Counters a source shares with its reader.
#[derive(Debug, Default)]
pub struct SourceStats {
    /// Samples that did not fit in the ring.
    pub overrun_samples: AtomicU64,
    /// Samples pushed.
    pub pushed_samples: AtomicU64,
    /// Samples the device gave that were not numbers (NaN, ±∞), pushed as silence.
    pub non_finite_samples: AtomicU64,
    /// The source has ended (end of file, device gone).
    pub ended: AtomicBool,
}

/// Why [`drain`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drained {
    /// The source ended and its ring is empty.
    Ended,
    /// The stop flag was set, or the reader asked to stop.
    Stopped,
}

/// Samples popped from the ring at a time, at most.
const DRAIN_BLOCK: usize = 4096;

/// How long the ring may stay empty before [`drain`] hands `take` an empty block, s.
const IDLE_BLOCK_S: f64 = 0.1;

/// The reader's side of a ring: hands each block of samples (at most 4096) to `take` as they
/// come, waiting a millisecond whenever the ring is empty, until the source has ended and its
/// ring is drained, `stop` is set, or `take` breaks. While the ring stays empty, `take` gets an
/// empty block every 100 ms, so that it can judge a device that stopped delivering. The first
/// error of `take` ends it.
pub fn drain<E>(
    samples: &mut SampleReceiver,
    stats: &SourceStats,
    stop: &AtomicBool,
    mut take: impl FnMut(&[f32]) -> Result<ControlFlow<()>, E>,
) -> Result<Drained, E> {
    let mut block = vec![0.0f32; DRAIN_BLOCK];
    let mut last_block = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let n = samples.pop_slice(&mut block);
        let idle = n == 0 && last_block.elapsed().as_secs_f64() >= IDLE_BLOCK_S;
        if n > 0 || idle {
            last_block = Instant::now();
            if take(&block[..n])?.is_break() {
                return Ok(Drained::Stopped);
            }
        } else if stats.ended.load(Ordering::Acquire) && samples.is_empty() {
            return Ok(Drained::Ended);
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    Ok(Drained::Stopped)
}

/// A file played in real time into a ring, as a microphone would fill it.
pub struct FileSource {
    stats: Arc<SourceStats>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    started: Instant,
    samples: usize,
}

/// Block the player pushes at a time: 5 ms, as an audio callback delivers.
const BLOCK_S: f64 = 0.005;

impl FileSource {
    /// Plays samples at [`SAMPLE_RATE_HZ`] into a ring of `ring_s` seconds at `speed` × real
    /// time.
    pub fn play(audio: Vec<f32>, ring_s: f64, speed: f64) -> (Self, SampleReceiver) {
        let capacity = ((ring_s * f64::from(SAMPLE_RATE_HZ)) as usize).max(1024);
        let (mut producer, consumer) = HeapRb::<f32>::new(capacity).split();
        let stats = Arc::new(SourceStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let samples = audio.len();
        let started = Instant::now();
        let thread = {
            let (stats, stop) = (stats.clone(), stop.clone());
            std::thread::Builder::new()
                .name("file-source".into())
                .spawn(move || {
                    let rate = f64::from(SAMPLE_RATE_HZ) * speed.max(1e-3);
                    let mut sent = 0usize;
                    while sent < audio.len() && !stop.load(Ordering::Relaxed) {
                        let due =
                            ((started.elapsed().as_secs_f64() * rate) as usize).min(audio.len());
                        if due > sent {
                            let pushed = producer.push_slice(&audio[sent..due]);
                            stats
                                .pushed_samples
                                .fetch_add(pushed as u64, Ordering::Relaxed);
                            stats
                                .overrun_samples
                                .fetch_add((due - sent - pushed) as u64, Ordering::Relaxed);
                            sent = due;
                        }
                        std::thread::sleep(Duration::from_secs_f64(BLOCK_S / speed.max(1e-3)));
                    }
                    stats.ended.store(true, Ordering::Release);
                })
                .ok()
        };
        if thread.is_none() {
            stats.ended.store(true, Ordering::Release);
        }
        (
            Self {
                stats,
                stop,
                thread,
                started,
                samples,
            },
            consumer,
        )
    }

    /// The counters.
    pub fn stats(&self) -> &SourceStats {
        &self.stats
    }

    /// When playing started: audio time 0.
    pub fn started(&self) -> Instant {
        self.started
    }

    /// Samples in the file.
    pub fn samples(&self) -> usize {
        self.samples
    }
}

impl Drop for FileSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_ring_hands_the_reader_empty_blocks_until_it_stops() {
        let (mut producer, mut consumer) = HeapRb::<f32>::new(64).split();
        let stats = SourceStats::default();
        let stop = AtomicBool::new(false);
        assert_eq!(producer.push_slice(&[0.5; 10]), 10);
        let (mut samples, mut empty) = (0, 0);
        let drained = drain(&mut consumer, &stats, &stop, |block| {
            samples += block.len();
            empty += usize::from(block.is_empty());
            // The reader judges the device after a few empty blocks and stops.
            Ok::<_, ()>(if empty == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            })
        });
        assert_eq!(drained, Ok(Drained::Stopped));
        assert_eq!((samples, empty), (10, 3));
    }
}
