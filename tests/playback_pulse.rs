//! The music played while conducting, through a real sound stack without hardware: a PulseAudio
//! server of the test's own with a null sink, reached by cpal through ALSA's pulse plugin. What
//! the sink's monitor records is the demo at its own speed, the loop follows the device's clock
//! and the robot's strokes stay with the sound the sink played, on one wall clock, for the whole
//! piece; when the sound server dies mid-run, the run goes on by the wall clock and says so.
//! The server's monitor is a microphone for `conduct --mic`; and a pipe source the test writes
//! into is a microphone that misbehaves (faster or slower than real time, samples that are not
//! numbers): the run stops softly and says what the device did.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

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

/// The sink's monitor as the test hears it: `parec` writes raw samples to a pipe the test reads,
/// noting when they arrive on the system clock.
struct MonitorCapture {
    recorder: Child,
    reader: JoinHandle<(Vec<f32>, f64)>,
}

/// The system clock, s since the Unix epoch.
fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
}

impl MonitorCapture {
    fn start(server: &SoundServer) -> Self {
        let mut recorder = server
            .command("parec")
            .args([
                "--device=stage.monitor",
                "--rate=22050",
                "--channels=1",
                "--format=float32le",
                "--raw",
                "--latency-msec=10",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .expect("parec");
        let mut pipe = recorder.stdout.take().expect("parec's output");
        let reader = std::thread::spawn(move || {
            let (mut bytes, mut buffer) = (Vec::new(), [0u8; 4096]);
            // A sample cannot arrive before it was heard: the earliest start that every read
            // allows (arrival less the samples so far) is the first sample's time, within the
            // monitor's 10 ms of latency.
            let mut first_s = f64::INFINITY;
            while let Ok(n @ 1..) = pipe.read(&mut buffer) {
                let now_s = unix_now_s();
                bytes.extend_from_slice(&buffer[..n]);
                first_s = first_s.min(now_s - (bytes.len() / 4) as f64 / 22_050.0);
            }
            let samples = bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            (samples, first_s)
        });
        Self { recorder, reader }
    }

    /// Stops it: the samples heard and the system time of the first, s since the epoch.
    fn finish(self) -> (Vec<f32>, f64) {
        interrupt(self.recorder);
        self.reader.join().expect("the reader")
    }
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
    let monitor = MonitorCapture::start(&server);
    let dir = work.path().join("run");
    let out = conduct(&server, &dir).output().expect("runs");
    let (recorded, recording_start_unix_s) = monitor.finish();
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

    // What the sink played is the demo, at its own speed: each 8 s of the music lies equally
    // far into the recording (within 20 ms), so nothing was dropped or stretched.
    let (demo, _) = conductor_host::audio::demo::demo().expect("the demo");
    let (source, signal) = (envelope(&demo), envelope(&recorded));
    let frame = |t: f64| (t * 22_050.0 / HOP as f64) as usize;
    let music_s = demo.len() as f64 / 22_050.0;
    // (music time, how far into the recording the music's time 0 lies), s.
    let placed: Vec<(f64, f64)> = (0..)
        .map(|k| 2.0 + 4.0 * f64::from(k))
        .take_while(|t| t + 8.0 <= music_s)
        .map(|t| {
            (
                t + 4.0,
                lag_s(&source[frame(t)..frame(t + 8.0)], &signal) - t,
            )
        })
        .collect();
    let (early, late) = (placed[0].1, placed[placed.len() - 1].1);
    eprintln!(
        "the music starts {early:.3} s into the recording, {late:.3} s by its end; output latency {latency:.3} s, {} underruns; robot {measured}",
        playback["underruns"]
    );
    assert!(early > 0.0, "the music starts {early} s into the recording");
    for &(t, at) in &placed {
        assert!(
            (at - early).abs() <= 0.02,
            "the music drifted {:.0} ms by {t:.0} s",
            (at - early) * 1e3
        );
    }

    // And the robot strikes with the sound the audience heard, on one clock: each ictus of its
    // measured hand against the wall time its beat came out of the sink, from the first beats
    // to the last within 20 ms (the goal), and near the beat throughout.
    let beats: Vec<f64> = serde_json::from_value(
        conductor_tests::read_json(&dir.join("beats.json"))["beats"].clone(),
    )
    .expect("beats");
    let started_unix_s = report["started_unix_s"].as_f64().expect("started_unix_s");
    let ictus = &report["robot_ictus"];
    let as_vec = |key: &str| -> Vec<f64> {
        serde_json::from_value(ictus[key].clone()).unwrap_or_else(|e| panic!("{key}: {e}"))
    };
    let heard_unix_s = |m: f64| {
        let at = placed
            .iter()
            .min_by(|a, b| (a.0 - m).abs().total_cmp(&(b.0 - m).abs()))
            .expect("placed")
            .1;
        recording_start_unix_s + at + m
    };
    // (beat, ictus − the beat's sound), s, for beats struck within a third of their interval.
    let offsets: Vec<(f64, f64)> = as_vec("audio_s")
        .iter()
        .zip(as_vec("wall_s"))
        .filter_map(|(&audio_s, wall_s)| {
            let beat = *beats
                .iter()
                .min_by(|a, b| (*a - audio_s).abs().total_cmp(&(*b - audio_s).abs()))?;
            ((beat - audio_s).abs() <= 0.22)
                .then(|| (beat, started_unix_s + wall_s - heard_unix_s(beat)))
        })
        .collect();
    assert!(
        offsets.len() as f64 >= 0.8 * beats.len() as f64,
        "{} of {} beats struck",
        offsets.len(),
        beats.len()
    );
    let median = |part: &[(f64, f64)]| {
        let mut v: Vec<f64> = part.iter().map(|o| o.1).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let third = offsets.len() / 3;
    let (first, last) = (
        median(&offsets[..third]),
        median(&offsets[offsets.len() - third..]),
    );
    let all = median(&offsets);
    eprintln!(
        "robot ictus − sound of its beat: median {:.1} ms; first third {:.1} ms, last third {:.1} ms",
        all * 1e3,
        first * 1e3,
        last * 1e3
    );
    assert!(
        (last - first).abs() <= 0.02,
        "the robot drifted {:.0} ms against the sound over the piece",
        (last - first) * 1e3
    );
    assert!(
        all.abs() <= 0.07,
        "the robot strikes {:.0} ms off the sound of the beat",
        all * 1e3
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

/// Writes `samples` into the pipe source's FIFO in 10 ms blocks at `speed` × real time, on a
/// thread of its own, until they run out or the server goes away.
fn feed(fifo: &Path, samples: Vec<f32>, speed: f64) {
    let fifo = fifo.to_path_buf();
    std::thread::spawn(move || {
        use std::io::Write as _;
        let Ok(mut pipe) = std::fs::OpenOptions::new().write(true).open(&fifo) else {
            return;
        };
        let started = std::time::Instant::now();
        for (k, block) in samples.chunks(220).enumerate() {
            let due = Duration::from_secs_f64(k as f64 * 0.01 / speed);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
            let bytes: Vec<u8> = block.iter().flat_map(|v| v.to_le_bytes()).collect();
            if pipe.write_all(&bytes).is_err() {
                return;
            }
        }
    });
}

/// `conductor ARGS` with the pipe source fed with `samples` at `speed` × real time as its
/// microphone (`alsa:pulse`), and `dir` for it to record into: its output (`None` without a
/// sound server to run it on).
fn run_on_pipe(
    test: &str,
    samples: Vec<f32>,
    speed: f64,
    args: &[&str],
    dir: &Path,
) -> Option<Output> {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let server = SoundServer::start(test)?;
    let fifo = server.pipe_source("pipe");
    feed(&fifo, samples, speed);
    let out = server
        .command(conductor_binary())
        .env("PULSE_SOURCE", "pipe")
        .args(args)
        .arg(dir)
        .output()
        .expect("runs");
    Some(out)
}

/// `conduct --mic` on the pipe source fed with `samples` at `speed` × real time: its output and
/// report.
fn conduct_from_pipe(
    test: &str,
    samples: Vec<f32>,
    speed: f64,
) -> Option<(Output, serde_json::Value)> {
    let work = tempfile::tempdir().expect("temp");
    let dir = work.path().join("run");
    let args = [
        "conduct",
        "--mic",
        "alsa:pulse",
        "--duration",
        "20",
        "--record",
    ];
    let out = run_on_pipe(test, samples, speed, &args, &dir)?;
    Some((out, report(&dir)))
}

/// The demo at the features' rate.
fn demo_samples() -> Vec<f32> {
    conductor_host::audio::demo::demo().expect("the demo").0
}

/// The demo three times over: 33 s of feeding at 3× real time, so that a slow start of the
/// program under test (a debug build loading its model) still finds the device racing.
fn demo_thrice() -> Vec<f32> {
    demo_samples().repeat(3)
}

/// The run stopped softly because of its input device, and said so with every one of
/// `needles`; returns its control cycles.
fn assert_stopped_for_the_device(
    out: &Output,
    report: &serde_json::Value,
    needles: &[&str],
) -> u64 {
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{}", stderr.lines().last().unwrap_or_default());
    assert!(!out.status.success(), "{stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{needle:?} missing from:\n{stderr}"
        );
    }
    let outcome = &report["outcome"];
    assert_eq!(outcome["stop"]["kind"], "listening-failed", "{outcome}");
    assert_eq!(outcome["soft_stopped"], true, "{outcome}");
    assert_eq!(outcome["torque_off"], true, "{outcome}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    outcome["counters"]["cycles"].as_u64().expect("cycles")
}

#[test]
fn a_device_faster_than_real_time_stops_the_run_softly() {
    let Some((out, report)) = conduct_from_pipe("fast device", demo_thrice(), 3.0) else {
        return;
    };
    let cycles =
        assert_stopped_for_the_device(&out, &report, &["× real time", "not paced by a clock"]);
    // Said within seconds of the device settling, not after the music it raced through.
    assert!(cycles < 1_000, "{cycles} cycles before the stop");
}

#[test]
fn listen_to_a_device_faster_than_real_time_ends_with_the_reason_and_keeps_its_frames() {
    let work = tempfile::tempdir().expect("temp");
    let frames = work.path().join("frames.npy");
    let args = ["listen", "--mic", "alsa:pulse", "--record"];
    let Some(out) = run_on_pipe("listen, fast device", demo_thrice(), 3.0, &args, &frames) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("not paced by a clock"), "{stderr}");
    assert!(
        frames.exists(),
        "the frames heard were not written: {stderr}"
    );
}

#[test]
fn a_device_slower_than_real_time_stops_the_run_softly() {
    let Some((out, report)) = conduct_from_pipe("slow device", demo_samples(), 0.5) else {
        return;
    };
    assert_stopped_for_the_device(&out, &report, &["× real time", "falling behind the clock"]);
}

#[test]
fn a_device_that_gives_samples_that_are_not_numbers_stops_the_run_softly() {
    // A second of the demo, then nothing but NaN and infinities (a float device in the wrong
    // format): heard as silence, counted, and then the run stops.
    let mut samples = demo_samples();
    samples.truncate(22_050);
    samples.extend((0..22_050 * 10).map(|k| if k % 3 == 0 { f32::INFINITY } else { f32::NAN }));
    let Some((out, report)) = conduct_from_pipe("non-finite device", samples, 1.0) else {
        return;
    };
    assert_stopped_for_the_device(&out, &report, &["not numbers", "sample format"]);
    let bad = report["input_non_finite_samples"]
        .as_u64()
        .expect("counted");
    assert!(bad >= 22_050, "{bad} samples that are not numbers counted");
}

#[test]
fn a_microphone_whose_sound_server_dies_stops_the_run_softly() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(server) = SoundServer::start("microphone, server killed") else {
        return;
    };
    let fifo = server.pipe_source("pipe");
    feed(&fifo, demo_samples(), 1.0);
    let work = tempfile::tempdir().expect("temp");
    let dir = work.path().join("run");
    let stderr_path = work.path().join("stderr.txt");
    let mut child = server
        .command(conductor_binary())
        .env("PULSE_SOURCE", "pipe")
        .args([
            "conduct",
            "--mic",
            "alsa:pulse",
            "--duration",
            "20",
            "--record",
        ])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr_path).expect("stderr file"))
        .spawn()
        .expect("runs");
    std::thread::sleep(Duration::from_secs(6));
    server.kill();
    // It ends, rather than hang on the dead server (it did: stopping cpal's capture joined a
    // thread blocked in ALSA's pulse plugin).
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().expect("waits") {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!(
                "still running 60 s after the kill:\n{}",
                std::fs::read_to_string(&stderr_path).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = Output {
        status,
        stdout: Vec::new(),
        stderr: std::fs::read(&stderr_path).expect("stderr"),
    };
    let report = report(&dir);
    let needles = ["delivered nothing for", "sound server gone"];
    let cycles = assert_stopped_for_the_device(&out, &report, &needles);
    // It stopped at the kill, not at the end of the 20 s.
    assert!(cycles < 1_500, "{cycles} cycles");
}

#[test]
fn listen_to_the_sound_server_s_monitor_keeps_pace_with_the_music() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(server) = SoundServer::start("listen, monitor") else {
        return;
    };
    let work = tempfile::tempdir().expect("temp");
    let wav = work.path().join("demo.wav");
    conductor_tests::write_wav_i16(&wav, &demo_samples(), 1, 22_050).expect("wav");
    let frames_path = work.path().join("frames.npy");
    let started = std::time::Instant::now();
    let listener = server
        .command(conductor_binary())
        .env("PULSE_SOURCE", "stage.monitor")
        .args(["listen", "--mic", "alsa:pulse", "--record"])
        .arg(&frames_path)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(work.path().join("stderr.txt")).expect("stderr"))
        .spawn()
        .expect("runs");
    let player = server
        .command("paplay")
        .arg("--device=stage")
        .arg(&wav)
        .spawn()
        .expect("paplay");
    std::thread::sleep(Duration::from_secs(15));
    let heard_s = started.elapsed().as_secs_f64();
    interrupt(listener);
    interrupt(player);
    let stderr = std::fs::read_to_string(work.path().join("stderr.txt")).expect("stderr");
    let summary = stderr
        .lines()
        .rev()
        .find(|l| l.contains("frames;"))
        .unwrap_or_else(|| {
            panic!("no summary:\n{stderr}");
        });
    eprintln!("{summary}");
    // Captured in real time: no overrun, and no more keypoint frames than 30 a second of the
    // time it listened (an unpaced device gives thousands), though some (the model loads and
    // the network's lookahead take their seconds first: 375 frames in 15 s here).
    assert!(summary.ends_with("overruns 0"), "{summary}");
    let frames = conductor_models::npy::read_f32(&frames_path).expect("frames.npy");
    let count = frames.shape[0] as f64;
    assert!(
        count <= 30.0 * heard_s && count >= 100.0,
        "{count} frames in {heard_s:.1} s"
    );
}
