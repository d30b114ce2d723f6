//! The control loop: at a fixed rate, the keypoints interpolated to the music's present (plus
//! the servos' lag), retargeted, through the safety limiter, one Sync Write of goals and one
//! Sync Read of positions; soft start and soft stop around it, a watchdog on the inference
//! stage, and faults turned into soft stops that name the servo.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use conductor_kinematics::retarget::Retargeter;
use conductor_models::contract::MOTION_VALUES_PER_FRAME;
use firmware_shared::KeypointFrame;

use crate::live::StampedKeypoints;
use crate::servo::{BusError, ChainError, MAX_JOINTS, ServoBus, ServoChain};

use super::config::ConductConfig;
use super::telemetry::{ControlSample, KeypointSample, Phase, Telemetry, TelemetrySender};
use super::timeline::{FrameGate, KeypointTimeline, KeypointValues, Rejection};

/// What the inference stage sends the control loop.
#[derive(Debug)]
pub enum StageMessage {
    /// A keypoint frame.
    Frame(StampedKeypoints),
    /// The music has ended: no more frames.
    Ended,
    /// The stage failed.
    Failed(String),
}

/// Where the music's time comes from.
#[derive(Clone, Copy, Debug)]
pub enum AudioClock {
    /// A file: its play-out starts when the soft start ends, and every frame is known ahead.
    File,
    /// Live input whose audio time 0 was captured at `started`: the loop plays behind the
    /// newest keypoints by the measured delay.
    Live {
        /// When the input's first sample was captured.
        started: Instant,
    },
}

/// Why the run stopped.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", content = "detail", rename_all = "kebab-case")]
pub enum StopReason {
    /// The music ended.
    EndOfMusic,
    /// Ctrl-C (or SIGTERM).
    Interrupted,
    /// The requested duration passed.
    Duration,
    /// No keypoints came for the watchdog's time.
    InferenceStalled(String),
    /// The inference stage failed.
    InferenceFailed(String),
    /// A servo reported a fault or stopped answering.
    ServoFault(String),
    /// The bus itself failed: nothing more could be sent.
    BusLost(String),
}

impl StopReason {
    /// Whether the run ended because something went wrong.
    pub fn is_fault(&self) -> bool {
        !matches!(
            self,
            StopReason::EndOfMusic | StopReason::Interrupted | StopReason::Duration
        )
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::EndOfMusic => write!(f, "end of the music"),
            StopReason::Interrupted => write!(f, "interrupted"),
            StopReason::Duration => write!(f, "the requested duration passed"),
            StopReason::InferenceStalled(d) => write!(f, "inference stalled: {d}"),
            StopReason::InferenceFailed(d) => write!(f, "inference failed: {d}"),
            StopReason::ServoFault(d) => write!(f, "servo fault: {d}"),
            StopReason::BusLost(d) => write!(f, "servo bus lost: {d}"),
        }
    }
}

/// What the loop did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ControlCounters {
    /// Control cycles run.
    pub cycles: u64,
    /// Cycles that ended after their deadline.
    pub overruns: u64,
    /// Reads that failed and were retried within their cycle.
    pub retried_reads: u64,
    /// Cycles without a state read.
    pub failed_reads: u64,
    /// Keypoint frames received.
    pub frames: u64,
    /// Frames rejected: NaN or infinite values.
    pub rejected_not_finite: u64,
    /// Frames rejected: keypoints outside the image.
    pub rejected_out_of_image: u64,
    /// Frames rejected: keypoints that jumped.
    pub rejected_jump: u64,
    /// Cycles in which some joint's target was outside its range.
    pub position_limited_cycles: u64,
    /// Cycles in which the speed or acceleration bound held some joint back.
    pub motion_limited_cycles: u64,
    /// Keypoint frames retargeted out of reach (the nearest pose was used).
    pub unreachable_cycles: u64,
}

impl ControlCounters {
    /// Frames rejected for any reason.
    pub fn rejected(&self) -> u64 {
        self.rejected_not_finite + self.rejected_out_of_image + self.rejected_jump
    }
}

/// How the loop ended.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ControlOutcome {
    /// Why.
    pub stop: StopReason,
    /// Whether the soft stop ran to its end (not after a lost bus).
    pub soft_stopped: bool,
    /// Whether the torque was switched off at the end.
    pub torque_off: bool,
    /// The counters.
    pub counters: ControlCounters,
    /// Live input: the delay the loop played behind the audio, s (0 for a file).
    pub live_delay_s: f64,
    /// Wall time from the loop's start to the music's audio time 0, s.
    pub music_start_s: Option<f64>,
}

