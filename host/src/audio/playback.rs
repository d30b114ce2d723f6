//! The music played while conducting: a file's samples through an output device (cpal), and the
//! clock of what the audience hears — the frames the device has taken, less the latency it
//! reports between a callback and its first frame being played. The callback only copies samples
//! and publishes the clock (no allocation, lock or log there).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use cpal::traits::{DeviceTrait, StreamTrait};
use cpal::{FromSample, SampleFormat, SizedSample};

use conductor_models::contract::SAMPLE_RATE_HZ;

use super::devices::{self, AudioDevice, Direction};
use super::resample::{ResampleError, resample_mono};

/// Why the music cannot be played.
#[derive(Debug, thiserror::Error)]
pub enum PlaybackError {
    /// No output device at all (or none of that name).
    #[error("{0}")]
    NoDevice(String),
    /// The device exists but cannot be opened now.
    #[error("output device \"{device}\": {reason}")]
    Unavailable {
        /// The device.
        device: String,
        /// What the audio system said.
        reason: String,
    },
    /// The music cannot be brought to the device's rate.
    #[error("output device \"{device}\": resampling to {rate_hz} Hz")]
    Resample {
        /// The device.
        device: String,
        /// Its rate, Hz.
        rate_hz: u32,
        /// What the resampler said.
        #[source]
        source: ResampleError,
    },
}

/// The output devices of the default audio host.
pub fn output_devices() -> Result<Vec<AudioDevice>, PlaybackError> {
    devices::list(Direction::Output).map_err(PlaybackError::NoDevice)
}

/// What the audience hears, as the output callback last saw it; shared between the callback
/// (the writer) and the control loop (the reader) through atomics, a sequence number making the
/// reader's three values one callback's.
#[derive(Debug)]
pub struct PlaybackClock {
    rate_hz: u32,
    base: Instant,
    start: AtomicBool,
    /// Odd while the callback writes.
    sequence: AtomicU64,
    /// Frames of the music handed to the device before the last callback's buffer.
    position_frames: AtomicU64,
    /// The last callback since the start, ns after `base` (0: none yet).
    callback_ns: AtomicU64,
    /// The device's latency at the last callback: from the callback to its first frame being
    /// played, ns (`u64::MAX`: no callback yet).
    latency_ns: AtomicU64,
    ended: AtomicBool,
    failed: AtomicBool,
    /// Glitches the device recovered from (buffer underruns).
    underruns: AtomicU64,
    /// Other errors the device reported.
    errors: AtomicU64,
    /// The first of them (written by cpal's error callback, not the audio callback).
    first_error: std::sync::Mutex<Option<String>>,
}

/// A started device that has not called back for this long has stopped, s (its callbacks come
/// every few to few tens of milliseconds).
const STALLED_S: f64 = 0.5;

impl PlaybackClock {
    /// A clock of a device at `rate_hz` that has not called back yet.
    pub(crate) fn new(rate_hz: u32) -> Self {
        Self {
            rate_hz,
            base: Instant::now(),
            start: AtomicBool::new(false),
            sequence: AtomicU64::new(0),
            position_frames: AtomicU64::new(0),
            callback_ns: AtomicU64::new(0),
            latency_ns: AtomicU64::new(u64::MAX),
            ended: AtomicBool::new(false),
            failed: AtomicBool::new(false),
            underruns: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            first_error: std::sync::Mutex::new(None),
        }
    }

    /// Starts the music (the device plays silence until then).
    pub fn start(&self) {
        self.start.store(true, Ordering::Release);
    }

    /// Whether the music was started.
    pub fn started(&self) -> bool {
        self.start.load(Ordering::Acquire)
    }

    /// The device's latency (from a callback to its first frame being played), s, once it has
    /// called back.
    pub fn latency_s(&self) -> Option<f64> {
        let ns = self.latency_ns.load(Ordering::Acquire);
        (ns != u64::MAX).then_some(ns as f64 * 1e-9)
    }

