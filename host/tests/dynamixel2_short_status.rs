//! An upstream-ready reproduction: dynamixel2 0.9.1 computes `body_len - 2` from a status
//! packet's length field without checking it (`Bus::read_status_response_deadline`), so a
//! packet whose length field is 0 or 1 — line noise, a servo that resets mid-answer — panics
//! with "attempt to subtract with overflow" in a debug build (and wraps in a release build).
//! conductor's bus reads answers with its own parser, which calls such a packet garbled and
//! takes the good answer after it.
//!
//! The servo is the simulator's on a pseudo-terminal, which puts the short packet on the wire
//! before its real answer.

use std::panic::AssertUnwindSafe;

use conductor_host::servo::{DynamixelBus, ServoBus};
use conductor_sim::{PtyServos, VirtualBus, VirtualServo};
use firmware_shared::dynamixel::control_table::Model;
use firmware_shared::dynamixel::units::Ticks;

const BAUD: u32 = 1_000_000;

/// A status packet's header, ID 1, and a length field of 1 (a status needs at least 4:
/// instruction, error and CRC), then three more bytes so that the reader looks at the length.
const SHORT_STATUS: [u8; 11] = [
    0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x01, 0x00, 0x55, 0x00, 0x00, 0x00,
];

fn servo_after_a_short_status() -> PtyServos {
    let model = Model::by_name("XM430-W210").expect("known");
    let pty = PtyServos::spawn(VirtualBus::new(vec![VirtualServo::new(
        model,
        1,
        Ticks(2048),
    )]))
    .expect("a pseudo-terminal");
    pty.with_bus(|b| b.faults.garbage_before_reply = SHORT_STATUS.to_vec());
    pty
}

#[test]
fn dynamixel2_0_9_1_panics_on_a_status_packet_with_a_short_length() {
    let pty = servo_after_a_short_status();
    let mut bus = dynamixel2::Bus::open(pty.path(), BAUD).expect("opens");
    let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| bus.ping(1).map(|_| ())));
    if cfg!(debug_assertions) {
        // When this fails, dynamixel2 has fixed it: this file can go.
        assert!(
            outcome.is_err(),
            "dynamixel2 no longer panics on a short status: {outcome:?}"
        );
    }
}

#[test]
fn conductor_s_bus_calls_it_garbled_and_takes_the_answer_after_it() {
    let pty = servo_after_a_short_status();
    let mut bus = DynamixelBus::open(pty.path(), BAUD).expect("opens");
    let reply = bus.ping(1).expect("the good answer after the short one");
    assert_eq!(reply.model_number, 1030);
    let mut position = [0u8; 4];
    bus.read(1, 132, &mut position).expect("reads");
    assert_eq!(i32::from_le_bytes(position), 2048);
}
