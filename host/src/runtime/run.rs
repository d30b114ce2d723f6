//! One conducting run: the robot and its bus, the listening stage, the control loop, the
//! recorder, and the report.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use conductor_kinematics::retarget::{RetargetError, Retargeter};
use conductor_models::beats::TempoRangeError;
use conductor_sim::{PtyServos, Scenario};

use crate::audio::{PlaybackError, Player};
use crate::beats::{BeatNetworkError, Tracker};
use crate::inference::InferenceError;
use crate::inference::PulsedGenerator;
use crate::inference::model_file::{Bundled, ModelFile};
use crate::robot::SimulatedRobotError;
use crate::robot::{self, Robot, RobotError};
use crate::servo::{BusError, ChainError, DynamixelBus, ServoChain, ServoMap};

use super::config::{BusChoice, ConductConfig, ConductConfigError, SyncMode};
use super::control::{AudioClock, ControlLoop, ControlOutcome, LiveStatus};
use super::stage::{self, LiveInput, LiveStageError, StageTimings};
use crate::record::analysis::{self, Beats, LatencyBudget, RobotIctus, Tracking};
use crate::record::output::{self, RecordedRobot};
use crate::record::recording::{Recorder, RecordingError};
use crate::record::scene::RobotScene;
use crate::record::telemetry::{WallClock, telemetry_channel};

/// What to conduct.
#[derive(Clone, Debug)]
pub enum ConductInput {
    /// A decoded file at the feature rate.
    File {
        /// Mono samples at 22 050 Hz.
        samples: Arc<Vec<f32>>,
        /// How to name it.
        label: String,
        /// Its beats, s, when known (for the beat alignment).
        beats: Option<Vec<f64>>,
        /// Played in real time through the live path, as a microphone would hear it (causal
        /// features and beat tracking, the live lock), instead of read ahead.
        live: bool,
    },
    /// A microphone: the default input, or the one named.
    Mic {
        /// The device.
        device: Option<String>,
    },
}

/// Whether a file's music is played aloud while the robot conducts it (read ahead; live input
/// is not played).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Playback {
    /// Not played (headless runs, `--no-play`).
    Off,
    /// Through the default output; without one the run goes on in silence, and says why.
    Default,
    /// Through the output device named; without it, the run does not start.
    Device(String),
}

/// How the music was played (`report.json`'s `playback`).
#[derive(Debug, serde::Serialize)]
pub struct PlaybackReport {
    /// The output device, when the music was played.
    pub device: Option<String>,
    /// Why it was not played, when asked to be.
    pub silent_because: Option<String>,
    /// The device's latency from a callback to its first frame played, s (the loop follows what
    /// is heard, this much after what is taken).
    pub latency_s: Option<f64>,
    /// Whether every sample was handed to the device.
    pub played_to_end: bool,
    /// Whether the device failed during the run (the loop then ran on by the wall clock).
    pub failed: bool,
    /// Errors the device reported other than underruns (some pass, some are its end).
    pub device_errors: u64,
    /// The first of them.
    pub first_device_error: Option<String>,
    /// Glitches the device recovered from (buffer underruns).
    pub underruns: u64,
}

/// A run's settings.
pub struct ConductRun<'a> {
    /// The effective configuration.
    pub config: &'a ConductConfig,
    /// Where it came from (for messages).
    pub config_origin: &'a Path,
    /// The music.
    pub input: ConductInput,
    /// The recording's folder.
    pub record: Option<&'a Path>,
    /// Stop after this much music, s.
    pub duration_s: Option<f64>,
    /// Where the control loop shows how far it is.
    pub status: Arc<LiveStatus>,
    /// Faults for the simulator to inject (bus `sim` only).
    pub faults: Option<Scenario>,
    /// Set by Ctrl-C.
    pub stop: Arc<AtomicBool>,
    /// Whether a file is played aloud.
    pub playback: Playback,
}

