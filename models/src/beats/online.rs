//! The causal tracker: forward filtering of the bar pointer on each frame's activation, so that
//! at every frame it knows the tempo, where the next beat falls and how sure it is.

use crate::contract::MEL_FRAME_HZ;

use super::activation::Activation;
use super::metre::MetreTracker;
use super::state_space::StateSpace;
use super::tempo::TempoEvidence;

/// Silence longer than this forgets the tempo and phase, s: the music that follows may be
/// another piece or another tempo.
pub const SILENCE_RESET_S: f64 = 1.0;
/// Silence longer than this reports no beat (the tempo and phase are kept until
/// [`SILENCE_RESET_S`]), s.
pub const SILENCE_HOLD_S: f64 = 0.3;
/// Time constant of the confidence's average, s.
const CONFIDENCE_S: f64 = 2.0;
/// The confidence above which beats are reported.
pub const CONFIDENT: f64 = 0.5;
/// The log-likelihood gain per beat over a tracker that expects no periodicity at which the
/// confidence is one half, nats.
const CONFIDENCE_HALF_NATS_PER_BEAT: f64 = 1.0;

/// What the tracker knows after a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeatEstimate {
    /// The frame's time, s from the start of the stream.
    pub time_s: f64,
    /// Whether a beat falls on this frame (reported only when confident).
    pub beat: bool,
    /// When the next beat is expected, s from the start of the stream (`None` when not
    /// confident: "no beat").
    pub next_beat_s: Option<f64>,
    /// The likeliest tempo, beats per minute.
    pub tempo_bpm: f64,
    /// How sure the tracker is that the music has this beat, in [0, 1] (0 until it has heard a
    /// whole beat of the likeliest tempo with sound since it last started).
    pub confidence: f64,
    /// Which beat of the bar the next beat is (0 = the downbeat), and the beats per bar.
    pub next_beat_in_bar: Option<(usize, usize)>,
}

/// The causal beat tracker. Feed it one [`Activation`] per 90 Hz frame.
#[derive(Clone, Debug)]
pub struct OnlineTracker {
    space: StateSpace,
    alpha: Vec<f64>,
    scratch: Vec<f64>,
    /// Frames until the next beat, histogram over the states.
    countdown: Vec<f64>,
    /// The mass leaving each interval at its last position in the present step.
    wrapping: Vec<f64>,
    frame: usize,
    silent_frames: usize,
    /// Frames with sound since the tracker last started afresh.
    heard_frames: usize,
    llr_average: f64,
    previous_countdown: Option<usize>,
    last_beat_frame: Option<usize>,
    beat_share: f64,
    metre: MetreTracker,
    tempo: TempoEvidence,
    /// Each interval's weight from the present frame's tempo belief (ratios, not logs).
    tempo_weights: Vec<f64>,
}

impl Default for OnlineTracker {
    fn default() -> Self {
        Self::new()
    }
}

impl OnlineTracker {
    /// A tracker of onset activations that has heard nothing.
    pub fn new() -> Self {
        Self::with_space(StateSpace::new())
    }

    /// A tracker on `space` (which says what its activations are) that has heard nothing.
    pub fn with_space(space: StateSpace) -> Self {
        let longest = space.intervals.last().copied().unwrap_or(1);
        let mut tracker = Self {
            alpha: vec![0.0; space.states],
            scratch: vec![0.0; space.states],
            countdown: vec![0.0; longest + 1],
            wrapping: vec![0.0; space.intervals.len()],
            frame: 0,
            silent_frames: 0,
            heard_frames: 0,
            llr_average: 0.0,
            previous_countdown: None,
            last_beat_frame: None,
            beat_share: space.beat_share(),
            metre: MetreTracker::new(),
            tempo: TempoEvidence::new(&space),
            tempo_weights: vec![0.0; space.intervals.len()],
            space,
        };
        tracker.reset();
        tracker
    }

    /// Forgets tempo and phase: every state as likely as the prior makes it.
    fn reset(&mut self) {
        for (i, &tau) in self.space.intervals.iter().enumerate() {
            let p = self.space.log_prior[i].exp() / tau as f64;
            let start = self.space.offsets[i];
            self.alpha[start..start + tau].fill(p);
        }
        self.llr_average = 0.0;
        self.heard_frames = 0;
        self.previous_countdown = None;
    }

    /// The state space in use.
    pub fn space(&self) -> &StateSpace {
        &self.space
    }

    /// Frames seen so far.
    pub fn frames(&self) -> usize {
        self.frame
    }

