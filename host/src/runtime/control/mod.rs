//! The control loop: at a fixed rate, the keypoints interpolated to the music's present (plus
//! the servos' lag), retargeted, through the safety limiter, one Sync Write of goals and one
//! Sync Read of positions; soft start and soft stop around it, a watchdog on the inference
//! stage, and faults turned into soft stops that name the servo.
//!
//! [`ControlLoop::run`] is the sequence of its parts, each with tests of its own:
//! - [`intake`]: the frames that arrived, through the gate into the timeline;
//! - [`clock`]: the music's present, and the pace of the cycles;
//! - [`stop`]: the reasons to stop of itself (Ctrl-C, duration, end of music, watchdog);
//! - [`ramp`]: the soft start and the soft stop;
//! - [`cycle`]: the state read, whole, partial or missed;
//! - telemetry: each cycle to the recorder ([`crate::record::telemetry`]) and the status line.

pub mod clock;
pub mod cycle;
pub mod intake;
pub mod ramp;
pub mod stop;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use conductor_kinematics::retarget::Retargeter;
use conductor_models::contract::MOTION_VALUES_PER_FRAME;
use firmware_shared::KeypointFrame;
use firmware_shared::safety::{LimitReport, LimiterMode};

use crate::inference::StampedKeypoints;
use crate::record::telemetry::{
    ControlSample, KeypointValues, Phase, Telemetry, TelemetrySender, WallClock,
};
use crate::servo::{AnswerWait, ChainError, MAX_JOINTS, ServoBus, ServoChain};

use super::config::ConductConfig;
use clock::{MusicClock, MusicTimes, Pace, Pacer};
use cycle::{CycleRead, StateReads};
use intake::{FrameIntake, StageNews};
use ramp::{RampStep, Ramps};
use stop::{FIRST_FRAME_TIMEOUT_S, Progress, StopPolicy};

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
    /// The listening stage failed: its input device, its features or its network.
    ListeningFailed(String),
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
            StopReason::ListeningFailed(d) => write!(f, "listening failed: {d}"),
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
    /// Cycles that ended after their deadline (on the 100 Hz grid: a cycle after a late one
    /// starts late, and is late too unless it has time to spare).
    pub overruns: u64,
    /// Whole periods lost to cycles later than a period (the grid then starts again): what
    /// lateness cost the loop's rate.
    pub skipped_periods: u64,
    /// Cycles in which some servos did not answer the state read (their angles missing).
    pub partial_reads: u64,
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
    /// Cycles in which the limiter's speed or acceleration bound held some joint back.
    pub motion_limited_cycles: u64,
    /// Cycles in which the retargeter itself kept some joint within the servos' speed and
    /// acceleration bounds (its output is then one they can follow).
    pub retarget_bounded_cycles: u64,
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
    /// A file's music played aloud: its clock times the loop (see [`MusicClock::with_playback`]).
    pub playback: Option<Arc<crate::audio::PlaybackClock>>,
    /// The run's wall clock, the telemetry's time (the loop's time 0 is its origin).
    pub wall_clock: WallClock,
}

impl ControlCounters {
    fn count_limits(&mut self, report: &LimitReport) {
        if report.position_limited > 0 {
            self.position_limited_cycles += 1;
        }
        if report.motion_limited > 0 {
            self.motion_limited_cycles += 1;
        }
    }
}

impl LiveStatus {
    fn show(&self, audio_s: f64, counters: &ControlCounters) {
        self.audio_ms
            .store((audio_s.max(-1e6) * 1e3) as i64, Ordering::Relaxed);
        self.cycles.store(counters.cycles, Ordering::Relaxed);
        self.overruns.store(counters.overruns, Ordering::Relaxed);
        self.rejected.store(counters.rejected(), Ordering::Relaxed);
    }
}

/// One cycle's angles, servo order, rad.
struct CycleAngles<'a> {
    targets: &'a [f32],
    commanded: &'a [f32],
    measured: &'a [f32],
}

