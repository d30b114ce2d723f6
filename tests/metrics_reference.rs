//! conductor's metrics against the official formulas run by numpy/scipy
//! (`tests/python/official_metrics.py`), and its beat alignment against scipy's peak finder and
//! mir_eval (`tests/python/beat_reference.py`), on the official generator's reference motions.

use std::path::Path;
use std::process::Command;

use conductor_models::metrics::{beat_alignment, ictus_times_s, motion_metrics};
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

/// The same motion's beat alignment by scipy's peak finder and mir_eval
/// (`tests/python/beat_reference.py`), given conductor's ictus and the beats within the motion.
fn reference_alignment(motion_path: &Path, beats: &[f64], ictus: &[f64]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let (beats_path, ictus_path) = (dir.path().join("beats.json"), dir.path().join("ictus.json"));
    std::fs::write(
        &beats_path,
        serde_json::json!({ "beats": beats }).to_string(),
    )
    .unwrap();
    std::fs::write(&ictus_path, serde_json::json!(ictus).to_string()).unwrap();
    let script = conductor_tests::workspace_root().join("tests/python/beat_reference.py");
    let out = Command::new("python3")
        .arg(&script)
        .args([motion_path, &beats_path, &ictus_path])
        .output()
        .expect("python3 runs (CI installs scipy and mir_eval)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_official_motion_s_ictus_and_f_agree_with_scipy_and_mir_eval() {
    let Some(dir) =
        reference_dir("the_official_motion_s_ictus_and_f_agree_with_scipy_and_mir_eval")
    else {
        return;
    };
    let outputs = dir.join("outputs");
    for name in ["bach_bwv66_6", "beethoven_op18no1_m1"] {
        let motion_path = outputs.join(format!("{name}.motion.npy"));
        let motion = load_motion(&motion_path);
        let json = conductor_tests::read_json(&outputs.join(format!("{name}.beats.json")));
        let beats: Vec<f64> = json["beats"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_f64().unwrap())
            .filter(|b| (0.0..=motion.duration_s()).contains(b))
            .collect();
        let ictus = ictus_times_s(&motion);
        let ours = beat_alignment(&motion, &beats);
        let theirs = reference_alignment(&motion_path, &beats, &ictus);
        eprintln!("{name}: {ours:?}\n  reference {theirs}");
        // The F-measure of the same ictus is mir_eval's, exactly.
        let f_of_ours = theirs["f_of_ours"].as_f64().unwrap();
        assert!(
            (ours.f_measure - f_of_ours).abs() < 1e-12,
            "{name}: F {} vs {f_of_ours}",
            ours.f_measure
        );
        assert_eq!((ours.ictus, ours.beats), (ictus.len(), beats.len()));
        // The ictus are scipy's peaks but for the refinement between frames and the odd stroke
        // at the edge of the depth or spacing rule: counts within 3 % (and one), and nine in
        // ten of each side's within a frame of one of the other's. (Their F-measures are not
        // compared: on these motions many strokes fall right at ±70 ms of a beat, where the
        // refinement's fraction of a frame decides.)
        let scipy: Vec<f64> = theirs["scipy_ictus"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect();
        let counts = (ictus.len() as f64 - scipy.len() as f64).abs();
        assert!(
            counts <= 0.03 * scipy.len() as f64 + 1.0,
            "{name}: {} ictus vs {}",
            ictus.len(),
            scipy.len()
        );
        let near = |these: &[f64], those: &[f64]| {
            these
                .iter()
                .filter(|t| those.iter().any(|s| (*t - s).abs() <= 1.0 / 30.0 + 1e-9))
                .count() as f64
                / these.len() as f64
        };
        let (ours_near, scipy_near) = (near(&ictus, &scipy), near(&scipy, &ictus));
        assert!(
            ours_near >= 0.9 && scipy_near >= 0.9,
            "{name}: {ours_near:.2} of ours near scipy's, {scipy_near:.2} of scipy's near ours"
        );
        // The tempo ratio is the median beat interval over the median ictus interval (numpy's
        // medians).
        let ratio = ours.tempo_ratio.unwrap();
        let reference = theirs["tempo_ratio_of_ours"].as_f64().unwrap();
        assert!(
            (ratio - reference).abs() < 1e-12,
            "{name}: {ratio} vs {reference}"
        );
    }
}