    /// The music's time the audience hears at `now`, s: the frames taken before the last
    /// callback, plus the time since it, less the device's latency. `None` before the first
    /// callback since the start, or once the device has failed.
    pub fn heard_s(&self, now: Instant) -> Option<f64> {
        if self.failed() {
            return None;
        }
        loop {
            let before = self.sequence.load(Ordering::Acquire);
            if before % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let position = self.position_frames.load(Ordering::Acquire);
            let callback_ns = self.callback_ns.load(Ordering::Acquire);
            let latency_ns = self.latency_ns.load(Ordering::Acquire);
            if self.sequence.load(Ordering::Acquire) != before {
                continue;
            }
            if callback_ns == 0 {
                return None;
            }
            let callback = self.base + Duration::from_nanos(callback_ns);
            let since = if now >= callback {
                now.duration_since(callback).as_secs_f64()
            } else {
                -callback.duration_since(now).as_secs_f64()
            };
            let latency = if latency_ns == u64::MAX {
                0.0
            } else {
                latency_ns as f64 * 1e-9
            };
            return Some(position as f64 / f64::from(self.rate_hz) + since - latency);
        }
    }

    /// Whether every sample has been handed to the device.
    pub fn ended(&self) -> bool {
        self.ended.load(Ordering::Acquire)
    }

    /// Whether the device failed (unplugged, the sound server gone): it said it is gone, or,
    /// started, it has not called back for [`STALLED_S`] (backends also report a dead server as
    /// an I/O error, which they report for a passing glitch too).
    pub fn failed(&self) -> bool {
        if self.failed.load(Ordering::Acquire) {
            return true;
        }
        let callback_ns = self.callback_ns.load(Ordering::Acquire);
        callback_ns != 0 && {
            let callback = self.base + Duration::from_nanos(callback_ns);
            Instant::now()
                .saturating_duration_since(callback)
                .as_secs_f64()
                > STALLED_S
        }
    }

    /// Errors the device reported other than underruns, and the first of them.
    pub fn errors(&self) -> (u64, Option<String>) {
        let first = self.first_error.lock().ok().and_then(|f| f.clone());
        (self.errors.load(Ordering::Relaxed), first)
    }

    /// Glitches the device recovered from (buffer underruns: the sound missed a moment, and
    /// the clock runs that much ahead of it).
    pub fn underruns(&self) -> u64 {
        self.underruns.load(Ordering::Relaxed)
    }

    /// The callback's part: `position` frames taken before this buffer, at `now`, with
    /// `latency`.
    pub(crate) fn publish(&self, position: u64, now: Instant, latency: Duration, started: bool) {
        let latency_ns = u64::try_from(latency.as_nanos()).unwrap_or(u64::MAX - 1);
        self.sequence.fetch_add(1, Ordering::AcqRel);
        self.latency_ns.store(latency_ns, Ordering::Release);
        if started {
            let ns = u64::try_from(now.duration_since(self.base).as_nanos()).unwrap_or(u64::MAX);
            self.position_frames.store(position, Ordering::Release);
            self.callback_ns.store(ns.max(1), Ordering::Release);
        }
        self.sequence.fetch_add(1, Ordering::AcqRel);
    }
}

/// The music playing (or ready to) on an output device; dropping it stops the sound.
pub struct Player {
    _stream: cpal::Stream,
    clock: Arc<PlaybackClock>,
    /// The device's name.
    pub device: String,
    /// Its sample rate, Hz.
    pub rate_hz: u32,
    /// Its channel count.
    pub channels: u16,
}

