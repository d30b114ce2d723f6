//! The official features frame by frame, as the audio arrives: the same centred STFT, mel bands,
//! decibels and 86.13 → 90 Hz linear resizing as [`MelExtractor::extract`], done incrementally.
//!
//! Two things of the offline features need the whole file, and are replaced here:
//! - the dB reference (the file's loudest band power) becomes a [`Reference`]: a fixed power (with
//!   the file's peak the frames equal the offline ones), or a peak follower that tracks the loudest
//!   band power heard, decaying with a time constant;
//! - the resize's scale (STFT frames over 90 Hz frames of the whole file) becomes the nominal
//!   86.13/90 for a live stream, or the file's own when its length is given
//!   ([`StreamingMel::for_length`]), which again makes the frames equal the offline ones.

use crate::contract::{
    HOP_SAMPLES, MEL_FRAME_HZ, N_FFT, N_MELS, SAMPLE_RATE_HZ, mel_frames_for_samples,
};

use super::{AMIN, MelExtractor, TOP_DB, log10_positive, resize::source_rows};

/// How the decibels are referenced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reference {
    /// A fixed band power: 0 dB, the top of the network's [0, 1] scale.
    Fixed(f32),
    /// The loudest band power heard so far, decaying by a factor e every `time_constant_s`
    /// seconds: a loud passage sets the scale, and a long quiet one regains its range.
    PeakFollower {
        /// Decay time constant, s.
        time_constant_s: f32,
    },
}

impl Default for Reference {
    /// A peak follower with a 30 s time constant: about the length of a musical phrase group,
    /// so that the scale does not pump with the dynamics of a bar.
    fn default() -> Self {
        Self::PeakFollower {
            time_constant_s: 30.0,
        }
    }
}

/// One 90 Hz frame of features.
#[derive(Clone, Debug, PartialEq)]
pub struct MelFrame {
    /// Index of the frame from the start of the stream.
    pub index: usize,
    /// The audio time this frame describes, s from the start of the stream (the centre of the
    /// STFT frames it interpolates).
    pub time_s: f64,
    /// [`N_MELS`] values in [0, 1], highest band first.
    pub bands: [f32; N_MELS],
}

/// Incremental features: push samples at [`SAMPLE_RATE_HZ`], take 90 Hz frames.
pub struct StreamingMel {
    extractor: MelExtractor,
    reference: Reference,
    peak: f32,
    /// Samples from the first one still needed (the start of the next STFT window).
    samples: Vec<f32>,
    /// Stream position (in samples, counting the 1024 zeros of centring) of `samples[0]`.
    samples_start: usize,
    /// Samples pushed so far.
    pushed: usize,
    /// STFT frames computed so far, normalised and flipped, the last two kept.
    stft_done: usize,
    stft_rows: [[f32; N_MELS]; 2],
    /// Source rows per output row.
    scale: f64,
    total_frames: Option<usize>,
    total_stft: Option<usize>,
    next_frame: usize,
    finished: bool,
    mel: [f32; N_MELS],
}

impl StreamingMel {
    /// A live stream: nominal 86.13 → 90 Hz resizing, no end known.
    pub fn new(reference: Reference) -> Self {
        Self::with(
            reference,
            (SAMPLE_RATE_HZ as f64 / HOP_SAMPLES as f64) / MEL_FRAME_HZ as f64,
            None,
        )
    }

    /// A stream of known length (a file of `total_samples` samples): the offline features'
    /// exact resizing, and the same number of frames.
    pub fn for_length(reference: Reference, total_samples: usize) -> Self {
        let frames = mel_frames_for_samples(total_samples);
        let stft = 1 + total_samples / HOP_SAMPLES;
        let scale = if frames == 0 {
            1.0
        } else {
            1.0 / (frames as f64 / stft as f64)
        };
        let mut s = Self::with(reference, scale, Some(frames));
        s.total_stft = Some(stft);
        s
    }

    fn with(reference: Reference, scale: f64, total_frames: Option<usize>) -> Self {
        Self {
            extractor: MelExtractor::new(),
            peak: match reference {
                Reference::Fixed(power) => power.max(AMIN),
                Reference::PeakFollower { .. } => AMIN,
            },
            reference,
            // Centring: the first window starts 1024 samples before the audio, in zeros.
            samples: vec![0.0; N_FFT / 2],
            samples_start: 0,
            pushed: 0,
            stft_done: 0,
            stft_rows: [[0.0; N_MELS]; 2],
            scale,
            total_frames,
            total_stft: None,
            next_frame: 0,
            finished: false,
            mel: [0.0; N_MELS],
        }
    }

