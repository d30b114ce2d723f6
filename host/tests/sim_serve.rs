//! `conductor sim serve` against ROBOTIS' official Python SDK and against the host's own driver,
//! with the wire's timing and the fault scenarios.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use conductor_host::robot;
use conductor_host::robot::simulate;
use conductor_host::servo::{BusError, DynamixelBus, ServoBus, ServoChain};
use conductor_models::npy;
use conductor_sim::{FaultEvent, FaultKind, PtyServos, Scenario};
use firmware_shared::dynamixel::control_table::address;
use firmware_shared::dynamixel::{Parser, encode};

/// A running `conductor sim serve`, killed when dropped.
struct Served {
    child: Child,
    path: String,
}

impl Served {
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_conductor"))
            .args(["sim", "serve"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("conductor runs");
        let stdout = child.stdout.take().expect("piped");
        let mut first = String::new();
        BufReader::new(stdout)
            .read_line(&mut first)
            .expect("the first line");
        let path = first.trim().to_string();
        assert!(path.starts_with("/dev/pts/"), "first line: {first:?}");
        Self { child, path }
    }

    /// Waits for a run with --duration to end by itself.
    fn wait(mut self) -> (bool, String) {
        let status = self.child.wait().expect("waits");
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut err);
        }
        (status.success(), err)
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn python_client() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/dynamixel_sdk_client.py")
}

