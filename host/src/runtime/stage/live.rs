//! The listening stage on live input: a microphone, or a file played in real time as a
//! microphone would hear it, captured through its ring. With the live beat lock, the causal
//! tracker follows the same mel frames the generator hears, and the stage sends the lock's
//! frames, ahead of the music heard, instead of the network's.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use conductor_models::beats::{Activation, BeatTrack, LiveLock, track_online_activations};
use conductor_models::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_FFT, SAMPLE_RATE_HZ};
use conductor_models::{MelFrame, Reference};

use super::{Stage, StageTimings, timings};
use crate::audio::{
    Drained, FileSource, MicSource, PaceFault, SampleReceiver, SourceStats, StreamingResampler,
    drain,
};
use crate::beats::{BeatNetworkError, TrackerStream};
use crate::inference::{InferenceError, Listener, PulsedGenerator, StampedKeypoints};
use crate::runtime::control::StageMessage;

/// Where live audio comes from.
#[derive(Clone, Debug)]
pub enum LiveInput {
    /// A microphone: the default input, or the one named.
    Mic(Option<String>),
    /// Samples at [`SAMPLE_RATE_HZ`] played in real time into the ring, as a microphone would
    /// capture them.
    File(Arc<Vec<f32>>),
}

/// Why the live stage could not start.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct LiveStageError(String);

/// The input ring's length, s.
const RING_S: f64 = 2.0;

/// Starts the stage on live input (a device is opened on the stage's thread: audio streams stay
/// on the thread that made them). With `lock` (a tracker's stream and a lead, s), the strokes are
/// locked to the beats the stream predicts and sent that far ahead of the input's clock (at
/// least the servos' lag, the timeline's smoothing and the loop's margin). Returns when it is
/// capturing, with the instant of its audio time 0 and the input's name.
pub fn start_live(
    pulsed: PulsedGenerator,
    input: LiveInput,
    seed: u64,
    lock: Option<(TrackerStream, f64)>,
) -> Result<(Stage, Receiver<StageMessage>, Instant, String), LiveStageError> {
    let (sender, receiver) = channel();
    let (ready_tx, ready_rx) = channel::<Result<(Instant, String), String>>();
    let done = Arc::new(AtomicBool::new(false));
    let thread = {
        let done = done.clone();
        std::thread::Builder::new()
            .name("listening".into())
            .spawn(move || {
                let opened = match Opened::open(input) {
                    Ok(opened) => opened,
                    Err(message) => {
                        let _ = ready_tx.send(Err(message));
                        return StageTimings::default();
                    }
                };
                let _ = ready_tx.send(Ok((opened.source.started(), opened.label.clone())));
                run_live(opened, pulsed, seed, lock, &sender, &done)
            })
            .map_err(|e| LiveStageError(format!("cannot start the listening thread: {e}")))?
    };
    match ready_rx.recv() {
        Ok(Ok((started, name))) => Ok((Stage { thread, done }, receiver, started, name)),
        Ok(Err(message)) => {
            let _ = thread.join();
            Err(LiveStageError(message))
        }
        Err(_) => Err(LiveStageError("the listening thread ended at start".into())),
    }
}

/// A capturing source.
enum Source {
    Mic(MicSource),
    File(FileSource),
}

impl Source {
    fn stats(&self) -> &SourceStats {
        match self {
            Source::Mic(mic) => mic.stats(),
            Source::File(file) => file.stats(),
        }
    }

    fn started(&self) -> Instant {
        match self {
            Source::Mic(mic) => mic.started(),
            Source::File(file) => file.started(),
        }
    }

    /// A device off the wall clock (a file is played on it).
    fn pace_fault(&self) -> Option<PaceFault> {
        match self {
            Source::Mic(mic) => mic.pace_fault(),
            Source::File(_) => None,
        }
    }
}

/// A source, its ring, and the resampler its samples need.
struct Opened {
    source: Source,
    samples: SampleReceiver,
    resampler: Option<StreamingResampler>,
    label: String,
}

impl Opened {
    fn open(input: LiveInput) -> Result<Self, String> {
        match input {
            LiveInput::Mic(device) => {
                let (mic, samples, resampler) =
                    MicSource::open_resampled(device.as_deref(), RING_S, SAMPLE_RATE_HZ)
                        .map_err(|e| crate::error_chain(&e))?;
                let label = format!("{} ({} Hz, {} ch)", mic.device, mic.rate_hz, mic.channels);
                Ok(Self {
                    source: Source::Mic(mic),
                    samples,
                    resampler: Some(resampler),
                    label,
                })
            }
            LiveInput::File(audio) => {
                let (file, samples) = FileSource::play(audio.to_vec(), RING_S, 1.0);
                Ok(Self {
                    source: Source::File(file),
                    samples,
                    resampler: None,
                    label: "the file, played in real time".into(),
                })
            }
        }
    }
}

