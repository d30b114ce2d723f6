//! `conductor beats` and `conductor generate --sync beats` on a rendered piece with known beats.

use std::path::Path;
use std::process::Command;

use conductor_models::beats::{BeatTrack, render_beats};
use conductor_models::contract::SAMPLE_RATE_HZ;
use conductor_models::metrics::{align_ictus, beat_alignment};

fn conductor() -> Command {
    Command::new(env!("CARGO_BIN_EXE_conductor"))
}

/// Runs the command, which must succeed; returns its stderr.
fn succeeds(command: &mut Command) -> String {
    let run = command.output().expect("run");
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{stderr}");
    stderr
}

/// A 20 s piece in three-four at 96 BPM from 0.5 s; its beats.
fn write_piece(path: &Path) -> Vec<f64> {
    let beats: Vec<f64> = (0..31).map(|k| 0.5 + f64::from(k) * 0.625).collect();
    let audio = render_beats(&beats, 3, 20.0);
    let peak = audio.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let scaled: Vec<f32> = audio.iter().map(|v| 0.9 * v / peak).collect();
    conductor_models::wav::write_pcm16(path, &scaled, 1, SAMPLE_RATE_HZ).expect("write wav");
    beats
}

#[test]
fn beats_are_found_offline_and_online_and_junk_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("piece.wav");
    let truth = write_piece(&wav);
    for online in [false, true] {
        let out = dir.path().join(format!("beats-{online}.json"));
        // The onset tracker: the network takes this piece's soft half-beats for beats online
        // (README "Keeping time"); the default, the network, is tested in beat_network.rs.
        let mut command = conductor();
        command
            .arg("beats")
            .arg(&wav)
            .args(["--tracker", "onsets", "-o"])
            .arg(&out);
        if online {
            command.arg("--online");
        }
        succeeds(&mut command);
        let track: BeatTrack = conductor_tests::read_json_as(&out);
        // Online, the first beats go by while the tracker locks (about two seconds).
        let from = if online { 3.0 } else { 0.0 };
        let heard: Vec<f64> = track
            .beats
            .iter()
            .copied()
            .filter(|b| *b >= from - 0.1)
            .collect();
        let expected: Vec<f64> = truth.iter().copied().filter(|b| *b >= from).collect();
        let found = align_ictus(&heard, 20.0, &expected);
        assert!(found.f_measure >= 0.95, "online {online}: {found:?}");
        let bpm = track.median_bpm().expect("tempo");
        assert!(
            (bpm / 96.0 - 1.0).abs() < 0.02,
            "online {online}: {bpm} BPM"
        );
        if !online {
            assert_eq!(track.beats_per_bar, Some(3));
        }
        // The file reads as the beats.json that `conduct` takes beside a piece.
        conductor_models::dataset::BeatTimes::read(&out).expect("a beats.json");
    }

    let junk = dir.path().join("junk.wav");
    std::fs::write(&junk, b"RIFF\x10\x00\x00\x00WAVEjunkjunkjunk").expect("write");
    let run = conductor().arg("beats").arg(&junk).output().expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("junk.wav"), "{stderr}");

    // A tempo range the trackers cannot search is refused, naming the flags.
    let run = conductor()
        .arg("beats")
        .arg(&wav)
        .args(["--max-bpm", "400"])
        .output()
        .expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("--max-bpm") && stderr.contains("400"),
        "{stderr}"
    );

    let silence = dir.path().join("silence.wav");
    conductor_models::wav::write_pcm16(&silence, &vec![0.0; 5 * 22_050], 1, SAMPLE_RATE_HZ)
        .expect("write");
    let run = conductor()
        .arg("beats")
        .arg(&silence)
        .output()
        .expect("run");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no beat found"), "{stderr}");
}