/// What the loop is at, for a status line on another thread (relaxed atomics: a glance, not
/// a record).
#[derive(Debug, Default)]
pub struct LiveStatus {
    /// Audio time heard, ms.
    pub audio_ms: AtomicI64,
    /// Cycles run.
    pub cycles: AtomicU64,
    /// Cycles late.
    pub overruns: AtomicU64,
    /// Frames rejected.
    pub rejected: AtomicU64,
    /// The loop has ended.
    pub done: AtomicBool,
}

/// A robot ready to conduct: its servos, its retargeter and the joint correspondence.
pub struct ControlLoop<'a, B: ServoBus> {
    /// The servos.
    pub chain: &'a mut ServoChain<B>,
    /// Keypoints to joint angles, in the description's joint order.
    pub retargeter: Retargeter,
    /// For each servo (map order), its joint in the description.
    pub hinge_of_servo: Vec<usize>,
    /// The rest pose the soft stop ends in, rad, servo order.
    pub rest_rad: Vec<f32>,
    /// The configuration.
    pub config: ConductConfig,
    /// Stop after this much music, s.
    pub duration_s: Option<f64>,
    /// Where the loop shows how far it is.
    pub status: Arc<LiveStatus>,
}

/// How far a ramp of `duration_s` is after `elapsed_s`: 0 to 1 along a smoothstep (no jump
/// in speed at either end); a ramp of no duration is done at once.
fn ramp(elapsed_s: f64, duration_s: f64) -> f32 {
    if duration_s <= 0.0 {
        return 1.0;
    }
    let x = (elapsed_s / duration_s).clamp(0.0, 1.0);
    (x * x * (3.0 - 2.0 * x)) as f32
}

fn blend(from: &[f32], to: &[f32], w: f32, out: &mut [f32]) {
    for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
        *o = a + w * (b - a);
    }
}

/// Settling time after the soft stop's ramp, before the torque goes off, s.
const SETTLE_S: f64 = 0.2;
/// How long the loop waits for the first keypoint frame (the model's start-up), s.
const FIRST_FRAME_TIMEOUT_S: f64 = 30.0;

