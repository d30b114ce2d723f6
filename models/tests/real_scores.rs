//! Real scores end to end: `tools/music21_scores.py` exports music21's corpus as MIDI with its
//! beats, and the rendered music's onsets fall on those beats, also after
//! `tools/retime_scores.py` has moved them to another tempo. Needs music21 (CI installs it) and
//! a General MIDI SoundFont; says so and skips without them.
#![cfg(feature = "train")]

use std::path::Path;
use std::process::Command;

use conductor_models::MelExtractor;
use conductor_models::dataset::{BeatTimes, Split};
use conductor_models::metrics::beat_onset_contrast;
use conductor_models::synthetic::{
    Renderer, ScoreFile, SyntheticPlan, score_files, write_score_piece,
};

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
    assert_sounds_on_its_beats(&files, &dir.path().join("data"), &renderer);

    // Re-timed so that the beat is at 120 BPM: the MIDI file's tempo and the beats move alike.
    let retimed = dir.path().join("retimed");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/retime_scores.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&scores)
        .arg(&retimed)
        .args(["--beat-bpm", "120", "120"])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "the re-timer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let files = score_files(&retimed).unwrap();
    assert_eq!(files.len(), 2, "{}", String::from_utf8_lossy(&out.stdout));
    for file in &files {
        let beats = BeatTimes::read(&file.beats).unwrap();
        for pair in beats.beats.windows(2) {
            assert!(
                (pair[1] - pair[0] - 0.5).abs() < 1e-4,
                "{:?}: {pair:?}",
                file.beats
            );
        }
    }
    assert_sounds_on_its_beats(&files, &dir.path().join("retimed-data"), &renderer);
}

/// Renders `files` (MIDI with their beats) into a dataset at `root` and checks that the
/// features change more just after each piece's beats than anywhere.
fn assert_sounds_on_its_beats(files: &[ScoreFile], root: &Path, renderer: &Renderer) {
    let plan = SyntheticPlan {
        splits: vec![],
        seconds: 60.0,
        seed: 1,
        audio_splits: vec![],
    };
    let mut extractor = MelExtractor::new();
    for (i, file) in files.iter().enumerate() {
        write_score_piece(root, "train", i, file, &plan, renderer, &mut extractor).unwrap();
    }
    let split = Split::open(root, "train").unwrap();
    for i in 0..files.len() {
        let piece = split.piece(i).unwrap();
        let beats = piece.beats.unwrap();
        // The chords change on the beats music21 reported.
        let contrast = beat_onset_contrast(&piece.mel, &beats.beats).unwrap();
        eprintln!(
            "{}: onset contrast on the beats {contrast:.1}",
            beats.source
        );
        assert!(contrast > 2.0, "{}: {contrast}", beats.source);
    }
}
