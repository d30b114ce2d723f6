//! The listening stage's thread: audio to stamped keypoint frames for the control loop.
//!
//! A file is read as fast as inference goes (its play-out is known, so the frames are ready
//! before their music plays); a microphone is captured in real time through its ring.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use conductor_models::beats::{BeatTrack, LOCK_HORIZON_S, lock_to_beats, track_offline};
use conductor_models::contract::{
    MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, SAMPLE_RATE_HZ, mel_frames_for_samples,
};
use conductor_models::{MelExtractor, Motion, Reference};

use crate::audio::{Drained, MicSource, drain};
use crate::inference::{
    InferenceError, KeypointStream, Listener, PulsedGenerator, StampedKeypoints, file_reference,
};

use super::config::SyncMode;
use super::control::StageMessage;
use super::listening::Resampled;

/// What the stage measured.
#[derive(Clone, Debug, Default)]
pub struct StageTimings {
    /// Inference of each 30 Hz frame, s.
    pub inference_s: Vec<f64>,
    /// Live input: from the last sample each frame needed being captured to the frame being
    /// ready, s.
    pub processing_s: Vec<f64>,
    /// Samples the input ring could not hold (live input).
    pub overrun_samples: u64,
    /// The file's beats as tracked for the lock (`sync.mode = "beats"`).
    pub tracked_beats: Option<BeatTrack>,
}

/// The running stage.
pub struct Stage {
    thread: JoinHandle<StageTimings>,
    done: Arc<AtomicBool>,
}

impl Stage {
    /// Asks the stage to stop and waits for it.
    pub fn finish(self) -> StageTimings {
        self.done.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// Block of samples fed at a time.
const BLOCK: usize = 4096;

/// Starts the stage on a file's samples (at [`SAMPLE_RATE_HZ`]). With [`SyncMode::Beats`] the
/// file's beats are tracked first (offline, over the whole file) and each frame is locked to them
/// once the network's motion [`LOCK_HORIZON_S`] past it is known.
pub fn start_file(
    pulsed: PulsedGenerator,
    audio: Arc<Vec<f32>>,
    seed: u64,
    sync: SyncMode,
) -> std::io::Result<(Stage, Receiver<StageMessage>)> {
    let (sender, receiver) = channel();
    let done = Arc::new(AtomicBool::new(false));
    let thread = {
        let done = done.clone();
        std::thread::Builder::new()
            .name("listening".into())
            .spawn(move || run_file(pulsed, &audio, seed, sync, &sender, &done))?
    };
    Ok((Stage { thread, done }, receiver))
}

fn run_file(
    pulsed: PulsedGenerator,
    audio: &[f32],
    seed: u64,
    sync: SyncMode,
    sender: &Sender<StageMessage>,
    done: &AtomicBool,
) -> StageTimings {
    // The file's loudest band power as the dB reference, as `conductor listen` does by default.
    let mut listener = Listener::new(pulsed, file_reference(audio), Some(audio.len()), seed);
    let track = match sync {
        SyncMode::None => None,
        SyncMode::Beats => match MelExtractor::new().extract(audio) {
            Ok(mel) => Some(track_offline(&mel)),
            Err(e) => {
                let _ = sender.send(StageMessage::Failed(format!(
                    "beat tracking: {}",
                    crate::error_chain(&e)
                )));
                return timings(&listener, Vec::new(), 0);
            }
        },
    };
    if let Some(last) = stream_file(&mut listener, audio, track.as_ref(), sender, done) {
        let _ = sender.send(last);
    }
    StageTimings {
        tracked_beats: track,
        ..timings(&listener, Vec::new(), 0)
    }
}

/// The network's frames of a file, held so that their strokes can be moved onto the tracked
/// beats: a frame is locked and sent once the motion [`LOCK_HORIZON_S`] past it is known, when
/// the lock gives it what it would give with the whole piece known.
struct BeatLock<'a> {
    track: &'a BeatTrack,
    /// Every frame so far, as the network made it.
    held: Vec<StampedKeypoints>,
    /// Frames sent.
    sent: usize,
    /// The motion's length at the last lock, frames.
    locked_at: usize,
}

/// How much new motion triggers the next lock, frames (5 s at 30 Hz).
const LOCK_EVERY_FRAMES: usize = 150;

impl<'a> BeatLock<'a> {
    fn new(track: &'a BeatTrack) -> Self {
        Self {
            track,
            held: Vec::new(),
            sent: 0,
            locked_at: 0,
        }
    }

