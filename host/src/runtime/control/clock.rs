//! The music's present as the control loop sees it, and the pace of its cycles.

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::AudioClock;
use crate::audio::PlaybackClock;

/// The times of one control cycle, s of audio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MusicTimes {
    /// The audio heard now (negative before the music starts).
    pub audio_s: f64,
    /// The audio the robot plays now: `audio_s`, less the live input's delay.
    pub play_s: f64,
    /// The keypoints the targets are made from: `play_s` plus the servos' lag, so that the
    /// servos arrive on time.
    pub keypoints_s: f64,
}

/// Where the music is at each cycle. With a file, the music starts when the soft start that
/// the first keypoint frame begins has ended; played aloud, it then follows what the audience
/// hears (the output device's clock); with live input, the input's clock is the music's.
#[derive(Clone, Debug)]
pub struct MusicClock {
    clock: AudioClock,
    soft_start_s: f64,
    lead_s: f64,
    ramp_start: Option<Instant>,
    playback: Option<Arc<PlaybackClock>>,
    /// The last audio time given for a played file, and when.
    last: Option<(f64, Instant)>,
}

impl MusicClock {
    /// A clock on `clock`, with a soft start of `soft_start_s` and the servos' lag `lead_s`.
    pub fn new(clock: AudioClock, soft_start_s: f64, lead_s: f64) -> Self {
        Self {
            clock,
            soft_start_s,
            lead_s,
            ramp_start: None,
            playback: None,
            last: None,
        }
    }

    /// A file's music played through `playback`: started so that its first sample is heard as
    /// the soft start ends, then timed by what the device has played. Where the device has not
    /// called back since the start, or has failed, the time runs on from the last one; it never
    /// goes back.
    pub fn with_playback(mut self, playback: Arc<PlaybackClock>) -> Self {
        self.playback = Some(playback);
        self
    }

    /// The times at `now`; `has_frames` says whether a keypoint frame has arrived (the first
    /// one starts the soft start), `live_delay_s` how far live input plays behind the audio.
    pub fn tick(&mut self, now: Instant, has_frames: bool, live_delay_s: f64) -> MusicTimes {
        if self.ramp_start.is_none() && has_frames {
            self.ramp_start = Some(now);
        }
        let (audio_s, play_s) = match self.clock {
            // Until the first frame the ramp waits, and with it the music.
            AudioClock::File => {
                let audio_s = self.ramp_start.map_or(-self.soft_start_s, |r| {
                    now.saturating_duration_since(r).as_secs_f64() - self.soft_start_s
                });
                let audio_s = match &self.playback {
                    Some(playback) => self.played(playback.clone(), audio_s, now),
                    None => audio_s,
                };
                (audio_s, audio_s)
            }
            AudioClock::Live { started } => {
                let audio_s = now.saturating_duration_since(started).as_secs_f64();
                (audio_s, audio_s - live_delay_s)
            }
        };
        MusicTimes {
            audio_s,
            play_s,
            keypoints_s: play_s + self.lead_s,
        }
    }

    /// The audio time of a played file at `now`, `ramp_s` by the soft start's clock.
    fn played(&mut self, playback: Arc<PlaybackClock>, ramp_s: f64, now: Instant) -> f64 {
        if !playback.started() && self.ramp_start.is_some() {
            // The device's first sample is heard its latency after it is taken.
            if ramp_s >= -playback.latency_s().unwrap_or(0.0) {
                playback.start();
            }
        }
        let audio_s = if playback.started() {
            playback.heard_s(now).unwrap_or_else(|| {
                self.last.map_or(ramp_s, |(a, t)| {
                    a + now.saturating_duration_since(t).as_secs_f64()
                })
            })
        } else {
            ramp_s
        };
        let audio_s = self.last.map_or(audio_s, |(a, _)| audio_s.max(a));
        self.last = Some((audio_s, now));
        audio_s
    }

    /// When the soft start began (the first frame's arrival), if it has.
    pub fn ramp_start(&self) -> Option<Instant> {
        self.ramp_start
    }

    /// Wall time from `loop_start` to the music's audio time 0, s (negative when live input
    /// started before the loop); a file's music has no start before its first frame.
    pub fn music_start_s(&self, loop_start: Instant) -> Option<f64> {
        let since_loop = |t: Instant| t.duration_since(loop_start).as_secs_f64();
        match self.clock {
            AudioClock::File => self.ramp_start.map(|r| since_loop(r) + self.soft_start_s),
            AudioClock::Live { started } => Some(if started >= loop_start {
                since_loop(started)
            } else {
                -loop_start.duration_since(started).as_secs_f64()
            }),
        }
    }
}

/// A fixed cycle period on a fixed grid: each cycle sleeps to its deadline. A cycle that ends
/// late counts as an overrun; if it is late by less than a period the grid holds (the next cycle
/// starts at once and ends on its own deadline, so a slow cycle now and then costs no period),
/// and if it is later than that the grid starts again from now, rather than a burst of cycles
/// catching up (ROS's `Rate::sleep` does the same).
#[derive(Clone, Debug)]
pub struct Pacer {
    period: Duration,
    deadline: Instant,
}

impl Pacer {
    /// Cycles of `period`, the first deadline a period after `start`.
    pub fn new(period: Duration, start: Instant) -> Self {
        Self {
            period,
            deadline: start,
        }
    }

