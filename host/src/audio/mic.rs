//! Microphone capture with cpal: the device's own rate and channel count, mixed down to mono in
//! the audio callback and pushed into the ring (no allocation, lock or log there; samples that do
//! not fit are counted as overruns).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use cpal::traits::{DeviceTrait, StreamTrait};
use cpal::{FromSample, SampleFormat, SizedSample};
use ringbuf::HeapRb;
use ringbuf::traits::{Producer, Split};

use super::devices::{self, AudioDevice, Direction};
use super::pace::{self, PaceFault};
use super::resample::{ResampleError, StreamingResampler};
use super::source::{SampleReceiver, SourceStats};

/// Why a microphone cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum MicError {
    /// No input device at all (or none of that name).
    #[error("{0}")]
    NoDevice(String),
    /// The device exists but cannot be opened now.
    #[error("input device \"{device}\": {reason}")]
    Unavailable {
        /// The device.
        device: String,
        /// What the audio system said.
        reason: String,
    },
    /// The device's rate cannot be brought to the rate asked for.
    #[error("input device \"{device}\": resampling {rate_hz} Hz")]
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

/// The input devices of the default audio host.
pub fn input_devices() -> Result<Vec<AudioDevice>, MicError> {
    devices::list(Direction::Input).map_err(MicError::NoDevice)
}

/// A running capture; dropping it stops the stream (unless its device failed: see the `Drop`).
pub struct MicSource {
    /// `Some` until dropped.
    stream: Option<cpal::Stream>,
    stats: Arc<SourceStats>,
    heard: Heard,
    /// The device's name.
    pub device: String,
    /// Its sample rate, Hz.
    pub rate_hz: u32,
    /// Its channel count.
    pub channels: u16,
    started: Instant,
}

impl MicSource {
    /// Opens `name` (or the default input) as [`MicSource::open`] does, with the resampler
    /// that brings its samples to `rate_hz` on the reader's side.
    pub fn open_resampled(
        name: Option<&str>,
        ring_s: f64,
        rate_hz: u32,
    ) -> Result<(Self, SampleReceiver, StreamingResampler), MicError> {
        let (mic, samples) = Self::open(name, ring_s)?;
        let resampler =
            StreamingResampler::new(mic.rate_hz, rate_hz).map_err(|source| MicError::Resample {
                device: mic.device.clone(),
                rate_hz: mic.rate_hz,
                source,
            })?;
        Ok((mic, samples, resampler))
    }

    /// Opens `name` (or the default input) at its default configuration with a ring of
    /// `ring_s` seconds.
    pub fn open(name: Option<&str>, ring_s: f64) -> Result<(Self, SampleReceiver), MicError> {
        let device = devices::find(name, Direction::Input).map_err(MicError::NoDevice)?;
        let device_name = device.to_string();
        let unavailable = |reason: String| MicError::Unavailable {
            device: device_name.clone(),
            reason,
        };
        let config = device
            .default_input_config()
            .map_err(|e| unavailable(e.to_string()))?;
        let rate_hz = config.sample_rate();
        let channels = config.channels();
        let capacity = ((ring_s * f64::from(rate_hz)) as usize).max(4096);
        let (producer, consumer) = HeapRb::<f32>::new(capacity).split();
        let stats = Arc::new(SourceStats::default());
        let heard = Heard {
            origin: Instant::now(),
            last_us: Arc::new(AtomicU64::new(0)),
        };
        let (c, h) = (&config.config(), heard.clone());
        let stream = match config.sample_format() {
            SampleFormat::F32 => build::<f32>(&device, c, producer, stats.clone(), h),
            SampleFormat::I16 => build::<i16>(&device, c, producer, stats.clone(), h),
            SampleFormat::I32 => build::<i32>(&device, c, producer, stats.clone(), h),
            SampleFormat::U16 => build::<u16>(&device, c, producer, stats.clone(), h),
            SampleFormat::U8 => build::<u8>(&device, c, producer, stats.clone(), h),
            SampleFormat::I8 => build::<i8>(&device, c, producer, stats.clone(), h),
            other => {
                return Err(unavailable(format!(
                    "sample format {other:?} is not supported"
                )));
            }
        }
        .map_err(|e| unavailable(describe(&e)))?;
        stream.play().map_err(|e| unavailable(e.to_string()))?;
        Ok((
            Self {
                stream: Some(stream),
                stats,
                heard,
                device: device_name,
                rate_hz,
                channels,
                started: Instant::now(),
            },
            consumer,
        ))
    }

    /// The counters.
    pub fn stats(&self) -> &SourceStats {
        &self.stats
    }

    /// When capture started.
    pub fn started(&self) -> Instant {
        self.started
    }

