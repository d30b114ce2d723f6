//! The keypoint frames' way in: every frame the listening stage sent since the last cycle,
//! through the safety gate into the timeline, counted and forwarded to the recorder.

use std::sync::mpsc::{Receiver, TryRecvError};

use super::{AudioClock, ControlCounters, StageMessage};
use crate::record::telemetry::{KeypointSample, Rejection, Telemetry, TelemetrySender};
use crate::runtime::timeline::{FrameGate, KeypointTimeline};

/// What the listening stage said besides frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StageNews {
    /// The music has ended (said once).
    Ended,
    /// The stage failed.
    Failed(String),
}

/// The frames received so far, gated and smoothed, and how late live frames come.
#[derive(Debug)]
pub struct FrameIntake {
    gate: FrameGate,
    timeline: KeypointTimeline,
    live_margin_s: f64,
    live_delay_s: f64,
}

impl FrameIntake {
    /// A gate allowing `max_keypoint_step` image units per frame, a timeline smoothed over
    /// `smoothing_s`, and `live_margin_s` of margin on live input's delay.
    pub fn new(max_keypoint_step: f64, smoothing_s: f64, live_margin_s: f64) -> Self {
        Self {
            gate: FrameGate::new(max_keypoint_step),
            timeline: KeypointTimeline::with_smoothing(smoothing_s),
            live_margin_s,
            live_delay_s: 0.0,
        }
    }

    /// Takes every message waiting in `frames`: frames through the gate into the timeline
    /// (a rejected one counted by its reason), each forwarded to `telemetry` stamped
    /// `wall_s`. Returns the news that ended the intake, if any.
    pub fn take(
        &mut self,
        frames: &Receiver<StageMessage>,
        clock: AudioClock,
        wall_s: f64,
        counters: &mut ControlCounters,
        telemetry: &TelemetrySender,
    ) -> Option<StageNews> {
        loop {
            match frames.try_recv() {
                Ok(StageMessage::Frame(frame)) => {
                    counters.frames += 1;
                    let rejected = self.gate.check(frame.index, &frame.values).err();
                    match rejected {
                        None => self.timeline.push(frame.index, frame.values),
                        Some(Rejection::NotFinite) => counters.rejected_not_finite += 1,
                        Some(Rejection::OutOfImage) => counters.rejected_out_of_image += 1,
                        Some(Rejection::Jump) => counters.rejected_jump += 1,
                    }
                    if let AudioClock::Live { started } = clock {
                        // The loop plays far enough behind the input that every frame has
                        // arrived, and the smoothing's reach past it, when it is due.
                        let arrived = frame.ready.saturating_duration_since(started);
                        let delay = arrived.as_secs_f64() - frame.time_s
                            + self.timeline.reach_s()
                            + self.live_margin_s;
                        self.live_delay_s = self.live_delay_s.max(delay);
                    }
                    telemetry.send(Telemetry::Keypoints(KeypointSample {
                        index: frame.index,
                        time_s: frame.time_s,
                        values: frame.values,
                        rejected,
                        arrived_s: wall_s,
                    }));
                }
                Ok(StageMessage::Ended) | Err(TryRecvError::Disconnected) => {
                    if self.timeline.ended() {
                        return None;
                    }
                    self.timeline.end();
                    return Some(StageNews::Ended);
                }
                Ok(StageMessage::Failed(message)) => {
                    self.timeline.end();
                    return Some(StageNews::Failed(message));
                }
                Err(TryRecvError::Empty) => return None,
            }
        }
    }

    /// The accepted frames.
    pub fn timeline(&mut self) -> &mut KeypointTimeline {
        &mut self.timeline
    }

    /// How far live input must play behind its clock, s (0 for a file).
    pub fn live_delay_s(&self) -> f64 {
        self.live_delay_s
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc::channel;
    use std::time::{Duration, Instant};

    use conductor_models::contract::MOTION_VALUES_PER_FRAME;

    use super::*;
    use crate::inference::StampedKeypoints;
    use crate::record::telemetry::telemetry_channel;

    fn frame(index: usize, value: f32, ready: Instant) -> StageMessage {
        StageMessage::Frame(StampedKeypoints {
            index,
            time_s: index as f64 / 30.0,
            values: [value; MOTION_VALUES_PER_FRAME],
            needed_audio_s: index as f64 / 30.0,
            ready,
        })
    }

    #[test]
    fn frames_pass_the_gate_and_the_end_is_news_once() {
        let (sender, frames) = channel();
        let (telemetry, _recorder) = telemetry_channel(64);
        let mut intake = FrameIntake::new(0.2, 0.0, 0.05);
        let mut counters = ControlCounters::default();
        let now = Instant::now();
        sender.send(frame(0, 0.5, now)).expect("sent");
        sender.send(frame(1, f32::NAN, now)).expect("sent");
        sender.send(frame(2, 0.9, now)).expect("sent");
        sender.send(frame(3, 5.0, now)).expect("sent");
        sender.send(frame(4, 0.52, now)).expect("sent");
        let news = intake.take(&frames, AudioClock::File, 1.0, &mut counters, &telemetry);
        assert_eq!(news, None);
        assert_eq!(counters.frames, 5);
        assert_eq!(counters.rejected_not_finite, 1);
        assert_eq!(
            counters.rejected_jump, 1,
            "0.5 → 0.9 in two frames is a jump"
        );
        assert_eq!(counters.rejected_out_of_image, 1);
        assert_eq!(intake.timeline().newest_s(), Some(4.0 / 30.0));
        assert_eq!(intake.live_delay_s(), 0.0, "a file's frames are ahead");

        sender.send(StageMessage::Ended).expect("sent");
        let news = intake.take(&frames, AudioClock::File, 1.1, &mut counters, &telemetry);
        assert_eq!(news, Some(StageNews::Ended));
        assert!(intake.timeline().ended());
        drop(sender);
        let news = intake.take(&frames, AudioClock::File, 1.2, &mut counters, &telemetry);
        assert_eq!(news, None, "the end is said once");
    }

    #[test]
    fn a_failure_ends_the_timeline_and_live_frames_set_the_delay() {
        let (sender, frames) = channel();
        let (telemetry, _recorder) = telemetry_channel(64);
        let mut intake = FrameIntake::new(0.2, 0.0, 0.05);
        let mut counters = ControlCounters::default();
        let started = Instant::now();
        // Frame 30 (1 s of audio) ready 1.4 s after the input started: 0.4 s late.
        sender
            .send(frame(30, 0.5, started + Duration::from_millis(1_400)))
            .expect("sent");
        sender
            .send(StageMessage::Failed("the input device stopped".into()))
            .expect("sent");
        let news = intake.take(
            &frames,
            AudioClock::Live { started },
            1.5,
            &mut counters,
            &telemetry,
        );
        assert_eq!(
            news,
            Some(StageNews::Failed("the input device stopped".into()))
        );
        assert!(intake.timeline().ended());
        let delay = intake.live_delay_s();
        let expected = 0.4 + intake.timeline().reach_s() + 0.05;
        assert!((delay - expected).abs() < 1e-9, "{delay} vs {expected}");
    }
}
