//! What a run measured: the servos' response lag and how closely they tracked the commands, the
//! robot's beats against the music's, and the latency budget.

use conductor_kinematics::retarget::Retargeter;
use conductor_models::Motion;
use conductor_models::contract::MOTION_VALUES_PER_FRAME;
use conductor_models::metrics::{BeatAlignment, align_ictus, beat_alignment, ictus_times_in};

use super::telemetry::{ControlSample, KeypointSample, Phase};

/// Longest servo lag looked for, s.
const MAX_LAG_S: f64 = 0.4;

/// How the measured joints followed the commanded ones.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Tracking {
    /// The delay that best aligns the measured angles with the commanded ones, s.
    pub servo_lag_s: f64,
    /// RMS of measured − commanded at that delay, rad (over every joint and cycle).
    pub rms_error_rad: f64,
    /// RMS of the commanded angles' motion about their means, rad (the scale of the motion).
    pub rms_motion_rad: f64,
    /// Cycles compared.
    pub cycles: usize,
}

/// The median interval between the control cycles, s.
pub fn control_period_s(control: &[ControlSample]) -> Option<f64> {
    let mut dt: Vec<f64> = control
        .windows(2)
        .map(|w| w[1].wall_s - w[0].wall_s)
        .collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_by(f64::total_cmp);
    Some(dt[dt.len() / 2])
}

/// The servo lag and tracking error over the cycles where the robot followed the music.
pub fn tracking(control: &[ControlSample]) -> Option<Tracking> {
    let running: Vec<&ControlSample> = control
        .iter()
        .filter(|s| s.phase == Phase::Running)
        .collect();
    let period = control_period_s(control)?;
    let n = running.first()?.joints;
    let max_lag = ((MAX_LAG_S / period) as usize).min(running.len() / 4);
    let error_at = |lag: usize| -> (f64, usize) {
        let mut sum = 0.0;
        let mut count = 0;
        for t in lag..running.len() {
            for j in 0..n {
                let (m, c) = (
                    running[t].measured_rad[j],
                    running[t - lag].commanded_rad[j],
                );
                if m.is_finite() && c.is_finite() {
                    sum += f64::from(m - c).powi(2);
                    count += 1;
                }
            }
        }
        (
            if count > 0 {
                sum / count as f64
            } else {
                f64::INFINITY
            },
            count,
        )
    };
    let scored: Vec<(f64, usize)> = (0..=max_lag).map(error_at).collect();
    let errors: Vec<f64> = scored.iter().map(|e| e.0).collect();
    let best = (0..errors.len()).min_by(|&a, &b| errors[a].total_cmp(&errors[b]))?;
    if !errors[best].is_finite() {
        return None;
    }
    // Sub-cycle refinement by a parabola through the neighbours.
    let shift = if best > 0 && best + 1 < errors.len() {
        let (a, b, c) = (errors[best - 1], errors[best], errors[best + 1]);
        let curvature = a - 2.0 * b + c;
        if curvature > 0.0 {
            (0.5 * (a - c) / curvature).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    } else {
        0.0
    };
    let mut motion = 0.0;
    let mut count = 0;
    for j in 0..n {
        let values: Vec<f64> = running
            .iter()
            .map(|s| f64::from(s.commanded_rad[j]))
            .filter(|v| v.is_finite())
            .collect();
        if values.is_empty() {
            continue;
        }
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        motion += values.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        count += values.len();
    }
    Some(Tracking {
        servo_lag_s: (best as f64 + shift) * period,
        rms_error_rad: errors[best].sqrt(),
        rms_motion_rad: (motion / count.max(1) as f64).sqrt(),
        cycles: scored[best].1 / n.max(1),
    })
}

/// The beat alignment of the keypoints and of the robot's right hand, commanded and measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Beats {
    /// The network's keypoints (the right wrist's lowest points).
    pub keypoints: BeatAlignment,
    /// The robot's right hand as retargeted, before the safety limiter, scored where its
    /// strokes are due to land (the commands' lead added).
    pub targets: Option<BeatAlignment>,
    /// The robot's right hand as commanded, scored likewise.
    pub commanded: Option<BeatAlignment>,
    /// The robot's right hand as measured: the beat the audience sees.
    pub measured: Option<BeatAlignment>,
}