    /// Whether the device has stopped calling back, or is delivering its samples faster or
    /// slower than real time (see [`super::pace`]); its samples lost to a full ring count as
    /// delivered.
    pub fn pace_fault(&self) -> Option<PaceFault> {
        let delivered = self.stats.pushed_samples.load(Ordering::Relaxed)
            + self.stats.overrun_samples.load(Ordering::Relaxed);
        let elapsed_s = self.started.elapsed().as_secs_f64();
        let quiet_s = self.heard.quiet_s().min(elapsed_s);
        pace::check(delivered, self.rate_hz, elapsed_s, quiet_s)
    }
}

/// When the device last called back: µs from `origin`, shared with the callback.
#[derive(Clone, Debug)]
struct Heard {
    origin: Instant,
    last_us: Arc<AtomicU64>,
}

impl Heard {
    /// Stamps a callback (a clock read and a store: nothing that blocks).
    fn now(&self) {
        let us = self.origin.elapsed().as_micros() as u64;
        self.last_us.store(us, Ordering::Relaxed);
    }

    /// How long since the last callback, s.
    fn quiet_s(&self) -> f64 {
        let last_us = self.last_us.load(Ordering::Relaxed);
        self.origin.elapsed().as_secs_f64() - last_us as f64 * 1e-6
    }
}

impl Drop for MicSource {
    fn drop(&mut self) {
        // When the device has failed, or stopped calling back, the stream is left running: after
        // a PulseAudio server dies, cpal's capture thread can be blocked for good inside ALSA's
        // pulse plugin (waiting for the client's mainloop, which waits for a buffer that thread
        // holds), and stopping the stream joins that thread, so the run would hang after the
        // robot stopped, its report unwritten. Seen in `tests/playback_pulse.rs`; the thread
        // ends with the process.
        if self.stats.ended.load(Ordering::Acquire) || self.heard.quiet_s() > 1.0 {
            std::mem::forget(self.stream.take());
        }
    }
}

fn describe(e: &cpal::Error) -> String {
    match e.kind() {
        cpal::ErrorKind::DeviceBusy => format!("busy (another program has it): {e}"),
        cpal::ErrorKind::DeviceNotAvailable => format!("not available (unplugged?): {e}"),
        cpal::ErrorKind::PermissionDenied => format!("permission denied: {e}"),
        _ => e.to_string(),
    }
}

/// A sample as the listener hears it: a float device's overshoot clipped to full scale, and a
/// sample that is not a number silent (`false`: it was not).
fn audible(sample: f32) -> (f32, bool) {
    if sample.is_finite() {
        (sample.clamp(-1.0, 1.0), true)
    } else {
        (0.0, false)
    }
}

fn build<T>(
    device: &cpal::Device,
    config: &cpal::StreamConfig,
    mut producer: ringbuf::HeapProd<f32>,
    stats: Arc<SourceStats>,
    heard: Heard,
) -> Result<cpal::Stream, cpal::Error>
where
    T: SizedSample,
    f32: FromSample<T>,
{
    let channels = usize::from(config.channels.max(1));
    let scale = 1.0 / channels as f32;
    let errors = stats.clone();
    device.build_input_stream(
        *config,
        move |data: &[T], _: &cpal::InputCallbackInfo| {
            // The callback: mix down and push, nothing else.
            heard.now();
            let (mut lost, mut not_numbers) = (0u64, 0u64);
            for frame in data.chunks_exact(channels) {
                let mono: f32 = frame.iter().map(|&s| f32::from_sample_(s)).sum::<f32>() * scale;
                let (heard, finite) = audible(mono);
                not_numbers += u64::from(!finite);
                if producer.try_push(heard).is_err() {
                    lost += 1;
                }
            }
            if not_numbers > 0 {
                stats
                    .non_finite_samples
                    .fetch_add(not_numbers, Ordering::Relaxed);
            }
            stats
                .pushed_samples
                .fetch_add((data.len() / channels) as u64 - lost, Ordering::Relaxed);
            if lost > 0 {
                stats.overrun_samples.fetch_add(lost, Ordering::Relaxed);
            }
        },
        move |error| {
            // A glitch the backend recovers from is not the end of the capture.
            if !devices::stream_survives(&error) {
                errors.ended.store(true, Ordering::Release);
            }
        },
        None,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_callback_clips_overshoot_and_silences_what_is_not_a_number() {
        assert_eq!(audible(0.25), (0.25, true));
        assert_eq!(audible(1.7), (1.0, true));
        assert_eq!(audible(-3.0), (-1.0, true));
        assert_eq!(audible(f32::NAN), (0.0, false));
        assert_eq!(audible(f32::NEG_INFINITY), (0.0, false));
    }
}
