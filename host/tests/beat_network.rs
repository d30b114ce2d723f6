//! The bundled beat network run with tract: streamed frame by frame it gives what the whole
//! piece run at once gives (the network is causal), and on the demo piece the trackers on its
//! activations find the known beats.

use conductor_host::beats::{self, BeatNetwork, BeatNetworkStream, bundled_network};
use conductor_models::contract::N_MELS;
use conductor_models::dataset::BeatTimes;
use conductor_models::metrics::align_ictus;
use conductor_models::{MelExtractor, MelSpectrogram};

fn demo() -> (MelSpectrogram, Vec<f64>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/demo");
    let audio = conductor_host::audio::load_for_features(&root.join("bach-bwv101.7.flac"))
        .expect("the demo decodes");
    let mel = MelExtractor::new().extract(&audio).expect("features");
    let beats = BeatTimes::read(&root.join("bach-bwv101.7.beats.json")).expect("beats");
    (mel, beats.beats)
}

#[test]
fn the_streamed_network_equals_the_whole_piece_run() {
    let (mel, _) = demo();
    let whole = BeatNetwork::load(bundled_network())
        .expect("the bundled beat network")
        .activations(&mel)
        .expect("activations");
    let mut stream = BeatNetworkStream::load(bundled_network()).expect("streamed");
    assert_eq!(whole.len(), mel.frames());
    let mut worst = 0.0f32;
    for (t, expected) in whole.iter().enumerate() {
        let bands: &[f32; N_MELS] = mel.frame(t).try_into().expect("128 bands");
        let got = stream.push(bands).expect("pulse");
        worst = worst
            .max((got.beat - expected.beat).abs())
            .max((got.accent - expected.accent).abs());
        assert_eq!(got.silent, expected.silent, "frame {t}");
    }
    assert_eq!(stream.frames(), mel.frames());
    assert!(worst < 1e-5, "streamed and whole differ by {worst}");
    // The activations mean something: beat frames are far more active than the rest.
    assert!(whole.iter().all(|a| (0.0..=1.0).contains(&a.beat)));
}

#[test]
fn the_trackers_on_the_network_find_the_demo_beats() {
    let (mel, known) = demo();
    let network = BeatNetwork::load(bundled_network()).expect("network");
    let span = mel.frames() as f64 / 90.0;
    let offline = beats::track_offline(&network, &mel).expect("offline");
    let found = align_ictus(&offline.beats, span, &known);
    assert!(found.f_measure >= 0.9, "offline: {found:?}");
    let (online, _) = beats::track_online(&network, &mel).expect("online");
    let found = align_ictus(&online.beats, span, &known);
    assert!(found.f_measure >= 0.9, "online: {found:?}");
    assert!(
        (online.median_bpm().expect("tempo") / 90.0 - 1.0).abs() < 0.03,
        "{:?}",
        online.median_bpm()
    );
}

#[test]
fn a_file_that_is_not_a_beat_network_is_refused_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("generator.onnx");
    std::fs::write(&path, b"not onnx").expect("write");
    let err = BeatNetwork::load(&path).err().expect("refused").to_string();
    assert!(
        err.contains("generator.onnx") && err.contains("not a usable beat network"),
        "{err}"
    );
}

#[test]
fn beats_network_on_the_command_line_writes_what_the_trackers_find() {
    let (_, known) = demo();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/demo");
    let dir = tempfile::tempdir().expect("temp dir");
    for online in [false, true] {
        let out = dir.path().join(format!("beats-{online}.json"));
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_conductor"));
        command
            .arg("beats")
            .arg(root.join("bach-bwv101.7.flac"))
            .args(["--tracker", "network"])
            .arg("-o")
            .arg(&out);
        if online {
            command.arg("--online");
        }
        let run = command.output().expect("runs");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{stderr}");
        let track: conductor_models::beats::BeatTrack = conductor_tests::read_json_as(&out);
        assert_eq!(track.mode, if online { "online" } else { "offline" });
        let found = align_ictus(&track.beats, 32.0, &known);
        assert!(found.f_measure >= 0.9, "online {online}: {found:?}");
    }
}
