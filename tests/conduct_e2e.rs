//! The README's first command, end to end: `conductor conduct` with no arguments conducts the
//! bundled demo on the bundled robot in the simulator (the real serial driver on a
//! pseudo-terminal), and writes a recording and a page. Checked: the run ended on the music's
//! end with the torque off; the arm's measured motion follows the commanded one; the metrics
//! (beat alignment, limit hits, dropped frames, latency) are in the report; the arrays, the
//! MCAP log (its channels and JSON schemas), the beat plot; and the page, opened in headless
//! Chromium, draws frames of both views. And the same demo through the live path (played in
//! real time as a microphone would hear it), its strokes locked live to the predicted beats, on
//! the streamed beat network (the default) and on the onset tracker.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use conductor_models::npy;
use conductor_tests::{conductor_binary, read_json};

fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    [
        "chromium-headless-shell",
        "chromium",
        "chromium-browser",
        "google-chrome",
    ]
    .iter()
    .flat_map(|name| std::env::split_paths(&path).map(move |dir| dir.join(name)))
    .find(|p| p.is_file())
}

/// Opens `page#selftest` in headless Chromium and returns what the page says it drew. A browser
/// that exits without a page (it happens to headless Chromium on a loaded machine) is given a
/// second try; a page that ran and reported nothing, or garbage, fails at once.
fn page_selftest(browser: &Path, page: &Path) -> serde_json::Value {
    let url = format!("file://{}#selftest", page.display());
    let marker = "<pre id=\"selftest\">";
    let mut attempts = 0;
    let (dom, stderr) = loop {
        attempts += 1;
        let out = Command::new(browser)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--autoplay-policy=no-user-gesture-required",
                "--virtual-time-budget=8000",
                "--dump-dom",
                &url,
            ])
            .output()
            .expect("the browser runs");
        let dom = String::from_utf8_lossy(&out.stdout).into_owned();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        if dom.contains(marker) {
            break (dom, stderr);
        }
        assert!(
            attempts < 2 && dom.trim().is_empty(),
            "no self-test element in:\n{dom}\nthe browser said ({}):\n{stderr}",
            out.status
        );
        eprintln!(
            "the browser gave no page ({}), trying again:\n{stderr}",
            out.status
        );
    };
    let start = dom.find(marker).expect("checked above") + marker.len();
    let end = start + dom[start..].find("</pre>").expect("closed");
    serde_json::from_str(&dom[start..end]).unwrap_or_else(|e| {
        panic!(
            "the page did not finish its self-test ({e}): {:?}\n{stderr}",
            &dom[start..end]
        )
    })
}

/// A screenshot of the page, as headless Chromium renders it, shows the bundled robot's torso
/// (its slate grey, shaded, told apart from the black text and the blue figure). The PNG is
/// kept in the test's target folder (the README's picture is one of these).
fn page_screenshot_shows_the_robot(browser: &Path, page: &Path) {
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view.png");
    let _ = std::fs::remove_file(&shot);
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,900",
            // Without it the capture can come before the page's first full paint.
            "--run-all-compositor-stages-before-draw",
            "--virtual-time-budget=8000",
        ])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}#selftest", page.display()))
        .output()
        .expect("the browser runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let file =
        std::fs::File::open(&shot).unwrap_or_else(|e| panic!("no screenshot ({e}):\n{stderr}"));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().expect("a PNG");
    let mut pixels = vec![0; reader.output_buffer_size().expect("a size")];
    let frame = reader.next_frame(&mut pixels).expect("pixels");
    let channels = frame.color_type.samples();
    let torso = pixels[..frame.buffer_size()]
        .chunks_exact(channels)
        .filter(|p| {
            let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
            (20..110).contains(&r) && (r - g).abs() <= 3 && (2..=16).contains(&(b - r))
        })
        .count();
    eprintln!(
        "page screenshot: {} ({torso} pixels of the torso)",
        shot.display()
    );
    assert!(
        torso > 500,
        "the screenshot does not show the robot's torso ({torso} pixels)"
    );
}

