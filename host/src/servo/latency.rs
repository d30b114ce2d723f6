//! How late a port's answers come beyond their wire time, learnt from the port, so that a
//! control cycle's deadline gives up on an answer only once it is really lost.
//!
//! A servo's answer is due after the instruction's and the answer's bytes have crossed the wire
//! and the servo's Return Delay Time; what comes on top is the port's own latency: a USB
//! adapter's latency timer (16 ms by default on FTDI chips, 1 ms when set as ROBOTIS
//! recommends), a pseudo-terminal's scheduling on a loaded machine. The floor a cycle's
//! deadline leaves an answer is three times the 10th percentile of how late the last 256
//! answers came, plus 1.5 ms, within 1.5–34 ms (the ROBOTIS SDK's allowance, also the floor until
//! 32 answers have come). A port's latency timer delays every answer, so it moves the 10th
//! percentile; a late servo does not, though it holds up the answers behind it and the reads
//! queued after it until the bus is free (half the reads and more when one in ten is 15 ms late
//! at 100 Hz), and waiting for those would cost the cycles their period.

use std::collections::VecDeque;
use std::time::Duration;

/// The most an answer is awaited beyond its wire time: the ROBOTIS SDK's allowance.
pub const REPLY_MARGIN: Duration = Duration::from_millis(34);
/// The least.
pub const MIN_MARGIN: Duration = Duration::from_micros(1_500);
/// Answers it takes before the floor follows the port.
const WARM_UP: usize = 32;
/// Answers remembered.
const WINDOW: usize = 256;

/// The recent answers' lateness.
#[derive(Clone, Debug)]
pub struct ReplyLatency {
    late_us: VecDeque<u32>,
    sorted: Vec<u32>,
    floor: Duration,
}

impl Default for ReplyLatency {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplyLatency {
    /// No answers yet.
    pub fn new() -> Self {
        Self {
            late_us: VecDeque::with_capacity(WINDOW),
            sorted: Vec::with_capacity(WINDOW),
            floor: REPLY_MARGIN,
        }
    }

    /// The least time beyond its due time that a deadline should leave an answer.
    pub fn floor(&self) -> Duration {
        self.floor
    }

    /// An answer came `late` after it was due (zero when early).
    pub fn record(&mut self, late: Duration) {
        if self.late_us.len() == WINDOW {
            self.late_us.pop_front();
        }
        self.late_us
            .push_back(u32::try_from(late.as_micros()).unwrap_or(u32::MAX));
        if self.late_us.len() < WARM_UP {
            return;
        }
        // No allocation: the buffer holds the whole window.
        self.sorted.clear();
        self.sorted.extend(self.late_us.iter().copied());
        let rank = self.sorted.len() / 10;
        let (_, low, _) = self.sorted.select_nth_unstable(rank);
        let floor = MIN_MARGIN + Duration::from_micros(3 * u64::from(*low));
        self.floor = floor.clamp(MIN_MARGIN, REPLY_MARGIN);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: Duration = Duration::from_micros(1);

    #[test]
    fn the_full_allowance_holds_until_the_port_is_known() {
        let mut latency = ReplyLatency::new();
        for _ in 0..WARM_UP - 1 {
            latency.record(100 * US);
            assert_eq!(latency.floor(), REPLY_MARGIN);
        }
        latency.record(100 * US);
        assert_eq!(latency.floor(), MIN_MARGIN + 300 * US);
    }

    #[test]
    fn a_few_late_answers_do_not_raise_the_floor_but_a_slow_port_does() {
        let mut latency = ReplyLatency::new();
        for i in 0..WINDOW {
            // Most answers held up by a late servo ahead of them or the bus it kept busy.
            let late = if i % 5 == 0 { 300 } else { 15_000 };
            latency.record(late * US);
        }
        assert_eq!(latency.floor(), MIN_MARGIN + 900 * US);
        // A USB adapter at its default 16 ms latency timer (and a USB frame): the ROBOTIS
        // allowance.
        for _ in 0..WINDOW {
            latency.record(17_000 * US);
        }
        assert_eq!(latency.floor(), REPLY_MARGIN);
        // A pseudo-terminal that answers on time.
        for _ in 0..WINDOW {
            latency.record(Duration::ZERO);
        }
        assert_eq!(latency.floor(), MIN_MARGIN);
    }
}
