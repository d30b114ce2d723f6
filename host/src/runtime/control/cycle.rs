//! One cycle's state read. It is never retried within its cycle (a retry costs a whole Sync
//! Read, and the cycle its period): a servo that did not answer has its angle missing this
//! cycle, the loop goes on with what it commanded, and the cycles without any answer are
//! counted in a row. A servo's hardware fault is told apart.

use crate::servo::{ChainError, Unanswered};

/// How one cycle's read went.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CycleRead {
    /// Every servo answered.
    Read,
    /// Some servos did not answer (their angles are missing this cycle).
    Partial {
        /// How many did not.
        missing: usize,
        /// Reads in a row the longest silent of them has missed, this one included.
        in_row: u32,
        /// Which servo that is, and why.
        why: String,
    },
    /// A servo reported a hardware fault.
    Fault(String),
    /// No servo answered.
    Missed {
        /// Cycles in a row without any answer, this one included.
        in_row: u32,
        /// Why.
        why: String,
    },
}

/// The reads of successive cycles.
#[derive(Clone, Debug, Default)]
pub struct StateReads {
    missed_in_row: u32,
}

impl StateReads {
    /// Classifies this cycle's read (`result` of [`crate::servo::ServoChain::read_positions`]).
    pub fn read(&mut self, result: Result<Option<Unanswered>, ChainError>) -> CycleRead {
        let read = match result {
            Ok(None) => CycleRead::Read,
            Ok(Some(unanswered)) => CycleRead::Partial {
                missing: unanswered.count,
                in_row: unanswered.in_row,
                why: crate::error_chain(&unanswered.longest),
            },
            Err(e @ ChainError::Hardware { .. }) => CycleRead::Fault(crate::error_chain(&e)),
            Err(e) => {
                self.missed_in_row += 1;
                return CycleRead::Missed {
                    in_row: self.missed_in_row,
                    why: crate::error_chain(&e),
                };
            }
        };
        self.missed_in_row = 0;
        read
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::BusError;

    fn lost(id: u8) -> ChainError {
        ChainError::Bus {
            joint: "right_elbow".into(),
            id,
            source: BusError::Timeout { id },
        }
    }

    #[test]
    fn cycles_without_any_answer_are_counted_in_a_row_and_any_answer_resets_them() {
        let mut reads = StateReads::default();
        assert_eq!(reads.read(Ok(None)), CycleRead::Read);
        assert!(matches!(
            reads.read(Err(lost(2))),
            CycleRead::Missed { in_row: 1, .. }
        ));
        let CycleRead::Missed { in_row: 2, why } = reads.read(Err(lost(2))) else {
            panic!("two in a row");
        };
        assert!(
            why.contains("servo 2") && why.contains("did not answer"),
            "{why}"
        );
        // One servo answering is an answer: the run hears the robot.
        let partial = reads.read(Ok(Some(Unanswered {
            count: 3,
            longest: lost(4),
            in_row: 5,
        })));
        let CycleRead::Partial {
            missing: 3,
            in_row: 5,
            why,
        } = partial
        else {
            panic!("partial: {partial:?}");
        };
        assert!(why.contains("servo 4"), "{why}");
        assert!(matches!(
            reads.read(Err(lost(2))),
            CycleRead::Missed { in_row: 1, .. }
        ));
    }

    #[test]
    fn a_hardware_fault_is_named_and_is_not_a_lost_answer() {
        let mut reads = StateReads::default();
        let fault = reads.read(Err(ChainError::Hardware {
            joint: "right_elbow".into(),
            id: 4,
            faults: "overload".into(),
        }));
        let CycleRead::Fault(why) = fault else {
            panic!("a fault: {fault:?}");
        };
        assert!(why.contains("overload") && why.contains("servo 4"), "{why}");
        assert!(matches!(
            reads.read(Err(lost(2))),
            CycleRead::Missed { in_row: 1, .. }
        ));
    }
}
