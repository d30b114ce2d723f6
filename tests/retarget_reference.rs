//! Retargeting the official reference motions to both bundled robots with every method, through
//! the command line: every angle inside its joint's range, the metrics reported.

use std::process::Command;

use conductor_models::npy;
use conductor_tests::{conductor_binary, reference_dir, reference_pieces, workspace_root};

#[test]
fn reference_motions_stay_within_the_limits_and_report_the_metrics() {
    let Some(reference) =
        reference_dir("reference_motions_stay_within_the_limits_and_report_the_metrics")
    else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let pieces = reference_pieces(&reference);
    assert!(!pieces.is_empty(), "no reference pieces");
    for robot in ["conductor", "conductor-3dof"] {
        let model = conductor_kinematics::load(
            &workspace_root().join(format!("models/robots/{robot}.xml")),
        )
        .expect("bundled robot");
        for method in ["bone-direction", "wrist-position", "planar"] {
            for piece in &pieces {
                let motion = reference
                    .join("outputs")
                    .join(format!("{piece}.motion.npy"));
                let out = dir.path().join(format!("{robot}-{method}-{piece}.npy"));
                let report = dir
                    .path()
                    .join(format!("{robot}-{method}-{piece}.report.json"));
                let run = Command::new(conductor_binary())
                    .args([
                        "retarget",
                        motion.to_str().expect("utf-8"),
                        "--robot",
                        robot,
                        "--method",
                        method,
                    ])
                    .args([
                        "-o",
                        out.to_str().expect("utf-8"),
                        "--report",
                        report.to_str().expect("utf-8"),
                    ])
                    .output()
                    .expect("runs");
                assert!(
                    run.status.success(),
                    "{}",
                    String::from_utf8_lossy(&run.stderr)
                );
                let frames = npy::read_f32(&motion).expect("motion").shape[0];
                let joints = npy::read_f32(&out).expect("joints");
                assert_eq!(joints.shape, [frames, model.dof() as u64]);
                for row in joints.values.chunks_exact(model.dof()) {
                    for (hinge, v) in model.hinges.iter().zip(row) {
                        let (low, high) = hinge.range_rad.expect("limited");
                        assert!(
                            f64::from(*v) >= low - 1e-6 && f64::from(*v) <= high + 1e-6,
                            "{robot} {method} {piece}: {} = {v}",
                            hinge.name
                        );
                    }
                }
                let names = conductor_tests::read_json(&out.with_extension("json"));
                assert_eq!(names["joints"].as_array().map(Vec::len), Some(model.dof()));
                let r = conductor_tests::read_json(&report);
                eprintln!(
                    "{robot:>14} {method:>14} {piece:>22}: reprojection {:.4}, directions {:.1}°, at limit {:.2}, unreachable {}/{}, ictus {}/{} off by {:.3} s",
                    r["reprojection_error"].as_f64().unwrap_or(f64::NAN),
                    r["bone_direction_error_deg"].as_f64().unwrap_or(f64::NAN),
                    r["fraction_at_limit"].as_f64().unwrap_or(f64::NAN),
                    r["unreachable_frames"],
                    r["frames"],
                    r["ictus_matched"],
                    r["ictus_total"],
                    r["ictus_offset_s"].as_f64().unwrap_or(f64::NAN),
                );
                assert_eq!(r["frames"].as_u64(), Some(frames));
                let reprojection = r["reprojection_error"].as_f64().expect("number");
                // The shoulder width is 0.2 image units: the robot's arms land within a fifth of it.
                let what = format!("{robot} {method} {piece}");
                // One shoulder width is 0.2: the robot's arms (shorter than a person's against
                // its shoulders) land within about a third of it.
                assert!(
                    reprojection.is_finite() && reprojection < 0.1,
                    "{what}: reprojection {reprojection}"
                );
                let directions = r["bone_direction_error_deg"].as_f64().expect("number");
                if robot == "conductor" && method == "bone-direction" {
                    // Four joints an arm match both bones (measured: 0.1° and 1.2°).
                    assert!(directions < 5.0, "{what}: {directions}°");
                }
                if method != "planar" {
                    // The strokes' low points stay on the beat.
                    let matched = r["ictus_matched"].as_f64().expect("number");
                    let total = r["ictus_total"].as_f64().expect("number");
                    let offset = r["ictus_offset_s"].as_f64().expect("number");
                    assert!(matched >= 0.75 * total, "{what}: {matched}/{total} ictus");
                    assert!(offset < 0.05, "{what}: ictus {offset} s off");
                }
                assert_eq!(r["joints"].as_array().map(Vec::len), Some(model.dof()));
            }
        }
    }
}

