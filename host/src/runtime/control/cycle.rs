//! One cycle's state read: retried within the cycle when a reply was lost or corrupt, a
//! servo's hardware fault told apart, and the cycles without an answer counted in a row.

use crate::servo::{BusError, ChainError};

/// How one cycle's read went.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CycleRead {
    /// Read, after `retries` failed attempts (the last of which said `after`).
    Read {
        /// Failed attempts before the good one.
        retries: u32,
        /// What the last failed attempt said (empty without one).
        after: String,
    },
    /// A servo reported a hardware fault (no read this cycle).
    Fault(String),
    /// No read this cycle.
    Missed {
        /// Cycles in a row without a read, this one included.
        in_row: u32,
        /// What the last attempt said.
        last: String,
    },
}

/// The reads of successive cycles.
#[derive(Clone, Debug, Default)]
pub struct StateReads {
    missed_in_row: u32,
}

impl StateReads {
    /// Reads with `read` up to `attempts` times (at least once): a lost or corrupt reply is
    /// tried again, any other failure ends the cycle's attempts.
    pub fn read(
        &mut self,
        attempts: u32,
        mut read: impl FnMut() -> Result<(), ChainError>,
    ) -> CycleRead {
        let mut last = String::new();
        for attempt in 0..attempts.max(1) {
            match read() {
                Ok(()) => {
                    self.missed_in_row = 0;
                    return CycleRead::Read {
                        retries: attempt,
                        after: last,
                    };
                }
                Err(e @ ChainError::Hardware { .. }) => {
                    self.missed_in_row += 1;
                    return CycleRead::Fault(crate::error_chain(&e));
                }
                Err(e) => {
                    let retryable = matches!(
                        &e,
                        ChainError::Bus {
                            source: BusError::Timeout { .. } | BusError::Corrupt { .. },
                            ..
                        }
                    );
                    last = crate::error_chain(&e);
                    if !retryable {
                        break;
                    }
                }
            }
        }
        self.missed_in_row += 1;
        CycleRead::Missed {
            in_row: self.missed_in_row,
            last,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lost(id: u8) -> ChainError {
        ChainError::Bus {
            joint: "right_elbow".into(),
            id,
            source: BusError::Timeout { id },
        }
    }

    #[test]
    fn a_lost_reply_is_retried_within_the_cycle() {
        let mut reads = StateReads::default();
        let mut failures = 2;
        let outcome = reads.read(3, || {
            if failures > 0 {
                failures -= 1;
                Err(lost(4))
            } else {
                Ok(())
            }
        });
        let CycleRead::Read { retries, after } = outcome else {
            panic!("read on the third attempt: {outcome:?}");
        };
        assert_eq!(retries, 2);
        assert!(after.contains("servo 4"), "{after}");
        assert_eq!(
            reads.read(1, || Ok(())),
            CycleRead::Read {
                retries: 0,
                after: String::new()
            }
        );
    }

    #[test]
    fn missed_cycles_are_counted_in_a_row_and_a_read_resets_them() {
        let mut reads = StateReads::default();
        let mut calls = 0;
        let missed = reads.read(3, || {
            calls += 1;
            Err(lost(2))
        });
        assert_eq!(calls, 3, "every attempt tried");
        assert!(
            matches!(missed, CycleRead::Missed { in_row: 1, .. }),
            "{missed:?}"
        );
        assert!(matches!(
            reads.read(0, || Err(lost(2))),
            CycleRead::Missed { in_row: 2, .. }
        ));
        assert!(matches!(reads.read(1, || Ok(())), CycleRead::Read { .. }));
        assert!(matches!(
            reads.read(1, || Err(lost(2))),
            CycleRead::Missed { in_row: 1, .. }
        ));
    }

    #[test]
    fn a_hardware_fault_or_a_dead_port_is_not_retried() {
        let mut reads = StateReads::default();
        let mut calls = 0;
        let fault = reads.read(3, || {
            calls += 1;
            Err(ChainError::Hardware {
                joint: "right_elbow".into(),
                id: 4,
                faults: "overload".into(),
            })
        });
        assert_eq!(calls, 1);
        let CycleRead::Fault(why) = fault else {
            panic!("a fault: {fault:?}");
        };
        assert!(why.contains("overload"), "{why}");
        calls = 0;
        let dead = reads.read(3, || {
            calls += 1;
            Err(ChainError::Chain(BusError::Io(std::io::Error::other(
                "unplugged",
            ))))
        });
        assert_eq!(
            calls, 1,
            "only a lost or corrupt reply is worth another try"
        );
        // The fault's cycle had no read either: two in a row.
        assert!(
            matches!(dead, CycleRead::Missed { in_row: 2, .. }),
            "{dead:?}"
        );
    }
}
