//! Whether an input device delivers its samples in real time. A live run's timeline is the
//! wall clock from the start of capture; a device that delivers faster (an unpaced ALSA `file`
//! or `null` device, a pipe) or slower (a stalled driver, a rate it does not really run at) than
//! its rate says is not a microphone, and the robot would conduct music that is not being heard.

use std::fmt;

/// Capture time before the pace is judged, s: a device's first buffers may come in a burst.
pub const SETTLE_S: f64 = 3.0;

/// How far ahead of the wall clock a device's samples may be, s, beyond [`DRIFT`]: a device
/// cannot deliver what it has not yet captured.
pub const AHEAD_S: f64 = 0.5;

/// How far behind it they may be, s, beyond [`DRIFT`]: a device may deliver in large blocks
/// (the monitor of PulseAudio's null sink gives 2 s at a time while nothing plays into it, and
/// is up to 4 s behind).
pub const BEHIND_S: f64 = 5.0;

/// How long a device may go without calling back, s (the monitor of PulseAudio's idle null
/// sink calls back every 2 s).
pub const QUIET_S: f64 = 3.0;

/// How far the delivery rate may stray from the device's rate (a sound card's crystal is within
/// 0.01 %; a device that claims 48 kHz and runs at 44.1 kHz is 8 % off).
pub const DRIFT: f64 = 0.02;

/// A device that does not deliver in real time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PaceFault {
    /// Its samples run ahead of or behind the wall clock.
    OffTheClock {
        /// Samples delivered per second of wall clock over the device's rate.
        speed: f64,
        /// The device's rate, Hz.
        rate_hz: u32,
        /// Over how long, s.
        over_s: f64,
    },
    /// It has stopped calling back.
    Silent {
        /// For how long, s.
        for_s: f64,
    },
}

impl fmt::Display for PaceFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            PaceFault::OffTheClock {
                speed,
                rate_hz,
                over_s,
            } => write!(
                f,
                "the input device delivers its samples at {speed:.2}× real time ({:.0} a second \
                 for a {rate_hz} Hz device, over {over_s:.1} s): it is {}; a live run needs a \
                 device that captures in real time",
                speed * f64::from(rate_hz),
                if speed > 1.0 {
                    "not paced by a clock (an ALSA file or null device, a pipe?)"
                } else {
                    "falling behind the clock (a stalled driver, a rate it does not run at?)"
                }
            ),
            PaceFault::Silent { for_s } => write!(
                f,
                "the input device has delivered nothing for {for_s:.1} s (the sound server gone, \
                 the device unplugged?)"
            ),
        }
    }
}

/// Judges a device that has delivered `delivered` samples (pushed or lost) at `rate_hz`,
/// `elapsed_s` after capture started, the last of them `quiet_s` ago: a fault when it has been
/// quiet for more than [`QUIET_S`], or when, after [`SETTLE_S`], its samples are further ahead
/// of the wall clock than [`AHEAD_S`] or further behind it than [`BEHIND_S`], beyond [`DRIFT`]
/// of the time elapsed.
pub fn check(delivered: u64, rate_hz: u32, elapsed_s: f64, quiet_s: f64) -> Option<PaceFault> {
    if quiet_s > QUIET_S {
        return Some(PaceFault::Silent { for_s: quiet_s });
    }
    if elapsed_s < SETTLE_S || rate_hz == 0 {
        return None;
    }
    let ahead_s = delivered as f64 / f64::from(rate_hz) - elapsed_s;
    let allowed_s = if ahead_s > 0.0 { AHEAD_S } else { BEHIND_S };
    (ahead_s.abs() > allowed_s + DRIFT * elapsed_s).then_some(PaceFault::OffTheClock {
        speed: 1.0 + ahead_s / elapsed_s,
        rate_hz,
        over_s: elapsed_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: u32 = 48_000;

    fn delivered(seconds: f64) -> u64 {
        (seconds * f64::from(RATE)) as u64
    }

    #[test]
    fn a_device_on_the_clock_passes_with_its_start_up_burst() {
        // Half a second of buffers at once, then real time, for an hour.
        for t in [3.0, 10.0, 60.0, 3600.0] {
            assert_eq!(check(delivered(t + 0.4), RATE, t, 0.01), None, "{t} s");
        }
        // A crystal 100 ppm off, over an hour.
        assert_eq!(check(delivered(3600.0 * 1.0001), RATE, 3600.0, 0.01), None);
    }

    #[test]
    fn nothing_is_judged_while_the_device_settles() {
        assert_eq!(check(delivered(20.0), RATE, 2.9, 0.0), None);
        assert_eq!(check(0, RATE, 2.9, 2.9), None);
    }

    #[test]
    fn an_unpaced_device_is_caught_as_soon_as_it_settles() {
        let fault = check(delivered(30.0), RATE, 3.0, 0.0).expect("10× real time");
        assert!(
            matches!(fault, PaceFault::OffTheClock { speed, .. } if (speed - 10.0).abs() < 1e-9),
            "{fault:?}"
        );
        let text = fault.to_string();
        assert!(text.contains("10.00× real time"), "{text}");
        assert!(text.contains("not paced"), "{text}");
    }

    #[test]
    fn a_slow_device_is_caught_once_its_lag_outgrows_a_block_s_worth() {
        // Half speed: 5 s + 2 % behind after 10.4 s.
        assert_eq!(check(delivered(0.5 * 10.0), RATE, 10.0, 0.01), None);
        let fault = check(delivered(0.5 * 11.0), RATE, 11.0, 0.01).expect("half speed");
        assert!(
            matches!(fault, PaceFault::OffTheClock { speed, .. } if (speed - 0.5).abs() < 1e-9),
            "{fault:?}"
        );
        assert!(fault.to_string().contains("falling behind"));
        // PulseAudio's idle null-sink monitor: 2 s blocks, 4 s behind just before one comes.
        assert_eq!(check(delivered(0.3), RATE, 4.0, 2.0), None);
    }

    #[test]
    fn a_wrong_rate_is_caught_within_a_minute_and_a_half() {
        // A device that says 48 kHz and runs at 44.1 kHz (8 % slow) ...
        assert!(check((44_100.0 * 90.0) as u64, RATE, 90.0, 0.01).is_some());
        // ... or says 44.1 kHz and runs at 48 kHz: ahead at once.
        assert!(check((48_000.0 * 10.0) as u64, 44_100, 10.0, 0.01).is_some());
    }

    #[test]
    fn a_device_that_stops_calling_back_is_caught_after_three_quiet_seconds() {
        assert_eq!(check(delivered(8.0), RATE, 10.0, 2.5), None);
        let fault = check(delivered(7.0), RATE, 10.0, 3.1).expect("quiet");
        assert_eq!(fault, PaceFault::Silent { for_s: 3.1 });
        assert!(fault.to_string().contains("delivered nothing for 3.1 s"));
        // One that never called back at all.
        assert!(check(0, RATE, 3.5, 3.5).is_some());
    }
}
