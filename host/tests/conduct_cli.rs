//! `conductor config show`, and `conductor conduct` / `render` refusing bad input with a
//! message that says what and where, before anything moves.

use std::process::{Command, Output};

fn conductor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_conductor"))
        .args(args)
        .output()
        .expect("runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn config_show_prints_the_defaults_then_the_file_then_the_flags() {
    let out = conductor(&["config", "show"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let shown: toml::Value = toml::from_str(&text).expect("TOML");
    assert_eq!(shown["robot"].as_str(), Some("conductor"));
    assert_eq!(shown["bus"].as_str(), Some("sim"));
    assert_eq!(shown["rates"]["control_hz"].as_float(), Some(100.0));
    assert_eq!(shown["sync"]["tracker"].as_str(), Some("network"));

    let dir = tempfile::tempdir().expect("temp");
    let file = dir.path().join("conductor.toml");
    std::fs::write(
        &file,
        "robot = \"conductor-3dof\"\n[rates]\ncontrol_hz = 50.0\n[limits]\nvelocity_scale = 0.5\n",
    )
    .expect("written");
    let path = file.to_str().expect("utf-8");
    let out = conductor(&[
        "config",
        "show",
        "--config",
        path,
        "--control-hz",
        "200",
        "--tracker",
        "onsets",
        "--max-bpm",
        "120",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let shown: toml::Value = toml::from_str(&String::from_utf8_lossy(&out.stdout)).expect("TOML");
    assert_eq!(shown["robot"].as_str(), Some("conductor-3dof"));
    assert_eq!(shown["rates"]["control_hz"].as_float(), Some(200.0));
    assert_eq!(shown["sync"]["tracker"].as_str(), Some("onsets"));
    assert_eq!(shown["sync"]["max_bpm"].as_float(), Some(120.0));
    assert!(shown["sync"].get("min_bpm").is_none(), "{shown}");
    assert_eq!(shown["limits"]["velocity_scale"].as_float(), Some(0.5));
}

#[test]
fn a_bad_configuration_is_named_with_its_field() {
    let dir = tempfile::tempdir().expect("temp");
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, "[safety]\nwatchdog_s = -1.0\n").expect("written");
    let out = conductor(&["config", "show", "--config", file.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("bad.toml") && err.contains("safety.watchdog_s"),
        "{err}"
    );

    std::fs::write(
        &file,
        "[limits.joint.right_elbow]\nmin_deg = -90\nmax_deg = 90\n",
    )
    .expect("written");
    let out = conductor(&[
        "conduct",
        "--config",
        file.to_str().expect("utf-8"),
        "--no-record",
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("limits.joint.right_elbow") && err.contains("never loosened"),
        "{err}"
    );
}

#[test]
fn conduct_refuses_bad_input_before_anything_moves() {
    let out = conductor(&["conduct", "/nonexistent/piece.wav", "--no-record"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("/nonexistent/piece.wav"),
        "{}",
        stderr(&out)
    );

    let out = conductor(&[
        "conduct",
        "--bus",
        "/dev/conductor-no-such-port",
        "--no-record",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("/dev/conductor-no-such-port"),
        "{}",
        stderr(&out)
    );

    // A port that is not a serial port: its cause is said once, not once per layer.
    let out = conductor(&["conduct", "--bus", "/dev/null", "--no-record"]);
    assert!(!out.status.success());
    let said = stderr(&out);
    let error = said.lines().find(|l| l.starts_with("error:")).unwrap_or("");
    assert!(error.contains("servo bus /dev/null"), "{said}");
    assert_eq!(error.matches("cannot open /dev/null").count(), 1, "{said}");
    assert_eq!(error.matches("os error").count(), 1, "{said}");

    let dir = tempfile::tempdir().expect("temp");
    let faults = dir.path().join("faults.toml");
    std::fs::write(&faults, "[wire]\ndrop_rate = 0.1\n").expect("written");
    let out = conductor(&[
        "conduct",
        "--bus",
        "/dev/ttyUSB0",
        "--faults",
        faults.to_str().expect("utf-8"),
        "--no-record",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("needs the simulator"),
        "{}",
        stderr(&out)
    );

    let out = conductor(&["conduct", "--robot", "no-such-robot", "--no-record"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("no-such-robot"), "{}", stderr(&out));

    // A missing microphone is named, and the servos it never drove are let go.
    let out = conductor(&["conduct", "--mic", "no-such-microphone", "--no-record"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no input device named \"no-such-microphone\""),
        "{}",
        stderr(&out)
    );
}

#[test]
fn render_names_what_a_recording_lacks() {
    let dir = tempfile::tempdir().expect("temp");
    let out = conductor(&["render", dir.path().to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("keypoints.npy"), "{}", stderr(&out));
}
