//! The music played while conducting, through a real sound stack without hardware: a PulseAudio
//! server of the test's own with a null sink, reached by cpal through ALSA's pulse plugin. What
//! the sink's monitor records is the demo at its own speed, the loop follows the device's clock
//! and the robot stays on the beat; when the sound server dies mid-run, the run goes on by the
//! wall clock and says so.

use std::path::Path;
use std::process::{Child, Command, Output};
use std::sync::Mutex;
use std::time::Duration;

use conductor_tests::{SoundServer, conductor_binary};

/// The runs take turns: each is a real-time run on a machine of two cores.
static REAL_TIME: Mutex<()> = Mutex::new(());

/// Envelope frames, samples at 22 050 Hz (5 ms).
const HOP: usize = 110;

fn report(dir: &Path) -> serde_json::Value {
    conductor_tests::read_json(&dir.join("report.json"))
}

fn conduct(server: &SoundServer, dir: &Path) -> Command {
    let mut command = server.command(conductor_binary());
    command
        .args(["conduct", "--output", "alsa:pulse", "--record"])
        .arg(dir);
    command
}

fn succeeded(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    stderr
}

/// Ends a recorder as Ctrl-C would, so that it finishes its file (killed if it does not end
/// within 5 s, or if there is no `kill` to send the signal).
fn interrupt(mut child: Child) {
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .is_ok_and(|s| s.success());
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while sent && std::time::Instant::now() < deadline {
        if child.try_wait().is_ok_and(|status| status.is_some()) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// RMS of each [`HOP`] of samples.
fn envelope(samples: &[f32]) -> Vec<f64> {
    samples
        .chunks_exact(HOP)
        .map(|c| (c.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / HOP as f64).sqrt())
        .collect()
}

/// Where `segment` lies in `signal`, s (correlation of their centred envelopes, refined between
/// frames).
fn lag_s(segment: &[f64], signal: &[f64]) -> f64 {
    let centred = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| x - mean).collect::<Vec<_>>()
    };
    let s = centred(segment);
    let r = centred(signal);
    let scores: Vec<f64> = (0..=r.len().saturating_sub(s.len()))
        .map(|lag| s.iter().zip(&r[lag..]).map(|(a, b)| a * b).sum())
        .collect();
    let best = (0..scores.len())
        .max_by(|a, b| scores[*a].total_cmp(&scores[*b]))
        .expect("scores");
    let shift = if best > 0 && best + 1 < scores.len() {
        let (a, b, c) = (scores[best - 1], scores[best], scores[best + 1]);
        let curvature = a - 2.0 * b + c;
        if curvature < 0.0 {
            0.5 * (a - c) / curvature
        } else {
            0.0
        }
    } else {
        0.0
    };
    (best as f64 + shift) * HOP as f64 / 22_050.0
}

#[test]
fn the_music_plays_at_its_own_speed_and_the_robot_strikes_with_it() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(server) = SoundServer::start("playback") else {
        return;
    };
    let work = tempfile::tempdir().expect("temp");
    let heard = work.path().join("heard.wav");
    let recorder = server
        .command("parecord")
        .args([
            "--device=stage.monitor",
            "--rate=22050",
            "--channels=1",
            "--file-format=wav",
        ])
        .arg(&heard)
        .spawn()
        .expect("parecord");
    let dir = work.path().join("run");
    let out = conduct(&server, &dir).output().expect("runs");
    interrupt(recorder);
    let stderr = succeeded(&out);
    assert!(stderr.contains("music played on"), "{stderr}");

    let report = report(&dir);
    let playback = &report["playback"];
    assert!(playback["device"].is_string(), "{playback}");
    assert_eq!(playback["played_to_end"], true, "{playback}");
    assert_eq!(playback["failed"], false, "{playback}");
    let latency = playback["latency_s"].as_f64().expect("latency");
    assert!((0.0..0.5).contains(&latency), "{playback}");
    // The loop follows the device's clock, and the robot is on the beat of what it plays.
    let measured = &report["beats"]["measured"];
    assert!(
        measured["f_measure"].as_f64().expect("F") >= 0.9,
        "{measured}"
    );
    let ratio = measured["tempo_ratio"].as_f64().expect("ratio");
    assert!((0.95..=1.05).contains(&ratio), "{measured}");
    assert!(
        measured["median_offset_s"]
            .as_f64()
            .is_some_and(|o| o.abs() <= 0.04),
        "{measured}"
    );

    // What the sink played is the demo, at its own speed: the music at 2–12 s and at 18–28 s
    // lies equally far into the recording (within 20 ms), so nothing was dropped or stretched.
    let (demo, _) = conductor_host::audio::demo::demo().expect("the demo");
    let recorded = conductor_host::audio::load_for_features(&heard).expect("the recording");
    let (source, signal) = (envelope(&demo), envelope(&recorded));
    let frame = |t: f64| (t * 22_050.0 / HOP as f64) as usize;
    let early = lag_s(&source[frame(2.0)..frame(12.0)], &signal) - 2.0;
    let late = lag_s(&source[frame(18.0)..frame(28.0)], &signal) - 18.0;
    eprintln!(
        "the music starts {early:.3} s into the recording, {late:.3} s by its second half; output latency {latency:.3} s, {} underruns; robot {measured}",
        playback["underruns"]
    );
    assert!(early > 0.0, "the music starts {early} s into the recording");
    assert!(
        (late - early).abs() <= 0.02,
        "the music drifted {} ms over 16 s",
        (late - early) * 1e3
    );
}

