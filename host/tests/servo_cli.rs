//! `conductor servos …` end to end, against virtual servos on a pseudo-terminal.

use std::process::Command;

use conductor_sim::{PtyServos, VirtualBus, VirtualServo};
use firmware_shared::dynamixel::control_table::{Model, address};
use firmware_shared::dynamixel::units::Ticks;

fn conductor() -> Command {
    Command::new(env!("CARGO_BIN_EXE_conductor"))
}

const MAP: &str = r#"
[[joint]]
name = "right_elbow"
id = 7
model = "XM430-W210"
min_deg = -20
max_deg = 40
max_velocity_deg_s = 200
max_acceleration_deg_s2 = 2000

[[joint]]
name = "head_tilt"
id = 8
model = "XM430-W210"
min_deg = -15
max_deg = 15
max_acceleration_deg_s2 = 1000
"#;

fn setup() -> (PtyServos, tempfile::TempDir, std::path::PathBuf) {
    let model = Model::by_name("XM430-W210").expect("known");
    let servos = VirtualBus::new(vec![
        VirtualServo::new(model, 7, Ticks(2048)),
        VirtualServo::new(model, 8, Ticks(2048)),
    ]);
    let pty = PtyServos::spawn(servos).expect("a pseudo-terminal");
    let dir = tempfile::tempdir().expect("temp dir");
    let map = dir.path().join("robot.toml");
    std::fs::write(&map, MAP).expect("write the map");
    (pty, dir, map)
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = conductor().args(args).output().expect("runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn scan_info_and_move_through_the_limiter() {
    let (pty, _dir, map) = setup();
    let port = pty.path().to_str().expect("utf-8 path").to_string();
    let map = map.to_str().expect("utf-8 path").to_string();

    let (ok, out, err) = run(&["servos", "scan", "--port", &port, "--baud", "1000000"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("ID   7  XM430-W210") && out.contains("ID   8  XM430-W210"),
        "{out}"
    );

    let (ok, out, err) = run(&["servos", "info", "--port", &port, "--robot", &map]);
    assert!(ok, "{err}");
    assert!(
        out.contains("right_elbow") && out.contains("head_tilt"),
        "{out}"
    );

    // 90° is beyond the elbow's 40° end: the move stops there, and lets go afterwards.
    let (ok, out, err) = run(&[
        "servos",
        "move",
        "--port",
        &port,
        "--robot",
        &map,
        "--joint",
        "right_elbow",
        "--angle-deg",
        "90",
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("outside its range"), "{err}");
    // The servo's own position loop settles within a degree of the end.
    let reached: f32 = out
        .split("right_elbow at ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no final angle in {out}"));
    assert!((reached - 40.0).abs() < 1.0, "{out}");
    pty.with_bus(|b| {
        let elbow = &b.servos()[0];
        let at = |a: u16| {
            let a = usize::from(a);
            i32::from_le_bytes(elbow.table()[a..a + 4].try_into().expect("4 bytes"))
        };
        let forty_deg = Ticks::from_rad(40f32.to_radians()).0;
        assert!((at(address::PRESENT_POSITION) - forty_deg).abs() <= 12);
        assert!(at(address::GOAL_POSITION) <= forty_deg);
    });
    // Torque off on exit is a broadcast write, which no servo answers: the command may exit
    // before the simulator has taken it in.
    let torque_off = (0..100).any(|_| {
        let off = pty.with_bus(|b| b.servos()[0].table()[usize::from(address::TORQUE_ENABLE)] == 0);
        if !off {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        off
    });
    assert!(
        torque_off,
        "the elbow's torque is still on a second after the command"
    );
}

#[test]
fn the_return_delay_is_written_to_every_servo_and_read_back() {
    let (pty, _dir, map) = setup();
    let port = pty.path().to_str().expect("utf-8 path").to_string();
    let map = map.to_str().expect("utf-8 path").to_string();
    let delay = |pty: &PtyServos| {
        pty.with_bus(|b| {
            b.servos()
                .iter()
                .map(|s| s.table()[usize::from(address::RETURN_DELAY_TIME)])
                .collect::<Vec<_>>()
        })
    };
    // The factory's 250 × 2 µs.
    assert_eq!(delay(&pty), [250, 250]);
    let args = ["servos", "return-delay", "--port", &port, "--robot", &map];
    let (ok, out, err) = run(&args);
    assert!(ok, "{err}");
    assert!(
        out.contains("right_elbow") && out.contains("servo   7: return delay 0 µs"),
        "{out}"
    );
    assert_eq!(delay(&pty), [0, 0]);
    let (ok, _, err) = run(&[&args[..], &["--us", "100"]].concat());
    assert!(ok, "{err}");
    assert_eq!(delay(&pty), [50, 50]);
    // Beyond the register: refused before anything is written.
    let (ok, _, err) = run(&[&args[..], &["--us", "1000"]].concat());
    assert!(!ok);
    assert!(err.contains("0–508 µs"), "{err}");
    assert_eq!(delay(&pty), [50, 50]);
}

#[test]
fn bad_maps_ports_and_joints_are_clear_errors() {
    let (pty, dir, map) = setup();
    let port = pty.path().to_str().expect("utf-8 path").to_string();
    let map = map.to_str().expect("utf-8 path").to_string();

    let (ok, _, err) = run(&[
        "servos",
        "info",
        "--port",
        "/dev/no-such-port",
        "--robot",
        &map,
    ]);
    assert!(!ok);
    assert!(err.contains("cannot open /dev/no-such-port"), "{err}");

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, MAP.replace("id = 8", "id = 7")).expect("write");
    let (ok, _, err) = run(&[
        "servos",
        "info",
        "--port",
        &port,
        "--robot",
        bad.to_str().expect("utf-8"),
    ]);
    assert!(!ok);
    assert!(
        err.contains("bad.toml") && err.contains("\"head_tilt\": ID 7"),
        "{err}"
    );

    let (ok, _, err) = run(&[
        "servos",
        "move",
        "--port",
        &port,
        "--robot",
        &map,
        "--joint",
        "left_knee",
        "--angle-deg",
        "5",
    ]);
    assert!(!ok);
    assert!(
        err.contains("no joint \"left_knee\"") && err.contains("right_elbow, head_tilt"),
        "{err}"
    );

    // A servo that has gone quiet is named by joint.
    pty.with_bus(|b| b.faults.silent = vec![8]);
    let (ok, _, err) = run(&["servos", "info", "--port", &port, "--robot", &map]);
    assert!(!ok);
    assert!(
        err.contains("\"head_tilt\" (servo 8)") && err.contains("timeout"),
        "{err}"
    );
}
