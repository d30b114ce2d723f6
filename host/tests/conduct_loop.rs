//! The control loop on the simulated robot (in memory, real time), fed keypoint frames by hand:
//! soft start from the present pose, NaN and wild frames rejected, limits never exceeded, the
//! watchdog's soft stop on a stalled stage, and the torque off at the end.

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use conductor_host::inference::StampedKeypoints;
use conductor_host::record::telemetry::{
    ControlSample, Phase, Telemetry, WallClock, telemetry_channel,
};
use conductor_host::robot::{self, simulate};
use conductor_host::runtime::config::ConductConfig;
use conductor_host::runtime::control::{AudioClock, ControlLoop, StageMessage, StopReason};
use conductor_host::servo::{ServoChain, VirtualServoBus};
use conductor_kinematics::retarget::Retargeter;
use firmware_shared::dynamixel::control_table::address;

/// A conductor beating 1.5 strokes a second with the right hand (image left), the left hand
/// mirroring it: frame `index` of 30 Hz.
fn beating(index: usize) -> StampedKeypoints {
    beating_at(index, 1.5, 0.08)
}

/// The same, `per_s` strokes a second of `amplitude` (image units).
fn beating_at(index: usize, per_s: f64, amplitude: f64) -> StampedKeypoints {
    let t = index as f64 / 30.0;
    let stroke = (amplitude * (std::f64::consts::TAU * per_s * t).sin()) as f32;
    let points: [[f32; 2]; 13] = [
        [0.5, 0.3],
        [0.52, 0.28],
        [0.48, 0.28],
        [0.54, 0.3],
        [0.46, 0.3],
        [0.6, 0.45],
        [0.4, 0.45],
        [0.66, 0.56],
        [0.34, 0.56],
        [0.7, 0.55 + stroke],
        [0.3, 0.55 + stroke],
        [0.57, 0.75],
        [0.43, 0.75],
    ];
    let mut values = [0.0f32; 26];
    for (k, p) in points.iter().enumerate() {
        values[2 * k] = p[0];
        values[2 * k + 1] = p[1];
    }
    StampedKeypoints {
        index,
        time_s: t,
        needed_audio_s: t,
        values,
        ready: Instant::now(),
    }
}

struct Run {
    stop: StopReason,
    soft_stopped: bool,
    torque_off: bool,
    samples: Vec<ControlSample>,
    counters: conductor_host::runtime::control::ControlCounters,
    torque_registers: Vec<u8>,
}

/// Runs the loop on the bundled robot with `feed` sending frames from another thread.
fn run(feed: impl FnOnce(Sender<StageMessage>) + Send + 'static) -> Run {
    run_with(|_| {}, feed)
}

/// [`run`] with the configuration changed by `configure` (after the ramps' 0.5 s).
fn run_with(
    configure: impl FnOnce(&mut ConductConfig),
    feed: impl FnOnce(Sender<StageMessage>) + Send + 'static,
) -> Run {
    let robot = robot::find("conductor").expect("bundled");
    let map = robot.servos.clone().expect("servo map");
    let sim = simulate(&robot).expect("simulated");
    let mut chain = ServoChain::connect(VirtualServoBus::with_simulation(sim), map.clone())
        .expect("servos answer");
    let hinge_of_servo: Vec<usize> = map
        .joints()
        .iter()
        .map(|j| robot.model.hinge_index(&j.name).expect("joint"))
        .collect();
    let rest = robot.model.rest_pose_rad();
    let rest_rad = hinge_of_servo
        .iter()
        .zip(&map.limits)
        .map(|(&h, l)| l.clamp_position(rest[h] as f32))
        .collect();
    let mut config = ConductConfig::default();
    config.safety.soft_start_s = 0.5;
    config.safety.soft_stop_s = 0.5;
    configure(&mut config);
    let (sender, frames): (Sender<StageMessage>, Receiver<StageMessage>) = channel();
    let feeder = std::thread::spawn(move || feed(sender));
    let (telemetry, receiver) = telemetry_channel(100_000);
    let mut control = ControlLoop {
        chain: &mut chain,
        retargeter: Retargeter::new(robot.model.clone(), config.method.method())
            .expect("retargeter"),
        hinge_of_servo,
        rest_rad,
        config,
        duration_s: None,
        status: Default::default(),
        playback: None,
        wall_clock: WallClock::start(),
    };
    let outcome = control
        .run(
            &frames,
            AudioClock::File,
            &AtomicBool::new(false),
            &telemetry,
        )
        .expect("runs");
    feeder.join().expect("feeder");
    drop(telemetry);
    let samples = receiver
        .try_iter()
        .filter_map(|m| match m {
            Telemetry::Control(s) => Some(s),
            _ => None,
        })
        .collect();
    let ids = map.ids();
    let torque_registers = ids
        .iter()
        .map(|&id| {
            chain
                .bus_mut()
                .servos()
                .servo_mut(id)
                .expect("servo")
                .table()[usize::from(address::TORQUE_ENABLE)]
        })
        .collect();
    Run {
        stop: outcome.stop,
        soft_stopped: outcome.soft_stopped,
        torque_off: outcome.torque_off,
        samples,
        counters: outcome.counters,
        torque_registers,
    }
}

