//! How late a port's answers come beyond their wire time, learnt from the port, so that a
//! control cycle's read gives up on an answer as soon as it is really lost.
//!
//! A servo's answer is due after the instruction's and the answer's bytes have crossed the wire
//! and the servo's Return Delay Time; what comes on top is the port's own latency: a USB
//! adapter's latency timer (16 ms by default on FTDI chips, 1 ms when set as ROBOTIS
//! recommends), a pseudo-terminal's scheduling on a loaded machine. A cycle's read awaits an
//! answer beyond its due time twice the 3rd quartile of how late the last 256 answers came,
//! plus 1 ms, within 1–34 ms (the ROBOTIS SDK's allowance, also the wait until 32 answers have
//! come), twice as long after each read beyond the fourth in a row that no servo answered. A
//! port's latency timer delays every answer, so it moves the quartile; servos late by tens of
//! milliseconds, even one answer in five, do not (the 95th percentile did, once a wait grew
//! long enough to hear them, and then every lost answer cost 20 ms). An answer later than the
//! wait is lost, which the cycle survives. At 1 Mbps and the servos' default Return Delay Time the Sync
//! Write and Sync Read of ten servos take 7.5 of a 100 Hz cycle's 10 ms: a lost answer may
//! cost little more than a millisecond.

use std::collections::VecDeque;
use std::time::Duration;

/// The most an answer is awaited beyond its wire time: the ROBOTIS SDK's allowance.
pub const REPLY_MARGIN: Duration = Duration::from_millis(34);
/// The least.
pub const MIN_MARGIN: Duration = Duration::from_micros(1_000);
/// Reads in a row without any answer before the waits double (under 5 % of each wire fault,
/// a third of the reads lose every answer, a few of them in a row).
const BACKOFF_AFTER: u32 = 4;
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
    /// Reads in a row that no servo answered: past [`BACKOFF_AFTER`] each doubles the wait, so
    /// that a port that slowed down all at once (whose answers, all lost, teach nothing) is
    /// heard again before the run gives the servos up.
    unanswered_in_row: u32,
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
            unanswered_in_row: 0,
        }
    }

    /// How long beyond its due time a control cycle's read should await an answer.
    pub fn floor(&self) -> Duration {
        let doublings = (self.unanswered_in_row.saturating_add(1))
            .saturating_sub(BACKOFF_AFTER)
            .min(6);
        (self.floor * (1 << doublings)).min(REPLY_MARGIN)
    }

    /// No servo answered a read.
    pub fn unanswered(&mut self) {
        self.unanswered_in_row = self.unanswered_in_row.saturating_add(1);
    }

    /// An answer came `late` after it was due (zero when early).
    pub fn record(&mut self, late: Duration) {
        self.unanswered_in_row = 0;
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
        let rank = self.sorted.len() * 3 / 4;
        let (_, usual, _) = self.sorted.select_nth_unstable(rank);
        let floor = MIN_MARGIN + Duration::from_micros(2 * u64::from(*usual));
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
        assert_eq!(latency.floor(), MIN_MARGIN + 200 * US);
    }

    #[test]
    fn a_few_late_answers_do_not_raise_the_floor_but_a_slow_port_does() {
        let mut latency = ReplyLatency::new();
        for i in 0..WINDOW {
            // One answer in five held up 15 ms by a late servo ahead of it.
            let late = if i % 5 == 0 { 15_000 } else { 300 };
            latency.record(late * US);
        }
        assert_eq!(latency.floor(), MIN_MARGIN + 600 * US);
        // A USB adapter at its default 16 ms latency timer (and a USB frame): the ROBOTIS
        // allowance.
        for _ in 0..WINDOW {
            latency.record(17_000 * US);
        }
        assert_eq!(latency.floor(), REPLY_MARGIN);
        // At a 1 ms latency timer.
        for _ in 0..WINDOW {
            latency.record(1_000 * US);
        }
        assert_eq!(latency.floor(), MIN_MARGIN + 2_000 * US);
        // A pseudo-terminal that answers on time.
        for _ in 0..WINDOW {
            latency.record(Duration::ZERO);
        }
        assert_eq!(latency.floor(), MIN_MARGIN);
    }

    #[test]
    fn reads_unanswered_in_a_row_lengthen_the_wait_until_an_answer_comes() {
        let mut latency = ReplyLatency::new();
        for _ in 0..WINDOW {
            latency.record(Duration::ZERO);
        }
        // The port slows down all at once: its answers are lost, and teach nothing. A few
        // reads lost in a row happen under wire faults; more double the wait each time.
        for _ in 1..BACKOFF_AFTER {
            latency.unanswered();
            assert_eq!(latency.floor(), MIN_MARGIN);
        }
        for k in 1..=4 {
            latency.unanswered();
            assert_eq!(latency.floor(), MIN_MARGIN * (1 << k));
        }
        for _ in 0..10 {
            latency.unanswered();
        }
        assert_eq!(latency.floor(), REPLY_MARGIN);
        // One comes: the learnt wait again.
        latency.record(Duration::ZERO);
        assert_eq!(latency.floor(), MIN_MARGIN);
    }
}
