//! Retargeting within the servos' speed and acceleration bounds: every step is one the servos'
//! limiter lets through unchanged, a motion they can follow is left as it is, and a joint held
//! back is made up by the rest of its arm.

use std::path::PathBuf;

use conductor_kinematics::RobotModel;
use conductor_kinematics::retarget::{MOTION_MARGIN, Method, Retargeter};
use firmware_shared::KeypointFrame;
use firmware_shared::safety::{JointLimits, LimiterMode, SafetyLimiter};

const DT: f64 = 0.01;
/// How the limiter meets its bounds, by default.
const MODE: LimiterMode = LimiterMode::preserve_beat();

fn conductor() -> RobotModel {
    let robots = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/robots");
    conductor_kinematics::load(&robots.join("conductor.xml")).expect("loads")
}

/// A conductor beating `per_s` strokes a second, the right wrist swinging by `depth` (image
/// units), the left arm mirroring it, the head nodding along.
fn frame(t: f64, per_s: f64, depth: f32) -> KeypointFrame {
    let swing = (std::f64::consts::TAU * per_s * t).sin() as f32;
    let points: [[f32; 2]; 13] = [
        [0.5 + 0.01 * swing, 0.30 + 0.01 * swing],
        [0.52, 0.28],
        [0.48, 0.28],
        [0.55, 0.29],
        [0.45, 0.29],
        [0.62, 0.42],
        [0.38, 0.42],
        [0.70, 0.52 + 0.2 * depth * swing],
        [0.30, 0.50 + 0.5 * depth * swing],
        [0.72, 0.40 + 0.3 * depth * swing],
        [0.22, 0.36 + depth * swing],
        [0.57, 0.75],
        [0.43, 0.75],
    ];
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    KeypointFrame::from_flat(&flat).expect("13 points")
}

/// Every joint: its range, `speed` rad/s and `acceleration` rad/s².
fn limits(model: &RobotModel, speed: f32, acceleration: f32) -> Vec<Option<JointLimits>> {
    model
        .hinges
        .iter()
        .map(|h| {
            let (low, high) = h.range_rad.expect("a range");
            Some(JointLimits {
                min_rad: low as f32,
                max_rad: high as f32,
                max_velocity_rad_s: speed,
                max_acceleration_rad_s2: acceleration,
            })
        })
        .collect()
}

/// Retargets `frames` at 100 Hz; returns the poses and the frames in which some joint was
/// held back.
fn run(retargeter: &mut Retargeter, frames: &[KeypointFrame]) -> (Vec<Vec<f64>>, usize) {
    let mut q = vec![0.0; retargeter.model().dof()];
    let mut bounded = 0;
    let poses = frames
        .iter()
        .map(|f| {
            bounded += usize::from(retargeter.retarget_within(f, DT, &mut q).bounded_joints > 0);
            q.clone()
        })
        .collect();
    (poses, bounded)
}

#[test]
fn every_step_is_one_the_limiter_lets_through() {
    // The limiter downstream in either mode: nothing to change.
    for mode in [LimiterMode::Delay, MODE] {
        every_step_within_the_bounds(mode);
    }
}

fn every_step_within_the_bounds(mode: LimiterMode) {
    let model = conductor();
    let (speed, acceleration) = (2.0, 20.0);
    let bounds = limits(&model, speed, acceleration);
    let mut retargeter = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    let rest = retargeter.rest().to_vec();
    retargeter.bound_motion(bounds.clone());
    // Three deep strokes a second: far beyond 2 rad/s.
    let frames: Vec<KeypointFrame> = (0..400).map(|k| frame(k as f64 * DT, 3.0, 0.2)).collect();
    let (poses, bounded) = run(&mut retargeter, &frames);
    assert!(bounded > 100, "{mode:?}: bounded in {bounded} frames");
    let (v_max, a_max) = (
        f64::from(speed * MOTION_MARGIN),
        f64::from(acceleration * MOTION_MARGIN),
    );
    let mut previous = (rest.clone(), vec![0.0; model.dof()]);
    for (k, q) in poses.iter().enumerate() {
        for (h, hinge) in model.hinges.iter().enumerate() {
            let (low, high) = hinge.range_rad.expect("range");
            let v = (q[h] - previous.0[h]) / DT;
            let a = (v - previous.1[h]) / DT;
            assert!(
                q[h] >= low - 1e-9 && q[h] <= high + 1e-9,
                "{k} {}",
                hinge.name
            );
            assert!(
                v.abs() <= v_max + 1e-4,
                "frame {k} {}: {v} rad/s",
                hinge.name
            );
            assert!(
                a.abs() <= a_max + 1e-2,
                "frame {k} {}: {a} rad/s²",
                hinge.name
            );
            previous.1[h] = v;
        }
        previous.0.clone_from(q);
    }
    // The limiter itself, at the full bounds, from the same rest: nothing to change.
    let full: Vec<JointLimits> = bounds.into_iter().map(|l| l.expect("bounded")).collect();
    let mut limiter = SafetyLimiter::<16>::new(&full, mode).expect("limits");
    let start: Vec<f32> = rest.iter().map(|&v| v as f32).collect();
    limiter.start(&start).expect("finite");
    let mut commands = vec![0.0f32; model.dof()];
    for (k, q) in poses.iter().enumerate() {
        let targets: Vec<f32> = q.iter().map(|&v| v as f32).collect();
        let report = limiter
            .limit(&targets, DT as f32, &mut commands)
            .expect("limits");
        assert_eq!(report.motion_limited, 0, "{mode:?}, frame {k}: {report:?}");
    }
}