/// The accepted keypoint frames as a motion from frame 0 (a gap holds the frame before it).
pub fn accepted_motion(keypoints: &[KeypointSample]) -> Option<Motion> {
    let last = keypoints
        .iter()
        .filter(|k| k.rejected.is_none())
        .map(|k| k.index)
        .max()?;
    let mut values = vec![f32::NAN; (last + 1) * MOTION_VALUES_PER_FRAME];
    for k in keypoints.iter().filter(|k| k.rejected.is_none()) {
        values[k.index * MOTION_VALUES_PER_FRAME..][..MOTION_VALUES_PER_FRAME]
            .copy_from_slice(&k.values);
    }
    let mut previous: Option<Vec<f32>> = None;
    for frame in values.chunks_exact_mut(MOTION_VALUES_PER_FRAME) {
        if frame[0].is_nan() {
            match &previous {
                Some(p) => frame.copy_from_slice(p),
                None => frame.fill(0.5),
            }
        }
        previous = Some(frame.to_vec());
    }
    Motion::from_flat(values)
}

/// Which angles of a control sample.
#[derive(Clone, Copy, Debug)]
pub enum Angles {
    /// The retargeted angles, before the limiter.
    Targets,
    /// What was sent.
    Commanded,
    /// What was read back.
    Measured,
}

/// The robot's right-hand height on a uniform grid over the music (audio time ≥ 0, cycles
/// while running or stopping), scaled to image units (its shoulders 0.2 apart) and downwards:
/// `(rate_hz, y)` from audio time 0.
pub fn hand_height(
    control: &[ControlSample],
    angles: Angles,
    retargeter: &mut Retargeter,
    hinge_of_servo: &[usize],
) -> Option<(f64, Vec<f64>)> {
    let period = control_period_s(control)?;
    let rate = 1.0 / period;
    let scale = image_units_per_m(retargeter)?;
    let mut q = retargeter.rest().to_vec();
    // A servo that missed a cycle's read keeps its last reading (10 ms old): its joint does not
    // jump back to rest, and the other joints' readings of that cycle are kept.
    let mut read = vec![false; hinge_of_servo.len()];
    let mut samples: Vec<(f64, f64)> = Vec::new();
    for s in control
        .iter()
        .filter(|s| s.audio_s >= 0.0 && s.phase != Phase::Starting)
    {
        let values = match angles {
            Angles::Targets => &s.targets_rad,
            Angles::Commanded => &s.commanded_rad,
            Angles::Measured => &s.measured_rad,
        };
        for ((&h, &v), read) in hinge_of_servo.iter().zip(values).zip(&mut read) {
            if v.is_finite() {
                q[h] = f64::from(v);
                *read = true;
            }
        }
        let fresh = values[..s.joints].iter().any(|v| v.is_finite());
        if !fresh || read.iter().any(|r| !r) {
            continue;
        }
        let [(_, wrist), _] = retargeter.arm_points(&q);
        samples.push((s.audio_s, -wrist.z * scale));
    }
    if samples.is_empty() {
        return None;
    }
    Some((rate, uniform(&samples, rate)))
}

/// `(time s, value)` samples (ascending) linearly interpolated onto the grid `k / rate` from
/// time 0 to the last sample; before the first sample, its value.
pub fn uniform(series: &[(f64, f64)], rate: f64) -> Vec<f64> {
    let Some(&(_, first)) = series.first() else {
        return Vec::new();
    };
    let end = series.last().map_or(0.0, |s| s.0);
    let frames = (end * rate).floor().max(0.0) as usize + 1;
    let mut out = Vec::with_capacity(frames);
    let mut j = 0;
    for k in 0..frames {
        let t = k as f64 / rate;
        while j + 1 < series.len() && series[j + 1].0 < t {
            j += 1;
        }
        let (a, b) = (series[j], series[(j + 1).min(series.len() - 1)]);
        if t <= a.0 {
            out.push(if j == 0 { first } else { a.1 });
        } else {
            let w = if b.0 > a.0 {
                (t - a.0) / (b.0 - a.0)
            } else {
                0.0
            };
            out.push(a.1 + w.clamp(0.0, 1.0) * (b.1 - a.1));
        }
    }
    out
}

