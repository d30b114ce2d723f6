//! Positive and negative music–motion pairs for M²S learning (paper section 4.5).
//!
//! From a batch of long windows, two clips are cut from each: `(music₁, motion₁)` and
//! `(music₂, motion₂)` are in sync, `(music₁, motion₂)` and `(music₂, motion₁)` are not.
//! - easy: clip 2 is another piece of the batch (the batch reversed) at the same time;
//! - hard: clip 2 is the same piece at least 10 s later;
//! - super-hard: clip 2 is the same piece 0.5–5 s later.

use burn::tensor::Tensor;
use rand::Rng;

use super::data::Batch;
use crate::contract::{MEL_FRAMES_PER_MOTION_FRAME, MOTION_FRAME_HZ};

/// How negatives are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Negatives {
    /// Another piece at the same time.
    Easy,
    /// The same piece, at least 10 s apart.
    Hard,
    /// The same piece, 0.5–5 s apart.
    SuperHard,
}

/// Gap of hard negatives, s.
pub const HARD_GAP_S: f64 = 10.0;
/// Shift range of super-hard negatives, s.
pub const SUPER_HARD_SHIFT_S: (f64, f64) = (0.5, 5.0);

/// Two in-sync clips per window of the batch.
#[derive(Debug, Clone)]
pub struct Pairs {
    /// First clips' `(N, 90·C, 128)` features and `(N, 30·C, 13, 2)` motion.
    pub first: Batch,
    /// Second clips', the same shapes.
    pub second: Batch,
}

/// The least window length, s, that a clip of `clip_s` needs for `negatives`.
pub fn window_seconds_needed(negatives: Negatives, clip_s: usize) -> f64 {
    match negatives {
        Negatives::Easy => clip_s as f64,
        Negatives::Hard => clip_s as f64 + HARD_GAP_S,
        Negatives::SuperHard => clip_s as f64 + SUPER_HARD_SHIFT_S.1,
    }
}

/// Cuts the pairs from `batch` (windows of `window_s`), clips of `clip_s`. Easy negatives need
/// an even batch so that no window is paired with itself.
pub fn build_pairs(
    batch: &Batch,
    negatives: Negatives,
    window_s: usize,
    clip_s: usize,
    rng: &mut impl Rng,
) -> Pairs {
    let (window, clip) = (window_s as f64, clip_s as f64);
    let (start_1, start_2) = match negatives {
        Negatives::Easy => {
            let s = rng.random::<f64>() * (window - clip);
            (s, s)
        }
        Negatives::Hard => {
            let s1 = rng.random::<f64>() * (window - clip - HARD_GAP_S);
            let s2 = s1 + HARD_GAP_S + rng.random::<f64>() * (window - clip - s1 - HARD_GAP_S);
            (s1, s2)
        }
        Negatives::SuperHard => {
            let s1 = rng.random::<f64>() * (window - clip - SUPER_HARD_SHIFT_S.1);
            let (lo, hi) = SUPER_HARD_SHIFT_S;
            (s1, s1 + lo + rng.random::<f64>() * (hi - lo))
        }
    };
    let first = cut(batch, start_1, clip_s);
    let mut second = cut(batch, start_2, clip_s);
    if negatives == Negatives::Easy {
        second = Batch {
            mel: second.mel.flip([0]),
            motion: second.motion.flip([0]),
        };
    }
    Pairs { first, second }
}

/// The clip of `clip_s` from `start_s` of every window.
fn cut(batch: &Batch, start_s: f64, clip_s: usize) -> Batch {
    let hz = MOTION_FRAME_HZ as usize;
    let start = (start_s * hz as f64) as usize;
    let frames = clip_s * hz;
    let m = MEL_FRAMES_PER_MOTION_FRAME;
    Batch {
        mel: slice_time3(batch.mel.clone(), start * m, frames * m),
        motion: slice_time4(batch.motion.clone(), start, frames),
    }
}

fn slice_time3(t: Tensor<3>, start: usize, len: usize) -> Tensor<3> {
    t.narrow(1, start, len)
}

fn slice_time4(t: Tensor<4>, start: usize, len: usize) -> Tensor<4> {
    t.narrow(1, start, len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A batch whose motion values are `100 · window + frame` (to read back where clips came from).
    fn labelled(n: usize, seconds: usize) -> Batch {
        let device = Device::default();
        let frames = seconds * 30;
        let motion: Vec<f32> = (0..n)
            .flat_map(|w| {
                (0..frames).flat_map(move |f| std::iter::repeat_n((w * 100_000 + f) as f32, 26))
            })
            .collect();
        let mel = vec![0.0f32; n * frames * 3 * 128];
        Batch {
            mel: Tensor::from_data(TensorData::new(mel, [n, frames * 3, 128]), &device),
            motion: Tensor::from_data(TensorData::new(motion, [n, frames, 13, 2]), &device),
        }
    }

    fn origin(b: &Batch, window: usize) -> (usize, usize) {
        let v: Vec<f32> = b
            .motion
            .clone()
            .narrow(0, window, 1)
            .into_data()
            .try_to_vec()
            .unwrap();
        let v = v[0] as usize;
        (v / 100_000, v % 100_000)
    }

    #[test]
    fn negatives_come_from_where_they_should() {
        let batch = labelled(4, 30);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let easy = build_pairs(&batch, Negatives::Easy, 30, 10, &mut rng);
            let ((w1, f1), (w2, f2)) = (origin(&easy.first, 0), origin(&easy.second, 0));
            assert_eq!((w1, w2, f1), (0, 3, f2));
            assert_eq!(easy.first.motion.dims(), [4, 300, 13, 2]);
            assert_eq!(easy.first.mel.dims(), [4, 900, 128]);

            let hard = build_pairs(&batch, Negatives::Hard, 30, 10, &mut rng);
            let ((w1, f1), (w2, f2)) = (origin(&hard.first, 1), origin(&hard.second, 1));
            assert_eq!(w1, w2);
            assert!(f2 >= f1 + 299 && f2 + 300 <= 900, "{f1} {f2}");

            let close = build_pairs(&batch, Negatives::SuperHard, 30, 10, &mut rng);
            let ((_, f1), (_, f2)) = (origin(&close.first, 2), origin(&close.second, 2));
            assert!((14..=151).contains(&(f2 - f1)), "{f1} {f2}");
        }
    }
}