#[test]
fn a_fast_beat_gets_a_hint_and_a_range_below_it_beats_at_half_the_tempo() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("fast.wav");
    // 20 s in four at 168 BPM from 0.5 s.
    let beats: Vec<f64> = (0..54).map(|k| 0.5 + f64::from(k) * 60.0 / 168.0).collect();
    let audio = render_beats(&beats, 4, 20.0);
    let peak = audio.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let scaled: Vec<f32> = audio.iter().map(|v| 0.9 * v / peak).collect();
    conductor_models::wav::write_pcm16(&wav, &scaled, 1, SAMPLE_RATE_HZ).expect("write wav");
    let tempo = |range: &[&str]| {
        let out = dir.path().join("beats.json");
        let stderr = succeeds(
            conductor()
                .arg("beats")
                .arg(&wav)
                .args(["--tracker", "onsets"])
                .args(range)
                .arg("-o")
                .arg(&out),
        );
        let track: BeatTrack = conductor_tests::read_json_as(&out);
        (track.median_bpm().expect("a tempo"), stderr)
    };
    let (bpm, stderr) = tempo(&[]);
    assert!((bpm / 168.0 - 1.0).abs() < 0.02, "{bpm} BPM");
    assert!(
        stderr.contains("hint:") && stderr.contains("--max-bpm 118"),
        "{stderr}"
    );
    // Told that the beat is slower than 120 BPM, it beats every other one, and says nothing.
    let (bpm, stderr) = tempo(&["--max-bpm", "118"]);
    assert!((bpm / 84.0 - 1.0).abs() < 0.02, "{bpm} BPM");
    assert!(!stderr.contains("hint:"), "{stderr}");
}

#[test]
fn generate_locks_the_strokes_to_the_beats_unless_told_not_to() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("piece.wav");
    let truth = write_piece(&wav);
    let generate = |sync: &str| {
        let out = dir.path().join(format!("motion-{sync}.npy"));
        succeeds(
            conductor()
                .arg("generate")
                .arg(&wav)
                .args(["--seed", "5", "--sync", sync, "-o"])
                .arg(&out),
        );
        conductor_models::npy::read_motion(&out).expect("motion")
    };
    let locked = generate("beats");
    let own = generate("none");
    assert_eq!(locked.frames(), own.frames());
    let on_beat = beat_alignment(&locked, &truth);
    assert!(on_beat.f_measure >= 0.9, "locked: {on_beat:?}");
    let ratio = on_beat.tempo_ratio.expect("strokes");
    assert!((0.95..=1.05).contains(&ratio), "locked: {on_beat:?}");
    assert!(
        on_beat.median_offset_s.expect("offset").abs() <= 0.02,
        "{on_beat:?}"
    );
    // Everything but the right hand keeps the network's motion within the seams' offsets.
    let head_moved = locked
        .as_flat()
        .iter()
        .zip(own.as_flat())
        .enumerate()
        .filter(|(i, _)| i % 26 < 2)
        .map(|(_, (a, b))| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(head_moved < 0.05, "the nose moved {head_moved}");
    assert!(locked.as_flat().iter().all(|v| v.is_finite()));
}

#[test]
fn beats_from_a_missing_microphone_name_it_and_neither_source_is_refused() {
    let out = conductor()
        .args(["beats", "--mic", "no-such-microphone", "--duration", "1"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no input device named \"no-such-microphone\""),
        "{stderr}"
    );
    let out = conductor().arg("beats").output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_file_without_beats_is_conducted_on_its_tracked_beats_and_measured_against_them() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wav = dir.path().join("piece.wav");
    // 12 s of the three-four piece; no beats.json beside it.
    let truth: Vec<f64> = write_piece(&wav)
        .into_iter()
        .filter(|b| *b < 12.0)
        .collect();
    let record = dir.path().join("run");
    let stderr = succeeds(
        conductor()
            .arg("conduct")
            .arg(&wav)
            .args(["--duration", "12", "--record"])
            .arg(&record),
    );
    assert!(stderr.contains("against the tracked beats"), "{stderr}");
    let report = conductor_tests::read_json(&record.join("report.json"));
    assert_eq!(report["beats_reference"], "tracked");
    let tracked: Vec<f64> = report["tracked_beats"]["beats"]
        .as_array()
        .expect("tracked beats")
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .filter(|b| *b < 12.0)
        .collect();
    let found = align_ictus(&tracked, 12.0, &truth);
    assert!(found.f_measure >= 0.95, "tracked: {found:?}");
    // The robot's ictus land on the tracked beats, one stroke per beat. (Recall is not held:
    // the recording runs on through the soft stop after --duration, whose beats have no stroke.)
    let measured = &report["beats"]["measured"];
    assert!(
        measured["precision"].as_f64().expect("precision") >= 0.8,
        "{measured}"
    );
    let ratio = measured["tempo_ratio"].as_f64().expect("tempo ratio");
    assert!((0.9..=1.1).contains(&ratio), "{measured}");
}