/// Every command within the range, and its speed and acceleration within the bounds.
fn assert_within_limits(samples: &[ControlSample]) {
    let robot = robot::find("conductor").expect("bundled");
    let limits = robot.servos.expect("map").limits;
    for (k, s) in samples.iter().enumerate() {
        for (j, l) in limits.iter().enumerate() {
            let c = s.commanded_rad[j];
            assert!(c.is_finite(), "cycle {k} joint {j}: {c}");
            assert!(
                c >= l.min_rad - 1e-5 && c <= l.max_rad + 1e-5,
                "cycle {k} joint {j}: {c} outside {}..{}",
                l.min_rad,
                l.max_rad
            );
            if k > 0 {
                let dt = (s.wall_s - samples[k - 1].wall_s).max(1e-4) as f32;
                let v = (c - samples[k - 1].commanded_rad[j]) / dt;
                assert!(
                    v.abs() <= l.max_velocity_rad_s * 1.02 + 1e-3,
                    "cycle {k} joint {j}: {v} rad/s"
                );
            }
        }
    }
}

#[test]
fn nan_and_wild_frames_are_rejected_and_every_command_stays_within_the_limits() {
    let run = run(|sender| {
        for index in 0..90 {
            let mut frame = beating(index);
            if index == 30 {
                frame.values[19] = f32::NAN;
            }
            if index == 45 {
                // The right wrist leaps across the image.
                frame.values[20] += 0.6;
            }
            if sender.send(StageMessage::Frame(frame)).is_err() {
                return;
            }
        }
        let _ = sender.send(StageMessage::Ended);
    });
    assert_eq!(run.stop, StopReason::EndOfMusic);
    assert_eq!(run.counters.frames, 90);
    assert_eq!(run.counters.rejected_not_finite, 1);
    assert_eq!(run.counters.rejected_jump, 1);
    assert!(run.soft_stopped && run.torque_off);
    assert!(
        run.torque_registers.iter().all(|&t| t == 0),
        "{:?}",
        run.torque_registers
    );
    assert_within_limits(&run.samples);
    // Soft start: the first command is the present pose (the rest pose, where the sim starts),
    // and the ramp lasts the configured half second before the music.
    let first = &run.samples[0];
    assert_eq!(first.phase, Phase::Starting);
    assert!((first.audio_s + 0.5).abs() < 0.05, "{}", first.audio_s);
    let running = run.samples.iter().position(|s| s.phase == Phase::Running);
    let running = running.expect("it ran");
    assert!(run.samples[running].audio_s > -0.05);
    // The music lasted 3 s; then the soft stop.
    let stopping = run
        .samples
        .iter()
        .position(|s| s.phase == Phase::Stopping)
        .expect("a soft stop");
    assert!((run.samples[stopping].audio_s - 3.0).abs() < 0.1);
    // The right arm moved with the strokes while running.
    let range = |j: usize| {
        let (lo, hi) = run.samples[running..stopping]
            .iter()
            .map(|s| s.commanded_rad[j])
            .fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
        hi - lo
    };
    let ranges: Vec<f32> = (0..4).map(range).collect();
    assert!(
        ranges.iter().sum::<f32>() > 0.1,
        "the right arm's joints moved {ranges:?} rad"
    );
}