#[test]
fn the_official_python_sdk_works_unchanged() {
    let served = Served::start(&["--baud", "1000000"]);
    let out = Command::new("python3")
        .arg(python_client())
        .args([&served.path, "1000000"])
        .output()
        .expect("python3 runs (CI installs it with dynamixel-sdk==4.1.0)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the SDK client failed (pip install dynamixel-sdk==4.1.0): {stderr}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["errors"], serde_json::json!([]), "{v}");
    assert_eq!(v["ping_model"], 1030);
    assert!(
        v["ping_absent_result"]
            .as_str()
            .unwrap_or("")
            .contains("no status packet")
    );
    assert_eq!(
        v["broadcast_ids"],
        serde_json::json!([1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
    );
    assert_eq!(v["max_position_limit"], 4000);
    assert!(
        v["eeprom_with_torque_on_error"]
            .as_str()
            .unwrap_or("")
            .contains("not available"),
        "{v}"
    );
    assert!(
        v["out_of_range_error"]
            .as_str()
            .unwrap_or("")
            .contains("out of range"),
        "{v}"
    );
    // The servos drove their joints to the goals (within their position loop's error under
    // gravity: 800/128 PWM per tick gives a few ticks).
    for id in ["4", "9"] {
        let goal = v["goals"][id].as_i64().expect("goal");
        let got = v["sync_read"][id].as_i64().expect("sync read");
        assert!((goal - got).abs() <= 15, "servo {id}: {got} for {goal}");
    }
    let bulk_position = v["bulk_read"]["4_position"].as_i64().expect("bulk read");
    assert!((bulk_position - v["goals"]["4"].as_i64().expect("goal")).abs() <= 15);
    let temperature = v["bulk_read"]["9_temperature"].as_i64().expect("bulk read");
    assert!((20..=40).contains(&temperature), "{temperature} °C");
    assert_eq!(v["bulk_read"]["1_max_limit"], 4095);
}

#[test]
fn the_hosts_driver_moves_the_simulated_arm_and_the_record_shows_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let record = dir.path().join("record");
    let served = Served::start(&[
        "--duration",
        "4",
        "--record",
        record.to_str().expect("utf-8"),
    ]);
    let robot = robot::find("conductor").expect("bundled");
    let map = robot.servos.clone().expect("servo map");
    let elbow = map.joint_index("right_elbow").expect("elbow");
    let bus = DynamixelBus::open(Path::new(&served.path), 1_000_000).expect("opens");
    let mut chain = ServoChain::connect(bus, map).expect("ten servos answer");
    let start = chain.enable_torque().expect("torque on");
    let mut targets = start.clone();
    targets[elbow] = 60f32.to_radians();
    let mut commanded = vec![0.0; targets.len()];
    let mut present = vec![0.0; targets.len()];
    for _ in 0..200 {
        chain
            .command(&targets, 0.01, &mut commanded)
            .expect("commands");
        std::thread::sleep(Duration::from_millis(10));
    }
    let unanswered = chain.read_positions(&mut present).expect("reads");
    assert!(unanswered.is_none(), "{unanswered:?}");
    chain.disable_torque().expect("torque off");
    let reached = present[elbow].to_degrees();
    assert!((reached - 60.0).abs() < 2.0, "elbow at {reached}°");
    let (ok, err) = served.wait();
    assert!(ok, "{err}");

    let positions = npy::read_f32(&record.join("joints_rad.npy")).expect("record");
    let time = npy::read_f32(&record.join("time_s.npy"))
        .expect("times")
        .values;
    assert_eq!(positions.shape[1], 10);
    let positions = positions.values;
    // The physics rate: 1 kHz steps.
    assert!((time[1] - time[0] - 0.001).abs() < 1e-5);
    let elbow_track: Vec<f32> = positions.iter().skip(elbow).step_by(10).copied().collect();
    let peak = elbow_track.iter().fold(f32::MIN, |a, &b| a.max(b));
    assert!(
        (peak.to_degrees() - 60.0).abs() < 3.0,
        "peak {}°",
        peak.to_degrees()
    );
    let (low, high) = robot.model.hinges[elbow].range_rad.expect("limited");
    // Soft limits: never more than a degree beyond the range.
    assert!(
        elbow_track
            .iter()
            .all(|&q| f64::from(q) > low - 0.02 && f64::from(q) < high + 0.02)
    );
}

#[test]
fn answers_arrive_after_the_wire_time_at_the_baud_rate() {
    let served = Served::start(&["--baud", "57600"]);
    let mut bus = DynamixelBus::open(Path::new(&served.path), 57_600).expect("opens");
    bus.ping(1).expect("answers");
    let pings = 20;
    let started = Instant::now();
    for _ in 0..pings {
        bus.ping(1).expect("answers");
    }
    let each_s = started.elapsed().as_secs_f64() / f64::from(pings);
    // Ping: 10 bytes out, 14 back, 10 bits a byte, plus the 500 µs factory Return Delay.
    let wire_s = 24.0 * 10.0 / 57_600.0 + 500e-6;
    assert!(
        each_s >= 0.97 * wire_s,
        "{:.2} ms per ping, faster than the wire's {:.2} ms",
        each_s * 1e3,
        wire_s * 1e3
    );
}

#[test]
fn every_fault_of_a_scenario_reaches_the_driver() {
    let robot = robot::find("conductor").expect("bundled");
    let mut sim = simulate(&robot).expect("simulates");
    let event = |at_s, servo, fault| FaultEvent { at_s, servo, fault };
    sim.set_scenario(&Scenario {
        events: vec![
            event(0.6, Some(3), FaultKind::Overheat),
            event(0.6, Some(4), FaultKind::Overload),
            event(0.6, Some(5), FaultKind::Vanish),
            event(1.6, None, FaultKind::ClosePort),
        ],
        ..Scenario::default()
    });
    let pty = PtyServos::serve(sim, Some(1_000_000)).expect("pty");
    // Simulated time starts with the server.
    let started = Instant::now();
    let mut bus = DynamixelBus::open(pty.path(), 1_000_000).expect("opens");
    for id in [3, 4, 5] {
        assert!(!bus.ping(id).expect("answers").alert);
    }
    bus.write(3, address::TORQUE_ENABLE, &[1])
        .expect("torque on");
    std::thread::sleep(Duration::from_millis(900).saturating_sub(started.elapsed()));
    let mut error = [0u8];
    // Overheating and overload: the alert bit, the error status, and the torque off.
    for (id, bit) in [(3, 2), (4, 5)] {
        assert!(bus.ping(id).expect("answers").alert, "servo {id}");
        bus.read(id, address::HARDWARE_ERROR_STATUS, &mut error)
            .expect("reads");
        assert_eq!(error[0], 1 << bit, "servo {id}");
        let mut torque = [1u8];
        bus.read(id, address::TORQUE_ENABLE, &mut torque)
            .expect("reads");
        assert_eq!(torque[0], 0, "servo {id}");
    }
    assert!(matches!(bus.ping(5), Err(BusError::Timeout { id: 5 })));
    assert!(bus.ping(6).is_ok());
    std::thread::sleep(Duration::from_millis(1800).saturating_sub(started.elapsed()));
    assert!(!pty.is_serving());
    assert!(bus.ping(1).is_err());

    // Wire faults at rate 1: every answer dropped, or with a bad CRC, or late.
    for name in ["drop", "crc", "late"] {
        let mut sim = simulate(&robot).expect("simulates");
        let mut scenario = Scenario::default();
        match name {
            "drop" => scenario.wire.drop_rate = 1.0,
            "crc" => scenario.wire.crc_error_rate = 1.0,
            _ => {
                scenario.wire.late_reply_rate = 1.0;
                scenario.wire.late_reply_ms = 40.0;
            }
        }
        sim.set_scenario(&scenario);
        let pty = PtyServos::serve(sim, Some(1_000_000)).expect("pty");
        let mut bus = DynamixelBus::open(pty.path(), 1_000_000).expect("opens");
        let started = Instant::now();
        let result = bus.ping(1);
        match name {
            "drop" => assert!(
                matches!(result, Err(BusError::Timeout { .. })),
                "{result:?}"
            ),
            "crc" => assert!(result.is_err(), "{result:?}"),
            _ => assert!(
                result.is_err() || started.elapsed() >= Duration::from_millis(40),
                "{result:?} after {:?}",
                started.elapsed()
            ),
        }
    }
}

#[test]
fn an_instruction_cuts_off_the_answers_still_to_come() {
    // Every answer 40 ms late. A second ping 5 ms after the first is heard by every servo, and
    // the first servo's answer, not sent yet, is lost: a late servo does not hold the wire
    // while it waits, so a busy bus cannot fall further and further behind.
    let robot = robot::find("conductor").expect("bundled");
    let mut sim = simulate(&robot).expect("simulates");
    let mut scenario = Scenario::default();
    scenario.wire.late_reply_rate = 1.0;
    scenario.wire.late_reply_ms = 40.0;
    sim.set_scenario(&scenario);
    let pty = PtyServos::serve(sim, Some(1_000_000)).expect("pty");
    let mut port = serial2::SerialPort::open(pty.path(), 1_000_000).expect("opens");
    port.set_read_timeout(Duration::from_millis(5))
        .expect("timeout");
    let ping = |port: &mut serial2::SerialPort, id| {
        let mut packet = [0u8; 16];
        let n = encode::ping(&mut packet, id).expect("encodes");
        port.write_all(&packet[..n]).expect("writes");
    };
    ping(&mut port, 1);
    std::thread::sleep(Duration::from_millis(5));
    ping(&mut port, 2);
    let second = Instant::now();
    let mut parser = Parser::<64>::new();
    let mut answers = Vec::new();
    let mut bytes = [0u8; 64];
    while second.elapsed() < Duration::from_millis(150) {
        if let Ok(n) = port.read(&mut bytes) {
            parser.feed(&bytes[..n], |event| {
                if let Ok(packet) = event
                    && packet.is_status()
                {
                    answers.push((packet.id, second.elapsed()));
                }
            });
        }
    }
    let ids: Vec<u8> = answers.iter().map(|a| a.0).collect();
    assert_eq!(ids, [2], "{answers:?}");
    assert!(answers[0].1 >= Duration::from_millis(40), "{answers:?}");
}

#[test]
fn a_bad_scenario_file_is_named() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("faults.toml");
    // A rate out of range, and a misspelt field.
    for (text, named) in [
        ("[wire]\ndrop_rate = 2.0\n", "drop_rate"),
        ("[wire]\ndrop_rat = 0.1\n", "drop_rat"),
    ] {
        std::fs::write(&file, text).expect("writes");
        let out = Command::new(env!("CARGO_BIN_EXE_conductor"))
            .args(["sim", "serve", "--faults", file.to_str().expect("utf-8")])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains("faults.toml") && err.contains(named), "{err}");
    }
}
