//! `conductor conduct` against the simulator's fault injection, over the real serial driver on
//! its pseudo-terminal: each fault is either ridden out (lost and late answers cost the cycle
//! its reading, not its period) or ends the run with a soft stop and a message naming the servo; nothing is ever commanded outside the
//! limits, and the recording up to the fault is intact.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use conductor_host::{audio, robot};
use conductor_models::npy;

fn conductor() -> Command {
    Command::new(env!("CARGO_BIN_EXE_conductor"))
}

/// The first `seconds` of the bundled demo as a wav, with its beats beside it.
fn demo_excerpt(dir: &Path, seconds: f64) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let decoded = audio::decode_file(&root.join("models/demo/bach-bwv101.7.flac")).expect("demo");
    let n = (seconds * f64::from(decoded.sample_rate_hz)) as usize;
    let path = dir.join("excerpt.wav");
    conductor_models::wav::write_pcm16(&path, &decoded.samples[..n], 1, decoded.sample_rate_hz)
        .expect("written");
    let beats: Vec<f64> = (0..)
        .map(|k| f64::from(k) * 2.0 / 3.0)
        .take_while(|b| *b < seconds)
        .collect();
    std::fs::write(
        dir.join("excerpt.beats.json"),
        serde_json::json!({ "beats": beats }).to_string(),
    )
    .expect("written");
    path
}

struct Conducted {
    output: Output,
    report: serde_json::Value,
    dir: PathBuf,
    _work: tempfile::TempDir,
}