    /// The present dB reference, band power.
    pub fn reference_power(&self) -> f32 {
        self.peak
    }

    /// The audio time (s) up to which 90 Hz frame `index` needs samples: the end of the STFT
    /// window of the later of the two rows it interpolates.
    pub fn audio_needed_s(&self, index: usize) -> f64 {
        let (_, upper, _) = source_rows(index, self.scale, None);
        (upper * HOP_SAMPLES + N_FFT / 2) as f64 / SAMPLE_RATE_HZ as f64
    }

    /// Frames emitted so far.
    pub fn frames_emitted(&self) -> usize {
        self.next_frame
    }

    /// Adds samples (mono, [`SAMPLE_RATE_HZ`]; non-finite values count as silence) and appends
    /// every frame they complete to `out`.
    pub fn push(&mut self, samples: &[f32], out: &mut Vec<MelFrame>) {
        if self.finished {
            return;
        }
        self.samples
            .extend(samples.iter().map(|&s| if s.is_finite() { s } else { 0.0 }));
        self.pushed += samples.len();
        // STFT frame t needs stream samples [t·256, t·256 + 2048) (stream = audio + 1024).
        loop {
            if self.total_stft.is_some_and(|total| self.stft_done >= total) {
                break;
            }
            let start = self.stft_done * HOP_SAMPLES;
            let available = self.samples_start + self.samples.len();
            if start + N_FFT > available {
                break;
            }
            self.compute_stft_frame(start);
            self.emit(out);
        }
    }

    /// Ends the stream: the last STFT frames with the end's zero padding, and every frame left.
    pub fn finish(&mut self, out: &mut Vec<MelFrame>) {
        if self.finished {
            return;
        }
        let total_stft = 1 + self.pushed / HOP_SAMPLES;
        self.samples.extend(std::iter::repeat_n(0.0, N_FFT));
        while self.stft_done < total_stft {
            let start = self.stft_done * HOP_SAMPLES;
            self.compute_stft_frame(start);
            self.emit(out);
        }
        self.total_stft = Some(total_stft);
        if self.total_frames.is_none() {
            self.total_frames = Some(mel_frames_for_samples(self.pushed));
        }
        self.emit(out);
        self.finished = true;
    }

    fn compute_stft_frame(&mut self, start: usize) {
        let offset = start - self.samples_start;
        let window = &self.samples[offset..offset + N_FFT];
        self.extractor.frame_power(window, &mut self.mel);
        let loudest = self.mel.iter().copied().fold(0.0f32, f32::max);
        if let Reference::PeakFollower { time_constant_s } = self.reference {
            let hop_s = HOP_SAMPLES as f32 / SAMPLE_RATE_HZ as f32;
            let decay = (-hop_s / time_constant_s.max(1e-3)).exp();
            self.peak = (self.peak * decay).max(loudest).max(AMIN);
        }
        let ref_db = 10.0 * log10_positive(self.peak);
        let floor = -TOP_DB;
        let row = &mut self.stft_rows[self.stft_done % 2];
        for (out, &p) in row.iter_mut().rev().zip(&self.mel) {
            let db = 10.0 * log10_positive(p.max(AMIN)) - ref_db;
            *out = (db.max(floor) + TOP_DB).abs() / TOP_DB;
        }
        self.stft_done += 1;
        // Drop the samples no later window needs.
        let next_start = self.stft_done * HOP_SAMPLES;
        let keep_from = next_start - self.samples_start;
        if keep_from > 4 * N_FFT {
            self.samples.drain(..keep_from);
            self.samples_start = next_start;
        }
    }