    /// Takes new frames; sends those that are settled (all of them at the end). Returns false
    /// when nobody listens any more.
    fn push(
        &mut self,
        frames: impl Iterator<Item = StampedKeypoints>,
        last: bool,
        sender: &Sender<StageMessage>,
    ) -> bool {
        self.held.extend(frames);
        let horizon = (LOCK_HORIZON_S * f64::from(MOTION_FRAME_HZ)).ceil() as usize;
        let settled = if last {
            self.held.len()
        } else if self.held.len() >= self.locked_at + LOCK_EVERY_FRAMES {
            self.held.len().saturating_sub(horizon)
        } else {
            return true;
        };
        if settled <= self.sent {
            return true;
        }
        self.locked_at = self.held.len();
        let values: Vec<f32> = self.held.iter().flat_map(|f| f.values).collect();
        let Some(motion) = Motion::from_flat(values) else {
            return false;
        };
        let locked = lock_to_beats(&motion, &self.track.beats, &self.track.beats_in_bar);
        let rows = locked.as_flat().chunks_exact(MOTION_VALUES_PER_FRAME);
        for (frame, values) in self.held.iter().zip(rows).take(settled).skip(self.sent) {
            let mut frame = frame.clone();
            frame.values.copy_from_slice(values);
            if sender.send(StageMessage::Frame(frame)).is_err() {
                return false;
            }
        }
        self.sent = settled;
        true
    }
}

/// Feeds the whole file, sending its frames; returns the message that ends the stream
/// (`Ended`, or `Failed`), or `None` when stopped or nobody listens any more.
fn stream_file(
    listener: &mut Listener,
    audio: &[f32],
    track: Option<&BeatTrack>,
    sender: &Sender<StageMessage>,
    done: &AtomicBool,
) -> Option<StageMessage> {
    // The frames the flush after the end adds beyond the audio are not the music's.
    let keep = mel_frames_for_samples(audio.len()) / 3;
    let mut frames = Vec::new();
    let mut lock = track.map(BeatLock::new);
    let mut send = |frames: &mut Vec<StampedKeypoints>, last: bool| {
        let mut ready = frames.drain(..).filter(|f| f.index < keep);
        match &mut lock {
            None => ready.all(|f| sender.send(StageMessage::Frame(f)).is_ok()),
            Some(lock) => lock.push(ready, last, sender),
        }
    };
    for block in audio.chunks(BLOCK) {
        if done.load(Ordering::Relaxed) {
            return None;
        }
        if let Err(e) = listener.feed(block, &mut frames) {
            return Some(StageMessage::Failed(crate::error_chain(&e)));
        }
        if !send(&mut frames, false) {
            return None;
        }
    }
    if let Err(e) = listener.finish(&mut frames) {
        return Some(StageMessage::Failed(crate::error_chain(&e)));
    }
    send(&mut frames, true).then_some(StageMessage::Ended)
}

fn timings(listener: &dyn KeypointStream, processing_s: Vec<f64>, overruns: u64) -> StageTimings {
    StageTimings {
        inference_s: listener.inference_s().to_vec(),
        processing_s,
        overrun_samples: overruns,
        tracked_beats: None,
    }
}

/// Why the microphone stage could not start.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct MicStageError(String);

/// Starts the stage on a microphone (the default input, or `device`): the device is opened on
/// the stage's thread (audio streams stay on the thread that made them). Returns when it is
/// capturing, with the instant of its audio time 0.
pub fn start_mic(
    pulsed: PulsedGenerator,
    device: Option<String>,
    seed: u64,
) -> Result<(Stage, Receiver<StageMessage>, Instant, String), MicStageError> {
    let (sender, receiver) = channel();
    let (ready_tx, ready_rx) = channel::<Result<(Instant, String), String>>();
    let done = Arc::new(AtomicBool::new(false));
    let thread = {
        let done = done.clone();
        std::thread::Builder::new()
            .name("listening".into())
            .spawn(move || run_mic(pulsed, device, seed, &sender, &ready_tx, &done))
            .map_err(|e| MicStageError(format!("cannot start the listening thread: {e}")))?
    };
    match ready_rx.recv() {
        Ok(Ok((started, name))) => Ok((Stage { thread, done }, receiver, started, name)),
        Ok(Err(message)) => {
            let _ = thread.join();
            Err(MicStageError(message))
        }
        Err(_) => Err(MicStageError("the listening thread ended at start".into())),
    }
}

fn run_mic(
    pulsed: PulsedGenerator,
    device: Option<String>,
    seed: u64,
    sender: &Sender<StageMessage>,
    ready: &Sender<Result<(Instant, String), String>>,
    done: &AtomicBool,
) -> StageTimings {
    let (mic, mut samples, resampler) =
        match MicSource::open_resampled(device.as_deref(), 2.0, SAMPLE_RATE_HZ) {
            Ok(opened) => opened,
            Err(e) => {
                let _ = ready.send(Err(crate::error_chain(&e)));
                return StageTimings::default();
            }
        };
    let started = mic.started();
    let _ = ready.send(Ok((
        started,
        format!("{} ({} Hz, {} ch)", mic.device, mic.rate_hz, mic.channels),
    )));
    let mut listener = Resampled::new(
        resampler,
        Listener::new(pulsed, Reference::default(), None, seed),
    );
    let mut frames = Vec::new();
    let mut processing = Vec::new();
    let stats = mic.stats();
    let drained = drain(
        &mut samples,
        stats,
        done,
        |block| -> Result<_, InferenceError> {
            listener.feed(block, &mut frames)?;
            for f in frames.drain(..) {
                let heard = started + Duration::from_secs_f64(f.needed_audio_s);
                processing.push(f.ready.saturating_duration_since(heard).as_secs_f64());
                if sender.send(StageMessage::Frame(f)).is_err() {
                    // Nobody listens any more.
                    return Ok(ControlFlow::Break(()));
                }
            }
            Ok(ControlFlow::Continue(()))
        },
    );
    let failure = match drained {
        Ok(Drained::Ended) => Some("the input device stopped (unplugged?)".to_string()),
        Ok(Drained::Stopped) => None,
        Err(e) => Some(crate::error_chain(&e)),
    };
    if let Some(message) = failure {
        let _ = sender.send(StageMessage::Failed(message));
    }
    let overruns = stats.overrun_samples.load(Ordering::Relaxed);
    timings(&listener, processing, overruns)
}
