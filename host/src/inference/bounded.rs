//! Bounded lookahead: the offline network run on a sliding window that ends at the newest
//! audio, for a latency shorter than the pulsed network's 8.8 s lookahead.
//!
//! Every second, the last `window_s` seconds of features (and their noise) go through the
//! whole-sequence model, and the second that ends `lookahead_s` before the window's end is kept.
//! The cost is quality: the network sees `lookahead_s` of future instead of 8.8 s and
//! `window_s` of past instead of the whole piece, and the window's end is padded where the
//! music goes on. `conductor listen --lookahead-s` prints how far its keypoints are from the
//! pulsed (offline-equal) ones is measured in the tests.

use std::time::Instant;

use conductor_models::contract::{
    MEL_FRAME_HZ, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS, NOISE_DIM,
};
use conductor_models::{MelFrame, Reference, StreamingMel};

use super::listener::{KeypointStream, StampedKeypoints};
use crate::inference::offline::{MIN_WINDOW_S, draw_noise};
use crate::inference::{GeneratorModel, InferenceError};

/// The sliding-window listener.
pub struct BoundedListener {
    mel: StreamingMel,
    model: GeneratorModel,
    seed: u64,
    window_s: usize,
    lookahead_s: usize,
    frames: Vec<MelFrame>,
    bands: Vec<f32>,
    noise: Vec<f32>,
    seconds_done: usize,
    /// Wall time of each window's inference, s.
    pub inference_s: Vec<f64>,
}

impl BoundedListener {
    /// A listener keeping `lookahead_s` seconds of future in a `window_s`-second window
    /// (`lookahead_s < window_s`, both at least 1).
    pub fn new(
        model: GeneratorModel,
        reference: Reference,
        total_samples: Option<usize>,
        seed: u64,
        window_s: usize,
        lookahead_s: usize,
    ) -> Result<Self, InferenceError> {
        if lookahead_s == 0 || lookahead_s >= window_s {
            return Err(InferenceError::Input(format!(
                "the lookahead ({lookahead_s} s) must be at least 1 s and shorter than the window ({window_s} s)"
            )));
        }
        let mel = match total_samples {
            Some(n) => StreamingMel::for_length(reference, n),
            None => StreamingMel::new(reference),
        };
        Ok(Self {
            mel,
            model,
            seed,
            window_s,
            lookahead_s,
            frames: Vec::new(),
            bands: Vec::new(),
            noise: Vec::new(),
            seconds_done: 0,
            inference_s: Vec::new(),
        })
    }

    /// The keypoints' delay behind the audio, s (the lookahead; a second's frames come out
    /// together, so up to one more second).
    pub fn lookahead_s(&self) -> f64 {
        self.lookahead_s as f64
    }

    /// Feeds samples at the feature rate; appends the keypoint frames they complete.
    pub fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        self.mel.push(samples, &mut self.frames);
        self.run(out)
    }

    /// Ends the stream: the last features, and the seconds still inside the lookahead.
    pub fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        self.mel.finish(&mut self.frames);
        self.run(out)?;
        // The last partial second, completed with silence (its frames past the end are not
        // the stream's).
        let per_second = N_MELS * MEL_FRAME_HZ as usize;
        let whole = self.bands.len().div_ceil(per_second) * per_second;
        self.bands.resize(whole, 0.0);
        let heard = self.bands.len() / per_second;
        // The last window holds the last seconds: emit them from it.
        while self.seconds_done < heard && heard >= MIN_WINDOW_S {
            self.emit(heard, self.seconds_done, out)?;
        }
        Ok(())
    }

    fn run(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        for f in self.frames.drain(..) {
            self.bands.extend_from_slice(&f.bands);
        }
        let per_second = N_MELS * MEL_FRAME_HZ as usize;
        let heard = self.bands.len() / per_second;
        // Second s is final once `lookahead_s` seconds after it are heard (and, at the start,
        // once the network's shortest window is).
        loop {
            let end = (self.seconds_done + 1 + self.lookahead_s).max(MIN_WINDOW_S);
            if heard < end {
                break;
            }
            self.emit(end, self.seconds_done, out)?;
        }
        Ok(())
    }

    /// Runs the window ending at second `end` and emits second `second` from it.
    fn emit(
        &mut self,
        end: usize,
        second: usize,
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        let start = end.saturating_sub(self.window_s);
        let per_second = N_MELS * MEL_FRAME_HZ as usize;
        if self.noise.len() < end * NOISE_DIM {
            self.noise = draw_noise(end + 60, self.seed);
        }
        let started = Instant::now();
        let motion = self.model.run(
            &self.bands[start * per_second..end * per_second],
            &self.noise[start * NOISE_DIM..end * NOISE_DIM],
        )?;
        self.inference_s.push(started.elapsed().as_secs_f64());
        let per = MOTION_FRAME_HZ as usize;
        let ready = Instant::now();
        for k in 0..per {
            let index = second * per + k;
            let row = (second - start) * per + k;
            let mut values = [0.0; MOTION_VALUES_PER_FRAME];
            values.copy_from_slice(
                &motion[row * MOTION_VALUES_PER_FRAME..(row + 1) * MOTION_VALUES_PER_FRAME],
            );
            out.push(StampedKeypoints {
                index,
                time_s: index as f64 / f64::from(MOTION_FRAME_HZ),
                needed_audio_s: self.mel.audio_needed_s(end * MEL_FRAME_HZ as usize - 1),
                values,
                ready,
            });
        }
        self.seconds_done = second + 1;
        Ok(())
    }
}

impl KeypointStream for BoundedListener {
    fn feed(
        &mut self,
        samples: &[f32],
        out: &mut Vec<StampedKeypoints>,
    ) -> Result<(), InferenceError> {
        BoundedListener::feed(self, samples, out)
    }
    fn finish(&mut self, out: &mut Vec<StampedKeypoints>) -> Result<(), InferenceError> {
        BoundedListener::finish(self, out)
    }
    fn lookahead_s(&self) -> f64 {
        BoundedListener::lookahead_s(self)
    }
    fn inference_s(&self) -> &[f64] {
        &self.inference_s
    }
}
