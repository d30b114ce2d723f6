//! Fault injection: what the wire gets wrong at random ([`Faults`]) and what happens to the
//! servos at given times ([`FaultEvent`], counted from the host's first write), together a [`Scenario`] that a TOML file describes:
//!
//! ```toml
//! seed = 7
//! [wire]
//! crc_error_rate = 0.01      # fraction of replies with a wrong CRC
//! corrupt_byte_rate = 0.001  # chance that each reply byte has a bit flipped
//! drop_rate = 0.01           # fraction of replies never sent
//! late_reply_rate = 0.01     # fraction of replies sent late …
//! late_reply_ms = 20.0       # … by this much
//! [[event]]
//! at_s = 5.0
//! servo = 3
//! fault = "overheat"         # overheat | overload | vanish | reappear
//! [[event]]
//! at_s = 8.0
//! fault = "close-port"
//! ```

use serde::Deserialize;

/// Faults on the wire, for testing the host's error handling.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Servos that stay silent (as if unplugged).
    pub silent: Vec<u8>,
    /// Answer every instruction with a wrong CRC.
    pub corrupt_crc: bool,
    /// Fraction of answers with a wrong CRC.
    pub crc_error_rate: f64,
    /// Chance that each byte of an answer has one bit flipped.
    pub corrupt_byte_rate: f64,
    /// Fraction of answers dropped.
    pub drop_rate: f64,
    /// Fraction of answers sent [`late_reply_ms`](Self::late_reply_ms) late.
    pub late_reply_rate: f64,
    /// How late a late answer is, ms.
    pub late_reply_ms: f64,
    /// Answer every instruction with this error instead of carrying it out.
    #[serde(skip)]
    pub error_reply: Option<firmware_shared::dynamixel::ErrorKind>,
    /// Bytes of garbage put on the wire before each answer.
    pub garbage_before_reply: Vec<u8>,
}

/// Something that happens to a servo or the port at a simulated time.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEvent {
    /// When, s of simulated time from the first instruction that writes to a servo (a
    /// conducting run's torque-on; pings and reads before it do not start the clock).
    pub at_s: f64,
    /// Which servo (not needed for `close-port`).
    #[serde(default)]
    pub servo: Option<u8>,
    /// What.
    pub fault: FaultKind,
}

/// The faults that happen at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// The servo's winding passes its temperature limit: Overheating, torque off.
    Overheat,
    /// The servo's output is held at its limit: Overload, torque off.
    Overload,
    /// The servo stops answering (cable pulled).
    Vanish,
    /// A vanished servo answers again.
    Reappear,
    /// The port closes: the simulator stops serving.
    ClosePort,
}

/// A whole fault scenario.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Seed of the random faults.
    #[serde(default)]
    pub seed: u64,
    /// Random faults on the wire.
    #[serde(default)]
    pub wire: Faults,
    /// Timed events, in any order.
    #[serde(default, rename = "event")]
    pub events: Vec<FaultEvent>,
}

impl Scenario {
    /// Checks what serde cannot: rates within 0–1, events with a servo where they need one.
    pub fn validate(&self) -> Result<(), String> {
        let w = &self.wire;
        for (name, rate) in [
            ("crc_error_rate", w.crc_error_rate),
            ("corrupt_byte_rate", w.corrupt_byte_rate),
            ("drop_rate", w.drop_rate),
            ("late_reply_rate", w.late_reply_rate),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return Err(format!("wire.{name} = {rate} is not between 0 and 1"));
            }
        }
        if !(w.late_reply_ms.is_finite() && w.late_reply_ms >= 0.0) {
            return Err(format!(
                "wire.late_reply_ms = {} is not ≥ 0",
                w.late_reply_ms
            ));
        }
        for (i, e) in self.events.iter().enumerate() {
            if !(e.at_s.is_finite() && e.at_s >= 0.0) {
                return Err(format!("event {}: at_s = {} is not ≥ 0", i + 1, e.at_s));
            }
            if e.fault != FaultKind::ClosePort && e.servo.is_none() {
                return Err(format!("event {}: {:?} needs a servo ID", i + 1, e.fault));
            }
        }
        Ok(())
    }
}

/// A small deterministic generator (xorshift64*), so that a seeded run repeats.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (any value).
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15 | 1)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// A uniform value in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// True with probability `p` (no draw when `p` is 0, so fault-free runs cost nothing).
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.uniform() < p
    }

    /// A uniform integer below `n` (n > 0).
    pub fn below(&mut self, n: u32) -> u32 {
        (self.uniform() * f64::from(n)) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_come_out_at_their_rate() {
        let mut rng = Rng::new(1);
        let hits = (0..100_000).filter(|_| rng.chance(0.1)).count();
        assert!((9_500..10_500).contains(&hits), "{hits}");
        assert!(!Rng::new(2).chance(0.0));
    }

    #[test]
    fn validation_names_the_field() {
        let mut s = Scenario::default();
        s.wire.drop_rate = 1.5;
        assert!(s.validate().unwrap_err().contains("drop_rate"));
        let s = Scenario {
            events: vec![FaultEvent {
                at_s: 1.0,
                servo: None,
                fault: FaultKind::Vanish,
            }],
            ..Scenario::default()
        };
        assert!(s.validate().unwrap_err().contains("needs a servo"));
    }
}
