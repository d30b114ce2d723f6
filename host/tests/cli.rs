//! The command line's behaviour on good and bad input.

use std::process::Command;

fn conductor() -> Command {
    Command::new(env!("CARGO_BIN_EXE_conductor"))
}

fn write_tone_wav(path: &std::path::Path, seconds: f64) {
    let rate = 22_050u32;
    let n = (seconds * f64::from(rate)) as usize;
    let tone: Vec<f32> = (0..n)
        .map(|i| {
            (0.3 * (2.0 * std::f64::consts::PI * 440.0 * i as f64 / f64::from(rate)).sin()) as f32
        })
        .collect();
    conductor_models::wav::write_pcm16(path, &tone, 1, rate).expect("write wav");
}

#[test]
fn mel_writes_t90_by_128() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("tone.wav");
    write_tone_wav(&wav, 2.0);
    let out = dir.path().join("mel.npy");
    let run = conductor()
        .arg("mel")
        .arg(&wav)
        .arg("-o")
        .arg(&out)
        .output()
        .expect("run");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mel = conductor_models::npy::read_f32(&out).expect("mel.npy");
    assert_eq!(mel.shape, vec![180, 128]);
}

#[test]
fn a_missing_file_is_named_and_fails() {
    let run = conductor()
        .args(["mel", "/no/such/piece.flac", "-o", "/tmp/never.npy"])
        .output()
        .expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("/no/such/piece.flac"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn generate_without_a_model_runs_the_bundled_one() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("tone.wav");
    write_tone_wav(&wav, 4.0);
    let out = dir.path().join("motion.npy");
    let run = conductor()
        .arg("generate")
        .arg(&wav)
        .args(["--seed", "3", "-o"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let motion = conductor_models::npy::read_motion(&out).expect("a (T, 13, 2) motion");
    assert_eq!(motion.frames(), 120, "4 s at 30 Hz");
    assert!(
        motion.as_flat().iter().all(|v| (0.0..=1.0).contains(v)),
        "keypoints in the image's [0, 1]"
    );
}

#[test]
fn a_model_that_is_not_onnx_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("tone.wav");
    write_tone_wav(&wav, 4.0);
    let model = dir.path().join("model.onnx");
    std::fs::write(&model, b"definitely not protobuf").expect("write");
    let run = conductor()
        .arg("generate")
        .arg(&wav)
        .arg("--model")
        .arg(&model)
        .args(["--seed", "1", "-o"])
        .arg(dir.path().join("out.npy"))
        .output()
        .expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("model.onnx") && stderr.contains("not a usable generator model"),
        "{stderr}"
    );
}

#[test]
fn a_mel_file_with_a_nan_is_named_with_its_row_and_column() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mel_path = dir.path().join("mel.npy");
    let mut mel = vec![0.5f32; 360 * 128];
    mel[200 * 128 + 7] = f32::NAN;
    conductor_models::npy::write_f32(&mel_path, &[360, 128], &mel).expect("write");
    let out = dir.path().join("motion.npy");
    let run = conductor()
        .arg("generate")
        .arg("--mel")
        .arg(&mel_path)
        .args(["--seed", "1", "-o"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("mel.npy") && stderr.contains("row 200, column 7 is NaN"),
        "{stderr}"
    );
    assert!(!out.exists(), "no motion written");
}

#[test]
fn generate_help_explains_the_noise() {
    let run = conductor()
        .args(["generate", "--help"])
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("ChaCha8") && stdout.contains("fades"),
        "{stdout}"
    );
}