/// The runs take turns: each is a real-time run of the control loop, the simulator and the
/// network on a machine of two cores.
static REAL_TIME: Mutex<()> = Mutex::new(());

/// The robot's ictus lands within 40 ms of the beat, median (the servo lag is led by 50 ms).
fn measured_offset_ok(measured: &serde_json::Value) -> bool {
    measured["median_offset_s"]
        .as_f64()
        .is_some_and(|o| o.abs() <= 0.04)
}

/// The recording's MCAP as Foxglove's own reader (the `mcap` Python package,
/// `tests/python/mcap_scene.py`) sees it: the 3D panel's frames, robot, figure, the beats and
/// the audio.
fn mcap_scene_is_the_robot(dir: &Path, cycles: u64) {
    let has_reader = Command::new("python3")
        .args(["-c", "import mcap, numpy"])
        .status()
        .is_ok_and(|s| s.success());
    if !has_reader {
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "CI=true and Python's mcap package is missing (.ci/run installs it)"
        );
        eprintln!("SKIPPED the MCAP scene check: no Python mcap package (pip install mcap)");
        return;
    }
    let script = conductor_tests::workspace_root().join("tests/python/mcap_scene.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(dir)
        .output()
        .expect("python3 runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let seen: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let schemas = &seen["schemas"];
    for (topic, schema) in [
        ("/tf", "foxglove.FrameTransforms"),
        ("/robot", "foxglove.SceneUpdate"),
        ("/figure", "foxglove.SceneUpdate"),
        ("/audio", "foxglove.RawAudio"),
        ("/log", "foxglove.Log"),
        ("/beats", "conductor.Beat"),
    ] {
        assert_eq!(schemas[topic], schema, "{seen}");
    }
    // Every frame hangs from the world; both robots' frames at 30 Hz (and the figure's once),
    // over the run's 10 ms cycles.
    assert_eq!(seen["orphan_frames"], serde_json::json!([]), "{seen}");
    let bodies = seen["bodies"].as_u64().expect("bodies");
    assert_eq!(seen["frames"].as_u64(), Some(1 + 2 * bodies + 1), "{seen}");
    let transforms = seen["topics"]["/tf"].as_f64().expect("/tf");
    let expected = 2.0 * cycles as f64 / 100.0 * 30.0;
    assert!(
        (transforms / expected - 1.0).abs() < 0.1,
        "{transforms} transform messages, {expected} expected"
    );
    // The measured robot drawn from its transforms stands where the recording's arrays put it.
    let compared = seen["measured_transforms_compared"]
        .as_f64()
        .expect("count");
    assert!(compared >= 0.45 * transforms, "{seen}");
    let worst = seen["worst_origin_difference_m"].as_f64().expect("m");
    assert!(worst < 1e-5, "body origins {worst} m from robot_points.npy");
    // Each body's shapes, locked to its frame, in both trees; the figure of 13 joints each
    // keypoint frame.
    assert_eq!(seen["robot_entities"].as_u64(), Some(2 * bodies), "{seen}");
    assert_eq!(seen["robot_frames_locked"], true);
    assert!(
        seen["robot_shapes"].as_u64().expect("shapes") > 2 * bodies,
        "{seen}"
    );
    assert_eq!(seen["topics"]["/figure"], 960);
    assert_eq!(seen["figure_joints"], serde_json::json!([13]));
    // Every beat of the file heard during the run, in order; the music as heard.
    assert_eq!(seen["beats"], seen["beats_heard"], "{seen}");
    assert_eq!(seen["beats_increasing"], true);
    assert_eq!(seen["audio_rates"], serde_json::json!([22050]));
    let (audio, heard) = (
        seen["audio_s"].as_f64().expect("s"),
        seen["audio_heard_s"].as_f64().expect("s"),
    );
    assert!(
        (audio - heard).abs() < 0.15,
        "{audio} s of audio, {heard} s heard"
    );
}

#[test]
fn conduct_with_no_arguments_conducts_the_demo_and_writes_a_recording_and_a_page() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let work = tempfile::tempdir().expect("temp");
    let out = Command::new(conductor_binary())
        .arg("conduct")
        .current_dir(work.path())
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let dir = work.path().join("conductor-recording");
    assert!(stderr.contains("view.html"), "{stderr}");

    let report = read_json(&dir.join("report.json"));
    // The default trackers follow the beat network.
    assert_eq!(report["config"]["sync"]["tracker"], "network");
    let outcome = &report["outcome"];
    assert_eq!(outcome["stop"]["kind"], "end-of-music", "{stderr}");
    assert_eq!(outcome["soft_stopped"], true);
    assert_eq!(outcome["torque_off"], true);
    let counters = &outcome["counters"];
    // 32 s of music at 100 Hz, plus the soft start and stop (3570 cycles on time), plus the
    // wait for the first frame locked to the beats (the demo's beats tracked and 16 s of motion
    // generated: 0.7–1 s here); a late cycle is not made up, so a loaded machine runs fewer.
    let cycles = counters["cycles"].as_u64().expect("cycles");
    assert!((2500..3900).contains(&cycles), "{cycles} cycles");
    assert_eq!(counters["frames"], 960);
    // The bundled model's frames are all good and the recorder keeps up: nothing is rejected
    // or dropped. The wire is clean; a read the cycle's deadline cut short (the simulator's
    // thread late on a loaded machine) is rare.
    for key in [
        "rejected_not_finite",
        "rejected_out_of_image",
        "rejected_jump",
    ] {
        assert_eq!(counters[key], 0, "{key}: {counters}");
    }
    for key in ["failed_reads", "partial_reads"] {
        let n = counters[key].as_u64().expect(key);
        assert!(n * 50 <= cycles, "{key}: {n} of {cycles} cycles");
    }
    assert_eq!(report["telemetry_dropped"], 0, "{report}");
    // A late cycle now and then, never a habit: this debug build on a shared machine runs
    // 1–6 % late (the release build 0.3–1.3 %, `conductor bench --conduct`).
    let overruns = counters["overruns"].as_u64().expect("overruns");
    assert!(
        overruns * 10 <= cycles,
        "{overruns} of {cycles} cycles late"
    );
    // The retargeter plans within the servos' speed and acceleration, so the limiter rarely
    // shapes the motion (measured: 10 cycles of 3 640, in the soft stop; 377 when the limiter
    // alone shaped it); the range only now and then.
    let limited = |key: &str| counters[key].as_u64().expect(key);
    assert!(limited("retarget_bounded_cycles") > 0, "{counters}");
    assert!(
        limited("motion_limited_cycles") * 20 <= cycles,
        "{counters}"
    );
    assert!(
        limited("position_limited_cycles") * 20 < cycles,
        "{counters}"
    );

    // The measured motion follows the commanded one: after the servo lag, the error is a
    // small part of the motion.
    let tracking = &report["tracking"];
    let lag = tracking["servo_lag_s"].as_f64().expect("lag");
    assert!((0.0..0.2).contains(&lag), "servo lag {lag} s");
    let (error, motion) = (
        tracking["rms_error_rad"].as_f64().expect("error"),
        tracking["rms_motion_rad"].as_f64().expect("motion"),
    );
    assert!(motion > 0.03, "the arm hardly moved: {motion} rad RMS");
    assert!(
        error < 0.35 * motion,
        "tracking error {error} for a motion of {motion}"
    );

    // Beat alignment of the keypoints and of the robot's measured hand, against the demo's
    // known beats: the strokes are locked to the tracked beats, one per beat (the streaming
    // network bundled before December 24 struck about twice per beat here alone, F 0.5), and
    // every stage keeps the ictus.
    let beats = &report["beats"];
    assert_eq!(beats["keypoints"]["beats"], 48);
    let f = |stage: &str| beats[stage]["f_measure"].as_f64().expect("F");
    for stage in ["keypoints", "targets", "commanded", "measured"] {
        let ratio = beats[stage]["tempo_ratio"].as_f64().expect("tempo ratio");
        assert!((0.95..=1.05).contains(&ratio), "{stage}: {}", beats[stage]);
    }
    assert!(f("keypoints") >= 0.9, "{}", beats["keypoints"]);
    for (before, after) in [
        ("keypoints", "targets"),
        ("targets", "commanded"),
        ("commanded", "measured"),
    ] {
        assert!(f(after) >= f(before) - 0.05, "{before} → {after}: {beats}");
    }
    assert!(f("measured") >= 0.9, "{}", beats["measured"]);
    assert!(
        measured_offset_ok(&beats["measured"]),
        "the robot's hand is off the beat: {}",
        beats["measured"]
    );
    // The latency budget.
    let latency = &report["latency"];
    assert!(latency["model_lookahead_s"].as_f64().expect("lookahead") > 0.4);
    assert!(latency["residual_s"].as_f64().expect("residual").abs() < 0.1);

    // The arrays agree with each other and with the servo map.
    let joints = read_json(&dir.join("joints.json"));
    let n = joints["joints"].as_array().expect("names").len() as u64;
    for name in ["targets_rad.npy", "commanded_rad.npy", "measured_rad.npy"] {
        assert_eq!(
            npy::read_f32(&dir.join(name)).expect(name).shape,
            [cycles, n],
            "{name}"
        );
    }
    assert_eq!(
        npy::read_f32(&dir.join("keypoints.npy"))
            .expect("keypoints")
            .shape,
        [960, 13, 2]
    );

    // The MCAP log: its channels, JSON schemas and messages.
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let mut per_topic = std::collections::BTreeMap::<String, usize>::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let message = message.expect("a readable message");
        let schema = message.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(message.channel.message_encoding, "json");
        serde_json::from_slice::<serde_json::Value>(&message.data).expect("JSON payload");
        *per_topic.entry(message.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(per_topic["/keypoints"], 960);
    for topic in [
        "/joints/commanded",
        "/joints/measured",
        "/joints/target",
        "/control",
    ] {
        assert_eq!(per_topic[topic] as u64, cycles, "{topic}");
    }
    assert!(per_topic["/log"] >= 3, "{per_topic:?}");
    mcap_scene_is_the_robot(&dir, cycles);

    // The beat plot is a PNG as wide as the music.
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(dir.join("beats.png")).expect("beats.png"),
    ));
    let info = decoder.read_info().expect("a PNG");
    assert!(info.info().width > 1500 && info.info().height > 100);

    // The page, in a browser.
    let page = dir.join("view.html");
    match browser() {
        None => eprintln!(
            "SKIPPED the page check: no Chromium on PATH (CI installs chromium-headless-shell)"
        ),
        Some(browser) => {
            let drawn = page_selftest(&browser, &page);
            assert!(
                drawn["frames_drawn"].as_u64().expect("frames") >= 20,
                "{drawn}"
            );
            for view in ["figure", "robot", "timeline"] {
                assert!(
                    drawn["inked"][view].as_u64().expect("pixels") > 500,
                    "the {view} view is blank: {drawn}"
                );
            }
            assert_eq!(drawn["keypoint_frames"], 960);
            // The robot in 3D: its shapes' triangles cover a good part of its view.
            assert!(
                drawn["robot_triangles"].as_u64().expect("count") > 500,
                "{drawn}"
            );
            assert!(
                drawn["robot_shape_pixels"].as_u64().expect("pixels") > 3000,
                "{drawn}"
            );
            page_screenshot_shows_the_robot(&browser, &page);
        }
    }
}

