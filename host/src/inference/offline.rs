//! Whole pieces of any length, generated in overlapping windows that are cross-faded.
//!
//! The official code cuts a piece into independent 60 s chunks with fresh noise and drops the
//! remainder. Here:
//! - one noise vector is drawn per second of the *piece* (seeded, reproducible), and every window
//!   takes the vectors of the seconds it covers, so overlapping windows see the same noise;
//! - windows of [`WINDOW_S`] seconds advance by `WINDOW_S − OVERLAP_S`; the last one is aligned
//!   to the end of the piece; in each overlap the earlier window fades out and the later fades in
//!   with complementary raised-cosine weights, so there is no seam;
//! - a piece that does not end on a whole second, or is shorter than the network's minimum, is
//!   extended by mirroring its mel frames and the extra output is cut off, so every frame of the
//!   music gets a keypoint frame: `floor(mel frames / 3)` of them.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use conductor_models::Motion;
use conductor_models::contract::{
    MEL_FRAME_HZ, MEL_FRAMES_PER_MOTION_FRAME, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS,
    NOISE_DIM,
};

use crate::inference::{GeneratorModel, InferenceError};

/// Window length in seconds: the official training and inference length.
pub const WINDOW_S: usize = 60;
/// Overlap of consecutive windows, in seconds; the cross-fade spans it.
pub const OVERLAP_S: usize = 10;
/// The shortest window the network accepts (its widest reflection padding needs > 64 frames).
pub const MIN_WINDOW_S: usize = 3;

/// Draws the generator's noise for `seconds` seconds: `(seconds, 8)` standard normal values from
/// a ChaCha8 generator seeded with `seed`.
pub fn draw_noise(seconds: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..seconds * NOISE_DIM)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect()
}

/// Seconds of noise needed for `mel_frames` mel frames: one vector per started second, and at
/// least the network's minimum.
pub fn noise_seconds_for(mel_frames: usize) -> usize {
    mel_frames.div_ceil(MEL_FRAME_HZ as usize).max(MIN_WINDOW_S)
}

/// The windows `(start_s, length_s)` covering `seconds` seconds.
pub fn plan_windows(seconds: usize) -> Vec<(usize, usize)> {
    if seconds <= WINDOW_S {
        return vec![(0, seconds)];
    }
    let hop = WINDOW_S - OVERLAP_S;
    let mut windows: Vec<(usize, usize)> = (0..)
        .map(|k| k * hop)
        .take_while(|&s| s + WINDOW_S < seconds)
        .map(|s| (s, WINDOW_S))
        .collect();
    windows.push((seconds - WINDOW_S, WINDOW_S));
    windows
}

/// Extends `mel` (`frames` rows of 128) to `target` rows by mirroring it back and forth
/// (`a b c` → `a b c b a b ...`), the same reflection the network applies at its edges.
fn mirror_extend(mel: &[f32], frames: usize, target: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(target * N_MELS);
    out.extend_from_slice(mel);
    let period = 2 * frames.saturating_sub(1);
    for t in frames..target {
        let source = if period == 0 {
            0
        } else {
            let p = t % period;
            if p < frames { p } else { period - p }
        };
        out.extend_from_slice(&mel[source * N_MELS..(source + 1) * N_MELS]);
    }
    out
}

/// Raised-cosine weight of frame `i` of a window of `len` frames that fades in over `fade_in`
/// frames and out over `fade_out` frames.
fn window_weight(i: usize, len: usize, fade_in: usize, fade_out: usize) -> f64 {
    let ramp =
        |k: usize, n: usize| 0.5 - 0.5 * (std::f64::consts::PI * (k as f64 + 0.5) / n as f64).cos();
    let mut w = 1.0;
    if i < fade_in {
        w *= ramp(i, fade_in);
    }
    let from_end = len - 1 - i;
    if from_end < fade_out {
        w *= ramp(from_end, fade_out);
    }
    w
}

