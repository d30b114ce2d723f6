//! The servo bus trait: what the runtime needs from a chain of Dynamixel servos.

use firmware_shared::dynamixel::ErrorKind;

/// What a Ping answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PingReply {
    /// Model number (1030 for an XM430-W210).
    pub model_number: u16,
    /// Firmware version.
    pub firmware: u8,
    /// The alert bit: the servo has a hardware error.
    pub alert: bool,
}

/// Why a bus transfer failed. Each error names the servo when one is known.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The servo did not answer in time.
    #[error("servo {id} did not answer (timeout)")]
    Timeout {
        /// The servo.
        id: u8,
    },
    /// The answer was garbled: bad CRC, wrong ID, wrong length.
    #[error("servo {id}: garbled answer: {detail}")]
    Corrupt {
        /// The servo asked.
        id: u8,
        /// What was wrong.
        detail: String,
    },
    /// The servo refused the instruction (its status packet carries an error).
    #[error("servo {id} refused the instruction: {}", kind.describe())]
    Refused {
        /// The servo.
        id: u8,
        /// Its error.
        kind: ErrorKind,
    },
    /// The serial port failed.
    #[error("serial port")]
    Io(#[from] std::io::Error),
    /// A call with inconsistent arguments (a programming error, reported instead of panicking).
    #[error("bad bus call: {0}")]
    Usage(String),
}

/// A chain of servos behind one port. Implementations: [`DynamixelBus`](super::DynamixelBus)
/// (a real serial port, or the simulator's pseudo-terminal) and
/// [`VirtualServoBus`](super::VirtualServoBus) (the simulator's servos in memory).
///
/// # Implementation
/// Calls made every control cycle (`sync_write`, `sync_read`) take caller-owned buffers and must
/// not allocate. A status packet with the alert bit set is not an error: the instruction ran;
/// report the bit (in [`PingReply::alert`] and a Sync Read's `answers`) so that the caller reads the hardware
/// error status.
pub trait ServoBus {
    /// Pings one servo.
    fn ping(&mut self, id: u8) -> Result<PingReply, BusError>;

    /// Pings every servo at once (broadcast); appends each answer with its ID to `found`.
    fn broadcast_ping(&mut self, found: &mut Vec<(u8, PingReply)>) -> Result<(), BusError>;

    /// Reads `out.len()` bytes at `address`; returns the alert bit.
    fn read(&mut self, id: u8, address: u16, out: &mut [u8]) -> Result<bool, BusError>;

    /// Writes `data` at `address`; returns the alert bit.
    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError>;

    /// Writes `length` bytes at `address` of several servos in one packet: `records` is
    /// `(id, data…)` records of `1 + length` bytes. No servo answers.
    fn sync_write(&mut self, address: u16, length: u16, records: &[u8]) -> Result<(), BusError>;

    /// Reads `length` bytes at `address` of each of `ids` in one packet into `out`
    /// (`ids.len() · length` bytes, in the order of `ids`). `answers[i]` is `Some(alert bit)`
    /// for each servo that answered, its bytes in `out`, and `None` for one that did not. An
    /// error names the first servo without an answer; the answers that came are kept.
    fn sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
        out: &mut [u8],
        answers: &mut [Option<bool>],
    ) -> Result<(), BusError>;

    /// Restarts one servo, clearing its hardware error (torque comes back off).
    fn reboot(&mut self, id: u8) -> Result<(), BusError>;

    /// How long answers are awaited beyond their due time from now on ([`AnswerWait`]).
    /// Buses that never wait ignore it.
    fn set_answer_wait(&mut self, wait: AnswerWait) {
        let _ = wait;
    }
}

/// How long a bus awaits an answer beyond its due time (the request's and the answers' wire
/// time and the servos' Return Delay Times).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AnswerWait {
    /// The ROBOTIS SDK's 34 ms: start-up, pings, a servo's fault.
    #[default]
    Patient,
    /// As late as this port's answers usually come (learnt from them, 1–34 ms): a control
    /// cycle's read, where a lost answer should cost a few milliseconds, not the cycle.
    Usual,
}

/// Checks the buffers of a [`ServoBus::sync_read`] call.
pub(crate) fn check_sync_read(
    length: u16,
    ids: &[u8],
    out: &[u8],
    answers: &[Option<bool>],
) -> Result<(), BusError> {
    if out.len() != ids.len() * usize::from(length) || answers.len() != ids.len() {
        return Err(BusError::Usage(format!(
            "sync read of {} bytes from {} servos needs {} data bytes and {} answer slots, got {} and {}",
            length,
            ids.len(),
            ids.len() * usize::from(length),
            ids.len(),
            out.len(),
            answers.len()
        )));
    }
    Ok(())
}