#[test]
fn conduct_live_strikes_on_the_beats_it_predicts_not_after_them() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let work = tempfile::tempdir().expect("temp");
    let dir = work.path().join("live");
    let out = Command::new(conductor_binary())
        .args(["conduct", "--live", "--record"])
        .arg(&dir)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report = read_json(&dir.join("report.json"));
    assert_eq!(
        report["outcome"]["stop"]["kind"], "end-of-music",
        "{stderr}"
    );
    assert!(
        report["input"]
            .as_str()
            .is_some_and(|i| i.ends_with("played in real time")),
        "{}",
        report["input"]
    );
    let counters = &report["outcome"]["counters"];
    // The lock's frames, from when the network's first frame and the tracker's first estimate
    // are in (about half a second) to the end of the music: none rejected.
    let frames = counters["frames"].as_u64().expect("frames");
    assert!((900..=970).contains(&frames), "{frames} frames");
    for key in [
        "rejected_not_finite",
        "rejected_out_of_image",
        "rejected_jump",
    ] {
        assert_eq!(counters[key], 0, "{key}: {counters}");
    }
    // Live, the tracker is causal and starts knowing nothing: its first beats come a few
    // seconds in. Against the demo's known beats, one stroke per beat at every stage, and the
    // robot's hand on the beat: the network's own frames come 0.5 s after their audio, so a
    // lock that did not predict would strike that late.
    let beats = &report["beats"];
    assert_eq!(report["beats_reference"], "known");
    let f = |stage: &str| beats[stage]["f_measure"].as_f64().expect("F");
    for stage in ["keypoints", "targets", "commanded", "measured"] {
        let ratio = beats[stage]["tempo_ratio"].as_f64().expect("tempo ratio");
        assert!((0.95..=1.05).contains(&ratio), "{stage}: {}", beats[stage]);
    }
    assert!(f("keypoints") >= 0.85, "{}", beats["keypoints"]);
    assert!(f("measured") >= 0.85, "{}", beats["measured"]);
    assert!(
        measured_offset_ok(&beats["measured"]),
        "the robot's hand is off the beat: {}",
        beats["measured"]
    );
    // The causal tracker's beats are in the report, and the latency budget has the lock's
    // lead, which covers the servos' lag and the smoothing: nothing is left uncompensated.
    let tracked = report["tracked_beats"]["beats"].as_array().expect("beats");
    assert!(
        (35..=55).contains(&tracked.len()),
        "{} beats",
        tracked.len()
    );
    assert_eq!(report["tracked_beats"]["mode"], "online");
    let latency = &report["latency"];
    let lead = latency["beat_lead_s"].as_f64().expect("lead");
    assert!((0.15..0.5).contains(&lead), "lead {lead} s");
    assert!(latency["residual_s"].as_f64().expect("residual").abs() < 0.1);
}

