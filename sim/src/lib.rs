//! The simulator: virtual Dynamixel servos that answer Protocol 2.0 like the real ones, with
//! the servos' and the arm's physics, checked against MuJoCo.
//!
//! - [`VirtualServo`]: one servo's control table with the real servo's write checks (access
//!   rights, EEPROM with torque off, value ranges, goal within the position limits), hardware
//!   errors and shutdown, driving its shaft through [`ServoPhysics`] (profile, PID, motor
//!   torque–speed curve, current, temperature).
//! - [`VirtualBus`]: several servos behind one wire: decodes instruction packets with
//!   `firmware_shared`'s codec and writes the status packets the servos would send, with
//!   [`Faults`] to inject.
//! - [`ArmDynamics`]: the robot's rigid-body dynamics from its description, stepped as MuJoCo
//!   steps it.
//! - [`Simulation`]: the bus and the arm together at the physics rate, with a [`Scenario`]'s
//!   timed faults and an [`Observation`] of the true joint state.
//! - [`PtyServos`]: a simulation served on a pseudo-terminal in real time, with the wire's
//!   timing at the configured baud rate, so that the host's real serial driver (or ROBOTIS'
//!   SDK) talks to it through a real tty.
#![warn(missing_docs)]

mod bus;
mod dynamics;
mod faults;
mod motor;
mod pty;
mod servo;
mod world;

pub use bus::{PACKET_CAPACITY, Reply, VirtualBus};
pub use dynamics::{ArmDynamics, DynamicsError};
pub use faults::{FaultEvent, FaultKind, Faults, Rng, Scenario};
pub use motor::{ControlInputs, MotorOutput, ServoPhysics};
pub use pty::PtyServos;
pub use servo::{TABLE_BYTES, VirtualServo};
pub use world::{Mount, Observation, SimError, Simulation};

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_shared::dynamixel::control_table::{HardwareError, Model, address};
    use firmware_shared::dynamixel::units::Ticks;
    use firmware_shared::dynamixel::{ErrorKind, Packet, Parser, encode};

    fn bus() -> VirtualBus {
        let model = Model::by_name("XM430-W210").expect("known");
        VirtualBus::new(
            (1..=3)
                .map(|id| VirtualServo::new(model, id, Ticks(2048)))
                .collect(),
        )
    }

    fn packets(bytes: &[u8]) -> Vec<Packet<PACKET_CAPACITY>> {
        let mut parser = Parser::<PACKET_CAPACITY>::new();
        let mut out = Vec::new();
        parser.feed(bytes, |e| out.extend(e.ok()));
        out
    }

    /// Sends one instruction (encoded by `f`) and returns the answers.
    fn transact(
        bus: &mut VirtualBus,
        f: impl FnOnce(&mut [u8]) -> Result<usize, encode::EncodeError>,
    ) -> Vec<Packet<PACKET_CAPACITY>> {
        let mut buf = [0u8; 256];
        let n = f(&mut buf).expect("fits");
        let request = packets(&buf[..n]).pop().expect("one instruction");
        let mut wire = Vec::new();
        let _ = bus.handle(&request, &mut wire);
        packets(&wire)
    }

    #[test]
    fn ping_sync_write_and_sync_read_like_real_servos() {
        let mut sim = Simulation::servos_only(bus());
        let bus = sim.bus_mut();
        let answers = transact(bus, |b| encode::ping(b, 0xFE));
        assert_eq!(answers.iter().map(|p| p.id).collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(&answers[0].params[..2], &1030u16.to_le_bytes());

        let torque: [(u8, &[u8]); 3] = [(1, &[1]), (2, &[1]), (3, &[1])];
        assert!(
            transact(bus, |b| encode::sync_write(
                b,
                address::TORQUE_ENABLE,
                1,
                torque
            ))
            .is_empty()
        );
        let goals = [(1u8, 1000i32), (2, 2048), (3, 3000)].map(|(id, g)| (id, g.to_le_bytes()));
        let entries = goals.iter().map(|(id, g)| (*id, &g[..]));
        assert!(
            transact(bus, |b| encode::sync_write(
                b,
                address::GOAL_POSITION,
                4,
                entries
            ))
            .is_empty()
        );
        sim.advance(5.0).expect("finite");
        let bus = sim.bus_mut();
        let answers = transact(bus, |b| {
            encode::sync_read(b, address::PRESENT_POSITION, 4, &[3, 1])
        });
        let positions: Vec<(u8, i32)> = answers
            .iter()
            .map(|p| {
                (
                    p.id,
                    i32::from_le_bytes([p.params[0], p.params[1], p.params[2], p.params[3]]),
                )
            })
            .collect();
        // Driven there by the position controller: within a tick or two of the goal.
        assert_eq!(positions.iter().map(|p| p.0).collect::<Vec<_>>(), [3, 1]);
        for ((_, got), want) in positions.iter().zip([3000, 1000]) {
            assert!((got - want).abs() <= 2, "{got} for {want}");
        }
    }

    #[test]
    fn errors_alerts_and_faults_reach_the_wire() {
        let mut bus = bus();
        // A read-only register: an Access error, no data.
        let answers = transact(&mut bus, |b| {
            encode::write(b, 2, address::PRESENT_POSITION, &[0; 4])
        });
        assert_eq!(
            answers[0].status.and_then(|s| s.error),
            Some(ErrorKind::Access)
        );
        // A hardware error sets the alert bit of every answer; reboot clears it.
        bus.servo_mut(2)
            .expect("present")
            .inject_hardware_error(HardwareError(1 << 2));
        let answers = transact(&mut bus, |b| encode::ping(b, 2));
        assert!(
            answers[0]
                .status
                .is_some_and(|s| s.alert && s.error.is_none())
        );
        transact(&mut bus, |b| encode::reboot(b, 2));
        let answers = transact(&mut bus, |b| encode::ping(b, 2));
        assert!(answers[0].status.is_some_and(|s| !s.alert));
        // Silence, and corrupted answers that the parser rejects.
        bus.faults.silent = vec![2];
        assert!(transact(&mut bus, |b| encode::ping(b, 2)).is_empty());
        bus.faults.corrupt_crc = true;
        assert!(transact(&mut bus, |b| encode::ping(b, 1)).is_empty());
        bus.faults = Faults {
            garbage_before_reply: vec![0xFF, 0xFD, 0x00, 0x12],
            ..Faults::default()
        };
        assert_eq!(transact(&mut bus, |b| encode::ping(b, 1)).len(), 1);
    }

    #[test]
    fn a_scenario_s_events_count_from_the_first_write() {
        let mut sim = Simulation::servos_only(bus());
        sim.set_scenario(&Scenario {
            events: vec![FaultEvent {
                at_s: 0.5,
                servo: Some(2),
                fault: FaultKind::Vanish,
            }],
            ..Scenario::default()
        });
        // A slow start-up: pings and reads for 2 s, no write. The event waits.
        sim.advance(2.0).expect("finite");
        assert_eq!(transact(sim.bus_mut(), |b| encode::ping(b, 2)).len(), 1);
        // The torque goes on; the servo vanishes half a second later, not before.
        transact(sim.bus_mut(), |b| {
            encode::write(b, 2, address::TORQUE_ENABLE, &[1])
        });
        sim.advance(0.4).expect("finite");
        assert_eq!(transact(sim.bus_mut(), |b| encode::ping(b, 2)).len(), 1);
        sim.advance(0.2).expect("finite");
        assert!(transact(sim.bus_mut(), |b| encode::ping(b, 2)).is_empty());
    }
}