#[test]
fn a_motion_the_servos_can_follow_is_left_as_it_is() {
    let model = conductor();
    let frames: Vec<KeypointFrame> = (0..500).map(|k| frame(k as f64 * DT, 0.75, 0.05)).collect();
    let mut free = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    let (free_poses, _) = run(&mut free, &frames);
    // From rest, the first pose is a jump the bounds spread over a few frames; after a second
    // the two motions are one.
    let mut bounded = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    bounded.bound_motion(limits(&model, 6.0, 200.0));
    let mut q = vec![0.0; model.dof()];
    for (k, f) in frames.iter().enumerate() {
        let outcome = bounded.retarget_within(f, DT, &mut q);
        if k >= 100 {
            assert_eq!(outcome.bounded_joints, 0, "frame {k}");
            let gap = q
                .iter()
                .zip(&free_poses[k])
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(gap < 1e-3, "frame {k}: {gap} rad from the unbounded pose");
        }
    }
}

#[test]
fn a_joint_held_back_is_made_up_by_the_rest_of_its_arm() {
    let model = conductor();
    let frames: Vec<KeypointFrame> = (0..300).map(|k| frame(k as f64 * DT, 2.0, 0.15)).collect();
    let mut free = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    let (free_poses, _) = run(&mut free, &frames);
    // Only the right shoulder's pitch is slow; the other joints are free to make up for it.
    let pitch = model
        .hinge_index("right_shoulder_pitch")
        .expect("the joint");
    let mut slow: Vec<Option<JointLimits>> = vec![None; model.dof()];
    slow[pitch] = limits(&model, 1.0, 10.0)[pitch];
    let mut bounded = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    bounded.bound_motion(slow);
    let (poses, frames_bounded) = run(&mut bounded, &frames);
    assert!(frames_bounded > 50, "{frames_bounded}");
    // Against the pitch alone held where the bounds put it, the others as unbounded.
    let (mut made_up, mut held_only) = (0.0, 0.0);
    for (q, free_q) in poses.iter().zip(&free_poses) {
        let want = free.arm_points(free_q)[0].1;
        let mut clamped = free_q.clone();
        clamped[pitch] = q[pitch];
        held_only += (free.arm_points(&clamped)[0].1 - want).norm();
        made_up += (bounded.arm_points(q)[0].1 - want).norm();
    }
    // Measured: half the error.
    assert!(
        made_up < 0.7 * held_only,
        "the wrist {made_up:.3} m off in all against {held_only:.3} m with the pitch alone held"
    );
}

#[test]
fn a_step_of_no_time_moves_no_bounded_joint() {
    let model = conductor();
    let mut retargeter = Retargeter::new(model.clone(), Method::BoneDirection).expect("maps");
    retargeter.bound_motion(limits(&model, 2.0, 20.0));
    let frames: Vec<KeypointFrame> = (0..50).map(|k| frame(k as f64 * DT, 3.0, 0.2)).collect();
    let (poses, _) = run(&mut retargeter, &frames);
    let last = poses.last().expect("poses");
    let mut q = vec![0.0; model.dof()];
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        retargeter.retarget_within(&frame(0.6, 3.0, 0.2), dt, &mut q);
        assert_eq!(&q, last, "dt {dt}");
    }
}
