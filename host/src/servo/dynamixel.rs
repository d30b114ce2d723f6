//! The servo bus over a serial port: instructions written by the `dynamixel2` crate, answers
//! read by the project's own parser with deadlines of the wire's time.
//!
//! Why not dynamixel2's readers: in a Sync Read one lost answer puts every later servo's answer
//! in the wrong place; a caller cannot bound the wait (every answer gets the ROBOTIS SDK's flat
//! 34 ms beyond its wire time, for a USB adapter's latency timer, so one lost answer costs three
//! and a half 100 Hz cycles); and dynamixel2 0.9.1 subtracts 2 from a status packet's length
//! field unchecked, which panics on a short header (see `host/tests/dynamixel2_short_status.rs`).
//! Here an answer is awaited for its wire time and the same 34 ms, or in a control cycle's
//! read only as long beyond its wire time as this port's answers usually come
//! ([`AnswerWait::Usual`], learnt in [`super::latency`]); a Sync Read keeps the answers that
//! came, and a malformed packet is an error like any other.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dynamixel2::{Bus, WriteError};
use firmware_shared::dynamixel::{
    BROADCAST_ID, Instruction, Packet, ParseError, Parser, StatusError,
};
use serial2::SerialPort;

use super::bus::{AnswerWait, BusError, PingReply, ServoBus, check_sync_read};
use super::latency::{REPLY_MARGIN, ReplyLatency};

/// Bytes of the driver's write buffer: a Sync Write to 32 servos of 4 bytes, stuffed.
const BUFFER_BYTES: usize = 1024;
/// The largest packet the reader takes, bytes.
const PACKET_BYTES: usize = 1024;
/// A status packet's bytes besides its parameters: header, ID, length, instruction, error, CRC.
const STATUS_OVERHEAD: usize = 11;
/// The longest a servo waits before it answers: Return Delay Time 254 × 2 µs.
const MAX_RETURN_DELAY: Duration = Duration::from_micros(508);

/// Servos on a serial port: a USB adapter such as the U2D2, or the simulator's pseudo-terminal.
pub struct DynamixelBus {
    bus: Bus<Vec<u8>, Vec<u8>>,
    /// A second handle on the port, for the answers (its own read timeout).
    reader: SerialPort,
    parser: Parser<PACKET_BYTES>,
    /// Packets (or broken ones) read but not yet taken.
    events: VecDeque<Result<Packet<PACKET_BYTES>, ParseError>>,
    received: Vec<u8>,
    wait: AnswerWait,
    latency: ReplyLatency,
    path: PathBuf,
}

impl DynamixelBus {
    /// Opens `path` at `baud` bits per second (8N1, raw).
    pub fn open(path: &Path, baud: u32) -> Result<Self, BusError> {
        let cannot_open = |e: std::io::Error| {
            BusError::Io(std::io::Error::new(
                e.kind(),
                format!("cannot open {}: {e}", path.display()),
            ))
        };
        let bus = Bus::open_with_buffers(path, baud, vec![0; BUFFER_BYTES], vec![0; BUFFER_BYTES])
            .map_err(cannot_open)?;
        let reader = bus.serial_port().try_clone().map_err(cannot_open)?;
        Ok(Self {
            bus,
            reader,
            parser: Parser::new(),
            events: VecDeque::new(),
            received: vec![0; 256],
            wait: AnswerWait::Patient,
            latency: ReplyLatency::new(),
            path: path.to_path_buf(),
        })
    }

    /// The port's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The baud rate.
    pub fn baud(&self) -> u32 {
        self.bus.baud_rate()
    }

    /// Changes the port's baud rate (for scanning).
    pub fn set_baud(&mut self, baud: u32) -> Result<(), BusError> {
        Ok(self.bus.set_baud_rate(baud)?)
    }

    /// Time for `bytes` on the wire at the port's baud rate (10 bits a byte).
    fn wire_time(&self, bytes: usize) -> Duration {
        let baud = u64::from(self.bus.baud_rate().max(1));
        Duration::from_nanos(bytes as u64 * 10 * 1_000_000_000 / baud)
    }

    /// When `answers` answers of `params` parameters each, sent in turn after `request_bytes`
    /// of instruction, are all due at the latest.
    fn due(&self, request_bytes: usize, answers: usize, params: usize) -> Instant {
        let one = self.wire_time(STATUS_OVERHEAD + params) + MAX_RETURN_DELAY;
        Instant::now() + self.wire_time(request_bytes) + one * answers as u32
    }

    /// Drops what is left of earlier answers, as dynamixel2 empties the port's input before
    /// each instruction.
    fn forget_answers(&mut self) {
        self.parser.reset();
        self.events.clear();
    }