    /// Waits for the end of this cycle.
    pub fn wait(&mut self) -> Pace {
        self.deadline += self.period;
        let now = Instant::now();
        if now <= self.deadline {
            std::thread::sleep(self.deadline - now);
            return Pace::OnTime;
        }
        let late = now - self.deadline;
        if late <= self.period {
            return Pace::Late { skipped: 0 };
        }
        self.deadline = now;
        Pace::Late {
            skipped: (late.as_secs_f64() / self.period.as_secs_f64()) as u64,
        }
    }
}

/// How a cycle ended against its deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// In time: the pacer slept to the deadline.
    OnTime,
    /// After it; `skipped` whole periods were lost when it was later than a period (the grid
    /// started again).
    Late {
        /// Periods lost, 0 when the grid held.
        skipped: u64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_file_s_music_waits_for_the_first_frame_then_for_the_soft_start() {
        let t0 = Instant::now();
        let mut clock = MusicClock::new(AudioClock::File, 2.0, 0.05);
        let before = clock.tick(t0, false, 0.0);
        assert_eq!(before.audio_s, -2.0);
        assert_eq!(before.keypoints_s, -2.0 + 0.05);
        assert_eq!(clock.music_start_s(t0), None);
        // The first frame arrives 300 ms in: the soft start runs from there.
        let first = clock.tick(t0 + 300 * MS, true, 0.0);
        assert_eq!(first.audio_s, -2.0);
        let later = clock.tick(t0 + 2_800 * MS, true, 0.7);
        assert!((later.audio_s - 0.5).abs() < 1e-9, "{later:?}");
        // A file's frames are known ahead: no live delay applies.
        assert_eq!(later.play_s, later.audio_s);
        assert_eq!(clock.ramp_start(), Some(t0 + 300 * MS));
        let start = clock.music_start_s(t0).expect("started");
        assert!((start - 2.3).abs() < 1e-9, "{start}");
    }

    #[test]
    fn live_input_plays_behind_its_clock_by_the_delay_and_leads_by_the_lag() {
        let started = Instant::now();
        let mut clock = MusicClock::new(AudioClock::Live { started }, 2.0, 0.05);
        let times = clock.tick(started + 4_000 * MS, true, 1.5);
        assert!((times.audio_s - 4.0).abs() < 1e-9);
        assert!((times.play_s - 2.5).abs() < 1e-9);
        assert!((times.keypoints_s - 2.55).abs() < 1e-9);
        let loop_start = started + 500 * MS;
        let start = clock.music_start_s(loop_start).expect("live");
        assert!((start + 0.5).abs() < 1e-9, "{start}");
    }

    #[test]
    fn a_played_file_starts_its_sound_a_latency_early_and_then_follows_the_device() {
        let t0 = Instant::now();
        let device = Arc::new(PlaybackClock::new(48_000));
        // The device calls back before the start: 40 ms from a callback to its sound.
        device.publish(0, t0, 40 * MS, false);
        let mut clock = MusicClock::new(AudioClock::File, 1.0, 0.05).with_playback(device.clone());
        clock.tick(t0, true, 0.0);
        clock.tick(t0 + 900 * MS, true, 0.0);
        assert!(!device.started(), "100 ms before the ramp's end");
        clock.tick(t0 + 970 * MS, true, 0.0);
        assert!(device.started(), "within the latency of the ramp's end");
        // No callback since the start: the time runs on from the last.
        let before = clock.tick(t0 + 980 * MS, true, 0.0);
        assert!((before.audio_s + 0.02).abs() < 1e-9, "{before:?}");
        // The device took 0.5 s of music before its callback at 1.5 s: heard at 1.51 s is
        // 0.5 + 0.01 − 0.04.
        device.publish(24_000, t0 + 1_500 * MS, 40 * MS, true);
        let heard = clock.tick(t0 + 1_510 * MS, true, 0.0);
        assert!((heard.audio_s - 0.47).abs() < 1e-9, "{heard:?}");
        assert_eq!(heard.play_s, heard.audio_s);
        // A callback that would send the music back is not followed.
        device.publish(23_000, t0 + 1_520 * MS, 40 * MS, true);
        let held = clock.tick(t0 + 1_520 * MS, true, 0.0);
        assert_eq!(held.audio_s, heard.audio_s);
    }

    #[test]
    fn the_pacer_holds_its_grid_through_a_slow_cycle_and_restarts_it_after_a_stall() {
        let start = Instant::now();
        let mut pacer = Pacer::new(40 * MS, start);
        assert_eq!(pacer.wait(), Pace::OnTime);
        assert!(
            Instant::now() >= start + 40 * MS,
            "a cycle lasts its period"
        );
        // 70 ms of work in a 40 ms cycle: late by less than a period, so the next cycle ends
        // on the grid, 120 ms from the start (a pacer that started again from the late cycle's
        // end would end it at 150 ms or later).
        std::thread::sleep(70 * MS);
        assert_eq!(
            pacer.wait(),
            Pace::Late { skipped: 0 },
            "70 ms of work in a 40 ms cycle is late"
        );
        assert_eq!(
            pacer.wait(),
            Pace::OnTime,
            "the next cycle had time to spare"
        );
        let at = Instant::now().duration_since(start);
        assert!(at >= 120 * MS && at < 145 * MS, "the grid held: {at:?}");
        // A stall of several periods starts the grid again: the next cycle has a whole period,
        // rather than a burst of cycles catching up (which would return at once).
        std::thread::sleep(150 * MS);
        let stalled = Instant::now();
        assert!(
            matches!(pacer.wait(), Pace::Late { skipped: 2 | 3 }),
            "110 ms past a deadline is two whole periods lost"
        );
        pacer.wait();
        assert!(Instant::now() >= stalled + 40 * MS);
    }
}
