//! The Dynamixel driver against the simulator's virtual servos over a real pseudo-terminal.

use std::path::Path;

use conductor_host::servo::{
    BusError, ChainError, DynamixelBus, ServoBus, ServoChain, ServoMap, ServoState, VirtualServoBus,
};
use conductor_sim::{Faults, PtyServos, VirtualBus, VirtualServo};
use firmware_shared::dynamixel::control_table::{HardwareError, Model, address};
use firmware_shared::dynamixel::units::Ticks;
use firmware_shared::dynamixel::{ErrorKind, encode};

const BAUD: u32 = 1_000_000;

const MAP: &str = r#"
[limiter]
mode = "delay"

[[joint]]
name = "right_shoulder_pitch"
id = 1
model = "XM430-W210"
min_deg = -30
max_deg = 30
max_velocity_deg_s = 120
max_acceleration_deg_s2 = 1500

[[joint]]
name = "right_elbow"
id = 2
model = "XM430-W210"
offset_deg = 20
direction = -1
min_deg = 0
max_deg = 90
max_velocity_deg_s = 120
max_acceleration_deg_s2 = 1500

[[joint]]
name = "head_pan"
id = 3
model = "XM430-W210"
min_deg = -45
max_deg = 45
max_velocity_deg_s = 90
max_acceleration_deg_s2 = 1000
"#;

fn virtual_servos() -> VirtualBus {
    let model = Model::by_name("XM430-W210").expect("known");
    VirtualBus::new(
        [(1, 2048), (2, 2400), (3, 1900)]
            .into_iter()
            .map(|(id, ticks)| VirtualServo::new(model, id, Ticks(ticks)))
            .collect(),
    )
}

fn pty() -> PtyServos {
    PtyServos::spawn(virtual_servos()).expect("a pseudo-terminal")
}

fn map() -> ServoMap {
    ServoMap::parse(MAP, Path::new("test-robot.toml")).expect("valid map")
}

fn goal_ticks(servos: &VirtualBus, id: u8) -> i32 {
    let servo = servos
        .servos()
        .iter()
        .find(|s| s.id() == id)
        .expect("present");
    let a = usize::from(address::GOAL_POSITION);
    i32::from_le_bytes(servo.table()[a..a + 4].try_into().expect("4 bytes"))
}

fn torque(servos: &VirtualBus, id: u8) -> u8 {
    let servo = servos
        .servos()
        .iter()
        .find(|s| s.id() == id)
        .expect("present");
    servo.table()[usize::from(address::TORQUE_ENABLE)]
}

#[test]
fn the_drivers_packets_on_the_wire_are_the_codecs() {
    let pty = pty();
    let mut bus = DynamixelBus::open(pty.path(), BAUD).expect("opens the pty");
    let reply = bus.ping(2).expect("servo 2 answers");
    assert_eq!(reply.model_number, 1030);
    assert!(!reply.alert);
    let mut found = Vec::new();
    bus.broadcast_ping(&mut found).expect("broadcast");
    assert_eq!(
        found.iter().map(|(id, _)| *id).collect::<Vec<_>>(),
        [1, 2, 3]
    );

    pty.clear_received();
    let records: Vec<u8> = [(1u8, 2100i32), (2, 2300), (3, 2000)]
        .iter()
        .flat_map(|(id, ticks)| std::iter::once(*id).chain(ticks.to_le_bytes()))
        .collect();
    bus.sync_write(address::GOAL_POSITION, 4, &records)
        .expect("sync write");
    let mut out = [0u8; 12];
    let mut answers = [Some(true); 3];
    bus.sync_read(
        address::PRESENT_POSITION,
        4,
        &[1, 2, 3],
        &mut out,
        &mut answers,
    )
    .expect("sync read");
    assert_eq!(answers, [Some(false); 3]);
    let present: Vec<i32> = out
        .chunks(4)
        .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    // Torque is off: nothing moved.
    assert_eq!(present, [2048, 2400, 1900]);

    let mut expected = vec![0u8; 64];
    let n = encode::sync_write(
        &mut expected,
        address::GOAL_POSITION,
        4,
        records.chunks(5).map(|r| (r[0], &r[1..])),
    )
    .expect("fits");
    let mut read = vec![0u8; 32];
    let m = encode::sync_read(&mut read, address::PRESENT_POSITION, 4, &[1, 2, 3]).expect("fits");
    expected.truncate(n);
    expected.extend_from_slice(&read[..m]);
    assert_eq!(pty.received(), expected, "bytes on the wire");
}