fn control_sample(
    times: MusicTimes,
    wall_s: f64,
    phase: Phase,
    angles: &CycleAngles<'_>,
    report: &LimitReport,
    work_s: f64,
) -> ControlSample {
    let n = angles.targets.len();
    let mut sample = ControlSample {
        audio_s: times.audio_s,
        keypoints_s: times.keypoints_s,
        wall_s,
        phase,
        joints: n,
        targets_rad: [f32::NAN; MAX_JOINTS],
        commanded_rad: [f32::NAN; MAX_JOINTS],
        measured_rad: [f32::NAN; MAX_JOINTS],
        position_limited: report.position_limited,
        motion_limited: report.motion_limited,
        work_s,
    };
    sample.targets_rad[..n].copy_from_slice(angles.targets);
    sample.commanded_rad[..n].copy_from_slice(angles.commanded);
    sample.measured_rad[..n].copy_from_slice(angles.measured);
    sample
}

impl<B: ServoBus> ControlLoop<'_, B> {
    /// The keypoints at `keypoints_s` retargeted into `follow` (servo order); unchanged when
    /// there are none yet.
    fn follow(
        &mut self,
        timeline: &mut super::timeline::KeypointTimeline,
        keypoints_s: f64,
        dt_s: f64,
        scratch: &mut (KeypointValues, Vec<f64>),
        follow: &mut [f32],
        counters: &mut ControlCounters,
    ) {
        let (keypoints, q) = scratch;
        if timeline.sample(keypoints_s, keypoints).is_none() {
            return;
        }
        let Some(frame) = KeypointFrame::from_flat(keypoints) else {
            return;
        };
        let outcome = self.retargeter.retarget_within(&frame, dt_s, q);
        if outcome.unreachable_arms > 0 {
            counters.unreachable_cycles += 1;
        }
        if outcome.bounded_joints > 0 {
            counters.retarget_bounded_cycles += 1;
        }
        for (f, &h) in follow.iter_mut().zip(&self.hinge_of_servo) {
            *f = q[h] as f32;
        }
    }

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
        let safety = self.config.safety.clone();
        let wall_clock = self.wall_clock;
        let loop_start = wall_clock.origin();
        let wall = |t: Instant| wall_clock.wall_s(t);
        let event = |text: String, warning: bool| {
            telemetry.send(Telemetry::Event {
                wall_s: wall(Instant::now()),
                text,
                warning,
            });
        };

        if safety.retarget_within_limits {
            let limits = self.chain.map().motion_limits(self.retargeter.model());
            self.retargeter.bound_motion(limits);
        }
        // The chain is set to leave faults to us: a fault stops the run softly.
        self.chain.set_torque_off_on_fault(false);
        // The soft stop switches the limiter to Delay; the next run starts in this mode again.
        let run_mode = self.chain.limiter_mode();
        let start_pose = self.chain.enable_torque()?;
        event(format!("torque on at {start_pose:?} rad"), false);

        let mut intake = FrameIntake::new(
            safety.max_keypoint_step,
            safety.keypoint_smoothing_s,
            self.config.sync.live_margin_s,
        );
        let mut music = MusicClock::new(clock, safety.soft_start_s, self.config.sync.servo_lag_s);
        if let Some(playback) = &self.playback {
            music = music.with_playback(playback.clone());
        }
        let policy = StopPolicy {
            duration_s: self.duration_s,
            watchdog_s: safety.watchdog_s,
            first_frame_timeout_s: FIRST_FRAME_TIMEOUT_S,
        };
        let mut ramps = Ramps::new(start_pose.clone(), safety.soft_start_s, safety.soft_stop_s);
        let mut reads = StateReads::default();
        let mut pacer = Pacer::new(
            Duration::from_secs_f64(1.0 / self.config.rates.control_hz),
            Instant::now(),
        );
        let mut counters = ControlCounters::default();
        let mut scratch = (
            [0.0; MOTION_VALUES_PER_FRAME],
            vec![0.0f64; self.retargeter.model().dof()],
        );
        let mut follow = vec![0.0f32; n];
        let mut targets = vec![0.0f32; n];
        let mut commanded = start_pose;
        let mut measured = vec![f32::NAN; n];
        let mut stopping: Option<StopReason> = None;
        let mut last_command = Instant::now();

        loop {
            let now = Instant::now();
            match intake.take(frames, clock, wall(now), &mut counters, telemetry) {
                Some(StageNews::Ended) => event("the music has ended".into(), false),
                Some(StageNews::Failed(message)) => {
                    stopping.get_or_insert(StopReason::ListeningFailed(message));
                }
                None => {}
            }
            let newest_s = intake.timeline().newest_s();
            let times = music.tick(now, newest_s.is_some(), intake.live_delay_s());
            if stopping.is_none() {
                stopping = policy.check(&Progress {
                    interrupted: stop.load(Ordering::Relaxed),
                    times,
                    newest_s,
                    ended: intake.timeline().ended(),
                    wall_s: wall(now),
                });
            }
            if let Some(reason) = &stopping
                && ramps.begin_stop(now, &commanded)
            {
                // No beat to keep on the way to rest: the stop's ramp is followed as it is, not
                // scaled about the strokes' centre (which left a joint 6° short of rest when the
                // torque went off).
                self.chain.set_limiter_mode(LimiterMode::Delay);
                event(format!("soft stop: {reason}"), reason.is_fault());
            }

            // The time since the last command: the step the retargeter plans and the limiter
            // checks.
            let dt = now
                .duration_since(last_command)
                .as_secs_f64()
                .clamp(1e-4, 0.1);
            if ramps.phase() != Phase::Stopping {
                let timeline = intake.timeline();
                self.follow(
                    timeline,
                    times.keypoints_s,
                    dt,
                    &mut scratch,
                    &mut follow,
                    &mut counters,
                );
            }
            match ramps.targets(
                now,
                music.ramp_start(),
                &follow,
                &self.rest_rad,
                &mut targets,
            ) {
                RampStep::Holding => {}
                RampStep::Running => event("running".into(), false),
                RampStep::Rested => break,
            }

            // Command, then read.
            last_command = now;
            let report = match self.chain.command(&targets, dt as f32, &mut commanded) {
                Ok(report) => report,
                Err(e) => {
                    let reason = StopReason::BusLost(crate::error_chain(&e));
                    event(format!("stopped at once: {reason}"), true);
                    let torque_off = self.chain.disable_torque().is_ok();
                    self.chain.set_limiter_mode(run_mode);
                    return Ok(ControlOutcome {
                        stop: stopping.filter(|s| s.is_fault()).unwrap_or(reason),
                        soft_stopped: false,
                        torque_off,
                        counters,
                        live_delay_s: intake.live_delay_s(),
                        music_start_s: music.music_start_s(loop_start),
                    });
                }
            };
            counters.count_limits(&report);
            // A lost answer costs this cycle its angle and a few milliseconds, not the cycle
            // its period.
            self.chain.bus_mut().set_answer_wait(AnswerWait::Usual);
            let read = self.chain.read_positions(&mut measured);
            self.chain.bus_mut().set_answer_wait(AnswerWait::Patient);
            match reads.read(read) {
                CycleRead::Read => {}
                CycleRead::Partial { in_row, why, .. } => {
                    counters.partial_reads += 1;
                    // One servo silent for good (a cable pulled) ends the run like all of them.
                    if ramps.phase() != Phase::Stopping
                        && stopping.is_none()
                        && in_row >= safety.max_failed_cycles
                    {
                        stopping = Some(StopReason::ServoFault(format!(
                            "{in_row} control cycles without its answer: {why}"
                        )));
                    }
                }
                CycleRead::Fault(why) => {
                    measured.iter_mut().for_each(|m| *m = f32::NAN);
                    counters.failed_reads += 1;
                    stopping.get_or_insert(StopReason::ServoFault(why));
                }
                CycleRead::Missed { in_row, why } => {
                    measured.iter_mut().for_each(|m| *m = f32::NAN);
                    counters.failed_reads += 1;
                    if ramps.phase() != Phase::Stopping
                        && stopping.is_none()
                        && in_row >= safety.max_failed_cycles
                    {
                        stopping = Some(StopReason::ServoFault(format!(
                            "{in_row} control cycles without an answer; last: {why}"
                        )));
                    }
                }
            }

            counters.cycles += 1;
            self.status.show(times.audio_s, &counters);
            let angles = CycleAngles {
                targets: &targets,
                commanded: &commanded,
                measured: &measured,
            };
            let work_s = now.elapsed().as_secs_f64();
            let sample = control_sample(times, wall(now), ramps.phase(), &angles, &report, work_s);
            telemetry.send(Telemetry::Control(sample));
            if let Pace::Late { skipped } = pacer.wait() {
                counters.overruns += 1;
                counters.skipped_periods += skipped;
            }
        }
        let torque_off = self.chain.disable_torque().is_ok();
        self.chain.set_limiter_mode(run_mode);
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
            live_delay_s: intake.live_delay_s(),
            music_start_s: music.music_start_s(loop_start),
        })
    }
}