impl<B: ServoBus> ControlLoop<'_, B> {
    /// Runs until the music ends, `stop` is set, the duration passes or a fault; always ends
    /// with the torque off (unless the bus itself is gone).
    pub fn run(
        &mut self,
        frames: &Receiver<StageMessage>,
        clock: AudioClock,
        stop: &AtomicBool,
        telemetry: &TelemetrySender,
    ) -> Result<ControlOutcome, ChainError> {
        let n = self.hinge_of_servo.len();
        let period = Duration::from_secs_f64(1.0 / self.config.rates.control_hz);
        let safety = self.config.safety.clone();
        let lead_s = self.config.sync.servo_lag_s;
        let loop_start = Instant::now();
        let wall = |t: Instant| t.duration_since(loop_start).as_secs_f64();
        let event = |text: String, warning: bool| {
            telemetry.send(Telemetry::Event {
                wall_s: wall(Instant::now()),
                text,
                warning,
            });
        };

        // The chain is set to leave faults to us: a fault stops the run softly.
        self.chain.set_torque_off_on_fault(false);
        let start_pose = self.chain.enable_torque()?;
        event(format!("torque on at {start_pose:?} rad"), false);

        let mut timeline = KeypointTimeline::with_smoothing(safety.keypoint_smoothing_s);
        let mut gate = FrameGate::new(safety.max_keypoint_step);
        let mut counters = ControlCounters::default();
        let mut q = vec![0.0f64; self.retargeter.model().dof()];
        let mut keypoints: KeypointValues = [0.0; MOTION_VALUES_PER_FRAME];
        let mut follow = vec![0.0f32; n];
        let mut targets = vec![0.0f32; n];
        let mut commanded = start_pose.clone();
        let mut measured = vec![f32::NAN; n];
        let mut stop_from = vec![0.0f32; n];

        let mut phase = Phase::Starting;
        let mut ramp_start: Option<Instant> = None;
        let mut stop_start: Option<Instant> = None;
        let mut stopping: Option<StopReason> = None;
        let mut live_delay_s: f64 = 0.0;
        let mut failed_in_row = 0u32;
        let mut last_failure = String::new();
        let mut last_command = Instant::now();
        let mut deadline = Instant::now();

        loop {
            let now = Instant::now();
            // Frames that arrived.
            loop {
                match frames.try_recv() {
                    Ok(StageMessage::Frame(frame)) => {
                        counters.frames += 1;
                        let rejected = gate.check(frame.index, &frame.values).err();
                        match rejected {
                            None => timeline.push(frame.index, frame.values),
                            Some(Rejection::NotFinite) => counters.rejected_not_finite += 1,
                            Some(Rejection::OutOfImage) => counters.rejected_out_of_image += 1,
                            Some(Rejection::Jump) => counters.rejected_jump += 1,
                        }
                        if let AudioClock::Live { started } = clock {
                            let arrived = frame.ready.saturating_duration_since(started);
                            let delay = arrived.as_secs_f64() - frame.time_s
                                + timeline.reach_s()
                                + self.config.sync.live_margin_s;
                            live_delay_s = live_delay_s.max(delay);
                        }
                        telemetry.send(Telemetry::Keypoints(KeypointSample {
                            index: frame.index,
                            time_s: frame.time_s,
                            values: frame.values,
                            rejected,
                            arrived_s: wall(now),
                        }));
                    }
                    Ok(StageMessage::Ended) | Err(TryRecvError::Disconnected) => {
                        if !timeline.ended() {
                            timeline.end();
                            event("the music has ended".into(), false);
                        }
                        break;
                    }
                    Ok(StageMessage::Failed(message)) => {
                        timeline.end();
                        if stopping.is_none() {
                            stopping = Some(StopReason::InferenceFailed(message));
                        }
                        break;
                    }
                    Err(TryRecvError::Empty) => break,
                }
            }

            // The music's present.
            if ramp_start.is_none() && timeline.newest_s().is_some() {
                ramp_start = Some(now);
            }
            let audio_s = match clock {
                // Until the first frame the ramp waits, and with it the music.
                AudioClock::File => ramp_start.map_or(-safety.soft_start_s, |r| {
                    wall(now) - wall(r) - safety.soft_start_s
                }),
                AudioClock::Live { started } => now.duration_since(started).as_secs_f64(),
            };
            let play_s = match clock {
                AudioClock::File => audio_s,
                AudioClock::Live { .. } => audio_s - live_delay_s,
            };
            let keypoints_s = play_s + lead_s;

            // Reasons to stop.
            if stopping.is_none() {
                if stop.load(Ordering::Relaxed) {
                    stopping = Some(StopReason::Interrupted);
                } else if self.duration_s.is_some_and(|d| audio_s >= d) {
                    stopping = Some(StopReason::Duration);
                } else if let Some(newest) = timeline.newest_s() {
                    if timeline.ended() && play_s > newest {
                        stopping = Some(StopReason::EndOfMusic);
                    } else if !timeline.ended() && keypoints_s > newest + safety.watchdog_s {
                        stopping = Some(StopReason::InferenceStalled(format!(
                            "no keypoints past {newest:.2} s of audio while {keypoints_s:.2} s was due"
                        )));
                    }
                } else if timeline.ended() {
                    stopping = Some(StopReason::EndOfMusic);
                } else if wall(now) > FIRST_FRAME_TIMEOUT_S {
                    stopping = Some(StopReason::InferenceStalled(format!(
                        "no keypoint frame in the first {FIRST_FRAME_TIMEOUT_S} s"
                    )));
                }
            }
            if phase != Phase::Stopping
                && let Some(reason) = &stopping
            {
                event(format!("soft stop: {reason}"), reason.is_fault());
                phase = Phase::Stopping;
                stop_start = Some(now);
                stop_from.copy_from_slice(&commanded);
            }

            // The targets.
            if phase != Phase::Stopping
                && timeline.sample(keypoints_s, &mut keypoints).is_some()
                && let Some(frame) = KeypointFrame::from_flat(&keypoints)
            {
                let outcome = self.retargeter.retarget(&frame, &mut q);
                if outcome.unreachable_arms > 0 {
                    counters.unreachable_cycles += 1;
                }
                for (f, &h) in follow.iter_mut().zip(&self.hinge_of_servo) {
                    *f = q[h] as f32;
                }
            }
            match phase {
                Phase::Starting => {
                    let w =
                        ramp_start.map_or(0.0, |r| ramp(wall(now) - wall(r), safety.soft_start_s));
                    if ramp_start.is_some() {
                        blend(&start_pose, &follow, w, &mut targets);
                    } else {
                        targets.copy_from_slice(&start_pose);
                    }
                    if w >= 1.0 {
                        phase = Phase::Running;
                        event("running".into(), false);
                    }
                }
                Phase::Running => targets.copy_from_slice(&follow),
                Phase::Stopping => {
                    let since = stop_start.map_or(0.0, |s| wall(now) - wall(s));
                    blend(
                        &stop_from,
                        &self.rest_rad,
                        ramp(since, safety.soft_stop_s),
                        &mut targets,
                    );
                    if since >= safety.soft_stop_s + SETTLE_S {
                        break;
                    }
                }
            }

            // Command, then read.
            let dt = now
                .duration_since(last_command)
                .as_secs_f64()
                .clamp(1e-4, 0.1);
            last_command = now;
            let report = match self.chain.command(&targets, dt as f32, &mut commanded) {
                Ok(report) => report,
                Err(e) => {
                    let reason = StopReason::BusLost(e.to_string());
                    event(format!("stopped at once: {reason}"), true);
                    let torque_off = self.chain.disable_torque().is_ok();
                    return Ok(ControlOutcome {
                        stop: stopping.filter(|s| s.is_fault()).unwrap_or(reason),
                        soft_stopped: false,
                        torque_off,
                        counters,
                        live_delay_s,
                        music_start_s: music_start(ramp_start, clock, &safety, wall),
                    });
                }
            };
            if report.position_limited > 0 {
                counters.position_limited_cycles += 1;
            }
            if report.motion_limited > 0 {
                counters.motion_limited_cycles += 1;
            }
            let attempts = if phase == Phase::Stopping {
                1
            } else {
                1 + safety.bus_retries
            };
            let mut read = false;
            for attempt in 0..attempts {
                match self.chain.read_positions(&mut measured) {
                    Ok(()) => {
                        read = true;
                        if attempt > 0 {
                            counters.retried_reads += 1;
                            event(
                                format!("state read retried {attempt}× after: {last_failure}"),
                                true,
                            );
                        }
                        break;
                    }
                    Err(e @ ChainError::Hardware { .. }) => {
                        if stopping.is_none() {
                            stopping = Some(StopReason::ServoFault(e.to_string()));
                        }
                        break;
                    }
                    Err(e) => {
                        let retryable = matches!(
                            &e,
                            ChainError::Bus {
                                source: BusError::Timeout { .. } | BusError::Corrupt { .. },
                                ..
                            }
                        );
                        last_failure = e.to_string();
                        if !retryable {
                            break;
                        }
                    }
                }
            }
            if read {
                failed_in_row = 0;
            } else {
                measured.iter_mut().for_each(|m| *m = f32::NAN);
                counters.failed_reads += 1;
                failed_in_row += 1;
                if phase != Phase::Stopping
                    && stopping.is_none()
                    && failed_in_row >= safety.max_failed_cycles
                {
                    stopping = Some(StopReason::ServoFault(format!(
                        "{failed_in_row} control cycles without an answer; last: {last_failure}"
                    )));
                }
            }

            counters.cycles += 1;
            let status = &self.status;
            status
                .audio_ms
                .store((audio_s.max(-1e6) * 1e3) as i64, Ordering::Relaxed);
            status.cycles.store(counters.cycles, Ordering::Relaxed);
            status.overruns.store(counters.overruns, Ordering::Relaxed);
            status
                .rejected
                .store(counters.rejected(), Ordering::Relaxed);
            let mut sample = ControlSample {
                audio_s,
                keypoints_s,
                wall_s: wall(now),
                phase,
                joints: n,
                targets_rad: [f32::NAN; MAX_JOINTS],
                commanded_rad: [f32::NAN; MAX_JOINTS],
                measured_rad: [f32::NAN; MAX_JOINTS],
                position_limited: report.position_limited,
                motion_limited: report.motion_limited,
                work_s: now.elapsed().as_secs_f64(),
            };
            sample.targets_rad[..n].copy_from_slice(&targets);
            sample.commanded_rad[..n].copy_from_slice(&commanded);
            sample.measured_rad[..n].copy_from_slice(&measured);
            telemetry.send(Telemetry::Control(sample));

            deadline += period;
            let after = Instant::now();
            if after > deadline {
                counters.overruns += 1;
                // Late: start the next cycle now rather than running a burst to catch up.
                deadline = after;
            } else {
                std::thread::sleep(deadline - after);
            }
        }
        let torque_off = self.chain.disable_torque().is_ok();
        event(
            if torque_off {
                "torque off".into()
            } else {
                "could not switch the torque off".into()
            },
            !torque_off,
        );
        Ok(ControlOutcome {
            stop: stopping.unwrap_or(StopReason::EndOfMusic),
            soft_stopped: true,
            torque_off,
            counters,
            live_delay_s,
            music_start_s: music_start(ramp_start, clock, &safety, wall),
        })
    }
}

fn music_start(
    ramp_start: Option<Instant>,
    clock: AudioClock,
    safety: &super::config::Safety,
    wall: impl Fn(Instant) -> f64,
) -> Option<f64> {
    match clock {
        AudioClock::File => ramp_start.map(|r| wall(r) + safety.soft_start_s),
        AudioClock::Live { started } => {
            Some(-started.elapsed().as_secs_f64() + wall(Instant::now()))
        }
    }
}
