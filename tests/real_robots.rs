//! Real robots through the command line, with no hand-written map: the ROBOTIS OP3 and the
//! Unitree G1 (MJCF from MuJoCo Menagerie, and the G1's URDF from Unitree) in
//! `../shared/robots`, and the bundled OP3. Each maps itself (`conductor robot map`),
//! retargets an official reference motion with every angle inside its ranges and its strokes
//! kept (`conductor retarget`), gets a starting servo map (`conductor robot servos`) and
//! conducts the demo on the simulator (`conductor conduct`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use conductor_kinematics::retarget::RetargetMap;
use conductor_tests::{conductor_binary, read_json, reference_dir, shared_robots_dir};

fn run(args: &[&str]) -> Output {
    let out = Command::new(conductor_binary())
        .args(args)
        .output()
        .expect("conductor runs");
    assert!(
        out.status.success(),
        "conductor {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A real robot: its label, its file, each arm's joint count, whether it has a head, and the
/// largest mean bone-direction error its arms allow, degrees.
struct RealRobot {
    label: &'static str,
    file: PathBuf,
    arm_joints: usize,
    head: bool,
    bone_error_deg: f64,
}

fn real_robots(dir: &Path) -> Vec<RealRobot> {
    vec![
        RealRobot {
            label: "ROBOTIS OP3 (MJCF)",
            file: dir.join("robotis_op3/op3.xml"),
            arm_joints: 3,
            head: true,
            // Three joints cannot point both bones: least squares over the elbow and wrist.
            bone_error_deg: 40.0,
        },
        RealRobot {
            label: "Unitree G1 (MJCF)",
            file: dir.join("unitree_g1/g1.xml"),
            arm_joints: 4,
            head: false,
            bone_error_deg: 5.0,
        },
        RealRobot {
            label: "Unitree G1 (URDF)",
            file: dir.join("unitree_g1_urdf/g1_29dof_rev_1_0.urdf"),
            arm_joints: 4,
            head: false,
            bone_error_deg: 5.0,
        },
    ]
}

#[test]
fn real_robots_map_themselves_and_retarget_within_their_ranges() {
    let test = "real_robots_map_themselves_and_retarget_within_their_ranges";
    let (Some(robots), Some(reference)) = (shared_robots_dir(test), reference_dir(test)) else {
        return;
    };
    let motion = reference.join("outputs/bach_bwv66_6.motion.npy");
    let dir = tempfile::tempdir().expect("temp dir");
    let mut all = real_robots(&robots);
    all.push(RealRobot {
        label: "robotis-op3 (bundled)",
        file: PathBuf::from("robotis-op3"),
        arm_joints: 3,
        head: true,
        bone_error_deg: 40.0,
    });
    for robot in all {
        let file = robot.file.to_str().expect("utf-8");
        let map_file = dir.path().join("robot.map.toml");
        let out = run(&[
            "robot",
            "map",
            file,
            "-o",
            map_file.to_str().expect("utf-8"),
        ]);
        let why = String::from_utf8_lossy(&out.stderr);
        let text = std::fs::read_to_string(&map_file).expect("map written");
        let map = RetargetMap::parse(&text).expect("the map reads back");
        let model = conductor_host::robot::find(file).expect("loads").model;
        map.check(&model)
            .unwrap_or_else(|e| panic!("{}: {e}", robot.label));
        for arm in [&map.right, &map.left] {
            assert_eq!(arm.joints.len(), robot.arm_joints, "{}: {why}", robot.label);
        }
        assert_eq!(map.head.pan.is_some(), robot.head, "{}", robot.label);
        assert!(
            why.contains("right shoulder:") && why.contains("left wrist:"),
            "{why}"
        );

        let joints = dir.path().join("joints.npy");
        let report = dir.path().join("retarget.json");
        run(&[
            "retarget",
            motion.to_str().expect("utf-8"),
            "--robot",
            file,
            "-o",
            joints.to_str().expect("utf-8"),
            "--report",
            report.to_str().expect("utf-8"),
        ]);
        let r = read_json(&report);
        assert_eq!(r["map"], "found from the description", "{}", robot.label);
        let bone = r["bone_direction_error_deg"].as_f64().expect("bone error");
        assert!(
            bone < robot.bone_error_deg,
            "{}: bones {bone:.1}° off",
            robot.label
        );
        // The strokes survive: nine in ten of the motion's ictus are the robot hand's too.
        let (matched, total) = (
            r["ictus_matched"].as_u64().expect("matched"),
            r["ictus_total"].as_u64().expect("total"),
        );
        assert!(
            total > 50 && matched * 10 >= total * 9,
            "{}: {matched}/{total} ictus",
            robot.label
        );
        // Every angle inside its joint's range (the retargeter's limits are the description's).
        let q = conductor_models::npy::read_f32(&joints)
            .expect("joints")
            .values;
        let n = model.dof();
        assert_eq!(q.len() % n, 0);
        for row in q.chunks_exact(n) {
            for (v, hinge) in row.iter().zip(&model.hinges) {
                let v = f64::from(*v);
                assert!(v.is_finite(), "{}: {}", robot.label, hinge.name);
                if let Some((low, high)) = hinge.range_rad {
                    assert!(
                        v >= low - 1e-6 && v <= high + 1e-6,
                        "{}: {} at {v} outside {low}…{high}",
                        robot.label,
                        hinge.name
                    );
                }
            }
        }
    }
}

#[test]
fn real_robots_conduct_the_demo_on_the_simulator_with_a_generated_servo_map() {
    let test = "real_robots_conduct_the_demo_on_the_simulator_with_a_generated_servo_map";
    let Some(robots) = shared_robots_dir(test) else {
        return;
    };
    for (robot, servo) in real_robots(&robots).into_iter().zip([
        "XM430-W350",
        // The G1's arms are heavy for an XM430: the XM540 holds them.
        "XM540-W270",
        "XM540-W270",
    ]) {
        // The description alone in a folder of its own, its servo map made beside it.
        let dir = tempfile::tempdir().expect("temp dir");
        let name = robot.file.file_name().expect("file name");
        let file = dir.path().join(name);
        std::fs::copy(&robot.file, &file).expect("copied");
        let file = file.to_str().expect("utf-8").to_string();
        let servos = PathBuf::from(&file).with_extension("servos.toml");
        run(&[
            "robot",
            "servos",
            &file,
            "--servo",
            servo,
            "-o",
            servos.to_str().expect("utf-8"),
        ]);
        let shown = run(&["robot", "show", &file]);
        let shown = String::from_utf8_lossy(&shown.stdout);
        assert!(
            shown.contains("retarget map (found from the description)")
                && shown.contains("servos ("),
            "{label}: {shown}",
            label = robot.label
        );
        // The simulator alone serves the generated map's servos.
        run(&["sim", "serve", "--robot", &file, "--duration", "1"]);
        let record = dir.path().join("run");
        run(&[
            "conduct",
            "--robot",
            &file,
            "--no-play",
            "--duration",
            "12",
            "--record",
            record.to_str().expect("utf-8"),
        ]);
        let report = read_json(&record.join("report.json"));
        let label = robot.label;
        let outcome = &report["outcome"];
        assert_eq!(outcome["torque_off"], true, "{label}: {outcome}");
        assert_eq!(outcome["soft_stopped"], true, "{label}: {outcome}");
        assert_eq!(report["retarget"]["map"], "found from the description");
        // Only the arms (and the head) carry servos: the joints recorded are theirs.
        let joints = read_json(&record.join("joints.json"));
        let names = joints["joints"].as_array().expect("joints");
        assert_eq!(
            names.len(),
            2 * robot.arm_joints + if robot.head { 2 } else { 0 },
            "{label}"
        );
        // The robot's hand moved with the strokes: the measured hand strikes.
        let measured = &report["beats"]["measured"];
        let ictus = measured["ictus"].as_u64().expect("ictus");
        assert!(
            ictus >= 5,
            "{label}: the hand struck {ictus} times in 12 s: {measured}"
        );
    }
}