#[test]
fn conduct_live_on_the_onset_tracker_keeps_time() {
    let _turn = REAL_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let work = tempfile::tempdir().expect("temp");
    let dir = work.path().join("live-onsets");
    let out = Command::new(conductor_binary())
        .args(["conduct", "--live", "--tracker", "onsets", "--record"])
        .arg(&dir)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report = read_json(&dir.join("report.json"));
    assert_eq!(report["config"]["sync"]["tracker"], "onsets");
    assert_eq!(
        report["outcome"]["stop"]["kind"], "end-of-music",
        "{stderr}"
    );
    // The causal tracker on the onset function (the default until the beat network), locking
    // the strokes live: one stroke per beat at the robot's hand, most of them on the beat (it
    // found 0.92–0.95 of the demo's beats live).
    let beats = &report["beats"];
    assert_eq!(report["beats_reference"], "known");
    let measured = &beats["measured"];
    let ratio = measured["tempo_ratio"].as_f64().expect("tempo ratio");
    assert!((0.95..=1.05).contains(&ratio), "{measured}");
    assert!(
        measured["f_measure"].as_f64().expect("F") >= 0.8,
        "{measured}"
    );
    assert_eq!(report["tracked_beats"]["mode"], "online");
    let tracked = report["tracked_beats"]["beats"].as_array().expect("beats");
    assert!(
        (35..=55).contains(&tracked.len()),
        "{} beats",
        tracked.len()
    );
}
