//! Several virtual servos on one bus: decodes instruction packets and writes the answers the
//! servos would put on the wire, in protocol order, with the faults to inject.

use firmware_shared::dynamixel::control_table::address;
use firmware_shared::dynamixel::{BROADCAST_ID, ErrorKind, Packet, Request, encode};

use crate::faults::{Faults, Rng};
use crate::servo::VirtualServo;

/// Bytes of the largest packet the bus handles.
pub const PACKET_CAPACITY: usize = 1024;

/// The servos of one bus.
#[derive(Clone, Debug)]
pub struct VirtualBus {
    servos: Vec<VirtualServo>,
    /// Registered (Reg Write) instructions waiting for Action, per servo.
    registered: Vec<Option<(u16, Vec<u8>)>>,
    /// What to get wrong on purpose.
    pub faults: Faults,
    rng: Rng,
    written: bool,
}

/// What one instruction put on the wire.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reply {
    /// Time the servos wait before answering (their Return Delay Times, plus any late-reply
    /// fault), µs.
    pub delay_us: f64,
}

impl VirtualBus {
    /// A bus with these servos.
    pub fn new(servos: Vec<VirtualServo>) -> Self {
        Self {
            registered: vec![None; servos.len()],
            servos,
            faults: Faults::default(),
            rng: Rng::new(0x5eed),
            written: false,
        }
    }

    /// Reseeds the random faults.
    pub fn set_rng(&mut self, rng: Rng) {
        self.rng = rng;
    }

    /// The servos.
    pub fn servos(&self) -> &[VirtualServo] {
        &self.servos
    }

    /// The servos, to drive them.
    pub fn servos_mut(&mut self) -> &mut [VirtualServo] {
        &mut self.servos
    }