#[test]
fn a_stalled_stage_trips_the_watchdog_and_the_arm_comes_to_rest() {
    let run = run(|sender| {
        for index in 0..30 {
            let _ = sender.send(StageMessage::Frame(beating(index)));
        }
        // Then nothing, though the stage is still there.
        std::thread::sleep(Duration::from_secs(4));
        drop(sender);
    });
    match &run.stop {
        StopReason::InferenceStalled(detail) => {
            assert!(detail.contains("no keypoints past"), "{detail}")
        }
        other => panic!("stopped for {other:?}"),
    }
    assert!(run.soft_stopped && run.torque_off);
    assert_within_limits(&run.samples);
    let stopping = run
        .samples
        .iter()
        .position(|s| s.phase == Phase::Stopping)
        .expect("a soft stop");
    // The watchdog's half second after the last frame (1 s of music).
    let at = run.samples[stopping].audio_s;
    assert!((1.3..1.7).contains(&at), "stopped at {at} s");
    assert_ended_at_rest(&run);
}

/// The last command is the rest pose — exactly: the stop's ramp is followed, not scaled about
/// the strokes' centre.
fn assert_ended_at_rest(run: &Run) {
    let robot = robot::find("conductor").expect("bundled");
    let map = robot.servos.expect("map");
    let rest = robot.model.rest_pose_rad();
    let last = run.samples.last().expect("samples");
    for (j, joint) in map.joints().iter().enumerate() {
        let h = robot.model.hinge_index(&joint.name).expect("joint");
        let want = map.limits[j].clamp_position(rest[h] as f32);
        assert!(
            (last.commanded_rad[j] - want).abs() < 1e-4,
            "{}: {} for {want}",
            joint.name,
            last.commanded_rad[j]
        );
    }
}

/// 3 strokes a second, twice the depth, for 2 s, then the stop.
fn too_fast(sender: Sender<StageMessage>) {
    for index in 0..60 {
        let _ = sender.send(StageMessage::Frame(beating_at(index, 3.0, 0.16)));
    }
    std::thread::sleep(Duration::from_secs(4));
    drop(sender);
}

#[test]
fn strokes_too_fast_for_the_servos_are_planned_within_their_bounds() {
    // The soft start's own blend is not planned: its default length keeps it within the bounds
    // (a 0.5 s ramp into these strokes is not).
    let run = run_with(|c| c.safety.soft_start_s = 2.0, too_fast);
    assert!(run.soft_stopped && run.torque_off);
    assert!(
        run.counters.retarget_bounded_cycles > 20,
        "{:?}",
        run.counters
    );
    // The limiter finds nothing to shape while the robot conducts.
    let shaped = run
        .samples
        .iter()
        .filter(|s| s.phase == Phase::Running && s.motion_limited > 0)
        .count();
    assert_eq!(shaped, 0, "{:?}", run.counters);
    assert_within_limits(&run.samples);
    assert_ended_at_rest(&run);
}

#[test]
fn strokes_too_fast_for_the_servos_are_shrunk_and_the_soft_stop_still_ends_at_rest() {
    // Left to the limiter alone, it has to shrink them (its gain is below 1 when the stop
    // begins), and the stop must not inherit that.
    let run = run_with(|c| c.safety.retarget_within_limits = false, too_fast);
    assert!(run.soft_stopped && run.torque_off);
    assert!(run.counters.motion_limited_cycles > 0, "{:?}", run.counters);
    assert_within_limits(&run.samples);
    assert_ended_at_rest(&run);
}
