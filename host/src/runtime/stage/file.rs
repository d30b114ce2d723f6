//! The listening stage on a file: read as fast as inference goes (its play-out is known, so
//! the frames are ready before their music plays), the strokes locked to the beats tracked over
//! the whole file.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};

use conductor_models::beats::{BeatTrack, LOCK_HORIZON_S, lock_to_beats};
use conductor_models::contract::{
    MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, mel_frames_for_samples,
};
use conductor_models::{MelExtractor, Motion};

use super::{Stage, StageTimings, timings};
use crate::beats::Tracker;
use crate::inference::{Listener, PulsedGenerator, StampedKeypoints, file_reference};
use crate::runtime::control::StageMessage;

/// Block of samples fed at a time.
const BLOCK: usize = 4096;

/// Starts the stage on a file's samples (at
/// [`SAMPLE_RATE_HZ`](conductor_models::contract::SAMPLE_RATE_HZ)). With a `tracker` the file's
/// beats are tracked first (offline, over the whole file) and each frame is locked to them once
/// the network's motion [`LOCK_HORIZON_S`] past it is known; without one, the network's own
/// timing.
pub fn start_file(
    pulsed: PulsedGenerator,
    audio: Arc<Vec<f32>>,
    seed: u64,
    tracker: Option<Tracker>,
) -> std::io::Result<(Stage, Receiver<StageMessage>)> {
    let (sender, receiver) = channel();
    let done = Arc::new(AtomicBool::new(false));
    let thread = {
        let done = done.clone();
        std::thread::Builder::new()
            .name("listening".into())
            .spawn(move || run_file(pulsed, &audio, seed, tracker, &sender, &done))?
    };
    Ok((Stage { thread, done }, receiver))
}

fn run_file(
    pulsed: PulsedGenerator,
    audio: &[f32],
    seed: u64,
    tracker: Option<Tracker>,
    sender: &Sender<StageMessage>,
    done: &AtomicBool,
) -> StageTimings {
    // The file's loudest band power as the dB reference, as `conductor listen` does by default.
    let mut listener = Listener::new(pulsed, file_reference(audio), Some(audio.len()), seed);
    let track = match tracker {
        None => None,
        Some(tracker) => match MelExtractor::new()
            .extract(audio)
            .map_err(|e| crate::error_chain(&e))
            .and_then(|mel| tracker.offline(&mel).map_err(|e| crate::error_chain(&e)))
        {
            Ok(track) => Some(track),
            Err(e) => {
                let _ = sender.send(StageMessage::Failed(format!("beat tracking: {e}")));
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
