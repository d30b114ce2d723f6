//! Every bundled robot's servo map loads and agrees with its MJCF model: its joints are the
//! model's, in the model's order (all of them, or the arms and head the robot conducts with),
//! and no servo range is wider than the model's joint range.

use std::path::PathBuf;

use conductor_host::servo::ServoMap;

fn robots_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/robots")
}

#[test]
fn every_servo_map_matches_its_model() {
    let mut checked = 0;
    for entry in std::fs::read_dir(robots_dir()).expect("models/robots") {
        let path = entry.expect("entry").path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Some(robot) = name.strip_suffix(".servos.toml") else {
            continue;
        };
        let map = ServoMap::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let model = conductor_kinematics::load(&robots_dir().join(format!("{robot}.xml")))
            .unwrap_or_else(|e| panic!("{e}"));
        let hinges: Vec<usize> = map
            .joints()
            .iter()
            .map(|j| {
                model
                    .hinge_index(&j.name)
                    .unwrap_or_else(|| panic!("{name}: {}", j.name))
            })
            .collect();
        assert!(
            hinges.windows(2).all(|w| w[0] < w[1]),
            "{name}: not in the model's order"
        );
        if robot.starts_with("conductor") {
            assert_eq!(hinges.len(), model.dof(), "{name}: every joint");
        }
        for (limits, hinge) in map
            .limits
            .iter()
            .zip(hinges.iter().map(|&h| &model.hinges[h]))
        {
            let (low, high) = hinge.range_rad.expect("limited");
            assert!(
                limits.min_rad >= low as f32 - 1e-4 && limits.max_rad <= high as f32 + 1e-4,
                "{name}: {} allows more than the model",
                hinge.name
            );
            let speed = hinge.max_velocity_rad_s.expect("speed limit") as f32;
            assert!(
                limits.max_velocity_rad_s <= speed + 1e-3,
                "{name}: {}",
                hinge.name
            );
        }
        checked += 1;
    }
    assert_eq!(checked, 3, "conductor, conductor-3dof and robotis-op3");
}

fn conductor() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_conductor"))
}

#[test]
fn robot_show_prints_the_tree_limits_and_servos() {
    let out = conductor()
        .args(["robot", "show", "conductor"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for expected in [
        "10 joints",
        "right_upper_arm_yaw",
        "ID  10",
        "XM430-W210",
        "head_tilt",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in\n{text}");
    }
    let out = conductor()
        .args(["robot", "show", "no-such-robot"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("conductor, conductor-3dof"), "{err}");
}

#[test]
fn retarget_refuses_bad_motion_files_and_holds_through_nan() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A motion with the wrong shape.
    let bad = dir.path().join("bad.npy");
    conductor_models::npy::write_f32(&bad, &[4, 13], &[0.5; 52]).expect("write");
    let out = conductor()
        .args(["retarget", bad.to_str().expect("utf-8"), "-o"])
        .arg(dir.path().join("j.npy"))
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.npy"));
    // A standing conductor, with one frame of NaN in the middle.
    let mut frame = [0.0f32; 26];
    let points: [[f32; 2]; 13] = [
        [0.5, 0.40],
        [0.52, 0.38],
        [0.48, 0.38],
        [0.55, 0.39],
        [0.45, 0.39],
        [0.6, 0.5],
        [0.4, 0.5],
        [0.6, 0.66],
        [0.4, 0.66],
        [0.6, 0.8],
        [0.4, 0.8],
        [0.56, 0.75],
        [0.44, 0.75],
    ];
    for (i, p) in points.iter().enumerate() {
        frame[2 * i] = p[0];
        frame[2 * i + 1] = p[1];
    }
    let mut values = Vec::new();
    for t in 0..30 {
        if t == 15 {
            values.extend([f32::NAN; 26]);
        } else {
            values.extend(frame);
        }
    }
    let motion = dir.path().join("motion.npy");
    conductor_models::npy::write_f32(&motion, &[30, 13, 2], &values).expect("write");
    let joints = dir.path().join("joints.npy");
    let report = dir.path().join("report.json");
    let out = conductor()
        .args([
            "retarget",
            motion.to_str().expect("utf-8"),
            "--robot",
            "conductor-3dof",
            "-o",
        ])
        .arg(&joints)
        .arg("--report")
        .arg(&report)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let q = conductor_models::npy::read_f32(&joints).expect("joints");
    assert_eq!(q.shape, [30, 8]);
    assert!(q.values.iter().all(|v| v.is_finite()));
    // The NaN frame holds the previous pose.
    assert_eq!(q.values[15 * 8..16 * 8], q.values[14 * 8..15 * 8]);
    let r = conductor_tests::read_json(&report);
    assert_eq!(r["held_frames"], 1);
    let names = conductor_tests::read_json(&joints.with_extension("json"));
    assert_eq!(names["joints"][0], "right_shoulder_pitch");
}

#[test]
fn robots_without_arms_and_wrong_maps_are_refused_by_name() {
    let dir = tempfile::tempdir().expect("temp dir");
    let stderr = |args: &[&str]| {
        let out = conductor().args(args).output().expect("runs");
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // A pendulum has no arms.
    let pendulum = dir.path().join("pendulum.xml");
    std::fs::write(
        &pendulum,
        r#"<mujoco model="pendulum"><worldbody><body name="bob"><joint name="swing" axis="0 1 0"/>
           <inertial pos="0 0 -0.3" mass="1" diaginertia="0.01 0.01 0.001"/></body></worldbody></mujoco>"#,
    )
    .expect("written");
    let err = stderr(&["robot", "map", pendulum.to_str().expect("utf-8")]);
    assert!(
        err.contains("robot \"pendulum\" has no right arm that conductor can find"),
        "{err}"
    );
    // A map beside the description that names a joint the robot does not have.
    let robot = robots_dir().join("conductor.xml");
    let copy = dir.path().join("conductor.xml");
    std::fs::copy(&robot, &copy).expect("copied");
    let map = dir.path().join("conductor.map.toml");
    let out = conductor()
        .args(["robot", "map", copy.to_str().expect("utf-8"), "-o"])
        .arg(&map)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&map).expect("map");
    std::fs::write(&map, text.replace("\"right_elbow\"]", "\"right_knee\"]")).expect("edited");
    let motion = dir.path().join("m.npy");
    conductor_models::npy::write_f32(&motion, &[1, 13, 2], &[0.5; 26]).expect("write");
    let err = stderr(&[
        "retarget",
        motion.to_str().expect("utf-8"),
        "--robot",
        copy.to_str().expect("utf-8"),
        "-o",
        dir.path().join("q.npy").to_str().expect("utf-8"),
    ]);
    assert!(
        err.contains("conductor.map.toml")
            && err.contains("right.joints")
            && err.contains("right_knee"),
        "{err}"
    );
    // A description whose include cannot be found: its file, line and element.
    let broken = dir.path().join("broken.xml");
    std::fs::write(
        &broken,
        "<mujoco>\n  <include file=\"arms.xml\"/>\n</mujoco>",
    )
    .expect("written");
    let err = stderr(&["robot", "show", broken.to_str().expect("utf-8")]);
    assert!(
        err.contains("broken.xml:2:3: <include>: cannot read"),
        "{err}"
    );
}