impl Player {
    /// Opens `name` (or the default output) at its default configuration with `music` (mono,
    /// at [`SAMPLE_RATE_HZ`]) resampled to its rate; the device plays silence until
    /// [`PlaybackClock::start`].
    pub fn open(name: Option<&str>, music: &[f32]) -> Result<Self, PlaybackError> {
        let device = devices::find(name, Direction::Output).map_err(PlaybackError::NoDevice)?;
        let device_name = device.to_string();
        let unavailable = |reason: String| PlaybackError::Unavailable {
            device: device_name.clone(),
            reason,
        };
        let config = device
            .default_output_config()
            .map_err(|e| unavailable(e.to_string()))?;
        let rate_hz = config.sample_rate();
        let channels = config.channels();
        let samples = resample_mono(music, SAMPLE_RATE_HZ, rate_hz).map_err(|source| {
            PlaybackError::Resample {
                device: device_name.clone(),
                rate_hz,
                source,
            }
        })?;
        // Bad samples are not sent to the speakers.
        let samples: Arc<[f32]> = samples
            .into_iter()
            .map(|s| {
                if s.is_finite() {
                    s.clamp(-1.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let clock = Arc::new(PlaybackClock::new(rate_hz));
        let stream_config = config.config();
        let (c, m) = (clock.clone(), samples);
        let stream = match config.sample_format() {
            SampleFormat::F32 => build::<f32>(&device, &stream_config, m, c),
            SampleFormat::I16 => build::<i16>(&device, &stream_config, m, c),
            SampleFormat::I32 => build::<i32>(&device, &stream_config, m, c),
            SampleFormat::U16 => build::<u16>(&device, &stream_config, m, c),
            SampleFormat::U8 => build::<u8>(&device, &stream_config, m, c),
            SampleFormat::I8 => build::<i8>(&device, &stream_config, m, c),
            other => {
                return Err(unavailable(format!(
                    "sample format {other:?} is not supported"
                )));
            }
        }
        .map_err(|e| unavailable(e.to_string()))?;
        stream.play().map_err(|e| unavailable(e.to_string()))?;
        Ok(Self {
            _stream: stream,
            clock,
            device: device_name,
            rate_hz,
            channels,
        })
    }

    /// The clock of what the audience hears (and the start of the music).
    pub fn clock(&self) -> Arc<PlaybackClock> {
        self.clock.clone()
    }
}

fn build<T>(
    device: &cpal::Device,
    config: &cpal::StreamConfig,
    music: Arc<[f32]>,
    clock: Arc<PlaybackClock>,
) -> Result<cpal::Stream, cpal::Error>
where
    T: SizedSample + FromSample<f32>,
{
    let channels = usize::from(config.channels.max(1));
    let errors = clock.clone();
    let mut position = 0usize;
    device.build_output_stream(
        *config,
        move |data: &mut [T], info: &cpal::OutputCallbackInfo| {
            let now = Instant::now();
            let stamp = info.timestamp();
            let latency = stamp
                .playback
                .checked_duration_since(stamp.callback)
                .unwrap_or_default();
            let started = clock.started();
            clock.publish(position as u64, now, latency, started);
            for frame in data.chunks_exact_mut(channels) {
                let sample = if started {
                    let s = music.get(position).copied().unwrap_or(0.0);
                    position = (position + 1).min(music.len());
                    s
                } else {
                    0.0
                };
                frame.fill(T::from_sample_(sample));
            }
            if started && position >= music.len() {
                clock.ended.store(true, Ordering::Release);
            }
        },
        move |error| match error.kind() {
            cpal::ErrorKind::Xrun => {
                errors.underruns.fetch_add(1, Ordering::Relaxed);
            }
            kind => {
                errors.errors.fetch_add(1, Ordering::Relaxed);
                if let Ok(mut first) = errors.first_error.lock() {
                    first.get_or_insert_with(|| format!("{kind:?}: {error}"));
                }
                if devices::stream_ends(&error) {
                    errors.failed.store(true, Ordering::Release);
                }
                // The worker of a dead device (the sound server gone) reports its error in a
                // tight loop, a core's worth: at most one a millisecond (a passing error loses
                // a millisecond of a period of tens), once the device has failed one in 10 ms.
                let pause_ms = if errors.failed() { 10 } else { 1 };
                std::thread::sleep(Duration::from_millis(pause_ms));
            }
        },
        None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_counts_the_frames_taken_less_the_latency() {
        let clock = PlaybackClock::new(48_000);
        let now = Instant::now();
        assert_eq!(clock.heard_s(now), None, "no callback yet");
        clock.publish(0, now, Duration::from_millis(30), false);
        let latency = clock.latency_s().expect("called back");
        assert!((latency - 0.03).abs() < 1e-12, "{latency}");
        assert_eq!(clock.heard_s(now), None, "not started");
        clock.start();
        clock.publish(48_000, now, Duration::from_millis(30), true);
        let heard = clock
            .heard_s(now + Duration::from_millis(10))
            .expect("heard");
        assert!((heard - (1.0 + 0.01 - 0.03)).abs() < 1e-9, "{heard}");
        clock.failed.store(true, Ordering::Release);
        assert_eq!(clock.heard_s(now), None, "a failed device hears nothing");
    }
}
