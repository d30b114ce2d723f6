//! conductor's metrics against the official formulas run by numpy/scipy
//! (`tests/python/official_metrics.py`), on the official generator's reference motions.

use std::process::Command;

use conductor_models::metrics::{beat_alignment, motion_metrics};
use conductor_models::{Motion, npy};
use conductor_tests::reference_dir;

fn load_motion(path: &std::path::Path) -> Motion {
    let array = npy::read_f32(path).expect("reference motion");
    Motion::from_flat(array.values).expect("(T, 13, 2)")
}

fn first_frames(motion: &Motion, frames: usize) -> Motion {
    Motion::from_flat(motion.as_flat()[..frames * 26].to_vec()).unwrap()
}

/// The reference values from the Python implementation.
fn scipy_metrics(pred: &Motion, truth: &Motion) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let (p, t) = (dir.path().join("pred.npy"), dir.path().join("truth.npy"));
    for (path, m) in [(&p, pred), (&t, truth)] {
        let shape = m.shape().map(|d| d as u64);
        npy::write_f32(path, &shape, m.as_flat()).unwrap();
    }
    let script = conductor_tests::workspace_root().join("tests/python/official_metrics.py");
    let out = Command::new("python3")
        .arg(&script)
        .args([&p, &t])
        .output()
        .expect("python3 runs (CI installs numpy and scipy)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn metrics_equal_the_official_formulas_on_reference_motions() {
    let Some(dir) = reference_dir("metrics_equal_the_official_formulas_on_reference_motions")
    else {
        return;
    };
    let outputs = dir.join("outputs");
    let bach = load_motion(&outputs.join("bach_bwv66_6.motion.npy"));
    let beethoven = load_motion(&outputs.join("beethoven_op18no1_m1.motion.npy"));
    let frames = bach.frames().min(beethoven.frames());
    let bach = first_frames(&bach, frames);
    // A quarter of a second late, and another piece altogether.
    let late = {
        let mut values = bach.as_flat()[..8 * 26].to_vec();
        values.extend_from_slice(&bach.as_flat()[..(frames - 8) * 26]);
        Motion::from_flat(values).unwrap()
    };
    let other = first_frames(&beethoven, frames);
    for (name, pred) in [("late", &late), ("other piece", &other)] {
        let ours = motion_metrics(pred, &bach).unwrap();
        let theirs = scipy_metrics(pred, &bach);
        eprintln!("{name}: ours {ours:?}\n  scipy {theirs}");
        for (key, value) in [
            ("mse", ours.mse),
            ("rde", ours.rde),
            ("sce", ours.sce),
            ("sd", ours.sd),
            ("sd_truth", ours.sd_truth),
            ("sdp", ours.sdp),
        ] {
            let reference = theirs[key].as_f64().unwrap();
            assert!(
                (value - reference).abs() <= 1e-9 * reference.abs().max(1.0),
                "{name} {key}: {value} vs {reference}"
            );
        }
        assert!(ours.rde > 0.0 && ours.sce > 0.0 && ours.mse > 0.0);
    }
}

#[test]
fn the_official_motion_against_the_scores_beats() {
    let Some(dir) = reference_dir("the_official_motion_against_the_scores_beats") else {
        return;
    };
    let outputs = dir.join("outputs");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let motion = load_motion(&outputs.join(format!("{name}.motion.npy")));
        let text = std::fs::read_to_string(outputs.join(format!("{name}.beats.json"))).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let beats: Vec<f64> = json["beats"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_f64().unwrap())
            .collect();
        let a = beat_alignment(&motion, &beats);
        eprintln!("{name}: {a:?}");
        // The official network beats the music: it finds strokes, at a tempo near the score's
        // or a simple multiple of it.
        assert!(a.ictus > 0 && a.beats > 0);
        let ratio = a.tempo_ratio.unwrap();
        assert!((0.2..=3.0).contains(&ratio), "tempo ratio {ratio}");
    }
}
