//! The recording's arrays, names, audio and report (the layout is in [`super::recording`]).

use std::path::Path;

use conductor_models::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, SAMPLE_RATE_HZ};
use conductor_models::{npy, wav};

use conductor_kinematics::retarget::Retargeter;

use super::recording::{Collected, RecordingError, write_file};

/// The robot a recording was made on, as its files name it.
pub struct RecordedRobot<'a> {
    /// The robot's name.
    pub name: &'a str,
    /// Its joints in the servo map's order (the columns of the angle arrays).
    pub joint_names: &'a [String],
    /// Its retargeter (the model for the stick figure, the scale of the hand's height).
    pub retargeter: &'a Retargeter,
    /// Each servo's hinge in the model.
    pub hinge_of_servo: &'a [usize],
    /// The control rate the samples were taken at, Hz.
    pub control_hz: f64,
}

/// Writes the recording's files into `dir` (which exists: the recorder made it): the arrays,
/// `joints.json`, the audio with its beats when there is one, and `report` as `report.json`.
pub fn write(
    dir: &Path,
    collected: &Collected,
    robot: &RecordedRobot<'_>,
    report: &impl serde::Serialize,
    audio: Option<(&[f32], Option<&[f64]>)>,
) -> Result<(), RecordingError> {
    let RecordedRobot {
        joint_names,
        retargeter,
        hinge_of_servo,
        ..
    } = *robot;
    let k = collected.keypoints.len() as u64;
    let keypoints: Vec<f32> = collected.keypoints.iter().flat_map(|s| s.values).collect();
    npy::write_f32(&dir.join("keypoints.npy"), &[k, 13, 2], &keypoints)?;
    debug_assert_eq!(keypoints.len(), k as usize * MOTION_VALUES_PER_FRAME);
    let times: Vec<f32> = collected
        .keypoints
        .iter()
        .map(|s| s.time_s as f32)
        .collect();
    npy::write_f32(&dir.join("keypoints_time_s.npy"), &[k], &times)?;
    let rejected: Vec<f32> = collected
        .keypoints
        .iter()
        .map(|s| f32::from(u8::from(s.rejected.is_some())))
        .collect();
    npy::write_f32(&dir.join("keypoints_rejected.npy"), &[k], &rejected)?;

    let n = collected.control.len() as u64;
    let j = joint_names.len();
    let time: Vec<f32> = collected.control.iter().map(|s| s.audio_s as f32).collect();
    npy::write_f32(&dir.join("time_s.npy"), &[n], &time)?;
    for (name, pick) in [
        ("targets_rad.npy", 0),
        ("commanded_rad.npy", 1),
        ("measured_rad.npy", 2),
    ] {
        let values: Vec<f32> = collected
            .control
            .iter()
            .flat_map(|s| {
                let v = match pick {
                    0 => &s.targets_rad,
                    1 => &s.commanded_rad,
                    _ => &s.measured_rad,
                };
                v[..j].to_vec()
            })
            .collect();
        npy::write_f32(&dir.join(name), &[n, j as u64], &values)?;
    }

    // The robot's stick figure: every body's origin, then the two wrists, from the measured
    // angles (the commanded ones where a read failed).
    let model = retargeter.model();
    let mut q = model.rest_pose_rad();
    let mut poses = Vec::new();
    // The wrists of the retarget map (right, left), whatever the robot calls them.
    let wrist_names = ["right_wrist", "left_wrist"];
    let wrists = retargeter.wrists();
    let points_per_sample = model.bodies.len() + wrists.len();
    let mut points = Vec::with_capacity(collected.control.len() * points_per_sample * 3);
    let mut rotations = Vec::with_capacity(collected.control.len() * model.bodies.len() * 4);
    for s in &collected.control {
        let measured_ok = s.measured_rad[..j].iter().all(|v| v.is_finite());
        let angles = if measured_ok {
            &s.measured_rad
        } else {
            &s.commanded_rad
        };
        for (&h, &v) in hinge_of_servo.iter().zip(angles.iter()) {
            q[h] = f64::from(v);
        }
        model.forward(&q, &mut poses);
        for pose in &poses {
            let t = pose.translation.vector;
            points.extend([t.x as f32, t.y as f32, t.z as f32]);
            let q = pose.rotation.quaternion();
            rotations.extend([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
        }
        for (body, point) in &wrists {
            let p = poses[*body] * point;
            points.extend([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    npy::write_f32(
        &dir.join("robot_points.npy"),
        &[n, points_per_sample as u64, 3],
        &points,
    )?;
    npy::write_f32(
        &dir.join("robot_rotations.npy"),
        &[n, model.bodies.len() as u64, 4],
        &rotations,
    )?;
    let mut point_names: Vec<String> = model.bodies.iter().map(|b| b.name.clone()).collect();
    let mut parents: Vec<Option<usize>> = model.bodies.iter().map(|b| b.parent).collect();
    for (name, (body, _)) in wrist_names.iter().zip(&wrists) {
        point_names.push((*name).to_string());
        parents.push(Some(*body));
    }
    let right_hand_point = model.bodies.len();
    // The same scale as the report's beat alignment, so that the plot's ictus are its.
    let hand_scale = super::analysis::image_units_per_m(retargeter);
    let names = serde_json::json!({
        "robot": robot.name,
        "joints": joint_names,
        "unit": "rad",
        "control_hz": robot.control_hz,
        "keypoint_hz": MOTION_FRAME_HZ,
        "robot_points": point_names,
        "robot_point_parents": parents,
        "right_hand_point": right_hand_point,
        "hand_scale": hand_scale,
        "robot_geoms": geoms_json(model),
    });
    write_file(dir, "joints.json", names.to_string().as_bytes())?;

    if let Some((samples, beats)) = audio {
        let path = dir.join("audio.wav");
        wav::write_pcm16(&path, samples, 1, SAMPLE_RATE_HZ)
            .map_err(|source| RecordingError::Io { path, source })?;
        if let Some(beats) = beats {
            let json = serde_json::json!({ "beats": beats });
            write_file(dir, "beats.json", json.to_string().as_bytes())?;
        }
    }
    let json = serde_json::to_string_pretty(report).unwrap_or_default();
    write_file(dir, "report.json", json.as_bytes())
}

/// The bodies' shapes for the page: body index, shape, sizes (m: a ball's radius; an
/// ellipsoid's radii, a box's half sizes; a cylinder's or capsule's radius and half length),
/// the pose in the body (position, quaternion x y z w) and the colour (red, green, blue, alpha).
fn geoms_json(model: &conductor_kinematics::RobotModel) -> serde_json::Value {
    let mut geoms = Vec::new();
    for (body, b) in model.bodies.iter().enumerate() {
        for geom in &b.geoms {
            let p = geom.pose_in_body.translation.vector;
            let q = geom.pose_in_body.rotation.quaternion();
            geoms.push(serde_json::json!({
                "body": body,
                "shape": geom.shape.mjcf_type(),
                "size": geom.shape.mjcf_size_m(),
                "position": [p.x, p.y, p.z],
                "rotation": [q.i, q.j, q.k, q.w],
                "rgba": geom.rgba.unwrap_or(crate::record::scene::GEOM_RGBA),
            }));
        }
    }
    serde_json::Value::Array(geoms)
}