/// Image units per metre of the robot: the dataset's shoulders are 0.2 apart, so the robot's
/// are scaled to that (`None` for a robot whose shoulders coincide).
pub fn image_units_per_m(retargeter: &Retargeter) -> Option<f64> {
    use conductor_kinematics::retarget::Side;
    let (r, _, _) = retargeter.arm_geometry(Side::Right);
    let (l, _, _) = retargeter.arm_geometry(Side::Left);
    let shoulders = (r - l).norm();
    (shoulders > 1e-6).then(|| 0.2 / shoulders)
}

/// Beat alignment of the keypoints and of the robot's hand against `beats_s`. The loop sends
/// each command `command_lead_s` (the servo lag it compensates) before the motion it asks for
/// is due, so the targets' and the commands' ictus are scored that much later: when the
/// strokes they ask for land, as the keypoints' and the measured hand's are.
pub fn beats(
    keypoints: &[KeypointSample],
    control: &[ControlSample],
    beats_s: &[f64],
    command_lead_s: f64,
    retargeter: &mut Retargeter,
    hinge_of_servo: &[usize],
) -> Option<Beats> {
    let motion = accepted_motion(keypoints)?;
    let mut robot = |angles, lead_s: f64| {
        let (rate, y) = hand_height(control, angles, retargeter, hinge_of_servo)?;
        let span = y.len() as f64 / rate;
        let ictus: Vec<f64> = ictus_times_in(&y, rate)
            .into_iter()
            .map(|t| t + lead_s)
            .collect();
        Some(align_ictus(&ictus, span, beats_s))
    };
    Some(Beats {
        keypoints: beat_alignment(&motion, beats_s),
        targets: robot(Angles::Targets, command_lead_s),
        commanded: robot(Angles::Commanded, command_lead_s),
        measured: robot(Angles::Measured, 0.0),
    })
}

/// The wall time, s, at which the control cycles heard `audio_s` (linear between the two
/// cycles around it); `None` outside the run. The cycles' audio time does not go back.
pub fn wall_of_audio(control: &[ControlSample], audio_s: f64) -> Option<f64> {
    let after = control.partition_point(|s| s.audio_s < audio_s);
    let next = control.get(after)?;
    if after == 0 {
        return (next.audio_s == audio_s).then_some(next.wall_s);
    }
    let before = &control[after - 1];
    let span = next.audio_s - before.audio_s;
    let t = if span > 0.0 {
        (audio_s - before.audio_s) / span
    } else {
        0.0
    };
    Some(before.wall_s + t * (next.wall_s - before.wall_s))
}

/// Where the robot's measured hand struck: its ictus (the right hand's lowest points), on the
/// music's timeline and on the run's wall clock.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RobotIctus {
    /// Audio time of each ictus, s.
    pub audio_s: Vec<f64>,
    /// Its wall time, s from the run's start (`started_unix_s` in the report), where the
    /// cycles place it.
    pub wall_s: Vec<f64>,
}

/// The measured hand's ictus over the run (`None` without a measured hand).
pub fn robot_ictus(
    control: &[ControlSample],
    retargeter: &mut Retargeter,
    hinge_of_servo: &[usize],
) -> Option<RobotIctus> {
    let (rate, y) = hand_height(control, Angles::Measured, retargeter, hinge_of_servo)?;
    let (audio_s, wall_s) = ictus_times_in(&y, rate)
        .into_iter()
        .filter_map(|t| Some((t, wall_of_audio(control, t)?)))
        .unzip();
    Some(RobotIctus { audio_s, wall_s })
}