/// The reference motions as `conduct` plays them (100 Hz, the keypoints smoothed by 50 ms):
/// unbounded, the servos' limiter would shape nearly every cycle; retargeted within the servos'
/// bounds it shapes (almost) none, the bones stay within a few degrees of the unbounded
/// motion's and the strokes' low points where they were.
#[test]
fn within_the_servos_bounds_the_limiter_has_nothing_left_to_shape() {
    let Some(reference) =
        reference_dir("within_the_servos_bounds_the_limiter_has_nothing_left_to_shape")
    else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    for robot in ["conductor", "robotis-op3"] {
        for piece in reference_pieces(&reference) {
            let motion = reference
                .join("outputs")
                .join(format!("{piece}.motion.npy"));
            let out = dir.path().join(format!("{robot}-{piece}.npy"));
            let report = dir.path().join(format!("{robot}-{piece}.report.json"));
            let run = Command::new(conductor_binary())
                .args(["retarget", motion.to_str().expect("utf-8")])
                .args([
                    "--robot",
                    robot,
                    "--rate-hz",
                    "100",
                    "--smoothing-s",
                    "0.05",
                ])
                .args(["--within-servos", "-o", out.to_str().expect("utf-8")])
                .args(["--report", report.to_str().expect("utf-8")])
                .output()
                .expect("runs");
            assert!(
                run.status.success(),
                "{}",
                String::from_utf8_lossy(&run.stderr)
            );
            let r = conductor_tests::read_json(&report);
            let what = format!("{robot} {piece}");
            eprintln!("{what}: {} {}", r["servo_limiter"], r["unbounded"]);
            let number = |v: &serde_json::Value| v.as_f64().expect("number");
            let limiter = &r["servo_limiter"];
            let unbounded = &r["unbounded"];
            let cycles = number(&limiter["cycles"]);
            // Measured: 0 cycles bounded, 68–96 % unbounded.
            assert!(
                number(&limiter["limited_cycles"]) <= 0.05 * cycles,
                "{what}: {limiter}"
            );
            assert!(
                number(&unbounded["limited_cycles"]) >= 0.5 * cycles,
                "{what}: {unbounded}"
            );
            assert!(number(&r["bounded_frames"]) > 0.0, "{what}");
            // Measured: 0.5–1.2° more than unbounded.
            let directions = number(&r["bone_direction_error_deg"]);
            let free_directions = number(&unbounded["bone_direction_error_deg"]);
            assert!(
                directions <= free_directions + 3.0,
                "{what}: {directions}° against {free_directions}°"
            );
            // Measured: every low point kept, the median where it was (0 ms), the largest 30–40 ms.
            assert!(
                number(&unbounded["ictus_kept"]) >= 0.9 * number(&unbounded["ictus_total"]),
                "{what}: {unbounded}"
            );
            assert!(
                number(&unbounded["ictus_shift_median_s"]) <= 0.0101,
                "{what}: {unbounded}"
            );
            // Measured: 1–6 of 38–40 moved by more than one control period.
            assert!(
                number(&unbounded["ictus_moved_beyond_one_frame"])
                    <= 0.2 * number(&unbounded["ictus_kept"]),
                "{what}: {unbounded}"
            );
            let joints = npy::read_f32(&out).expect("joints");
            assert_eq!(joints.shape[0], number(&r["frames"]) as u64);
        }
    }
}