    /// Writes an instruction.
    fn send(
        &mut self,
        id: u8,
        instruction: Instruction,
        params: usize,
        encode: impl FnOnce(&mut [u8]),
    ) -> Result<(), BusError> {
        self.forget_answers();
        self.bus
            .write_instruction(id, instruction as u8, params, encode)
            .map_err(write_error)
    }

    /// The next status packet, or `None` once `due` and the margin of the [`AnswerWait`] have
    /// passed. Bytes that are not a packet are skipped; a packet that is framed but broken is an
    /// error naming its ID.
    fn next_status(
        &mut self,
        due: Instant,
    ) -> Result<Option<Packet<PACKET_BYTES>>, (u8, ParseError)> {
        let deadline = due
            + match self.wait {
                AnswerWait::Patient => REPLY_MARGIN,
                AnswerWait::Usual => self.latency.floor(),
            };
        loop {
            while let Some(event) = self.events.pop_front() {
                match event {
                    Ok(packet) if packet.is_status() => {
                        self.latency
                            .record(Instant::now().saturating_duration_since(due));
                        return Ok(Some(packet));
                    }
                    Ok(_) => {} // an instruction echoed by a half-duplex adapter
                    Err(e) => return Err((parse_error_id(&e), e)),
                }
            }
            let Some(left) = deadline
                .checked_duration_since(Instant::now())
                .filter(|d| !d.is_zero())
            else {
                return Ok(None);
            };
            // serial2 waits whole milliseconds (rounded down): under one it would not wait at
            // all and this loop would spin a core through every Sync Read, so the last fraction
            // is slept in steps of 0.2 ms between reads that do not wait.
            let short = left < Duration::from_millis(1);
            let timeout = if short { Duration::ZERO } else { left };
            if self.reader.set_read_timeout(timeout).is_err() {
                return Ok(None);
            }
            match self.reader.read(&mut self.received) {
                Ok(n) => {
                    let events = &mut self.events;
                    self.parser
                        .feed(&self.received[..n], |event| events.push_back(event));
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
                    ) =>
                {
                    if short {
                        std::thread::sleep(left.min(Duration::from_micros(200)));
                    }
                }
                Err(_) => return Ok(None),
            }
        }
    }

    /// One servo's answer to an instruction sent to it: its parameters and alert bit. Answers
    /// of other servos (late ones, to an earlier instruction) are skipped; a broken packet of
    /// this servo's is too, in case a good one follows before the deadline.
    fn answer(
        &mut self,
        id: u8,
        due: Instant,
        params: Option<usize>,
    ) -> Result<(Vec<u8>, bool), BusError> {
        let mut garbled = None;
        loop {
            let packet = match self.next_status(due) {
                Ok(Some(packet)) => packet,
                Ok(None) => {
                    return Err(match garbled {
                        Some(detail) => BusError::Corrupt { id, detail },
                        None => BusError::Timeout { id },
                    });
                }
                Err((from, e)) => {
                    if from == id || from == BROADCAST_ID {
                        garbled.get_or_insert(format!("{e:?}"));
                    }
                    continue;
                }
            };
            if packet.id != id || params.is_some_and(|p| p != packet.params.len()) {
                continue;
            }
            let status = packet.status.unwrap_or(StatusError::OK);
            if let Some(kind) = status.error {
                return Err(BusError::Refused { id, kind });
            }
            return Ok((packet.params.to_vec(), status.alert));
        }
    }
}

fn parse_error_id(e: &ParseError) -> u8 {
    match *e {
        ParseError::Crc { id, .. }
        | ParseError::LengthTooShort { id, .. }
        | ParseError::TooLong { id, .. } => id,
        _ => BROADCAST_ID,
    }
}

fn write_error(e: WriteError) -> BusError {
    match e {
        WriteError::Write(io) | WriteError::DiscardBuffer(io) => BusError::Io(io),
        WriteError::BufferTooSmall(b) => BusError::Usage(format!(
            "instruction of {} bytes exceeds the {}-byte buffer",
            b.required_size, b.total_size
        )),
    }
}

/// An instruction's bytes on the wire besides its parameters (unstuffed).
const INSTRUCTION_OVERHEAD: usize = 10;

fn ping_reply(id: u8, params: &[u8], alert: bool) -> Result<PingReply, BusError> {
    match params {
        [low, high, firmware] => Ok(PingReply {
            model_number: u16::from_le_bytes([*low, *high]),
            firmware: *firmware,
            alert,
        }),
        other => Err(BusError::Corrupt {
            id,
            detail: format!("ping answer of {} bytes", other.len()),
        }),
    }
}

impl ServoBus for DynamixelBus {
    fn ping(&mut self, id: u8) -> Result<PingReply, BusError> {
        self.send(id, Instruction::Ping, 0, |_| ())?;
        let due = self.due(INSTRUCTION_OVERHEAD, 1, 3);
        let (params, alert) = self.answer(id, due, Some(3))?;
        ping_reply(id, &params, alert)
    }