    /// The servo with ID `id`.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut VirtualServo> {
        self.servos.iter_mut().find(|s| s.id() == id)
    }

    /// Whether any instruction has written to a servo yet.
    pub fn written(&self) -> bool {
        self.written
    }

    /// Carries out one instruction packet and appends the servos' answers to `wire`.
    pub fn handle(&mut self, packet: &Packet<PACKET_CAPACITY>, wire: &mut Vec<u8>) -> Reply {
        let mut reply = Reply::default();
        let Ok(request) = Request::from_packet(packet) else {
            if let Some(index) = self.index(packet.id) {
                self.answer(index, Some(ErrorKind::Instruction), &[], wire, &mut reply);
            }
            return reply;
        };
        // A scenario's timed events count from the first write: the host's start of motion.
        self.written |= matches!(
            request,
            Request::Write { .. }
                | Request::RegWrite { .. }
                | Request::SyncWrite { .. }
                | Request::BulkWrite { .. }
        );
        match request {
            Request::SyncRead {
                address,
                length,
                ids,
            } => {
                for &id in ids {
                    if let Some(index) = self.index(id) {
                        let mut data = Vec::new();
                        let error = self.servos[index].read(address, length, &mut data).err();
                        self.answer(index, error, &data, wire, &mut reply);
                    }
                }
            }
            Request::SyncWrite { address, .. } => {
                for entry in request.sync_write_entries() {
                    if let Some(index) = self.index(entry.id)
                        && self.faults.error_reply.is_none()
                    {
                        let _ = self.servos[index].write(address, entry.data);
                    }
                }
            }
            Request::BulkRead { .. } => {
                for entry in request.bulk_read_entries() {
                    if let Some(index) = self.index(entry.id) {
                        let mut data = Vec::new();
                        let error = self.servos[index]
                            .read(entry.address, entry.length, &mut data)
                            .err();
                        self.answer(index, error, &data, wire, &mut reply);
                    }
                }
            }
            Request::BulkWrite { .. } => {
                for entry in request.bulk_write_entries() {
                    if let Some(index) = self.index(entry.id)
                        && self.faults.error_reply.is_none()
                    {
                        let _ = self.servos[index].write(entry.address, entry.data);
                    }
                }
            }
            single => {
                let targets: Vec<usize> = if packet.id == BROADCAST_ID {
                    (0..self.servos.len())
                        .filter(|&i| !self.faults.silent.contains(&self.servos[i].id()))
                        .collect()
                } else {
                    self.index(packet.id).into_iter().collect()
                };
                for index in targets {
                    let mut data = Vec::new();
                    let error = self.single(index, single, &mut data);
                    let level = self.servos[index].status_return_level();
                    let answers = match single {
                        Request::Ping => true,
                        Request::Read { .. } => level >= 1,
                        _ => level >= 2,
                    };
                    // Only Ping is answered to a broadcast.
                    if answers && (packet.id != BROADCAST_ID || matches!(single, Request::Ping)) {
                        self.answer(index, error, &data, wire, &mut reply);
                    }
                }
            }
        }
        reply
    }

    fn single(
        &mut self,
        index: usize,
        request: Request<'_>,
        data: &mut Vec<u8>,
    ) -> Option<ErrorKind> {
        if let Some(error) = self.faults.error_reply {
            return Some(error);
        }
        let servo = &mut self.servos[index];
        match request {
            Request::Ping => {
                data.extend_from_slice(&servo.model().model_number.to_le_bytes());
                data.push(servo.table()[6]);
                None
            }
            Request::Read { address, length } => servo.read(address, length, data).err(),
            Request::Write {
                address,
                data: bytes,
            } => servo.write(address, bytes).err(),
            Request::RegWrite {
                address,
                data: bytes,
            } => {
                self.registered[index] = Some((address, bytes.to_vec()));
                None
            }
            Request::Action => {
                let pending = self.registered[index].take();
                pending.and_then(|(address, bytes)| servo.write(address, &bytes).err())
            }
            Request::Reboot => {
                servo.reboot();
                self.registered[index] = None;
                None
            }
            Request::FactoryReset { mode } => servo.factory_reset(mode).err(),
            // Clear Multi-Turn: only meaningful in extended position mode with the shaft at
            // rest; the simulator keeps no turn count beyond the position itself.
            Request::Clear { .. } => {
                let mode = servo.table()[usize::from(address::OPERATING_MODE)];
                let moving = servo.table()[usize::from(address::MOVING)] != 0;
                (mode != 4 || moving).then_some(ErrorKind::ResultFail)
            }
            _ => Some(ErrorKind::Instruction),
        }
    }

    fn index(&self, id: u8) -> Option<usize> {
        if self.faults.silent.contains(&id) {
            return None;
        }
        self.servos.iter().position(|s| s.id() == id)
    }

    fn answer(
        &mut self,
        index: usize,
        error: Option<ErrorKind>,
        data: &[u8],
        wire: &mut Vec<u8>,
        reply: &mut Reply,
    ) {
        let servo = &self.servos[index];
        reply.delay_us += f64::from(servo.return_delay_us());
        if self.rng.chance(self.faults.drop_rate) {
            return;
        }
        if self.rng.chance(self.faults.late_reply_rate) {
            reply.delay_us += self.faults.late_reply_ms * 1000.0;
        }
        let error = self.faults.error_reply.or(error);
        let status = servo.status_error(error);
        let data = if error.is_some() { &[][..] } else { data };
        let mut buf = vec![0u8; data.len() * 2 + 16];
        let Ok(n) = encode::status(&mut buf, servo.id(), status, data) else {
            return;
        };
        if self.faults.corrupt_crc || self.rng.chance(self.faults.crc_error_rate) {
            buf[n - 1] ^= 0x5A;
        }
        for byte in &mut buf[..n] {
            if self.rng.chance(self.faults.corrupt_byte_rate) {
                *byte ^= 1 << self.rng.below(8);
            }
        }
        wire.extend_from_slice(&self.faults.garbage_before_reply);
        wire.extend_from_slice(&buf[..n]);
    }
}
