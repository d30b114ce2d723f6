//! The simulator's servos in memory, through the same codec as the wire: for tests and for
//! runs without a tty.

use std::time::Instant;

use conductor_sim::{PACKET_CAPACITY, Simulation, VirtualBus};
use firmware_shared::dynamixel::{BROADCAST_ID, EncodeError, Packet, Parser, encode};

use super::bus::{BusError, PingReply, ServoBus, check_sync_read};

/// A [`Simulation`]'s bus behind the [`ServoBus`] trait. Every call is encoded to bytes,
/// decoded by the virtual servos, and their answers decoded again, exactly as over a serial
/// line; the physics runs in wall-clock time.
pub struct VirtualServoBus {
    sim: Simulation,
    start: Instant,
    request: Vec<u8>,
    wire: Vec<u8>,
    answers: Vec<Packet<PACKET_CAPACITY>>,
}

impl VirtualServoBus {
    /// Wraps servos on free shafts.
    pub fn new(bus: VirtualBus) -> Self {
        Self::with_simulation(Simulation::servos_only(bus))
    }

    /// Wraps a whole simulation (servos driving a robot).
    pub fn with_simulation(sim: Simulation) -> Self {
        Self {
            sim,
            start: Instant::now(),
            request: vec![0; 2 * PACKET_CAPACITY],
            wire: Vec::new(),
            answers: Vec::new(),
        }
    }

    /// The servos, to inspect them or inject faults.
    pub fn servos(&mut self) -> &mut VirtualBus {
        self.sim.bus_mut()
    }

    /// The simulation.
    pub fn simulation(&mut self) -> &mut Simulation {
        &mut self.sim
    }

    fn transact(
        &mut self,
        encode: impl FnOnce(&mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<(), BusError> {
        let n = encode(&mut self.request).map_err(|e| BusError::Usage(e.to_string()))?;
        let mut parser = Parser::<PACKET_CAPACITY>::new();
        let request = self.request[..n]
            .iter()
            .find_map(|&b| parser.push(b))
            .and_then(Result::ok)
            .ok_or_else(|| BusError::Usage("the codec wrote an unreadable packet".into()))?;
        let behind = self.start.elapsed().as_secs_f64() - self.sim.time_s();
        self.sim
            .advance(behind)
            .map_err(|e| BusError::Usage(format!("simulator: {e}")))?;
        self.wire.clear();
        let _ = self.sim.bus_mut().handle(&request, &mut self.wire);
        self.answers.clear();
        // A garbled answer is as good as none: the caller times out on it.
        let answers = &mut self.answers;
        Parser::<PACKET_CAPACITY>::new().feed(&self.wire, |result| answers.extend(result.ok()));
        Ok(())
    }

    /// The answer of `id`, checked: an error status is a refusal.
    fn answer(&self, id: u8) -> Result<&Packet<PACKET_CAPACITY>, BusError> {
        let packet = self
            .answers
            .iter()
            .find(|p| p.id == id)
            .ok_or(BusError::Timeout { id })?;
        match packet.status.and_then(|s| s.error) {
            Some(kind) => Err(BusError::Refused { id, kind }),
            None => Ok(packet),
        }
    }
}

fn alert(packet: &Packet<PACKET_CAPACITY>) -> bool {
    packet.status.is_some_and(|s| s.alert)
}

impl ServoBus for VirtualServoBus {
    fn ping(&mut self, id: u8) -> Result<PingReply, BusError> {
        self.transact(|b| encode::ping(b, id))?;
        let packet = self.answer(id)?;
        match packet.params.as_slice() {
            [low, high, firmware] => Ok(PingReply {
                model_number: u16::from_le_bytes([*low, *high]),
                firmware: *firmware,
                alert: alert(packet),
            }),
            other => Err(BusError::Corrupt {
                id,
                detail: format!("ping answer of {} bytes", other.len()),
            }),
        }
    }

    fn broadcast_ping(&mut self, found: &mut Vec<(u8, PingReply)>) -> Result<(), BusError> {
        self.transact(|b| encode::ping(b, BROADCAST_ID))?;
        for packet in &self.answers {
            if let [low, high, firmware] = packet.params.as_slice() {
                found.push((
                    packet.id,
                    PingReply {
                        model_number: u16::from_le_bytes([*low, *high]),
                        firmware: *firmware,
                        alert: alert(packet),
                    },
                ));
            }
        }
        Ok(())
    }

    fn read(&mut self, id: u8, address: u16, out: &mut [u8]) -> Result<bool, BusError> {
        let length =
            u16::try_from(out.len()).map_err(|_| BusError::Usage("read too long".into()))?;
        self.transact(|b| encode::read(b, id, address, length))?;
        let packet = self.answer(id)?;
        if packet.params.len() != out.len() {
            return Err(BusError::Corrupt {
                id,
                detail: format!("{} bytes read, {} asked", packet.params.len(), out.len()),
            });
        }
        out.copy_from_slice(&packet.params);
        Ok(alert(packet))
    }

    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError> {
        self.transact(|b| encode::write(b, id, address, data))?;
        Ok(alert(self.answer(id)?))
    }

    fn sync_write(&mut self, address: u16, length: u16, records: &[u8]) -> Result<(), BusError> {
        let stride = 1 + usize::from(length);
        let entries = records.chunks(stride).map(|r| (r[0], &r[1..]));
        self.transact(|b| encode::sync_write(b, address, length, entries))
    }

    fn sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
        out: &mut [u8],
        answers: &mut [Option<bool>],
    ) -> Result<(), BusError> {
        check_sync_read(length, ids, out, answers)?;
        answers.iter_mut().for_each(|a| *a = None);
        self.transact(|b| encode::sync_read(b, address, length, ids))?;
        let stride = usize::from(length);
        let mut failure = None;
        for (i, &id) in ids.iter().enumerate() {
            let packet = match self.answer(id) {
                Ok(packet) if packet.params.len() == stride => packet,
                Ok(packet) => {
                    failure.get_or_insert(BusError::Corrupt {
                        id,
                        detail: format!("{} bytes read, {stride} asked", packet.params.len()),
                    });
                    continue;
                }
                Err(e) => {
                    failure.get_or_insert(e);
                    continue;
                }
            };
            out[i * stride..(i + 1) * stride].copy_from_slice(&packet.params);
            answers[i] = Some(alert(packet));
        }
        failure.map_or(Ok(()), Err)
    }

    fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.transact(|b| encode::reboot(b, id))?;
        self.answer(id).map(|_| ())
    }
}
