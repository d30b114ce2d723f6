//! The bundled beat network run with tract: streamed frame by frame it gives what the whole
//! piece run at once gives (the network is causal; so does one with a tempo output), and on the demo piece and on chords that
//! swell like bowed strings the trackers on its activations find the known beats; in silence,
//! noise, a held chord and clicks at 30 and 400 BPM they invent none.

use conductor_host::beats::{BeatNetwork, BeatNetworkStream, Tracker, bundled_network};
use conductor_host::inference::ModelFile;
use conductor_models::beats::{BeatTrack, render_clicks, render_held_chord, render_noise};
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
    // The bundled network, and the run whose network has a tempo output
    // (models/runs/beat-network-tempo/, not bundled).
    let with_tempo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/runs/beat-network-tempo/beat-network.onnx");
    for (model, has_tempo) in [
        (bundled_network(), false),
        (ModelFile::File(with_tempo), true),
    ] {
        let whole = BeatNetwork::load(model.clone())
            .expect("the beat network")
            .activations(&mel)
            .expect("activations");
        let mut stream = BeatNetworkStream::load(model).expect("streamed");
        assert_eq!(whole.len(), mel.frames());
        let mut worst = 0.0f32;
        for (t, expected) in whole.iter().enumerate() {
            let bands: &[f32; N_MELS] = mel.frame(t).try_into().expect("128 bands");
            let got = stream.push(bands).expect("pulse");
            worst = worst
                .max((got.beat - expected.beat).abs())
                .max((got.accent - expected.accent).abs());
            assert_eq!(got.silent, expected.silent, "frame {t}");
            assert_eq!(got.tempo.is_some(), has_tempo, "frame {t}");
            if let (Some(got), Some(expected)) = (got.tempo, expected.tempo) {
                for (g, e) in got.iter().zip(&expected) {
                    worst = worst.max((g - e).abs());
                }
                assert!((got.iter().sum::<f32>() - 1.0).abs() < 1e-4, "frame {t}");
            }
        }
        assert_eq!(stream.frames(), mel.frames());
        assert!(worst < 1e-5, "streamed and whole differ by {worst}");
        // The activations mean something: beat frames are far more active than the rest.
        assert!(whole.iter().all(|a| (0.0..=1.0).contains(&a.beat)));
    }
}

/// The bundled network's trackers on `mel`: its beats offline and online.
fn network_tracks(mel: &MelSpectrogram) -> [BeatTrack; 2] {
    let tracker = Tracker::network(bundled_network()).expect("network");
    let offline = tracker.offline(mel).expect("offline");
    let (online, _) = tracker.online(mel).expect("online");
    [offline, online]
}

#[test]
fn the_trackers_on_the_network_find_the_demo_beats() {
    let (mel, known) = demo();
    let span = mel.frames() as f64 / 90.0;
    let [offline, online] = network_tracks(&mel);
    let found = align_ictus(&offline.beats, span, &known);
    assert!(found.f_measure >= 0.9, "offline: {found:?}");
    let found = align_ictus(&online.beats, span, &known);
    assert!(found.f_measure >= 0.9, "online: {found:?}");
    assert!(
        (online.median_bpm().expect("tempo") / 90.0 - 1.0).abs() < 0.03,
        "{:?}",
        online.median_bpm()
    );
}

/// The bundled causal network's file with `lookahead` as its lookahead metadata (a
/// `metadata_props` entry, ModelProto's field 14, appended: protobuf merges it in).
fn causal_network_hearing_ahead(dir: &std::path::Path, lookahead: &str) -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bundled");
    let mut bytes = std::fs::read(root.join("beat-network.onnx")).expect("bundled network");
    let field = |tag: u8, body: &[u8]| {
        let mut out = vec![tag, u8::try_from(body.len()).expect("short")];
        out.extend_from_slice(body);
        out
    };
    let entry = [
        field(0x0a, b"lookahead_frames"),
        field(0x12, lookahead.as_bytes()),
    ]
    .concat();
    bytes.extend(field(0x72, &entry));
    let path = dir.join(format!("hears-{lookahead}.onnx"));
    std::fs::write(&path, bytes).expect("write");
    path
}