/// Generates the motion for `mel` (`(T90, 128)` row-major official features) with `noise`
/// (`(S, 8)`, at least [`noise_seconds_for`]`(T90)` vectors). `progress` is called with
/// `(windows done, windows in all)`.
pub fn generate_motion(
    model: &mut GeneratorModel,
    mel: &[f32],
    noise: &[f32],
    mut progress: impl FnMut(usize, usize),
) -> Result<Motion, InferenceError> {
    let frames = mel.len() / N_MELS;
    if frames == 0 || mel.len() != frames * N_MELS {
        return Err(InferenceError::Input(format!(
            "mel must be (T, {N_MELS}) with T ≥ 1; got {} values",
            mel.len()
        )));
    }
    let seconds = noise_seconds_for(frames);
    if noise.len() < seconds * NOISE_DIM || !noise.len().is_multiple_of(NOISE_DIM) {
        return Err(InferenceError::Input(format!(
            "{frames} mel frames ({:.2} s) need {seconds} noise vectors of {NOISE_DIM} values (one per started second), got {} values",
            frames as f64 / MEL_FRAME_HZ as f64,
            noise.len()
        )));
    }
    let mel_per_s = MEL_FRAME_HZ as usize;
    let mel = mirror_extend(mel, frames, seconds * mel_per_s);

    let motion_per_s = MOTION_FRAME_HZ as usize;
    let total = seconds * motion_per_s;
    let mut sum = vec![0.0f64; total * MOTION_VALUES_PER_FRAME];
    let mut weight = vec![0.0f64; total];
    let windows = plan_windows(seconds);
    let fade = OVERLAP_S * motion_per_s;
    for (k, &(start_s, len_s)) in windows.iter().enumerate() {
        let window_mel = &mel[start_s * mel_per_s * N_MELS..(start_s + len_s) * mel_per_s * N_MELS];
        let window_noise = &noise[start_s * NOISE_DIM..(start_s + len_s) * NOISE_DIM];
        let out = model.run(window_mel, window_noise)?;
        let len = len_s * motion_per_s;
        let fade_in = if k == 0 { 0 } else { fade };
        let fade_out = if k + 1 == windows.len() { 0 } else { fade };
        let offset = start_s * motion_per_s;
        for (i, frame) in out.chunks_exact(MOTION_VALUES_PER_FRAME).enumerate() {
            let w = window_weight(i, len, fade_in, fade_out);
            weight[offset + i] += w;
            for (acc, &v) in sum[(offset + i) * MOTION_VALUES_PER_FRAME..]
                .iter_mut()
                .zip(frame)
            {
                *acc += w * v as f64;
            }
        }
        progress(k + 1, windows.len());
    }

    let keep = frames / MEL_FRAMES_PER_MOTION_FRAME;
    let values = sum[..keep * MOTION_VALUES_PER_FRAME]
        .chunks_exact(MOTION_VALUES_PER_FRAME)
        .zip(&weight)
        .flat_map(|(frame, &w)| frame.iter().map(move |v| (v / w) as f32))
        .collect();
    Motion::from_flat(values).ok_or_else(|| InferenceError::Input("internal: motion length".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_every_second_with_the_overlap() {
        assert_eq!(plan_windows(25), vec![(0, 25)]);
        assert_eq!(plan_windows(60), vec![(0, 60)]);
        let windows = plan_windows(180);
        assert_eq!(windows.first(), Some(&(0, 60)));
        assert_eq!(windows.last(), Some(&(120, 60)));
        for pair in windows.windows(2) {
            let overlap = pair[0].0 + pair[0].1 - pair[1].0;
            assert!(overlap >= OVERLAP_S, "{pair:?}");
        }
        for seconds in [61, 100, 111, 179, 181, 1000] {
            let windows = plan_windows(seconds);
            assert_eq!(windows.last().map(|w| w.0 + w.1), Some(seconds));
            assert!(windows.iter().all(|w| w.1 == WINDOW_S));
        }
    }

    #[test]
    fn cross_fade_weights_are_complementary_in_an_exact_overlap() {
        let fade = OVERLAP_S * 30;
        let len = WINDOW_S * 30;
        for i in 0..fade {
            let outgoing = window_weight(len - fade + i, len, 0, fade);
            let incoming = window_weight(i, len, fade, 0);
            assert!((outgoing + incoming - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn mirroring_reflects_without_repeating_the_edge() {
        let mel: Vec<f32> = (0..3)
            .flat_map(|t| std::iter::repeat_n(t as f32, N_MELS))
            .collect();
        let out = mirror_extend(&mel, 3, 8);
        let rows: Vec<f32> = out.chunks_exact(N_MELS).map(|r| r[0]).collect();
        assert_eq!(rows, vec![0.0, 1.0, 2.0, 1.0, 0.0, 1.0, 2.0, 1.0]);
        let single = mirror_extend(&mel[..N_MELS], 1, 3);
        assert_eq!(single.len(), 3 * N_MELS);
    }

    #[test]
    fn noise_is_reproducible_and_standard_normal() {
        let a = draw_noise(100, 7);
        assert_eq!(a, draw_noise(100, 7));
        assert_ne!(a, draw_noise(100, 8));
        let mean = a.iter().map(|&v| v as f64).sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(
            mean.abs() < 0.15 && (var - 1.0).abs() < 0.2,
            "mean {mean} var {var}"
        );
    }
}