    fn broadcast_ping(&mut self, found: &mut Vec<(u8, PingReply)>) -> Result<(), BusError> {
        self.send(BROADCAST_ID, Instruction::Ping, 0, |_| ())?;
        // Every ID may answer, in turn.
        let due = self.due(INSTRUCTION_OVERHEAD, 253, 3);
        loop {
            match self.next_status(due) {
                Ok(Some(packet)) => {
                    let status = packet.status.unwrap_or(StatusError::OK);
                    if status.error.is_none()
                        && let Ok(reply) = ping_reply(packet.id, &packet.params, status.alert)
                    {
                        found.push((packet.id, reply));
                    }
                }
                Ok(None) => return Ok(()),
                // A garbled answer among many: the scan reports those it could read.
                Err(_) => {}
            }
        }
    }

    fn read(&mut self, id: u8, address: u16, out: &mut [u8]) -> Result<bool, BusError> {
        let length =
            u16::try_from(out.len()).map_err(|_| BusError::Usage("read too long".into()))?;
        self.send(id, Instruction::Read, 4, |params| {
            params[..2].copy_from_slice(&address.to_le_bytes());
            params[2..4].copy_from_slice(&length.to_le_bytes());
        })?;
        let due = self.due(INSTRUCTION_OVERHEAD + 4, 1, out.len());
        let (params, alert) = self.answer(id, due, None)?;
        if params.len() != out.len() {
            return Err(BusError::Corrupt {
                id,
                detail: format!("{} bytes read, {} asked", params.len(), out.len()),
            });
        }
        out.copy_from_slice(&params);
        Ok(alert)
    }

    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError> {
        self.send(id, Instruction::Write, 2 + data.len(), |params| {
            params[..2].copy_from_slice(&address.to_le_bytes());
            params[2..].copy_from_slice(data);
        })?;
        let due = self.due(INSTRUCTION_OVERHEAD + 2 + data.len(), 1, 0);
        Ok(self.answer(id, due, Some(0))?.1)
    }

    fn sync_write(&mut self, address: u16, length: u16, records: &[u8]) -> Result<(), BusError> {
        let stride = 1 + usize::from(length);
        if !records.len().is_multiple_of(stride) {
            return Err(BusError::Usage(format!(
                "sync write records of {} bytes do not divide into {stride}-byte records",
                records.len()
            )));
        }
        let entries =
            records
                .chunks_exact(stride)
                .map(|r| dynamixel2::instructions::SyncWriteData {
                    motor_id: r[0],
                    data: &r[1..],
                });
        self.forget_answers();
        self.bus
            .sync_write(address, length, entries)
            .map_err(write_error)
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
        self.send(
            BROADCAST_ID,
            Instruction::SyncRead,
            4 + ids.len(),
            |params| {
                params[..2].copy_from_slice(&address.to_le_bytes());
                params[2..4].copy_from_slice(&length.to_le_bytes());
                params[4..].copy_from_slice(ids);
            },
        )?;
        let stride = usize::from(length);
        let due = self.due(INSTRUCTION_OVERHEAD + 4 + ids.len(), ids.len(), stride);
        let mut failure = None;
        // The servos answer in turn; any answer may be lost. Each answer fills its servo's
        // slot (a later one of the same servo replaces an earlier, late one).
        while answers.iter().any(Option::is_none) {
            let packet = match self.next_status(due) {
                Ok(Some(packet)) => packet,
                Ok(None) => break,
                Err((id, e)) => {
                    if ids.contains(&id) {
                        failure.get_or_insert(BusError::Corrupt {
                            id,
                            detail: format!("{e:?}"),
                        });
                    }
                    continue;
                }
            };
            let Some(index) = ids.iter().position(|&id| id == packet.id) else {
                continue;
            };
            let status = packet.status.unwrap_or(StatusError::OK);
            if let Some(kind) = status.error {
                failure.get_or_insert(BusError::Refused {
                    id: packet.id,
                    kind,
                });
                continue;
            }
            if packet.params.len() != stride {
                continue; // a late answer to another instruction
            }
            out[index * stride..(index + 1) * stride].copy_from_slice(&packet.params);
            answers[index] = Some(status.alert);
        }
        if answers.iter().all(Option::is_none) {
            self.latency.unanswered();
        }
        if let Some(index) = answers.iter().position(Option::is_none) {
            return Err(failure.unwrap_or(BusError::Timeout { id: ids[index] }));
        }
        Ok(())
    }

    fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.send(id, Instruction::Reboot, 0, |_| ())?;
        let due = self.due(INSTRUCTION_OVERHEAD, 1, 0);
        self.answer(id, due, Some(0)).map(|_| ())
    }

    fn set_answer_wait(&mut self, wait: AnswerWait) {
        self.wait = wait;
    }
}