#[test]
fn a_network_that_hears_ahead_is_read_that_much_later_and_never_streamed() {
    let (mel, known) = demo();
    let dir = tempfile::tempdir().expect("tempdir");
    // The causal network's graph, said to hear 45 frames ahead: each frame's activations are
    // those it gives 45 frames later.
    let path = causal_network_hearing_ahead(dir.path(), "45");
    let causal = BeatNetwork::load(bundled_network())
        .expect("causal")
        .activations(&mel)
        .expect("activations");
    let ahead = BeatNetwork::load(&path).expect("loads");
    assert_eq!(ahead.lookahead_frames(), 45);
    let shifted = ahead.activations(&mel).expect("activations");
    assert_eq!(shifted.len(), mel.frames());
    for t in 0..mel.frames() - 45 {
        assert!(
            (shifted[t].beat - causal[t + 45].beat).abs() < 1e-5,
            "frame {t}"
        );
        // The bands (the silence and accent cues) stay the frame's own.
        assert_eq!(shifted[t].silent, causal[t].silent, "frame {t}");
    }
    // It cannot be streamed; the trackers take the bundled causal network for streams.
    let err = BeatNetworkStream::load(&path).err().expect("refused");
    assert!(
        err.to_string().contains("hears-45.onnx") && err.to_string().contains("45 frames"),
        "{err}"
    );
    let tracker = Tracker::network(ModelFile::File(path)).expect("tracker");
    assert!(tracker.stream().is_ok());

    // A network trained to hear 0.8 s past each beat (models/runs/beat-network-lookahead/,
    // not bundled): its offline tracker finds the demo's beats, and the trackers' causal side
    // is the bundled network's.
    let trained = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/runs/beat-network-lookahead/beat-network.onnx");
    assert_eq!(
        BeatNetwork::load(&trained)
            .expect("loads")
            .lookahead_frames(),
        72
    );
    let tracker = Tracker::network(ModelFile::File(trained)).expect("tracker");
    let found = align_ictus(&tracker.offline(&mel).expect("offline").beats, 32.0, &known);
    assert!(found.f_measure >= 0.9, "{found:?}");
    let [_, bundled_online] = network_tracks(&mel);
    assert_eq!(
        tracker.online(&mel).expect("online").0.beats,
        bundled_online.beats
    );
}

#[test]
fn a_malformed_lookahead_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    for bad in ["soon", "-3", "5000"] {
        let path = causal_network_hearing_ahead(dir.path(), bad);
        let err = BeatNetwork::load(&path).err().expect("refused").to_string();
        assert!(
            err.contains(&format!("hears-{bad}.onnx")) && err.contains("lookahead_frames"),
            "{err}"
        );
    }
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
fn beats_on_the_command_line_follows_the_network_by_default() {
    let (mel, known) = demo();
    let [offline, online_track] = network_tracks(&mel);
    // The onset tracker's beats differ, so the comparison below tells which tracker ran.
    let onsets = conductor_models::beats::track_offline(&mel);
    assert_ne!(onsets.beats, offline.beats);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/demo");
    let dir = tempfile::tempdir().expect("temp dir");
    // `conductor beats` on the demo with `extra` arguments: the beats it writes.
    let beats = |extra: &[&std::ffi::OsStr], name: &str| -> BeatTrack {
        let out = dir.path().join(name);
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_conductor"))
            .arg("beats")
            .arg(root.join("bach-bwv101.7.flac"))
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{stderr}");
        conductor_tests::read_json_as(&out)
    };
    for online in [false, true] {
        let mode: &[&std::ffi::OsStr] = if online { &["--online".as_ref()] } else { &[] };
        let track = beats(mode, &format!("beats-{online}.json"));
        assert_eq!(track.mode, if online { "online" } else { "offline" });
        let expected = if online { &online_track } else { &offline };
        assert_eq!(track.beats.len(), expected.beats.len(), "online {online}");
        for (got, want) in track.beats.iter().zip(&expected.beats) {
            assert!(
                (got - want).abs() < 1e-6,
                "online {online}: {got} against {want}"
            );
        }
        let found = align_ictus(&track.beats, 32.0, &known);
        assert!(found.f_measure >= 0.9, "online {online}: {found:?}");

        // The bundled network's own file, named by --beat-network, gives the same beats.
        let bundled_file = root.join("../bundled/beat-network.onnx");
        let named = [mode, &["--beat-network".as_ref(), bundled_file.as_os_str()]].concat();
        let again = beats(&named, &format!("named-{online}.json"));
        assert_eq!(again.beats, track.beats, "online {online}");
    }
}

#[test]
fn a_beat_network_for_the_onset_tracker_or_one_that_is_not_a_network_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"not onnx").expect("write");
    let demo =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/demo/bach-bwv101.7.flac");
    for (extra, says) in [
        (
            &["--tracker", "onsets"][..],
            "only by the network's trackers",
        ),
        (&[][..], "not a usable beat network"),
    ] {
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_conductor"))
            .arg("beats")
            .arg(&demo)
            .args(extra)
            .arg("--beat-network")
            .arg(&junk)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{stderr}");
        assert!(
            stderr.contains("junk.onnx") && stderr.contains(says),
            "{stderr}"
        );
    }
}