/// The delay from a sound to the robot's motion, stage by stage, s.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LatencyBudget {
    /// The features' STFT window reaches this far past a frame's time.
    pub features_window_s: f64,
    /// The network's lookahead.
    pub model_lookahead_s: f64,
    /// Inference of one 30 Hz frame, median.
    pub inference_s: f64,
    /// Inference of one frame, 99th percentile.
    pub inference_p99_s: f64,
    /// Live input: from the last sample a frame needs being captured to the frame being
    /// ready (audio buffering, features, inference, scheduling), median.
    pub processing_s: Option<f64>,
    /// Live input: the margin the loop keeps behind the newest frame.
    pub live_margin_s: Option<f64>,
    /// Live input locked to the beats: how far ahead of the input's clock the strokes are
    /// played onto the predicted beats (covering their way to the loop, the smoothing, the
    /// margin and the servos' lag); the features' window and the network's latency are then off
    /// the beat's path.
    pub beat_lead_s: Option<f64>,
    /// One control cycle's work (interpolation, retargeting, limiter, Sync Write, Sync Read),
    /// median; the write's share of it is inside the servo lag.
    pub control_work_s: f64,
    /// Its 99th percentile: the cycles that waited out a lost answer.
    pub control_work_p99_s: f64,
    /// The servos' response, measured from the commands as sent to the angles read back
    /// (the Sync Write's wire time included).
    pub servo_lag_s: Option<f64>,
    /// The whole delay from a sound to the robot's motion (with the beat lock, to its
    /// strokes), without compensation.
    pub total_s: f64,
    /// How much of it the loop compensates: for a file, everything but the servo lag runs
    /// ahead of the play-out, and the commands lead by the configured servo lag; live with the
    /// beat lock, the predicted beats lead likewise; live without it, only the servo lag is
    /// predicted.
    pub compensated_s: f64,
    /// What is left: total − compensated (positive: the robot is late).
    pub residual_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::MAX_JOINTS;

    #[test]
    fn the_uniform_grid_interpolates_and_holds_the_first_value() {
        let series = [(0.05, 1.0), (0.15, 3.0), (0.25, 3.0)];
        let grid = uniform(&series, 10.0);
        assert_eq!(grid.len(), 3);
        assert_eq!(grid[0], 1.0);
        assert!((grid[1] - 2.0).abs() < 1e-9);
        assert!((grid[2] - 3.0).abs() < 1e-9);
    }

    /// The bundled robot's retargeter, its servos' hinges, and 4 s of control cycles at 100 Hz
    /// in which every joint swings at 1.5 Hz about its rest angle, the same in the targets, the
    /// commands and the readings.
    fn swinging_arms() -> (Retargeter, Vec<usize>, Vec<ControlSample>) {
        let robot = crate::robot::find("conductor").expect("bundled");
        let map = robot.servos.clone().expect("a servo map");
        let hinge_of_servo: Vec<usize> = map
            .joints()
            .iter()
            .map(|j| {
                robot
                    .model
                    .hinge_index(&j.name)
                    .expect("a joint of the robot")
            })
            .collect();
        let method = conductor_kinematics::retarget::Method::BoneDirection;
        let retargeter = Retargeter::new(robot.model.clone(), method).expect("retargets");
        let rest = retargeter.rest().to_vec();
        let n = hinge_of_servo.len();
        let sample = |k: usize| {
            let t = k as f64 / 100.0;
            let mut s = ControlSample {
                audio_s: t,
                keypoints_s: t,
                wall_s: t,
                phase: Phase::Running,
                joints: n,
                targets_rad: [f32::NAN; MAX_JOINTS],
                commanded_rad: [f32::NAN; MAX_JOINTS],
                measured_rad: [f32::NAN; MAX_JOINTS],
                position_limited: 0,
                motion_limited: 0,
                work_s: 0.0,
            };
            for (j, &h) in hinge_of_servo.iter().enumerate() {
                let swing = 0.3 * (2.0 * std::f64::consts::PI * 1.5 * t).sin();
                let angle = (rest[h] + swing) as f32;
                s.targets_rad[j] = angle;
                s.commanded_rad[j] = angle;
                s.measured_rad[j] = angle;
            }
            s
        };
        let control = (0..400).map(sample).collect();
        (retargeter, hinge_of_servo, control)
    }

    #[test]
    fn a_servo_that_misses_reads_does_not_move_the_measured_hand() {
        let (mut retargeter, hinge_of_servo, whole) = swinging_arms();
        let n = hinge_of_servo.len();
        // Some servo misses its read in 19 cycles of 20 (a cycle that threw those away would
        // keep one in twenty), and one cycle in twenty hears no servo at all.
        let lossy: Vec<ControlSample> = (0..400)
            .map(|k| {
                let mut s = whole[k];
                if k % 20 == 10 {
                    s.measured_rad[..n].fill(f32::NAN);
                } else if k % 20 != 0 {
                    s.measured_rad[k % n] = f32::NAN;
                }
                s
            })
            .collect();
        let height = |control: &[ControlSample], retargeter: &mut Retargeter| {
            hand_height(control, Angles::Measured, retargeter, &hinge_of_servo)
                .expect("a hand height")
        };
        let (rate, clean) = height(&whole, &mut retargeter);
        let (_, held) = height(&lossy, &mut retargeter);
        assert!((rate - 100.0).abs() < 1e-6, "{rate}");
        assert_eq!(clean.len(), held.len());
        let range = clean.iter().copied().fold(f64::MIN, f64::max)
            - clean.iter().copied().fold(f64::MAX, f64::min);
        let worst = clean
            .iter()
            .zip(&held)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // A reading 10 ms old, or a cycle interpolated: under a tenth of the stroke.
        assert!(range > 0.02, "the hand hardly moved: {range}");
        assert!(worst < 0.1 * range, "{worst} of a {range} stroke");
        assert_eq!(
            ictus_times_in(&clean, rate).len(),
            ictus_times_in(&held, rate).len()
        );
    }

    #[test]
    fn commands_are_scored_when_the_strokes_they_ask_for_land() {
        let (mut retargeter, hinge_of_servo, control) = swinging_arms();
        let (rate, y) = hand_height(&control, Angles::Measured, &mut retargeter, &hinge_of_servo)
            .expect("a hand height");
        // The beats where the measured hand strikes: the commands, the same angles sent 50 ms
        // ahead of the motion they ask for, strike 50 ms before them.
        let beats_s = ictus_times_in(&y, rate);
        assert!(beats_s.len() >= 5, "{beats_s:?}");
        let still = KeypointSample {
            index: 0,
            time_s: 0.0,
            values: [0.5; MOTION_VALUES_PER_FRAME],
            rejected: None,
            arrived_s: 0.0,
        };
        let lead_s = 0.05;
        let scored = beats(
            &[still],
            &control,
            &beats_s,
            lead_s,
            &mut retargeter,
            &hinge_of_servo,
        )
        .expect("beat alignment");
        let offset = |a: &Option<BeatAlignment>| {
            let a = a.as_ref().expect("an alignment");
            a.median_offset_s.expect("an offset")
        };
        assert!(offset(&scored.measured).abs() < 1e-6, "{scored:?}");
        for stage in [&scored.targets, &scored.commanded] {
            assert!((offset(stage) - lead_s).abs() < 1e-6, "{scored:?}");
        }
    }

    #[test]
    fn audio_time_is_placed_on_the_wall_clock_between_cycles() {
        let cycle = |audio_s: f64, wall_s: f64| ControlSample {
            audio_s,
            keypoints_s: audio_s,
            wall_s,
            phase: Phase::Running,
            joints: 0,
            targets_rad: [0.0; crate::servo::MAX_JOINTS],
            commanded_rad: [0.0; crate::servo::MAX_JOINTS],
            measured_rad: [0.0; crate::servo::MAX_JOINTS],
            position_limited: 0,
            motion_limited: 0,
            work_s: 0.0,
        };
        // The music starts 2 s into the run and is heard at half speed after 1 s of it.
        let control = [cycle(0.0, 2.0), cycle(1.0, 3.0), cycle(1.5, 4.0)];
        assert_eq!(wall_of_audio(&control, 0.0), Some(2.0));
        assert_eq!(wall_of_audio(&control, 0.5), Some(2.5));
        assert_eq!(wall_of_audio(&control, 1.25), Some(3.5));
        assert_eq!(wall_of_audio(&control, 1.5), Some(4.0));
        assert_eq!(wall_of_audio(&control, -0.1), None);
        assert_eq!(wall_of_audio(&control, 1.6), None);
        assert_eq!(wall_of_audio(&[], 0.0), None);
    }
}
