//! Real scores end to end: `tools/music21_scores.py` exports music21's corpus as MIDI with its
//! beats, and the rendered music's onsets fall on those beats. Needs music21 (CI installs it) and
//! a General MIDI SoundFont; says so and skips without them.
#![cfg(feature = "train")]

use std::path::Path;
use std::process::Command;

use conductor_models::MelExtractor;
use conductor_models::contract::N_MELS;
use conductor_models::dataset::Split;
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
        // The features change more just after a beat than anywhere (spectral flux at 90 Hz):
        // the chords change on the beats music21 reported.
        let mel = piece.mel.as_flat();
        let flux = |t: usize| -> f32 {
            (0..N_MELS)
                .map(|b| (mel[t * N_MELS + b] - mel[(t - 1) * N_MELS + b]).max(0.0))
                .sum()
        };
        let frames = piece.mel.frames();
        let mean = (1..frames).map(flux).sum::<f32>() / (frames - 1) as f32;
        let on_beats: Vec<f32> = beats
            .beats
            .iter()
            .map(|b| (b * 90.0).round() as usize)
            .filter(|&t| t >= 1 && t + 3 < frames)
            .map(|t| (t..t + 3).map(flux).fold(0.0, f32::max))
            .collect();
        let on = on_beats.iter().sum::<f32>() / on_beats.len() as f32;
        eprintln!("{}: flux on beats {on:.2}, overall {mean:.2}", beats.source);
        assert!(on > 1.5 * mean, "{}: {on} vs {mean}", beats.source);
    }
}