/// The runs take turns: each is a real-time control loop beside a network, and two of them at
/// once on a small machine would measure the machine, not the loop.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn conduct_with_faults(name: &str, scenario: &str) -> Conducted {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let work = tempfile::tempdir().expect("temp");
    let audio = demo_excerpt(work.path(), 6.0);
    let faults = work.path().join("faults.toml");
    std::fs::write(&faults, scenario).expect("written");
    let dir = work.path().join(name);
    let output = conductor()
        .arg("conduct")
        .arg(&audio)
        .arg("--faults")
        .arg(&faults)
        .arg("--record")
        .arg(&dir)
        .output()
        .expect("runs");
    let text = std::fs::read_to_string(dir.join("report.json")).unwrap_or_else(|e| {
        panic!(
            "{name}: no report ({e}); stderr:\n{}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    Conducted {
        output,
        report: serde_json::from_str(&text).expect("report.json is JSON"),
        dir,
        _work: work,
    }
}

/// The recording is whole and every command is within the servo map's limits — or, for a joint
/// that sagged a little past its limit before the torque came on, no further out than where the
/// torque took it (the limiter brings it back in rather than jump).
fn assert_intact_and_within_limits(run: &Conducted) {
    let robot = robot::find("conductor").expect("bundled");
    let limits = robot.servos.expect("map").limits;
    let cycles = run.report["outcome"]["counters"]["cycles"]
        .as_u64()
        .expect("cycles");
    let time = npy::read_f32(&run.dir.join("time_s.npy")).expect("time_s.npy");
    assert_eq!(time.shape, [cycles]);
    let commanded = npy::read_f32(&run.dir.join("commanded_rad.npy")).expect("commanded");
    assert_eq!(commanded.shape, [cycles, limits.len() as u64]);
    let first = &commanded.values[..limits.len()];
    for (j, (c, l)) in first.iter().zip(&limits).enumerate() {
        assert!(
            *c >= l.min_rad - 0.005 && *c <= l.max_rad + 0.005,
            "joint {j} started at {c}, more than a sag outside {}..{}",
            l.min_rad,
            l.max_rad
        );
    }
    for (k, row) in commanded.values.chunks_exact(limits.len()).enumerate() {
        for (j, ((c, l), start)) in row.iter().zip(&limits).zip(first).enumerate() {
            let (low, high) = (l.min_rad.min(*start), l.max_rad.max(*start));
            assert!(
                c.is_finite() && *c >= low - 1e-5 && *c <= high + 1e-5,
                "cycle {k} joint {j}: {c} outside {}..{} (started at {start})",
                l.min_rad,
                l.max_rad
            );
        }
    }
    let keypoints = npy::read_f32(&run.dir.join("keypoints.npy")).expect("keypoints");
    assert!(keypoints.shape[0] > 0, "no keypoints recorded");
    assert!(run.dir.join("run.mcap").metadata().expect("mcap").len() > 1000);
    assert!(run.dir.join("view.html").exists(), "no page");
}

fn stderr(run: &Conducted) -> String {
    String::from_utf8_lossy(&run.output.stderr).into_owned()
}

/// Control cycles while the music's clock runs (after the wait for the first frame), and the
/// cycles its span would hold at 100 Hz.
fn running_cycles(run: &Conducted) -> (usize, f64) {
    let time = npy::read_f32(&run.dir.join("time_s.npy"))
        .expect("time_s.npy")
        .values;
    let first = time
        .iter()
        .position(|t| *t > time[0])
        .expect("the music started");
    let span_s = f64::from(time[time.len() - 1] - time[first]);
    (time.len() - first, span_s * 100.0)
}

fn counter(run: &Conducted, key: &str) -> u64 {
    run.report["outcome"]["counters"][key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} in {}", run.report["outcome"]))
}

#[test]
fn one_percent_of_each_wire_fault_costs_neither_the_period_nor_the_beat() {
    let clean = conduct_with_faults("clean", "");
    let faulted = conduct_with_faults(
        "faulted",
        "seed = 3\n[wire]\ndrop_rate = 0.01\ncrc_error_rate = 0.01\nlate_reply_rate = 0.01\nlate_reply_ms = 15.0\n",
    );
    for run in [&clean, &faulted] {
        assert!(run.output.status.success(), "{}", stderr(run));
        assert_eq!(run.report["outcome"]["stop"]["kind"], "end-of-music");
        assert_intact_and_within_limits(run);
    }
    // The faults reached the loop, which went on without the answers it lost.
    assert!(
        counter(&faulted, "partial_reads") + counter(&faulted, "failed_reads") > 0,
        "{}",
        faulted.report["outcome"]
    );
    // The period held: as many cycles as the music's span holds, and few of them late
    // (`conductor bench --conduct --faults` measures the release build against its goal).
    for run in [&clean, &faulted] {
        let (cycles, expected) = running_cycles(run);
        assert!(
            (cycles as f64 - expected).abs() <= 0.03 * expected,
            "{cycles} cycles where the span holds {expected:.0}: {}",
            run.report["outcome"]
        );
    }
    // A lost answer costs its cycle a millisecond or two beyond the answers' due time, not the
    // ROBOTIS SDK's 34 ms ...
    let work_p99_s = |run: &Conducted| {
        run.report["latency"]["control_work_p99_s"]
            .as_f64()
            .unwrap_or_else(|| panic!("control_work_p99_s in {}", run.report["latency"]))
    };
    assert!(
        work_p99_s(&faulted) <= work_p99_s(&clean) + 0.005,
        "a cycle's work, p99: {:.4} s faulted, {:.4} s clean",
        work_p99_s(&faulted),
        work_p99_s(&clean)
    );
    // ... and the loop pays it back: a late cycle is followed by cycles that end on the 100 Hz
    // grid again, rather than the lateness adding up until whole periods are lost. (At 1 Mbps and
    // the servos' default Return Delay Time the Sync Write and Sync Read of ten servos take 7.5
    // of the 10 ms, and a debug build's cycle has little more than a millisecond to spare, so
    // it takes the cycles after a lost answer a while to catch up; the release build keeps
    // 99.6 % of the cycles or more on time, `bench --conduct --faults` in the README. The reads'
    // old waits, and a simulator that queued what a late servo held up, made late cycles of
    // later ones: 538 of 2 120, 40 % of the cycles lost.)
    let share =
        |run: &Conducted, key: &str| counter(run, key) as f64 / counter(run, "cycles") as f64;
    eprintln!(
        "late cycles {:.3} faulted ({:.3} of its reads lost answers), {:.3} clean; periods skipped {} faulted, {} clean",
        share(&faulted, "overruns"),
        share(&faulted, "partial_reads") + share(&faulted, "failed_reads"),
        share(&clean, "overruns"),
        counter(&faulted, "skipped_periods"),
        counter(&clean, "skipped_periods"),
    );
    assert!(
        share(&faulted, "skipped_periods") <= share(&clean, "skipped_periods") + 0.01,
        "periods skipped: {} faulted, {} clean",
        counter(&faulted, "skipped_periods"),
        counter(&clean, "skipped_periods"),
    );
    // And so did the beat: the robot's hand strikes as it does on a clean wire (within one of
    // the excerpt's nine beats).
    let robot_f = |run: &Conducted| {
        run.report["beats"]["measured"]["f_measure"]
            .as_f64()
            .unwrap_or_else(|| panic!("measured F in {}", run.report["beats"]))
    };
    assert!(
        robot_f(&faulted) >= robot_f(&clean) - 0.12,
        "robot F {} under faults, {} clean",
        robot_f(&faulted),
        robot_f(&clean)
    );
}

/// The run stopped softly on a servo fault, with the torque off and a message holding
/// every one of `needles`.
fn assert_soft_stop_on_servo_fault(run: &Conducted, needles: &[&str]) {
    let err = stderr(run);
    assert!(!run.output.status.success(), "{err}");
    assert_eq!(
        run.report["outcome"]["stop"]["kind"], "servo-fault",
        "{err}"
    );
    for needle in needles {
        assert!(err.contains(needle), "{needle:?} missing from:\n{err}");
    }
    assert_eq!(run.report["outcome"]["soft_stopped"], true);
    assert_eq!(run.report["outcome"]["torque_off"], true);
    assert_intact_and_within_limits(run);
}

#[test]
fn an_overheating_servo_stops_the_run_softly_and_is_named() {
    let run = conduct_with_faults(
        "overheat",
        "[[event]]\nat_s = 4.0\nservo = 4\nfault = \"overheat\"\n",
    );
    assert_soft_stop_on_servo_fault(&run, &["right_elbow", "servo 4", "overheating", "soft"]);
}

#[test]
fn a_servo_that_stops_answering_stops_the_run_softly_and_is_named() {
    let run = conduct_with_faults(
        "vanish",
        "[[event]]\nat_s = 4.0\nservo = 2\nfault = \"vanish\"\n",
    );
    assert_soft_stop_on_servo_fault(&run, &["right_shoulder_roll", "servo 2", "did not answer"]);
}

#[test]
fn a_closed_port_stops_at_once_and_keeps_the_recording() {
    let run = conduct_with_faults("close", "[[event]]\nat_s = 4.0\nfault = \"close-port\"\n");
    let err = stderr(&run);
    assert!(!run.output.status.success(), "{err}");
    // Nothing more can be sent: no soft stop, and the torque cannot be confirmed off.
    assert_eq!(run.report["outcome"]["stop"]["kind"], "bus-lost", "{err}");
    assert!(
        err.contains("servo bus lost") && err.contains("NOT confirmed off"),
        "{err}"
    );
    assert_eq!(run.report["outcome"]["soft_stopped"], false);
    assert_intact_and_within_limits(&run);
}