    /// Takes the next frame's activation and says what is known after it.
    pub fn push(&mut self, activation: Activation) -> BeatEstimate {
        let fps = f64::from(MEL_FRAME_HZ);
        let t = self.frame;
        self.frame += 1;
        self.silent_frames = if activation.silent {
            self.silent_frames + 1
        } else {
            self.heard_frames += 1;
            0
        };
        let reset_after = (SILENCE_RESET_S * fps).ceil() as usize;
        if self.silent_frames >= reset_after {
            if self.silent_frames == reset_after {
                self.reset();
                self.metre.reset();
            }
            return BeatEstimate {
                time_s: t as f64 / fps,
                beat: false,
                next_beat_s: None,
                tempo_bpm: 0.0,
                confidence: 0.0,
                next_beat_in_bar: None,
            };
        }
        let believed = match &activation.tempo {
            Some(belief) => {
                self.tempo.log_weights(belief, &mut self.tempo_weights);
                self.tempo_weights.iter_mut().for_each(|w| *w = w.exp());
                true
            }
            None => false,
        };
        self.predict(believed);
        let (at_beat, elsewhere) = self.space.observation(activation.beat);
        // Weigh each state by the observation; the total is the predictive likelihood.
        let mut total = 0.0;
        for (i, &tau) in self.space.intervals.iter().enumerate() {
            let start = self.space.offsets[i];
            let block = &mut self.alpha[start..start + tau];
            let reach = StateSpace::beat_reach(tau);
            for (p, a) in block.iter_mut().enumerate() {
                if p <= reach || tau - p <= reach {
                    *a *= at_beat;
                } else {
                    *a *= elsewhere;
                }
                total += *a;
            }
        }
        let null = self.beat_share * at_beat + (1.0 - self.beat_share) * elsewhere;
        let gain = if total > 0.0 && null > 0.0 {
            (total / null).ln()
        } else {
            0.0
        };
        let keep = (-1.0 / (CONFIDENCE_S * fps)).exp();
        self.llr_average = keep * self.llr_average + (1.0 - keep) * gain;
        if total > 0.0 && total.is_finite() {
            self.alpha.iter_mut().for_each(|a| *a /= total);
        } else {
            self.reset();
        }

        // The likeliest tempo, and the countdown to the next beat within it (and the intervals
        // either side): other tempi's phases would blur the prediction.
        let mut tempo_index = 0;
        let mut best_mass = f64::NEG_INFINITY;
        for (i, &tau) in self.space.intervals.iter().enumerate() {
            let start = self.space.offsets[i];
            let mass: f64 = self.alpha[start..start + tau].iter().sum();
            if mass > best_mass {
                (tempo_index, best_mass) = (i, mass);
            }
        }
        self.countdown.fill(0.0);
        let near = tempo_index.saturating_sub(2)..(tempo_index + 3).min(self.space.intervals.len());
        for i in near {
            let tau = self.space.intervals[i];
            let start = self.space.offsets[i];
            let block = &self.alpha[start..start + tau];
            self.countdown[0] += block[0];
            for (p, a) in block.iter().enumerate().skip(1) {
                self.countdown[tau - p] += a;
            }
        }
        let tau = self.space.intervals[tempo_index];
        let tempo_bpm = self.space.bpm(tempo_index);
        let countdown = argmax(&self.countdown);
        let nats_per_beat = self.llr_average * tau as f64;
        // No confidence before a whole beat of sound has been heard: one strong onset after
        // silence (a click) is not yet a tempo.
        let confidence = if self.heard_frames < tau {
            0.0
        } else {
            1.0 / (1.0 + (-(nats_per_beat - CONFIDENCE_HALF_NATS_PER_BEAT)).exp())
        };
        let confident =
            confidence >= CONFIDENT && (self.silent_frames as f64) < SILENCE_HOLD_S * fps;

        // A beat is now when the countdown reaches 0, or when it jumps back up from close to
        // 0 (the phase was corrected past it).
        let passed = match self.previous_countdown {
            Some(previous) => countdown == 0 || (countdown > previous + 1 && previous <= 3),
            None => countdown == 0,
        };
        self.previous_countdown = Some(countdown);
        let spaced = self
            .last_beat_frame
            .is_none_or(|last| (t - last) as f64 >= 0.5 * tau as f64);
        let beat = passed && spaced && confident;
        if beat {
            self.last_beat_frame = Some(t);
        }
        self.metre.push(&activation, beat, tau);
        let next = if countdown == 0 { tau } else { countdown };
        BeatEstimate {
            time_s: t as f64 / fps,
            beat,
            next_beat_s: confident.then_some((t + next) as f64 / fps),
            tempo_bpm,
            confidence,
            next_beat_in_bar: if confident {
                self.metre.next_beat_in_bar()
            } else {
                None
            },
        }
    }

    /// Moves every state one frame on: positions advance, and the interval may change where
    /// they wrap; with `believed`, every state is weighed by its interval's weight from the
    /// frame's tempo belief (`tempo_weights`), and the whole is normalised again: the belief
    /// moves mass between tempi, and the confidence is the beat activations' alone.
    fn predict(&mut self, believed: bool) {
        let n = self.space.intervals.len();
        // The mass leaving each interval at its last position becomes beats of any interval.
        for (i, &tau) in self.space.intervals.iter().enumerate() {
            self.wrapping[i] = self.alpha[self.space.offsets[i] + tau - 1];
        }
        for (i, &tau) in self.space.intervals.iter().enumerate() {
            let start = self.space.offsets[i];
            self.scratch[start + 1..start + tau]
                .copy_from_slice(&self.alpha[start..start + tau - 1]);
            let mut arriving = 0.0;
            for (from, w) in self.wrapping.iter().enumerate() {
                arriving += w * self.space.transition[from * n + i];
            }
            self.scratch[start] = arriving;
            if believed {
                let weight = self.tempo_weights[i];
                self.scratch[start..start + tau]
                    .iter_mut()
                    .for_each(|a| *a *= weight);
            }
        }
        if believed {
            let total: f64 = self.scratch.iter().sum();
            if total > 0.0 && total.is_finite() {
                self.scratch.iter_mut().for_each(|a| *a /= total);
            }
        }
        std::mem::swap(&mut self.alpha, &mut self.scratch);
    }
}

fn argmax(values: &[f64]) -> usize {
    values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}
