//! Writing a whole synthetic dataset: train / val / test splits of composed, rendered and
//! conducted pieces.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{RenderError, Renderer, Style, compose, conduct};
use crate::contract::{
    MEL_FRAMES_PER_MOTION_FRAME, MOTION_VALUES_PER_FRAME, N_MELS, SAMPLE_RATE_HZ,
};
use crate::dataset::{DatasetError, write_piece};
use crate::{MelError, MelExtractor, MelSpectrogram, Motion};

/// What to make.
#[derive(Debug, Clone)]
pub struct SyntheticPlan {
    /// Pieces in each split, `(name, count)`.
    pub splits: Vec<(String, usize)>,
    /// Length of each piece, s (rounded down to whole seconds in the files).
    pub seconds: f64,
    /// Seed of the whole dataset; piece `i` of split `s` draws from its own stream, so any piece
    /// can be remade alone.
    pub seed: u64,
    /// Write `audio.wav` (22 050 Hz mono) beside the features of these splits.
    pub audio_splits: Vec<String>,
}

/// Errors making a synthetic dataset.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// Writing failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The features could not be computed.
    #[error("{path}: {source}")]
    Mel {
        /// The piece's folder.
        path: PathBuf,
        /// The reason.
        source: MelError,
    },
    /// The audio file could not be written.
    #[error("{path}: {source}")]
    Audio {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Makes piece `index` of `split` into `root/split/index/`; returns its folder.
pub fn write_synthetic_piece(
    root: &Path,
    split: &str,
    index: usize,
    plan: &SyntheticPlan,
    renderer: &Renderer,
    extractor: &mut MelExtractor,
) -> Result<PathBuf, SyntheticError> {
    let mut rng = ChaCha8Rng::seed_from_u64(piece_seed(plan.seed, split, index));
    let score = compose(&mut rng, plan.seconds);
    let style = Style::draw(&mut rng);
    let motion = conduct(&score, &style, &mut rng);
    let mut audio = renderer.render(&score)?;
    // Whole seconds, as the dataset's windows are.
    let seconds = plan.seconds.floor() as usize;
    audio.truncate(seconds * SAMPLE_RATE_HZ as usize);
    let dir = root.join(split).join(index.to_string());
    let mel = extractor
        .extract(&audio)
        .map_err(|source| SyntheticError::Mel {
            path: dir.clone(),
            source,
        })?;
    let frames = (mel.frames() / MEL_FRAMES_PER_MOTION_FRAME).min(motion.frames());
    let mel = MelSpectrogram::from_flat(
        mel.as_flat()[..frames * MEL_FRAMES_PER_MOTION_FRAME * N_MELS].to_vec(),
    )
    .expect("whole frames");
    let motion = Motion::from_flat(motion.as_flat()[..frames * MOTION_VALUES_PER_FRAME].to_vec())
        .expect("whole frames");
    let mut beats = score.beats.clone();
    let end = frames as f64 / f64::from(crate::contract::MOTION_FRAME_HZ);
    beats.beats.retain(|b| *b < end);
    beats.downbeats.retain(|b| *b < end);
    write_piece(&dir, &mel, &motion, Some(&beats))?;
    if plan.audio_splits.iter().any(|s| s == split) {
        let path = dir.join("audio.wav");
        crate::wav::write_pcm16(&path, &audio, 1, SAMPLE_RATE_HZ)
            .map_err(|source| SyntheticError::Audio { path, source })?;
    }
    Ok(dir)
}

/// The seed of one piece: the dataset's seed mixed with the split and the index (FNV-1a).
fn piece_seed(seed: u64, split: &str, index: usize) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for byte in split.bytes().chain(index.to_le_bytes()) {
        h ^= u64::from(byte);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Split;
    use crate::metrics::beat_alignment;

    #[test]
    fn pieces_are_reproducible_and_seeded_apart() {
        assert_ne!(piece_seed(1, "train", 0), piece_seed(1, "train", 1));
        assert_ne!(piece_seed(1, "train", 0), piece_seed(1, "test", 0));
        assert_eq!(piece_seed(7, "val", 3), piece_seed(7, "val", 3));
    }

    #[test]
    fn a_rendered_piece_has_its_beats_heard_and_conducted() {
        let renderer = match Renderer::open(None) {
            Ok(r) => r,
            Err(e) => {
                eprintln!(
                    "SKIPPED a_rendered_piece_has_its_beats_heard_and_conducted: {e} (CI installs it)"
                );
                return;
            }
        };
        let root = tempfile::tempdir().unwrap();
        let plan = SyntheticPlan {
            splits: vec![("test".into(), 1)],
            seconds: 20.0,
            seed: 11,
            audio_splits: vec!["test".into()],
        };
        let mut extractor = MelExtractor::new();
        let dir = write_synthetic_piece(root.path(), "test", 0, &plan, &renderer, &mut extractor)
            .unwrap();
        assert!(dir.join("audio.wav").is_file());
        let piece = Split::open(root.path(), "test").unwrap().piece(0).unwrap();
        assert_eq!(piece.motion.frames(), 600);
        assert_eq!(piece.mel.frames(), 1800);
        let beats = piece.beats.unwrap();
        assert!(beats.beats.iter().all(|b| *b < 20.0));
        let a = beat_alignment(&piece.motion, &beats.beats);
        assert!(a.f_measure > 0.95, "{a:?}");
        // The music marks its beats: the features change more just after a beat than between
        // beats (spectral flux at 90 Hz).
        let mel = piece.mel.as_flat();
        let flux = |t: usize| -> f32 {
            (0..N_MELS)
                .map(|b| (mel[t * N_MELS + b] - mel[(t - 1) * N_MELS + b]).max(0.0))
                .sum()
        };
        let frames = piece.mel.frames();
        let mean_flux = (1..frames).map(flux).sum::<f32>() / (frames - 1) as f32;
        let on_beats: Vec<f32> = beats
            .beats
            .iter()
            .map(|b| (b * 90.0).round() as usize)
            .filter(|&t| t >= 1 && t + 3 < frames)
            .map(|t| (t..t + 3).map(flux).fold(0.0, f32::max))
            .collect();
        let mean_on = on_beats.iter().sum::<f32>() / on_beats.len() as f32;
        assert!(
            mean_on > 2.0 * mean_flux,
            "flux on beats {mean_on} vs {mean_flux} overall"
        );
    }
}
