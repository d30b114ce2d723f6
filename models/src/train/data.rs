//! A split held in memory and cut into training windows and batches.

use std::path::PathBuf;

use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

use super::augment;

use crate::contract::{
    MEL_FRAMES_PER_MOTION_FRAME, MOTION_FRAME_HZ, MOTION_VALUES_PER_FRAME, N_MELS,
};
use crate::dataset::{DatasetError, Split};

/// Every piece of a split, features and motion, in memory.
#[derive(Debug, Clone)]
pub struct Pieces {
    /// `(T90, 128)` features of each piece, flat.
    pub mels: Vec<Vec<f32>>,
    /// `(T30, 13, 2)` motion of each piece, flat.
    pub motions: Vec<Vec<f32>>,
}

/// A batch of equally long windows as tensors.
#[derive(Debug, Clone)]
pub struct Batch {
    /// `(N, 90·S, 128)`.
    pub mel: Tensor<3>,
    /// `(N, 30·S, 13, 2)`.
    pub motion: Tensor<4>,
}

impl Pieces {
    /// Reads every piece of the split named `split` in each of `roots` (a root without that
    /// split adds none; none with it is the error of the first root's).
    pub fn load_all(roots: &[PathBuf], split: &str) -> Result<Self, DatasetError> {
        let mut pieces = Self {
            mels: Vec::new(),
            motions: Vec::new(),
        };
        let with_split: Vec<&PathBuf> = roots.iter().filter(|r| r.join(split).is_dir()).collect();
        if with_split.is_empty()
            && let Some(first) = roots.first()
        {
            Split::open(first, split)?;
        }
        for root in with_split {
            let split = Split::open(root, split)?;
            for i in 0..split.pieces.len() {
                let piece = split.piece(i)?;
                pieces.mels.push(piece.mel.as_flat().to_vec());
                pieces.motions.push(piece.motion.as_flat().to_vec());
            }
        }
        Ok(pieces)
    }

    /// 30 Hz frames of piece `i`.
    pub fn frames(&self, i: usize) -> usize {
        self.motions[i].len() / MOTION_VALUES_PER_FRAME
    }

    /// Pieces at least `seconds` long.
    pub fn long_enough(&self, seconds: usize) -> Vec<usize> {
        (0..self.motions.len())
            .filter(|&i| self.frames(i) >= seconds * MOTION_FRAME_HZ as usize)
            .collect()
    }

    /// `(mel, motion)` of piece `i` from 30 Hz frame `start` for `frames` frames.
    pub fn window(&self, i: usize, start: usize, frames: usize) -> (&[f32], &[f32]) {
        let m = MEL_FRAMES_PER_MOTION_FRAME * N_MELS;
        (
            &self.mels[i][start * m..(start + frames) * m],
            &self.motions[i]
                [start * MOTION_VALUES_PER_FRAME..(start + frames) * MOTION_VALUES_PER_FRAME],
        )
    }

    /// `n` windows of `seconds`, each from a random piece long enough at a random 30 Hz frame,
    /// made to sound like another room and microphone ([`augment::features`]) when `augmented`.
    /// `None` when no piece is long enough.
    pub fn random_batch(
        &self,
        rng: &mut impl Rng,
        n: usize,
        seconds: usize,
        augmented: bool,
        device: &Device,
    ) -> Option<Batch> {
        let candidates = self.long_enough(seconds);
        if candidates.is_empty() {
            return None;
        }
        let frames = seconds * MOTION_FRAME_HZ as usize;
        let picks: Vec<(usize, usize)> = (0..n)
            .map(|_| {
                let i = candidates[rng.random_range(0..candidates.len())];
                (i, rng.random_range(0..=self.frames(i) - frames))
            })
            .collect();
        let room = augmented.then_some(rng);
        Some(self.batch(&picks, frames, room, device))
    }

    /// The windows `(piece, start frame)` of `frames` frames as one batch, each window's
    /// features in another room drawn from `room` when given.
    pub fn batch<R: Rng>(
        &self,
        picks: &[(usize, usize)],
        frames: usize,
        mut room: Option<&mut R>,
        device: &Device,
    ) -> Batch {
        let window_values = frames * MEL_FRAMES_PER_MOTION_FRAME * N_MELS;
        let mut mel = Vec::with_capacity(picks.len() * window_values);
        let mut motion = Vec::with_capacity(picks.len() * frames * MOTION_VALUES_PER_FRAME);
        for &(i, start) in picks {
            let (m, y) = self.window(i, start, frames);
            mel.extend_from_slice(m);
            if let Some(rng) = room.as_deref_mut() {
                let at = mel.len() - window_values;
                augment::features(&mut mel[at..], frames * MEL_FRAMES_PER_MOTION_FRAME, rng);
            }
            motion.extend_from_slice(y);
        }
        let n = picks.len();
        Batch {
            mel: Tensor::from_data(
                TensorData::new(mel, [n, frames * MEL_FRAMES_PER_MOTION_FRAME, N_MELS]),
                device,
            ),
            motion: Tensor::from_data(TensorData::new(motion, [n, frames, 13, 2]), device),
        }
    }
}