    /// Emits every 90 Hz frame whose two source rows are known. Each frame advances by less
    /// than one source row, and this runs after every new row, so both rows are among the
    /// last two kept.
    fn emit(&mut self, out: &mut Vec<MelFrame>) {
        while self.stft_done > 0
            && self
                .total_frames
                .is_none_or(|total| self.next_frame < total)
        {
            let d = self.next_frame;
            let (lower, upper, fraction) =
                source_rows(d, self.scale, self.total_stft.map(|t| t - 1));
            if upper >= self.stft_done {
                return;
            }
            let (a, b) = (&self.stft_rows[lower % 2], &self.stft_rows[upper % 2]);
            let (wa, wb) = (1.0 - fraction, fraction);
            let mut bands = [0.0; N_MELS];
            for ((o, &x), &y) in bands.iter_mut().zip(a).zip(b) {
                *o = x * wa + y * wb;
            }
            out.push(MelFrame {
                index: d,
                time_s: (lower as f64 + f64::from(fraction)) * HOP_SAMPLES as f64
                    / SAMPLE_RATE_HZ as f64,
                bands,
            });
            self.next_frame += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn music(seconds: f64) -> Vec<f32> {
        let sr = SAMPLE_RATE_HZ as f64;
        (0..(seconds * sr) as usize)
            .map(|i| {
                let t = i as f64 / sr;
                let beat = (-(t * 2.0).fract() * 4.0).exp();
                let loud = 0.2 + 0.8 * (0.5 + 0.5 * (t * 0.7).sin());
                (beat
                    * loud
                    * ((440.0 * std::f64::consts::TAU * t).sin()
                        + 0.5 * (660.0 * std::f64::consts::TAU * t).sin())) as f32
                    * 0.4
            })
            .collect()
    }

    #[test]
    fn with_the_files_peak_and_length_the_frames_are_the_offline_ones() {
        let audio = music(7.3);
        let offline = MelExtractor::new().extract(&audio).expect("long enough");
        let mut power = MelExtractor::new().power_spectrogram(&audio);
        let peak = power.iter().copied().fold(0.0f32, f32::max);
        power.clear();
        let mut streaming = StreamingMel::for_length(Reference::Fixed(peak), audio.len());
        let mut frames = Vec::new();
        // Uneven chunks, as an audio callback delivers them.
        for chunk in audio.chunks(333) {
            streaming.push(chunk, &mut frames);
        }
        streaming.finish(&mut frames);
        assert_eq!(frames.len(), offline.frames());
        let mut worst = 0.0f32;
        for f in &frames {
            for (a, b) in f.bands.iter().zip(offline.frame(f.index)) {
                worst = worst.max((a - b).abs());
            }
        }
        // One FFT per frame here against two per transform offline: rounding only.
        assert!(worst < 1e-5, "largest difference {worst}");
    }

    #[test]
    fn frames_come_out_as_the_audio_arrives_with_their_times() {
        let audio = music(3.0);
        let mut streaming = StreamingMel::new(Reference::default());
        let mut frames = Vec::new();
        let mut counts = Vec::new();
        for chunk in audio.chunks(2205) {
            streaming.push(chunk, &mut frames);
            counts.push(frames.len());
        }
        // 0.1 s of audio gives 9 frames once the first window (46 ms) is full.
        let steady: Vec<usize> = counts.windows(2).skip(2).map(|w| w[1] - w[0]).collect();
        assert!(steady.iter().all(|&n| (8..=10).contains(&n)), "{steady:?}");
        for (i, f) in frames.iter().enumerate() {
            assert_eq!(f.index, i);
            let expected = i as f64 / 90.0;
            assert!(
                (f.time_s - expected).abs() < 0.012,
                "{} at frame {i}",
                f.time_s
            );
            assert!(f.bands.iter().all(|v| (0.0..=1.0).contains(v)));
        }
        // A frame is out no later than its STFT window's end: ≤ 46 ms + one hop behind.
        let last = frames.last().expect("frames");
        let audio_end_s = audio.len() as f64 / SAMPLE_RATE_HZ as f64;
        let behind_s = audio_end_s - last.time_s;
        assert!(
            behind_s < (N_FFT / 2 + 3 * HOP_SAMPLES) as f64 / SAMPLE_RATE_HZ as f64,
            "{behind_s}"
        );
    }

    #[test]
    fn the_peak_follower_rises_at_once_and_decays_slowly() {
        let mut streaming = StreamingMel::new(Reference::PeakFollower {
            time_constant_s: 1.0,
        });
        let mut frames = Vec::new();
        let loud = music(1.0);
        streaming.push(&loud, &mut frames);
        let after_loud = streaming.reference_power();
        streaming.push(&vec![0.0; SAMPLE_RATE_HZ as usize], &mut frames);
        let after_quiet = streaming.reference_power();
        // One second of silence at a 1 s time constant: down by about e (the first windows of
        // the silence still hold the loud second's end).
        let ratio = after_quiet / after_loud;
        assert!((0.3..0.45).contains(&ratio), "{ratio}");
    }
}