#[test]
fn a_sound_server_that_dies_mid_run_leaves_the_robot_conducting_by_the_wall_clock() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(server) = SoundServer::start("playback fault") else {
        return;
    };
    let work = tempfile::tempdir().expect("temp");
    let dir = work.path().join("run");
    let child = conduct(&server, &dir)
        .args(["--duration", "20"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    std::thread::sleep(Duration::from_secs(10));
    server.kill();
    let out = child.wait_with_output().expect("ends");
    let stderr = succeeded(&out);
    assert!(stderr.contains("the device failed"), "{stderr}");
    let report = report(&dir);
    eprintln!("playback after the kill: {}", report["playback"]);
    assert_eq!(report["playback"]["failed"], true, "{}", report["playback"]);
    // Its errors are not a core's worth of spinning: at most one per 10 ms of the 10 s left.
    let errors = report["playback"]["device_errors"]
        .as_u64()
        .expect("errors");
    assert!(errors < 5_000, "{errors} device errors");
    assert_eq!(report["outcome"]["stop"]["kind"], "duration");
    assert_eq!(report["outcome"]["torque_off"], true);
    // The loop ran on past the kill at 10 s: 20 s of music at 100 Hz is 2000 cycles, and a
    // debug build on two cores misses some.
    let cycles = report["outcome"]["counters"]["cycles"]
        .as_u64()
        .expect("cycles");
    assert!(cycles > 1500, "{cycles} cycles");
}

#[test]
fn conduct_from_the_sound_server_s_monitor_strikes_on_the_beats_it_hears() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(server) = SoundServer::start("microphone") else {
        return;
    };
    let work = tempfile::tempdir().expect("temp");
    let demo = conductor_tests::workspace_root().join("models/demo/bach-bwv101.7.flac");
    let decoded = conductor_host::audio::load_for_features(&demo).expect("the demo");
    let wav = work.path().join("demo.wav");
    conductor_tests::write_wav_i16(&wav, &decoded, 1, 22_050).expect("wav");
    let dir = work.path().join("run");
    // The monitor of the sink the demo is played into is the microphone.
    let child = server
        .command(conductor_binary())
        .env("PULSE_SOURCE", "stage.monitor")
        .args([
            "conduct",
            "--mic",
            "alsa:pulse",
            "--duration",
            "28",
            "--record",
        ])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    std::thread::sleep(Duration::from_secs(1));
    let played = server
        .command("paplay")
        .arg("--device=stage")
        .arg(&wav)
        .status()
        .expect("paplay");
    assert!(played.success());
    let out = child.wait_with_output().expect("ends");
    succeeded(&out);
    let report = report(&dir);
    assert_eq!(
        report["outcome"]["stop"]["kind"], "duration",
        "{}",
        report["outcome"]
    );
    // Captured in real time: nothing lost, every sample a number.
    assert_eq!(report["input_overrun_samples"], 0);
    assert_eq!(report["input_non_finite_samples"], 0);
    // The live lock strikes on the beats the causal tracker predicted (the report's reference,
    // with no file to know them): one stroke per beat, on time.
    assert_eq!(report["beats_reference"], "tracked");
    let tracked = report["tracked_beats"]["beats"].as_array().expect("beats");
    assert!(tracked.len() >= 18, "{} beats heard", tracked.len());
    let measured = &report["beats"]["measured"];
    eprintln!("{} beats heard; robot {measured}", tracked.len());
    assert!(
        measured["f_measure"].as_f64().expect("F") >= 0.85,
        "{measured}"
    );
    let ratio = measured["tempo_ratio"].as_f64().expect("ratio");
    assert!((0.95..=1.05).contains(&ratio), "{measured}");
}
