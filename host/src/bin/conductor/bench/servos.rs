//! `conductor bench --servos`: one control cycle (Sync Write of goals, Sync Read of positions)
//! of ten servos, measured through the real driver against the simulator's servos on a
//! pseudo-terminal, beside the time the same bytes take on a wire: once with the pty's instant
//! bytes (the software's own cost) and once with the simulator's wire timing at the baud rate
//! (what a bus of real servos with Return Delay Time 0 gives).

use conductor_sim::{PtyServos, Simulation, VirtualBus, VirtualServo};
use firmware_shared::dynamixel::control_table::{Model, address};
use firmware_shared::dynamixel::units::Ticks;
use firmware_shared::dynamixel::{PACKET_OVERHEAD, encode, wire_time_s};

use super::{Timing, time_runs};
use conductor_host::servo::{BusError, DynamixelBus, ServoBus};

/// Servos in the benchmark's chain (the default robot's ten).
pub const SERVOS: u8 = 10;

/// One measured cycle beside its wire time.
#[derive(Clone, Debug)]
pub struct CycleTiming {
    /// Baud rate the port was set to.
    pub baud: u32,
    /// The cycle through the driver, bytes moved instantly: the software's cost.
    pub measured: Timing,
    /// The cycle through the driver with the simulator's wire timing.
    pub on_the_wire: Timing,
    /// Bytes of the cycle on the wire (both directions).
    pub wire_bytes: usize,
    /// Their transfer time at `baud`, s (the servos' return delay set to 0).
    pub wire_s: f64,
}

impl CycleTiming {
    /// Software cost (best) over wire time.
    pub fn ratio(&self) -> f64 {
        self.measured.best_s / self.wire_s
    }

    /// The timed bus's cycle (best) over wire time: 1 would be the wire's own limit.
    pub fn wire_ratio(&self) -> f64 {
        self.on_the_wire.best_s / self.wire_s
    }
}

/// Bytes of one cycle: the Sync Write, the Sync Read request and every servo's answer.
pub fn cycle_bytes(servos: usize) -> Result<usize, encode::EncodeError> {
    let ids: Vec<u8> = (1..=servos as u8).collect();
    let mut buf = vec![0u8; 16 * servos + 64];
    let data = [0u8; 4];
    let write = encode::sync_write(
        &mut buf,
        address::GOAL_POSITION,
        4,
        ids.iter().map(|&id| (id, &data[..])),
    )?;
    let read = encode::sync_read(&mut buf, address::PRESENT_POSITION, 4, &ids)?;
    // Each answer: overhead, the error byte and four bytes of position.
    Ok(write + read + servos * (PACKET_OVERHEAD + 1 + 4))
}

/// Measures `runs` cycles at each baud rate, without and with the wire's timing.
pub fn run(bauds: &[u32], runs: usize) -> Result<Vec<CycleTiming>, BusError> {
    let model = Model::by_name("XM430-W210")
        .ok_or_else(|| BusError::Usage("no XM430-W210 table".into()))?;
    let servos = || {
        VirtualBus::new(
            (1..=SERVOS)
                .map(|id| {
                    let mut servo = VirtualServo::new(model, id, Ticks(2048));
                    // As the runtime sets real servos: answer at once.
                    let _ = servo.write(address::RETURN_DELAY_TIME, &[0]);
                    servo
                })
                .collect(),
        )
    };
    let instant = PtyServos::spawn(servos())?;
    let ids: Vec<u8> = (1..=SERVOS).collect();
    let wire_bytes = cycle_bytes(ids.len()).map_err(|e| BusError::Usage(e.to_string()))?;
    let mut results = Vec::new();
    for &baud in bauds {
        let measured = time_cycles(instant.path(), baud, &ids, runs)?;
        let timed = PtyServos::serve(Simulation::servos_only(servos()), Some(baud))?;
        let on_the_wire = time_cycles(timed.path(), baud, &ids, runs)?;
        results.push(CycleTiming {
            baud,
            measured,
            on_the_wire,
            wire_bytes,
            wire_s: f64::from(wire_time_s(wire_bytes, baud)),
        });
    }
    Ok(results)
}

fn time_cycles(
    path: &std::path::Path,
    baud: u32,
    ids: &[u8],
    runs: usize,
) -> Result<Timing, BusError> {
    let mut bus = DynamixelBus::open(path, baud)?;
    let mut records = Vec::new();
    for &id in ids {
        records.push(id);
        records.extend_from_slice(&2048i32.to_le_bytes());
    }
    let mut positions = vec![0u8; 4 * ids.len()];
    let mut answers = vec![None; ids.len()];
    let mut failure = None;
    let timing = time_runs(runs, || {
        let cycle = bus
            .sync_write(address::GOAL_POSITION, 4, &records)
            .and_then(|()| {
                bus.sync_read(
                    address::PRESENT_POSITION,
                    4,
                    ids,
                    &mut positions,
                    &mut answers,
                )
            });
        if let Err(e) = cycle {
            failure.get_or_insert(e);
        }
    });
    match failure {
        Some(e) => Err(e),
        None => Ok(timing),
    }
}

/// Formats the cycle timings.
pub fn report(results: &[CycleTiming]) -> String {
    let mut out = format!(
        "control cycle of {SERVOS} servos (sync write + sync read) through the driver, {} bytes\n\
         baud        wire time    software cost (instant pty)     on the simulated wire (goal ≤ 1.5×)\n",
        results.first().map_or(0, |r| r.wire_bytes)
    );
    for r in results {
        out.push_str(&format!(
            "{:<11} {:>6.3} ms    {:>6.3}/{:<6.3} ms = {:.2}×     {:>6.3}/{:<6.3} ms = {:.2}×\n",
            r.baud,
            r.wire_s * 1e3,
            r.measured.best_s * 1e3,
            r.measured.median_s * 1e3,
            r.ratio(),
            r.on_the_wire.best_s * 1e3,
            r.on_the_wire.median_s * 1e3,
            r.wire_ratio()
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_bytes_count_every_packet() {
        // Sync write: 10 overhead + address, length + 10 × 5; sync read: 10 + 4 + 10 IDs;
        // answers: 10 × 15.
        assert_eq!(cycle_bytes(10).expect("fits"), (14 + 50) + (14 + 10) + 150);
    }
}
