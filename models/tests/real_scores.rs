//! Real scores end to end: `tools/music21_scores.py` exports music21's corpus as MIDI with its
//! beats, and the rendered music's onsets fall on those beats. Needs music21 (CI installs it) and
//! a General MIDI SoundFont; says so and skips without them.
#![cfg(feature = "train")]

use std::path::Path;
use std::process::Command;

use conductor_models::MelExtractor;
use conductor_models::dataset::Split;
use conductor_models::metrics::beat_onset_contrast;
use conductor_models::synthetic::{Renderer, SyntheticPlan, score_files, write_score_piece};

#[test]
fn exported_chorales_sound_on_their_beats() {
    let renderer = match Renderer::open(None) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("SKIPPED exported_chorales_sound_on_their_beats: {e}");
            return;
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let scores = dir.path().join("scores");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/music21_scores.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&scores)
        .args(["--count", "2"])
        .output()
        .expect("python3 runs");
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("No module named 'music21'"),
            "the exporter failed: {stderr}"
        );
        eprintln!(
            "SKIPPED exported_chorales_sound_on_their_beats: no music21 (pip install music21==10.5.1)"
        );
        return;
    }
    let files = score_files(&scores).unwrap();
    assert_eq!(files.len(), 2, "{}", String::from_utf8_lossy(&out.stdout));
    let plan = SyntheticPlan {
        splits: vec![],
        seconds: 60.0,
        seed: 1,
        audio_splits: vec![],
    };
    let root = dir.path().join("data");
    let mut extractor = MelExtractor::new();
    for (i, file) in files.iter().enumerate() {
        write_score_piece(&root, "train", i, file, &plan, &renderer, &mut extractor).unwrap();
    }
    let split = Split::open(&root, "train").unwrap();
    for i in 0..files.len() {
        let piece = split.piece(i).unwrap();
        let beats = piece.beats.unwrap();
        // The chords change on the beats music21 reported: the features change more just
        // after them than anywhere.
        let contrast = beat_onset_contrast(&piece.mel, &beats.beats).unwrap();
        eprintln!(
            "{}: onset contrast on the beats {contrast:.1}",
            beats.source
        );
        assert!(contrast > 2.0, "{}: {contrast}", beats.source);
    }
}