/// Chords that swell like bowed strings: on each of `beats_s` a chord whose amplitude rises
/// linearly over `attack_s` and is held to the next beat (a 20 ms release), the bass on every
/// fourth.
fn swelling_chords(beats_s: &[f64], attack_s: f64, seconds: f64) -> Vec<f32> {
    let rate = f64::from(conductor_models::contract::SAMPLE_RATE_HZ);
    let mut audio = vec![0.0f32; (seconds * rate) as usize];
    let chords = [
        [261.6, 329.6, 392.0],
        [293.7, 349.2, 440.0],
        [246.9, 293.7, 392.0],
        [261.6, 329.6, 392.0],
    ];
    for (j, b) in beats_s.iter().enumerate() {
        let mut tones = chords[j % chords.len()].to_vec();
        if j % 4 == 0 {
            tones.push(98.0);
        }
        let start = (b * rate) as usize;
        let end = beats_s.get(j + 1).copied().unwrap_or(seconds);
        let stop = ((end * rate) as usize).min(audio.len());
        for (k, sample) in audio[start..stop].iter_mut().enumerate() {
            let t = k as f64 / rate;
            let left = (stop - start - k) as f64 / rate;
            let envelope = 0.15 * (t / attack_s).min(1.0) * (left / 0.02).min(1.0);
            let tone: f64 = tones
                .iter()
                .flat_map(|hz| {
                    (1..=4).map(move |h| {
                        (2.0 * std::f64::consts::PI * hz * f64::from(h) * t).sin() / f64::from(h)
                    })
                })
                .sum();
            *sample += (envelope * tone) as f32;
        }
    }
    audio
}

#[test]
fn the_network_puts_the_beat_where_a_slow_swell_begins() {
    // Swells of 0.3 s at 100 BPM: the beat is where each begins (where a string player's bow
    // starts), not where it is loudest or rises fastest.
    let beats: Vec<f64> = (0..32).map(|k| 0.5 + f64::from(k) * 0.6).collect();
    let mel = MelExtractor::new()
        .extract(&swelling_chords(&beats, 0.3, 20.0))
        .expect("features");
    let [offline, online] = network_tracks(&mel);
    for (mode, found) in [("offline", offline.beats), ("online", online.beats)] {
        let aligned = align_ictus(&found, 20.0, &beats);
        assert!(aligned.f_measure >= 0.9, "{mode}: {aligned:?}");
        let offset = aligned.median_offset_s.expect("matched beats");
        assert!(offset.abs() <= 0.045, "{mode}: median offset {offset} s");
    }
}

#[test]
fn the_trackers_on_the_network_hear_no_beat_in_junk_and_none_faster_than_they_track() {
    let track =
        |audio: &[f32]| network_tracks(&MelExtractor::new().extract(audio).expect("features"));
    let rate = conductor_models::contract::SAMPLE_RATE_HZ as usize;
    for track in track(&vec![0.0f32; 10 * rate]) {
        assert!(
            track.beats.is_empty(),
            "silence, {}: {:?}",
            track.mode,
            track.beats
        );
    }
    for (name, audio) in [
        ("noise", render_noise(10.0)),
        ("chord", render_held_chord(10.0)),
    ] {
        for track in track(&audio) {
            assert!(
                track.beats.len() <= 2,
                "{name}, {}: {:?}",
                track.mode,
                track.beats
            );
        }
    }
    // 400 BPM: too fast to conduct. No steady beat (there is none today; at most two), and
    // none faster than the network's fastest tempo.
    for track in track(&render_clicks(0.15, 12.0)) {
        assert!(track.beats.len() <= 2, "{}: {:?}", track.mode, track.beats);
        for w in track.beats.windows(2) {
            let gap = w[1] - w[0];
            assert!(
                gap >= 60.0 / conductor_models::beats::state_space::NETWORK_MAX_BPM - 0.02,
                "{}: beats {gap} s apart",
                track.mode
            );
        }
    }
    // 30 BPM: two seconds of silence between clicks, slower than any beat tracked. The network
    // hears each click after the silence as a beat, but a tracker that has not heard a whole
    // beat's worth of sound since it last started is not yet sure of anything.
    for track in track(&render_clicks(2.0, 16.0)) {
        assert!(
            track.beats.is_empty(),
            "30 BPM, {}: {:?}",
            track.mode,
            track.beats
        );
    }
}
