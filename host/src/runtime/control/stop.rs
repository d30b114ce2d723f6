//! When the run should stop of itself: Ctrl-C, the requested duration, the end of the music, or
//! a watchdog on the listening stage (no keypoints when they are due).

use super::StopReason;
use super::clock::MusicTimes;

/// How long the loop waits for the first keypoint frame (the model's start-up), s.
pub const FIRST_FRAME_TIMEOUT_S: f64 = 30.0;

/// Where the run is, as the stop policy needs it.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Ctrl-C (or SIGTERM) was pressed.
    pub interrupted: bool,
    /// The music's times this cycle.
    pub times: MusicTimes,
    /// The audio time of the newest keypoint frame, s, if one came.
    pub newest_s: Option<f64>,
    /// The listening stage said the music has ended.
    pub ended: bool,
    /// Wall time since the loop started, s.
    pub wall_s: f64,
}

/// The reasons to stop that the loop checks every cycle.
#[derive(Clone, Copy, Debug)]
pub struct StopPolicy {
    /// Stop after this much music, s.
    pub duration_s: Option<f64>,
    /// Keypoints this late stop the run, s.
    pub watchdog_s: f64,
    /// No frame in this long after the start stops the run, s.
    pub first_frame_timeout_s: f64,
}

impl StopPolicy {
    /// Why the run should stop now, if it should.
    pub fn check(&self, p: &Progress) -> Option<StopReason> {
        if p.interrupted {
            return Some(StopReason::Interrupted);
        }
        if self.duration_s.is_some_and(|d| p.times.audio_s >= d) {
            return Some(StopReason::Duration);
        }
        let Some(newest) = p.newest_s else {
            return if p.ended {
                Some(StopReason::EndOfMusic)
            } else if p.wall_s > self.first_frame_timeout_s {
                Some(StopReason::InferenceStalled(format!(
                    "no keypoint frame in the first {} s",
                    self.first_frame_timeout_s
                )))
            } else {
                None
            };
        };
        let due_s = p.times.keypoints_s;
        if p.ended && p.times.play_s > newest {
            Some(StopReason::EndOfMusic)
        } else if !p.ended && due_s > newest + self.watchdog_s {
            Some(StopReason::InferenceStalled(format!(
                "no keypoints past {newest:.2} s of audio while {due_s:.2} s was due"
            )))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const POLICY: StopPolicy = StopPolicy {
        duration_s: Some(60.0),
        watchdog_s: 0.5,
        first_frame_timeout_s: FIRST_FRAME_TIMEOUT_S,
    };

    fn at(audio_s: f64, newest_s: Option<f64>, ended: bool) -> Progress {
        Progress {
            interrupted: false,
            times: MusicTimes {
                audio_s,
                play_s: audio_s,
                keypoints_s: audio_s + 0.05,
            },
            newest_s,
            ended,
            wall_s: audio_s + 2.0,
        }
    }

    #[test]
    fn the_music_plays_while_its_keypoints_are_ahead() {
        assert_eq!(
            POLICY.check(&at(-2.0, None, false)),
            None,
            "waiting for the model"
        );
        assert_eq!(POLICY.check(&at(10.0, Some(12.0), false)), None);
        assert_eq!(
            POLICY.check(&at(10.0, Some(10.0), false)),
            None,
            "within the watchdog"
        );
        assert_eq!(
            POLICY.check(&at(10.0, Some(10.0), true)),
            None,
            "the last frame plays"
        );
    }

    #[test]
    fn each_reason_to_stop_is_named() {
        let mut p = at(10.0, Some(12.0), false);
        p.interrupted = true;
        assert_eq!(POLICY.check(&p), Some(StopReason::Interrupted));
        assert_eq!(
            POLICY.check(&at(60.0, Some(70.0), false)),
            Some(StopReason::Duration)
        );
        assert_eq!(
            POLICY.check(&at(10.1, Some(10.0), true)),
            Some(StopReason::EndOfMusic)
        );
        assert_eq!(
            POLICY.check(&at(0.0, None, true)),
            Some(StopReason::EndOfMusic),
            "music that ended before any frame"
        );
        let Some(StopReason::InferenceStalled(why)) = POLICY.check(&at(10.5, Some(10.0), false))
        else {
            panic!("keypoints 0.55 s late stop the run");
        };
        assert!(why.contains("10.00") && why.contains("10.55"), "{why}");
        let mut slow_start = at(-2.0, None, false);
        slow_start.wall_s = 31.0;
        let Some(StopReason::InferenceStalled(why)) = POLICY.check(&slow_start) else {
            panic!("no first frame in 30 s stops the run");
        };
        assert!(why.contains("first 30 s"), "{why}");
        let unlimited = StopPolicy {
            duration_s: None,
            ..POLICY
        };
        assert_eq!(unlimited.check(&at(600.0, Some(601.0), false)), None);
    }
}