#[test]
fn a_missing_microphone_is_named_before_anything_loads() {
    let out = conductor()
        .args([
            "listen",
            "--mic",
            "no-such-microphone",
            "--model",
            "/no/model.onnx",
        ])
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no input device named \"no-such-microphone\"")
            && stderr.contains("available:"),
        "{stderr}"
    );
    // Listing the devices works with or without a sound card.
    let out = conductor().arg("devices").output().expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn eval_prints_the_metrics_as_json_and_names_a_mismatch() {
    use conductor_models::{Motion, npy};
    let dir = tempfile::tempdir().expect("temp dir");
    // A right hand bouncing at 120 BPM on the beats of beats.json, 20 s.
    let beat = |amplitude: f64| {
        let values = (0..600)
            .flat_map(|t| {
                (0..26).map(move |j| {
                    let s = t as f64 / 30.0 / 0.5;
                    let bounce = if j == 21 {
                        (std::f64::consts::PI * s).sin().abs()
                    } else {
                        0.0
                    };
                    (0.5 - amplitude * bounce) as f32
                })
            })
            .collect();
        Motion::from_flat(values).unwrap()
    };
    let (truth, small) = (dir.path().join("truth.npy"), dir.path().join("small.npy"));
    npy::write_motion(&truth, &beat(0.1)).unwrap();
    npy::write_motion(&small, &beat(0.05)).unwrap();
    let beats = dir.path().join("beats.json");
    let times: Vec<String> = (0..40).map(|k| format!("{}", 0.5 * k as f64)).collect();
    std::fs::write(&beats, format!(r#"{{"beats": [{}]}}"#, times.join(","))).unwrap();

    let out = conductor()
        .args([
            "eval".as_ref(),
            small.as_os_str(),
            truth.as_os_str(),
            "--beats".as_ref(),
            beats.as_os_str(),
        ])
        .output()
        .expect("run conductor");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(report["frames"], 600);
    let sdp = report["metrics"]["sdp"].as_f64().unwrap();
    assert!((sdp - 50.0).abs() < 0.01, "{sdp}");
    assert!(report["metrics"]["rde"].as_f64().unwrap() > 0.0);
    // Half the amplitude, the same beats: every ictus on a beat.
    for key in ["beat_alignment", "truth_beat_alignment"] {
        let f = report[key]["f_measure"].as_f64().unwrap();
        assert!(f > 0.97, "{key}: {f}");
    }

    let short = dir.path().join("short.npy");
    npy::write_motion(&short, &Motion::from_flat(vec![0.5; 26 * 300]).unwrap()).unwrap();
    let out = conductor()
        .args(["eval".as_ref(), short.as_os_str(), truth.as_os_str()])
        .output()
        .expect("run conductor");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("short.npy") && err.contains("300 frames"),
        "{err}"
    );
}

#[test]
fn listen_without_a_model_streams_the_bundled_streaming_one() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("tone.wav");
    write_tone_wav(&wav, 4.0);
    let out = dir.path().join("listened.npy");
    let run = conductor()
        .arg("listen")
        .arg(&wav)
        .args(["--seed", "3", "--speed", "4", "--record"])
        .arg(&out)
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    // Half a second of lookahead, not the official network's 8.8 s.
    assert!(
        stderr.contains("m2sgan-synthetic-streaming.onnx")
            && stderr.contains("lookahead 14 frames"),
        "{stderr}"
    );
    let motion = conductor_models::npy::read_motion(&out).expect("a (T, 13, 2) motion");
    assert_eq!(motion.frames(), 120, "4 s at 30 Hz");
}

#[test]
fn contradictory_benchmarks_are_refused_before_anything_runs() {
    for args in [
        &["bench", "--ik", "--listen"][..],
        &["bench", "--beats", "--conduct"],
        &["bench", "--pieces", "/tmp"],
    ] {
        let run = conductor().args(args).output().expect("run");
        assert_eq!(run.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&run.stderr).contains("error:"),
            "{args:?}"
        );
    }
    // --conduct's own flags beside another benchmark are refused, not ignored.
    for (args, flag) in [
        (&["bench", "--beats", "--max-bpm", "120"][..], "--max-bpm"),
        (&["bench", "--ik", "--live"], "--live"),
        (&["bench", "--sim", "--faults", "f.toml"], "--faults"),
    ] {
        let run = conductor().args(args).output().expect("run");
        assert!(!run.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(
            stderr.contains(flag) && stderr.contains("only for"),
            "{args:?}: {stderr}"
        );
    }
}
