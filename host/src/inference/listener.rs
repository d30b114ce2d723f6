//! The listening pipeline after the ring: streaming mel features, noise drawn ahead from a seed,
//! the pulsed generator, and keypoint frames stamped with the audio time they describe.

use std::time::Instant;

use conductor_models::contract::{MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS};
use conductor_models::{MelExtractor, MelFrame, Reference, StreamingMel};

use super::pulsed::{CODES_BLOCK_S, MEL_FRAMES_PER_PULSE, NOISE_REACH_S, PulsedGenerator};
use crate::inference::InferenceError;
use crate::inference::offline::draw_noise;

/// One keypoint frame with its times.
#[derive(Clone, Debug, PartialEq)]
pub struct StampedKeypoints {
    /// Frame index at 30 Hz from the start of the audio.
    pub index: usize,
    /// The audio time it describes, s.
    pub time_s: f64,
    /// The audio time up to which it needed input (its lookahead included), s.
    pub needed_audio_s: f64,
    /// (x, y) of the 13 keypoints, as the network's output (26 values).
    pub values: [f32; MOTION_VALUES_PER_FRAME],
    /// When it was ready.
    pub ready: Instant,
}

/// Samples in, stamped keypoint frames out: the pulsed [`Listener`] or the sliding-window
/// [`BoundedListener`](super::BoundedListener).
pub trait KeypointStream {
    /// Feeds samples at the feature rate; appends the keypoint frames they complete.
    fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError>;
    /// Ends the stream; appends the frames still held back.
    fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError>;
    /// How far the keypoints lag the audio by construction, s.
    fn lookahead_s(&self) -> f64;
    /// Wall time of each inference run so far, s.
    fn inference_s(&self) -> &[f64];
}

impl KeypointStream for Listener {
    fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        Listener::feed(self, samples, out)
    }
    fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        Listener::finish(self, out)
    }
    fn lookahead_s(&self) -> f64 {
        self.pulsed.delay_s()
    }
    fn inference_s(&self) -> &[f64] {
        &self.inference_s
    }
}

/// Mel frames to keypoint frames, one pulse at a time.
pub struct Listener {
    mel: StreamingMel,
    pulsed: PulsedGenerator,
    seed: u64,
    noise: Vec<f32>,
    mel_frames: Vec<MelFrame>,
    /// A copy of every mel frame, for a beat tracker on the same features (when kept).
    heard: Option<Vec<MelFrame>>,
    pending: Vec<f32>,
    frames_in: usize,
    /// Wall time of each pulse's inference, s.
    pub inference_s: Vec<f64>,
    /// Wall time of the features per block of samples, s.
    pub features_s: Vec<f64>,
}

impl Listener {
    /// A listener on `pulsed`, with features referenced by `reference` and noise drawn from
    /// `seed` (the same noise as `conductor generate --seed`). `total_samples`, for a file,
    /// gives the features the offline resizing exactly.
    pub fn new(
        pulsed: PulsedGenerator,
        reference: Reference,
        total_samples: Option<usize>,
        seed: u64,
    ) -> Self {
        let mel = match total_samples {
            Some(n) => StreamingMel::for_length(reference, n),
            None => StreamingMel::new(reference),
        };
        Self {
            mel,
            pulsed,
            seed,
            noise: Vec::new(),
            mel_frames: Vec::new(),
            heard: None,
            pending: Vec::new(),
            frames_in: 0,
            inference_s: Vec::new(),
            features_s: Vec::new(),
        }
    }

    /// The generator (for its lookahead).
    pub fn generator(&self) -> &PulsedGenerator {
        &self.pulsed
    }

    /// Keeps a copy of every mel frame from now on, for [`Listener::take_heard`].
    pub fn keep_heard(&mut self) {
        self.heard.get_or_insert_with(Vec::new);
    }

    /// Appends the mel frames computed since the last call (none unless
    /// [`Listener::keep_heard`]).
    pub fn take_heard(&mut self, out: &mut Vec<MelFrame>) {
        if let Some(heard) = &mut self.heard {
            out.append(heard);
        }
    }

    /// Feeds samples at [`SAMPLE_RATE_HZ`]; appends the keypoint frames they complete.
    pub fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        let started = Instant::now();
        self.mel.push(samples, &mut self.mel_frames);
        self.features_s.push(started.elapsed().as_secs_f64());
        if let Some(heard) = &mut self.heard {
            heard.extend_from_slice(&self.mel_frames);
        }
        self.run_pulses(out)
    }

    /// Ends the stream: the last features, then silence until the lookahead has come out.
    pub fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        self.mel.finish(&mut self.mel_frames);
        self.run_pulses(out)?;
        let total = self.frames_in / MEL_FRAMES_PER_PULSE;
        let silence = vec![0.0; MEL_FRAMES_PER_PULSE * N_MELS];
        while self.pulsed.pulses() < total + self.pulsed.delay_frames() {
            self.pulse(&silence, out)?;
        }
        Ok(())
    }

    fn run_pulses(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        for frame in self.mel_frames.drain(..) {
            self.pending.extend_from_slice(&frame.bands);
            self.frames_in += 1;
        }
        let pulse_len = MEL_FRAMES_PER_PULSE * N_MELS;
        while self.pending.len() >= pulse_len {
            let mel: Vec<f32> = self.pending.drain(..pulse_len).collect();
            self.pulse(&mel, out)?;
        }
        Ok(())
    }

    fn pulse(
        &mut self,
        mel: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        let second = self.pulsed.pulses() / MOTION_FRAME_HZ as usize;
        let needed = (second + CODES_BLOCK_S + NOISE_REACH_S) * 8;
        if self.noise.len() < needed {
            // Drawn ahead, a minute at a time; the sequence's prefix never changes.
            self.noise = draw_noise(needed / 8 + 60, self.seed);
        }
        let started = Instant::now();
        let values = self.pulsed.push(mel, &self.noise)?;
        self.inference_s.push(started.elapsed().as_secs_f64());
        let k = self.pulsed.pulses() - 1;
        let delay = self.pulsed.delay_frames();
        if k < delay {
            return Ok(());
        }
        let index = k - delay;
        let mut frame = [0.0; MOTION_VALUES_PER_FRAME];
        frame.copy_from_slice(&values);
        // The audio that pulse k's last mel frame needed.
        let needed_audio_s = self.mel.audio_needed_s((k + 1) * MEL_FRAMES_PER_PULSE - 1);
        out.push(StampedKeypoints {
            index,
            time_s: index as f64 / f64::from(MOTION_FRAME_HZ),
            needed_audio_s,
            values: frame,
            ready: Instant::now(),
        });
        Ok(())
    }
}

/// The dB reference that makes streaming features equal the offline ones for a file: its
/// loudest band power, read before it plays.
pub fn file_reference(samples: &[f32]) -> Reference {
    let power = MelExtractor::new().power_spectrogram(samples);
    Reference::Fixed(power.iter().copied().fold(0.0f32, f32::max))
}

/// The median and 99th percentile of `values` (0 when empty).
pub fn median_p99(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}
