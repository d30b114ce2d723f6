//! The servo bus over a serial port, on the `dynamixel2` crate.

use std::path::{Path, PathBuf};

use dynamixel2::{Bus, InvalidMessage, ReadError, TransferError, WriteError};
use firmware_shared::dynamixel::{ErrorKind, Instruction, StatusError};

use super::bus::{BusError, PingReply, ServoBus, check_sync_read};

/// Bytes of the driver's read and write buffers: a Sync Write to 32 servos of 4 bytes, stuffed.
const BUFFER_BYTES: usize = 1024;

/// Servos on a serial port: a USB adapter such as the U2D2, or the simulator's pseudo-terminal.
pub struct DynamixelBus {
    bus: Bus<Vec<u8>, Vec<u8>>,
    path: PathBuf,
}

impl DynamixelBus {
    /// Opens `path` at `baud` bits per second (8N1, raw).
    pub fn open(path: &Path, baud: u32) -> Result<Self, BusError> {
        let bus = Bus::open_with_buffers(path, baud, vec![0; BUFFER_BYTES], vec![0; BUFFER_BYTES])
            .map_err(|e| {
                BusError::Io(std::io::Error::new(
                    e.kind(),
                    format!("cannot open {}: {e}", path.display()),
                ))
            })?;
        Ok(Self {
            bus,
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
}

fn read_error(id: u8, e: ReadError) -> BusError {
    match e {
        ReadError::Io(io) if io.kind() == std::io::ErrorKind::TimedOut => BusError::Timeout { id },
        ReadError::Io(io) => BusError::Io(io),
        ReadError::MotorError(m) => BusError::Refused {
            id,
            kind: StatusError::from_byte(m.raw)
                .error
                .unwrap_or(ErrorKind::ResultFail),
        },
        ReadError::InvalidMessage(m) => BusError::Corrupt {
            id,
            detail: format!("{m:?}"),
        },
        ReadError::BufferFull(b) => BusError::Corrupt {
            id,
            detail: format!("answer longer than the {}-byte buffer", b.total_size),
        },
    }
}

/// In a Sync Read the servos answer in turn: an answer from a later servo in the place of
/// `id`'s means that `id` did not answer.
fn sync_read_error(id: u8, ids: &[u8], e: ReadError) -> BusError {
    match e {
        ReadError::InvalidMessage(InvalidMessage::InvalidPacketId(p))
            if p.expected == Some(id) && ids.contains(&p.actual) =>
        {
            BusError::Timeout { id }
        }
        e => read_error(id, e),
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

fn transfer_error(id: u8, e: TransferError) -> BusError {
    match e {
        TransferError::WriteError(w) => write_error(w),
        TransferError::ReadError(r) => read_error(id, r),
    }
}

impl ServoBus for DynamixelBus {
    fn ping(&mut self, id: u8) -> Result<PingReply, BusError> {
        let reply = self.bus.ping(id).map_err(|e| transfer_error(id, e))?;
        Ok(PingReply {
            model_number: reply.data.model,
            firmware: reply.data.firmware,
            alert: reply.alert,
        })
    }

    fn broadcast_ping(&mut self, found: &mut Vec<(u8, PingReply)>) -> Result<(), BusError> {
        let replies = self.bus.scan().map_err(write_error)?;
        for reply in replies {
            let reply =
                reply.map_err(|e| read_error(firmware_shared::dynamixel::BROADCAST_ID, e))?;
            found.push((
                reply.motor_id,
                PingReply {
                    model_number: reply.data.model,
                    firmware: reply.data.firmware,
                    alert: reply.alert,
                },
            ));
        }
        Ok(())
    }

    fn read(&mut self, id: u8, address: u16, out: &mut [u8]) -> Result<bool, BusError> {
        let length =
            u16::try_from(out.len()).map_err(|_| BusError::Usage("read too long".into()))?;
        // transfer_single rather than read(): no allocation.
        let status = self
            .bus
            .transfer_single(id, Instruction::Read as u8, 4, length, |params| {
                params[..2].copy_from_slice(&address.to_le_bytes());
                params[2..4].copy_from_slice(&length.to_le_bytes());
            })
            .map_err(|e| transfer_error(id, e))?;
        let params = status.parameters();
        if params.len() != out.len() {
            return Err(BusError::Corrupt {
                id,
                detail: format!("{} bytes read, {} asked", params.len(), out.len()),
            });
        }
        out.copy_from_slice(params);
        Ok(status.alert())
    }

    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError> {
        let reply = self
            .bus
            .write(id, address, data)
            .map_err(|e| transfer_error(id, e))?;
        Ok(reply.alert)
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
        alerts: &mut [bool],
    ) -> Result<(), BusError> {
        check_sync_read(length, ids, out, alerts)?;
        let stride = usize::from(length);
        let mut failure = None;
        let mut index = 0;
        self.bus
            .sync_read_cb(ids, address, length, |reply| {
                let id = ids[index.min(ids.len() - 1)];
                match reply {
                    Ok(r) if failure.is_none() => {
                        out[index * stride..(index + 1) * stride].copy_from_slice(r.data);
                        alerts[index] = r.alert;
                    }
                    Ok(_) => {}
                    Err(e) => {
                        if failure.is_none() {
                            failure = Some(sync_read_error(id, ids, e));
                        }
                    }
                }
                index += 1;
            })
            .map_err(write_error)?;
        failure.map_or(Ok(()), Err)
    }

    fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.bus.reboot(id).map_err(|e| transfer_error(id, e))?;
        Ok(())
    }
}