#[test]
fn timeouts_crc_errors_refusals_and_garbage_are_errors_not_panics() {
    let pty = pty();
    let mut bus = DynamixelBus::open(pty.path(), BAUD).expect("opens the pty");

    pty.with_bus(|b| b.faults.silent = vec![2]);
    assert!(matches!(bus.ping(2), Err(BusError::Timeout { id: 2 })));
    let mut out = [0u8; 8];
    let mut answers = [None; 2];
    let err = bus
        .sync_read(
            address::PRESENT_POSITION,
            4,
            &[2, 1],
            &mut out,
            &mut answers,
        )
        .expect_err("servo 2 is silent");
    assert!(matches!(err, BusError::Timeout { id: 2 }), "{err}");
    // Servo 1 answered after the silent one: its answer is kept, in its place.
    assert_eq!(answers, [None, Some(false)]);
    assert_eq!(
        i32::from_le_bytes(out[4..8].try_into().expect("4 bytes")),
        2048
    );

    pty.with_bus(|b| {
        b.faults = Faults {
            corrupt_crc: true,
            ..Faults::default()
        }
    });
    let err = bus.ping(1).expect_err("bad CRC");
    assert!(matches!(err, BusError::Corrupt { id: 1, .. }), "{err}");

    pty.with_bus(|b| {
        b.faults = Faults {
            error_reply: Some(ErrorKind::DataRange),
            ..Faults::default()
        }
    });
    let err = bus.write(1, address::LED, &[1]).expect_err("refused");
    assert!(
        matches!(
            err,
            BusError::Refused {
                id: 1,
                kind: ErrorKind::DataRange
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("range"), "{err}");

    pty.with_bus(|b| {
        b.faults = Faults {
            garbage_before_reply: vec![0x00, 0xFF, 0xFF, 0xFD, 0x13, 0xFF],
            ..Faults::default()
        }
    });
    assert_eq!(bus.ping(3).expect("garbage is skipped").model_number, 1030);

    // A real refusal from the servo itself: Present Position is read-only.
    pty.with_bus(|b| b.faults = Faults::default());
    let err = bus
        .write(3, address::PRESENT_POSITION, &[0; 4])
        .expect_err("read-only");
    assert!(
        matches!(
            err,
            BusError::Refused {
                id: 3,
                kind: ErrorKind::Access
            }
        ),
        "{err}"
    );
    // And the bus is still fine afterwards.
    assert_eq!(bus.ping(1).expect("answers").model_number, 1030);
}

/// Drives the chain with targets far outside every range (and NaN); after each cycle every
/// servo's goal must lie in its joint's range, or, for the elbow that starts outside it, no
/// further out than where it started; by the end everything is inside.
fn never_past_the_limits<B: ServoBus>(
    chain: &mut ServoChain<B>,
    servos: impl Fn(&mut ServoChain<B>) -> VirtualBus,
) {
    let present = chain.enable_torque().expect("torque on");
    let map = chain.map().clone();
    let state = servos(chain);
    for (index, joint) in map.joints().iter().enumerate() {
        // The goal was set to the present pose before the torque came on: nothing jumps.
        assert_eq!(
            goal_ticks(&state, joint.id),
            map.to_ticks(index, present[index]).0
        );
        assert_eq!(torque(&state, joint.id), 1);
    }
    let start: Vec<i32> = map
        .joints()
        .iter()
        .map(|j| goal_ticks(&state, j.id))
        .collect();
    let mut commands = vec![0.0; 3];
    for step in 0..150 {
        let wild = if step % 40 < 20 { 10.0 } else { -10.0 };
        let targets = [wild, -wild, f32::NAN];
        chain
            .command(&targets, 0.01, &mut commands)
            .expect("command");
        let state = servos(chain);
        for (index, joint) in map.joints().iter().enumerate() {
            let (low, high) = map.tick_range(index);
            let (low, high) = if step < 100 {
                (low.0.min(start[index]), high.0.max(start[index]))
            } else {
                (low.0, high.0)
            };
            let goal = goal_ticks(&state, joint.id);
            assert!(
                low <= goal && goal <= high,
                "{} at step {step}: goal {goal} outside {low}..{high}",
                joint.name
            );
        }
    }
}

#[test]
fn the_chain_over_the_pty_never_commands_past_a_limit_and_stops_on_hardware_errors() {
    let pty = pty();
    let bus = DynamixelBus::open(pty.path(), BAUD).expect("opens the pty");

    // A map that names the wrong model is refused before anything is written.
    let wrong = ServoMap::parse(
        &MAP.replacen("XM430-W210", "XM540-W270", 1),
        Path::new("wrong.toml"),
    )
    .expect("valid map");
    let err = ServoChain::connect(bus, wrong).err().expect("wrong model");
    assert!(
        err.to_string().contains(
            "\"right_shoulder_pitch\" (servo 1): the map says XM540-W270, the servo is XM430-W210"
        ),
        "{err}"
    );

    let bus = DynamixelBus::open(pty.path(), BAUD).expect("opens the pty");
    let mut chain = ServoChain::connect(bus, map()).expect("servos match the map");
    // A Sync Write has no answer: a ping after it proves the servos have handled it.
    never_past_the_limits(&mut chain, |c| {
        c.bus_mut().ping(1).expect("barrier");
        pty.with_bus(|b| b.clone())
    });

    // Overheating on the elbow: the next state read reports it by joint and stops everything.
    pty.with_bus(|b| {
        b.servo_mut(2)
            .expect("present")
            .inject_hardware_error(HardwareError(1 << 2));
    });
    // The per-cycle position read sees the alert bit.
    let mut positions = [0.0; 3];
    let err = chain
        .read_positions(&mut positions)
        .expect_err("hardware error");
    assert!(matches!(err, ChainError::Hardware { id: 2, .. }), "{err}");
    assert!(
        err.to_string()
            .contains("\"right_elbow\" (servo 2) reports overheating"),
        "{err}"
    );
    chain.bus_mut().ping(1).expect("barrier");
    pty.with_bus(|b| {
        for id in 1..=3 {
            assert_eq!(torque(b, id), 0, "servo {id} let go");
        }
    });
    assert!(matches!(
        chain.command(&[0.0; 3], 0.01, &mut [0.0; 3]),
        Err(ChainError::TorqueOff)
    ));
    chain.reboot(1).expect("reboot clears it");
    let mut states = vec![ServoState::default(); 3];
    chain
        .read_state(&mut states)
        .expect("no error after the reboot");
}

#[test]
fn the_in_memory_bus_behaves_like_the_pty_and_drop_lets_go() {
    let mut chain =
        ServoChain::connect(VirtualServoBus::new(virtual_servos()), map()).expect("servos match");
    never_past_the_limits(&mut chain, |c| c.bus_mut().servos().clone());
    // The servos move in wall-clock time at their profile velocity: 100° at 120°/s.
    std::thread::sleep(std::time::Duration::from_millis(1200));
    let mut states = vec![ServoState::default(); 3];
    chain.read_state(&mut states).expect("state");
    for (state, limits) in states.iter().zip(&chain.map().limits) {
        assert!(
            state.position_rad >= limits.min_rad - 0.01
                && state.position_rad <= limits.max_rad + 0.01
        );
        assert!((state.voltage_v - 12.0).abs() < 1e-3);
    }
    let pty = pty();
    {
        let bus = DynamixelBus::open(pty.path(), BAUD).expect("opens the pty");
        let mut chain = ServoChain::connect(bus, map()).expect("servos match");
        chain.enable_torque().expect("torque on");
        chain.bus_mut().ping(1).expect("barrier");
        pty.with_bus(|b| assert_eq!(torque(b, 1), 1));
    }
    // The chain's last Sync Write has no answer: give the device thread a moment.
    let released = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(10));
        pty.with_bus(|b| (1..=3).all(|id| torque(b, id) == 0))
    });
    assert!(released, "a dropped chain switches the torque off");
}