/// Why a run could not start (once it runs, faults end it softly and are in its report).
#[derive(Debug, thiserror::Error)]
pub enum ConductError {
    /// The robot.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The robot has no servo map.
    #[error("robot {0}: no servo map (NAME.servos.toml beside the description)")]
    NoServoMap(String),
    /// A servo's joint is not in the description.
    #[error("robot {robot}: the servo map's joint {joint:?} is not in the description")]
    UnknownJoint {
        /// The robot.
        robot: String,
        /// The joint.
        joint: String,
    },
    /// The configuration.
    #[error(transparent)]
    Config(#[from] ConductConfigError),
    /// The trackers' tempo range (`sync.min_bpm`, `sync.max_bpm`).
    #[error(transparent)]
    TempoRange(#[from] TempoRangeError),
    /// The simulated robot.
    #[error(transparent)]
    Simulated(#[from] SimulatedRobotError),
    /// The simulator's pseudo-terminal.
    #[error("opening the simulator's pseudo-terminal")]
    Pty(#[source] std::io::Error),
    /// Faults were given for real servos.
    #[error("fault injection needs the simulator (bus = \"sim\"), not {0}")]
    FaultsNeedSim(String),
    /// The bus.
    #[error("servo bus {port}")]
    Bus {
        /// The port.
        port: String,
        /// Why.
        source: BusError,
    },
    /// The servos.
    #[error(transparent)]
    Chain(#[from] ChainError),
    /// The model.
    #[error(transparent)]
    Model(#[from] InferenceError),
    /// The live input.
    #[error(transparent)]
    Live(#[from] LiveStageError),
    /// The beat network the trackers were to follow.
    #[error(transparent)]
    BeatNetwork(#[from] BeatNetworkError),
    /// The output device asked for.
    #[error(transparent)]
    Playback(#[from] PlaybackError),
    /// Retargeting.
    #[error(transparent)]
    Retarget(#[from] RetargetError),
    /// The recording.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A thread could not start.
    #[error("cannot start a thread")]
    Thread(#[source] std::io::Error),
}

/// What a run did and measured (`report.json`).
#[derive(Debug, serde::Serialize)]
pub struct ConductReport {
    /// The robot.
    pub robot: String,
    /// The bus.
    pub bus: String,
    /// The model.
    pub model: String,
    /// How keypoints became joint angles.
    pub retarget: RetargetReport,
    /// The music.
    pub input: String,
    /// How it ended, with the loop's counters.
    pub outcome: ControlOutcome,
    /// Telemetry messages dropped because the recorder fell behind.
    pub telemetry_dropped: u64,
    /// The median control period, s.
    pub control_period_s: Option<f64>,
    /// The system clock at the run's wall time 0, s since the Unix epoch: the recording's
    /// `wall_s` and the MCAP's log times count from it.
    pub started_unix_s: f64,
    /// The servos' lag and tracking error.
    pub tracking: Option<Tracking>,
    /// Beat alignment against the file's beats, or (without them) against the tracked ones.
    pub beats: Option<Beats>,
    /// Where the robot's measured hand struck, on the music's timeline and the wall clock
    /// (to set beside a recording of what the audience heard).
    pub robot_ictus: Option<RobotIctus>,
    /// What `beats` is measured against: `"known"` (the file's beats.json) or `"tracked"`.
    pub beats_reference: Option<String>,
    /// The file's beats as tracked for the lock (`sync.mode = "beats"`).
    pub tracked_beats: Option<conductor_models::beats::BeatTrack>,
    /// How the music was played, when it was to be.
    pub playback: Option<PlaybackReport>,
    /// Live input: samples its ring could not hold (0 when the stage kept up).
    pub input_overrun_samples: Option<u64>,
    /// Live input: samples the device gave that were not numbers, heard as silence.
    pub input_non_finite_samples: Option<u64>,
    /// The latency budget.
    pub latency: LatencyBudget,
    /// Why the recording is incomplete, if it is.
    pub recording_error: Option<String>,
    /// In the simulator: each joint's peak torque against its motor's limit.
    pub simulated_load: Option<Vec<JointLoad>>,
    /// The configuration the run used.
    pub config: ConductConfig,
    /// The recording's folder.
    pub recording: Option<PathBuf>,
}

/// The retarget map and method a run used.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RetargetReport {
    /// The map's file, or `"found from the description"`.
    pub map: String,
    /// The method, and what it does on these arms.
    pub method: String,
}

/// How hard one joint's motor worked (in the simulator).
#[derive(Debug, Clone, serde::Serialize)]
pub struct JointLoad {
    /// The joint.
    pub joint: String,
    /// The largest torque on it, N·m.
    pub peak_torque_nm: f64,
    /// Its motor's torque limit from the description, N·m.
    pub max_torque_nm: Option<f64>,
}

fn joint_load(sim: &conductor_sim::Simulation) -> Vec<JointLoad> {
    // The simulated body's joints: the servoed ones (the others are locked).
    let Some(arm) = sim.arm() else {
        return Vec::new();
    };
    arm.model()
        .hinges
        .iter()
        .zip(sim.peak_torques_nm())
        .map(|(hinge, &peak)| JointLoad {
            joint: hinge.name.clone(),
            peak_torque_nm: peak,
            max_torque_nm: hinge.max_torque_nm,
        })
        .collect()
}

/// The robot, its limits tightened by the configuration.
fn robot_with_limits(
    config: &ConductConfig,
    origin: &Path,
) -> Result<(Robot, ServoMap), ConductError> {
    let robot = robot::find_with_map(&config.robot, config.map.as_deref())?;
    let mut map = robot
        .servos
        .clone()
        .ok_or_else(|| ConductError::NoServoMap(robot.origin.clone()))?;
    let names: Vec<&str> = map.joints().iter().map(|j| j.name.as_str()).collect();
    map.limits = config.tighten(&map.limits, &names, origin)?;
    Ok((robot, map))
}

/// `model` with each joint's range narrowed to its servo's, so that the retargeting shapes
/// the motion inside what the limiter lets through (a description may give no range at all).
fn within_servo_ranges(
    model: &conductor_kinematics::RobotModel,
    map: &ServoMap,
) -> conductor_kinematics::RobotModel {
    let mut model = model.clone();
    for (joint, limits) in map.joints().iter().zip(&map.limits) {
        if let Some(h) = model.hinge_index(&joint.name) {
            let (low, high) = (f64::from(limits.min_rad), f64::from(limits.max_rad));
            let range = model.hinges[h]
                .range_rad
                .map_or((low, high), |(l, u)| (l.max(low), u.min(high)));
            if range.0 < range.1 {
                model.hinges[h].range_rad = Some(range);
            }
        }
    }
    model
}

/// Conducts `run.input` on the configured robot and bus; returns the report (also written
/// to the recording).
pub fn conduct(run: ConductRun<'_>) -> Result<ConductReport, ConductError> {
    // The recording's folder first: a bad path is said before anything else happens.
    let created = match run.record {
        Some(dir) if !dir.exists() => {
            std::fs::create_dir_all(dir).map_err(|source| {
                ConductError::Recording(RecordingError::Io {
                    path: dir.to_path_buf(),
                    source,
                })
            })?;
            true
        }
        _ => false,
    };
    let result = start_and_run(&run);
    if result.is_err()
        && created
        && let Some(dir) = run.record
    {
        // Nothing was recorded: leave no empty folder behind (only an empty one is removed).
        let _ = std::fs::remove_dir(dir);
    }
    result
}

fn start_and_run(run: &ConductRun<'_>) -> Result<ConductReport, ConductError> {
    let config = run.config;
    let (robot, map) = robot_with_limits(config, run.config_origin)?;
    let hinge_of_servo = map
        .joints()
        .iter()
        .map(|j| {
            robot
                .model
                .hinge_index(&j.name)
                .ok_or_else(|| ConductError::UnknownJoint {
                    robot: robot.origin.clone(),
                    joint: j.name.clone(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let rest_hinges = robot.model.rest_pose_rad();
    let rest_rad: Vec<f32> = hinge_of_servo
        .iter()
        .zip(&map.limits)
        .map(|(&h, l)| l.clamp_position(rest_hinges[h] as f32))
        .collect();
    let joint_names: Vec<String> = map.joints().iter().map(|j| j.name.clone()).collect();
    let baud = config.baud.unwrap_or(map.config.baud);

    // The bus: the simulator on a pseudo-terminal, driven through the real serial driver.
    let (sim, port) = match &config.bus {
        BusChoice::Sim => {
            let mut sim = robot::simulate(&robot)?;
            if let Some(scenario) = &run.faults {
                sim.set_scenario(scenario);
            }
            let served = PtyServos::serve(sim, Some(baud)).map_err(ConductError::Pty)?;
            let port = served.path().to_path_buf();
            (Some(served), port)
        }
        BusChoice::Port(port) => {
            if run.faults.is_some() {
                return Err(ConductError::FaultsNeedSim(port.display().to_string()));
            }
            (None, port.clone())
        }
    };
    let bus = DynamixelBus::open(&port, baud).map_err(|source| ConductError::Bus {
        port: port.display().to_string(),
        source,
    })?;
    let commanded_model = within_servo_ranges(&robot.model, &map);
    let mut chain = ServoChain::connect(bus, map)?;

    let model = ModelFile::from_arg(config.model_path(), Bundled::Streaming);
    let pulsed = PulsedGenerator::load(model.clone())?;
    let model_lookahead_s = pulsed.delay_s();
    let chosen = robot.retarget_map()?;
    let method = config.method.method();
    let retargeter = Retargeter::with_map(commanded_model, &chosen.map, method)?;
    let retarget = RetargetReport {
        map: chosen.origin.clone(),
        method: method.on_arms(&chosen.map),
    };

    // Live input locked to the beats plays them this far ahead of the music heard.
    let live_lead_s = (config.sync.mode == SyncMode::Beats).then(|| live_lock_lead_s(config));
    // The beat trackers, when the strokes are locked to the beats.
    let tracker = match config.sync.mode {
        SyncMode::Beats => Some(Tracker::load(
            config.sync.tracker.evidence(),
            config.sync.beat_network.as_deref(),
            config.sync.tempo_range()?,
        )?),
        SyncMode::None => None,
    };
    // Read ahead, or live: the source and, for a file, its name.
    let live = match &run.input {
        ConductInput::File {
            samples,
            label,
            live: false,
            ..
        } => Err((samples.clone(), label.clone())),
        ConductInput::File {
            samples,
            label,
            live: true,
            ..
        } => Ok((
            LiveInput::File(samples.clone()),
            Some(format!("{label}, played in real time")),
        )),
        ConductInput::Mic { device } => Ok((LiveInput::Mic(device.clone()), None)),
    };
    // A file read ahead is played aloud as asked; live input is not.
    let mut player = (None, None);
    let (stage, frames, clock, input_label) = match live {
        Err((samples, label)) => {
            player = open_player(&samples, &run.playback)?;
            let (stage, frames) = stage::start_file(pulsed, samples, config.seed, tracker)
                .map_err(ConductError::Thread)?;
            (stage, frames, AudioClock::File, label)
        }
        Ok((input, label)) => {
            let lock = match (&tracker, live_lead_s) {
                (Some(tracker), Some(lead_s)) => Some((tracker.stream()?, lead_s)),
                _ => None,
            };
            let (stage, frames, started, name) =
                stage::start_live(pulsed, input, config.seed, lock)?;
            (
                stage,
                frames,
                AudioClock::Live { started },
                label.unwrap_or(name),
            )
        }
    };

    let (player, silent_because) = player;
    let (telemetry, receiver) = telemetry_channel(8192);
    let scene = run
        .record
        .map(|_| RobotScene::new(&retargeter, &hinge_of_servo));
    let wall_clock = WallClock::start();
    let recorder = Recorder::start(
        receiver,
        run.record,
        joint_names.clone(),
        scene,
        &wall_clock,
    )?;
    let mut control = ControlLoop {
        chain: &mut chain,
        retargeter,
        hinge_of_servo,
        rest_rad,
        config: config.clone(),
        duration_s: run.duration_s,
        status: run.status.clone(),
        playback: player.as_ref().map(Player::clock),
        wall_clock,
    };
    let outcome = control.run(&frames, clock, &run.stop, &telemetry);
    let playback = playback_report(player, silent_because);
    run.status
        .done
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let ControlLoop {
        mut retargeter,
        hinge_of_servo,
        ..
    } = control;
    let timings = stage.finish();
    let dropped = telemetry.dropped();
    drop(telemetry);
    let (collected, recording_error, mcap) = recorder.finish();
    drop(chain);
    let load = sim
        .as_ref()
        .map(|s| s.with_simulation(|sim| joint_load(sim)));
    drop(sim);
    let outcome = outcome?;

    let tracking = analysis::tracking(&collected.control);
    // The file's own beats when it has them; otherwise the tracker's, which is what a user's
    // own music has.
    let reference = match (&run.input, &timings.tracked_beats) {
        (
            ConductInput::File {
                beats: Some(beats), ..
            },
            _,
        ) => Some((beats.as_slice(), "known")),
        (_, Some(track)) => Some((track.beats.as_slice(), "tracked")),
        _ => None,
    };
    let beats = reference.and_then(|(beats, _)| {
        analysis::beats(
            &collected.keypoints,
            &collected.control,
            beats,
            config.sync.servo_lag_s,
            &mut retargeter,
            &hinge_of_servo,
        )
    });
    let robot_ictus = analysis::robot_ictus(&collected.control, &mut retargeter, &hinge_of_servo);
    let beats_reference = beats
        .as_ref()
        .and(reference)
        .map(|(_, what)| what.to_string());
    let control_period_s = analysis::control_period_s(&collected.control);
    let latency = latency_budget(
        config,
        &clock,
        live_lead_s,
        &timings,
        model_lookahead_s,
        &collected.control,
        tracking.as_ref(),
    );
    let mut report = ConductReport {
        robot: robot.origin.clone(),
        bus: match &config.bus {
            BusChoice::Sim => format!("sim ({})", port.display()),
            BusChoice::Port(port) => port.display().to_string(),
        },
        model: model.label().display().to_string(),
        retarget,
        input: input_label,
        outcome,
        telemetry_dropped: dropped,
        control_period_s,
        started_unix_s: wall_clock.unix_s(),
        tracking,
        beats,
        robot_ictus,
        beats_reference,
        tracked_beats: timings.tracked_beats.clone(),
        playback,
        input_overrun_samples: matches!(clock, AudioClock::Live { .. })
            .then_some(timings.overrun_samples),
        input_non_finite_samples: matches!(clock, AudioClock::Live { .. })
            .then_some(timings.non_finite_samples),
        latency,
        recording_error: recording_error.map(|e| crate::error_chain(&e)),
        simulated_load: load,
        config: config.clone(),
        recording: run.record.map(Path::to_path_buf),
    };
    if let Some(dir) = run.record {
        let audio = match &run.input {
            // The page and the plot draw the file's beats, or the tracked ones without them.
            ConductInput::File { samples, .. } => {
                Some((samples.as_slice(), reference.map(|(beats, _)| beats)))
            }
            ConductInput::Mic { .. } => None,
        };
        if let Some(mut log) = mcap {
            let mut logged = Ok(());
            if let Some((beats, source)) = reference {
                logged = log.beats(beats, source, &collected.control);
            }
            if let (Ok(()), Some((samples, _))) = (&logged, audio) {
                let rate_hz = conductor_models::contract::SAMPLE_RATE_HZ;
                logged = log.audio(samples, rate_hz, &collected.control);
            }
            if let Err(e) = logged.and_then(|()| log.finish()) {
                report.recording_error.get_or_insert(crate::error_chain(&e));
            }
        }
        let robot = RecordedRobot {
            name: &report.robot,
            joint_names: &joint_names,
            retargeter: &retargeter,
            hinge_of_servo: &hinge_of_servo,
            control_hz: report.config.rates.control_hz,
        };
        if let Err(e) = output::write(dir, &collected, &robot, &report, audio) {
            report.recording_error.get_or_insert(crate::error_chain(&e));
        }
    }
    Ok(report)
}

/// The player for a file read ahead (`samples`), as `playback` asks; without a default output,
/// none and why.
fn open_player(
    samples: &[f32],
    playback: &Playback,
) -> Result<(Option<Player>, Option<String>), PlaybackError> {
    match playback {
        Playback::Off => Ok((None, None)),
        Playback::Device(name) => Ok((Some(Player::open(Some(name), samples)?), None)),
        Playback::Default => match Player::open(None, samples) {
            Ok(player) => Ok((Some(player), None)),
            Err(e) => Ok((None, Some(crate::error_chain(&e)))),
        },
    }
}

/// How the music was played; stops it.
fn playback_report(
    player: Option<Player>,
    silent_because: Option<String>,
) -> Option<PlaybackReport> {
    // Neither played nor asked to be (`--no-play`, live input).
    if player.is_none() && silent_because.is_none() {
        return None;
    }
    let clock = player.as_ref().map(Player::clock);
    let errors = clock.as_ref().map_or((0, None), |c| c.errors());
    Some(PlaybackReport {
        device: player
            .as_ref()
            .map(|p| format!("{} ({} Hz, {} ch)", p.device, p.rate_hz, p.channels)),
        silent_because,
        latency_s: clock.as_ref().and_then(|c| c.latency_s()),
        played_to_end: clock.as_ref().is_some_and(|c| c.ended()),
        failed: clock.as_ref().is_some_and(|c| c.failed()),
        device_errors: errors.0,
        first_device_error: errors.1,
        underruns: clock.as_ref().map_or(0, |c| c.underruns()),
    })
}

/// Time the live lock's frames are given to reach the loop, s (the drain's blocks, the tracker,
/// the channel).
const LIVE_LOCK_SLACK_S: f64 = 0.05;

/// How far ahead of the input's clock the live lock plays the predicted beats, s: what a
/// stroke must be known that far ahead for — its way to the loop, the timeline's smoothing,
/// the loop's margin and the servos' lag.
fn live_lock_lead_s(config: &ConductConfig) -> f64 {
    let reach_s =
        super::timeline::KeypointTimeline::with_smoothing(config.safety.keypoint_smoothing_s)
            .reach_s();
    LIVE_LOCK_SLACK_S + reach_s + config.sync.live_margin_s + config.sync.servo_lag_s
}

fn latency_budget(
    config: &ConductConfig,
    clock: &AudioClock,
    live_lead_s: Option<f64>,
    timings: &StageTimings,
    model_lookahead_s: f64,
    control: &[crate::record::telemetry::ControlSample],
    tracking: Option<&Tracking>,
) -> LatencyBudget {
    use conductor_models::contract::{N_FFT, SAMPLE_RATE_HZ};
    let (inference_s, inference_p99_s) = crate::inference::median_p99(&timings.inference_s);
    let features_window_s = (N_FFT / 2) as f64 / f64::from(SAMPLE_RATE_HZ);
    let work: Vec<f64> = control.iter().map(|s| s.work_s).collect();
    let (control_work_s, control_work_p99_s) = crate::inference::median_p99(&work);
    let servo_lag_s = tracking.map(|t| t.servo_lag_s);
    let live = matches!(clock, AudioClock::Live { .. });
    let beat_lead_s = live_lead_s.filter(|_| live);
    let processing_s = live.then(|| crate::inference::median_p99(&timings.processing_s).0);
    let live_margin_s = live.then_some(config.sync.live_margin_s);
    let servo = servo_lag_s.unwrap_or(config.sync.servo_lag_s);
    let total_s = match beat_lead_s {
        // The strokes' timing is the tracker's prediction on the input's clock: the features'
        // window and the network's latency are off the beat's path.
        Some(_) => LIVE_LOCK_SLACK_S + live_margin_s.unwrap_or(0.0) + servo,
        None => {
            features_window_s
                + model_lookahead_s
                + processing_s.unwrap_or(inference_s)
                + live_margin_s.unwrap_or(0.0)
                + servo
        }
    };
    // A file: everything before the control loop runs ahead of the play-out, and the commands
    // lead by the configured lag; live with the beat lock likewise, by predicting the beats.
    // Live without it: only the lead is taken off.
    let compensated_s = if live && beat_lead_s.is_none() {
        config.sync.servo_lag_s
    } else {
        total_s - servo + config.sync.servo_lag_s
    };
    LatencyBudget {
        features_window_s,
        model_lookahead_s,
        inference_s,
        inference_p99_s,
        processing_s,
        live_margin_s,
        beat_lead_s,
        control_work_s,
        control_work_p99_s,
        servo_lag_s,
        total_s,
        compensated_s,
        residual_s: total_s - compensated_s,
    }
}