fn run_live(
    opened: Opened,
    pulsed: PulsedGenerator,
    seed: u64,
    lock: Option<(TrackerStream, f64)>,
    sender: &Sender<StageMessage>,
    done: &AtomicBool,
) -> StageTimings {
    let Opened {
        source,
        mut samples,
        mut resampler,
        label,
    } = opened;
    let started = source.started();
    // A microphone has no loudest band known ahead: the default reference, for a file too.
    let mut listener = Listener::new(pulsed, Reference::default(), None, seed);
    let mut beats = lock.map(|(stream, lead_s)| LiveBeats::new(stream, lead_s, started));
    if beats.is_some() {
        listener.keep_heard();
    }
    let (mut resampled, mut frames, mut processing) = (Vec::new(), Vec::new(), Vec::new());
    // Why the device is not heard as music, or its beats not tracked, when so.
    let mut fault: Option<String> = None;
    let drained = drain(
        &mut samples,
        source.stats(),
        done,
        |block| -> Result<_, InferenceError> {
            // A device that gives mostly samples that are not numbers (a wrong format, a broken
            // driver) is not music: say so rather than conduct the silence they become.
            let stats = source.stats();
            let bad = stats.non_finite_samples.load(Ordering::Relaxed);
            let pushed = stats.pushed_samples.load(Ordering::Relaxed);
            if bad >= u64::from(SAMPLE_RATE_HZ) && 2 * bad > pushed {
                fault = Some(format!(
                    "the input device gave {bad} samples that are not numbers (NaN or \
                     infinite) of {pushed}: check its sample format"
                ));
                return Ok(ControlFlow::Break(()));
            }
            // Nor is one that delivers faster or slower than real time: the robot would
            // conduct music nobody is hearing.
            if let Some(pace) = source.pace_fault() {
                fault = Some(format!("{label}: {pace}"));
                return Ok(ControlFlow::Break(()));
            }
            let block = match &mut resampler {
                Some(resampler) => {
                    resampled.clear();
                    resampler.push(block, &mut resampled)?;
                    resampled.as_slice()
                }
                None => block,
            };
            listener.feed(block, &mut frames)?;
            for f in &frames {
                let heard = started + Duration::from_secs_f64(f.needed_audio_s);
                processing.push(f.ready.saturating_duration_since(heard).as_secs_f64());
            }
            let listened = match &mut beats {
                None => frames
                    .drain(..)
                    .all(|f| sender.send(StageMessage::Frame(f)).is_ok()),
                Some(beats) => match beats.take(&mut listener, &mut frames, sender) {
                    Ok(listened) => listened,
                    Err(e) => {
                        fault = Some(format!("beat tracking: {}", crate::error_chain(&e)));
                        return Ok(ControlFlow::Break(()));
                    }
                },
            };
            // Stops when nobody listens any more.
            Ok(if listened {
                ControlFlow::Continue(())
            } else {
                ControlFlow::Break(())
            })
        },
    );
    let end = match (drained, &source) {
        _ if fault.is_some() => fault.map(StageMessage::Failed),
        (Ok(Drained::Ended), Source::File(_)) => Some(StageMessage::Ended),
        (Ok(Drained::Ended), Source::Mic(_)) => Some(StageMessage::Failed(
            "the input device stopped (unplugged?)".into(),
        )),
        (Ok(Drained::Stopped), _) => None,
        (Err(e), _) => Some(StageMessage::Failed(crate::error_chain(&e))),
    };
    if let Some(message) = end {
        let _ = sender.send(message);
    }
    let overruns = source.stats().overrun_samples.load(Ordering::Relaxed);
    StageTimings {
        tracked_beats: beats.map(|b| b.track()),
        non_finite_samples: source.stats().non_finite_samples.load(Ordering::Relaxed),
        ..timings(&listener, processing, overruns)
    }
}

/// The live beat lock's part of the stage: the causal tracker on the listener's mel frames, and
/// the lock of the network's frames onto the beats it predicts.
struct LiveBeats {
    tracker: TrackerStream,
    lock: LiveLock,
    lead_s: f64,
    /// The input's audio time 0.
    started: Instant,
    heard: Vec<MelFrame>,
    poses: Vec<(usize, [f32; MOTION_VALUES_PER_FRAME])>,
    activations: Vec<Activation>,
    /// The time of the newest mel frame the tracker has followed, s.
    heard_s: Option<f64>,
}

impl LiveBeats {
    fn new(tracker: TrackerStream, lead_s: f64, started: Instant) -> Self {
        Self {
            tracker,
            lock: LiveLock::new(),
            lead_s,
            started,
            heard: Vec::new(),
            poses: Vec::new(),
            activations: Vec::new(),
            heard_s: None,
        }
    }

    /// Follows the mel frames the listener computed and takes the network's `frames`; sends the
    /// lock's frames up to the lead past the input's clock — not past the newest frame heard, so
    /// that a device's capture latency or a scheduling delay lengthens the prediction rather
    /// than making the hand late. Returns false when nobody listens; an error when the beat
    /// network fails.
    fn take(
        &mut self,
        listener: &mut Listener,
        frames: &mut Vec<StampedKeypoints>,
        sender: &Sender<StageMessage>,
    ) -> Result<bool, BeatNetworkError> {
        listener.take_heard(&mut self.heard);
        for mel in self.heard.drain(..) {
            let (activation, estimate) = self.tracker.push(&mel.bands)?;
            self.activations.push(activation);
            self.lock.push_estimate(&estimate);
            // The tracker's time, which its predictions are in.
            self.heard_s = Some(estimate.time_s);
        }
        for f in frames.drain(..) {
            self.lock.push_frame(f.index, &f.values);
        }
        let Some(heard_s) = self.heard_s else {
            return Ok(true);
        };
        let now_s = self.started.elapsed().as_secs_f64();
        self.lock
            .poses_until(heard_s.max(now_s) + self.lead_s, &mut self.poses);
        let ready = Instant::now();
        // The newest mel frame needed half an STFT window past its centre.
        let needed_audio_s = heard_s + (N_FFT / 2) as f64 / f64::from(SAMPLE_RATE_HZ);
        Ok(self.poses.drain(..).all(|(index, values)| {
            let frame = StampedKeypoints {
                index,
                time_s: index as f64 / f64::from(MOTION_FRAME_HZ),
                needed_audio_s,
                values,
                ready,
            };
            sender.send(StageMessage::Frame(frame)).is_ok()
        }))
    }

    /// The beats the causal tracker reported as it heard them.
    fn track(&self) -> BeatTrack {
        track_online_activations(&self.activations, self.tracker.space()).0
    }
}
