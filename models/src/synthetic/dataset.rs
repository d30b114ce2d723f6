//! Writing a whole synthetic dataset: train / val / test splits of composed, rendered and
//! conducted pieces.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{
    RenderError, Renderer, Score, ScoreError, ScoreFile, Style, compose, conduct, render_score,
};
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
    /// A real score cannot be used.
    #[error(transparent)]
    Score(#[from] ScoreError),
    /// Writing failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The features could not be computed.
    #[error("{path}")]
    Mel {
        /// The piece's folder.
        path: PathBuf,
        /// The reason.
        source: MelError,
    },
    /// The audio file could not be written.
    #[error("{path}")]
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
    let audio = renderer.render(&score)?;
    let seconds = plan.seconds.floor() as usize;
    write_conducted(
        root, split, index, &score, audio, seconds, &mut rng, plan, extractor,
    )
}

/// Renders the real score `file` and writes it, conducted, as piece `index` of `split`;
/// returns its folder. Its length is the music's, in whole seconds.
pub fn write_score_piece(
    root: &Path,
    split: &str,
    index: usize,
    file: &ScoreFile,
    plan: &SyntheticPlan,
    renderer: &Renderer,
    extractor: &mut MelExtractor,
) -> Result<PathBuf, SyntheticError> {
    let mut rng = ChaCha8Rng::seed_from_u64(piece_seed(plan.seed, split, index));
    let (score, audio) = render_score(file, renderer)?;
    let seconds = score.duration_s.floor() as usize;
    write_conducted(
        root, split, index, &score, audio, seconds, &mut rng, plan, extractor,
    )
}

/// Draws a conductor for `score`, and writes the features, motion, beats and (for the splits
/// that keep it) the audio, cut to `seconds`.
#[allow(clippy::too_many_arguments)]
fn write_conducted(
    root: &Path,
    split: &str,
    index: usize,
    score: &Score,
    mut audio: Vec<f32>,
    seconds: usize,
    rng: &mut ChaCha8Rng,
    plan: &SyntheticPlan,
    extractor: &mut MelExtractor,
) -> Result<PathBuf, SyntheticError> {
    let style = Style::draw(rng);
    let motion = conduct(score, &style, rng);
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
    use crate::metrics::{beat_alignment, beat_onset_contrast};

    /// A format-0 MIDI file at 120 BPM: a piano chord on each of `beats` beats, accented on the
    /// first of every four.
    fn midi_on_the_beat(beats: usize) -> Vec<u8> {
        let mut track = vec![0x00, 0xFF, 0x51, 0x03, 0x07, 0xA1, 0x20, 0x00, 0xC0, 0x00];
        for b in 0..beats {
            let velocity = if b % 4 == 0 { 110 } else { 70 };
            for (i, key) in [60u8, 64, 67].iter().enumerate() {
                track.extend([
                    if i == 0 && b > 0 { 0x60 } else { 0x00 },
                    0x90,
                    *key,
                    velocity,
                ]);
            }
            track.extend([0x60, 0x80, 60, 0, 0x00, 0x80, 64, 0, 0x00, 0x80, 67, 0]);
        }
        track.extend([0x00, 0xFF, 0x2F, 0x00]);
        let mut file = b"MThd".to_vec();
        file.extend([0, 0, 0, 6, 0, 0, 0, 1, 0, 0xC0]); // format 0, 1 track, 192 ticks a beat
        file.extend(b"MTrk");
        file.extend((track.len() as u32).to_be_bytes());
        file.extend(track);
        file
    }

    #[test]
    fn a_real_score_is_rendered_and_conducted_on_its_beats() {
        let renderer = match Renderer::open(None) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("SKIPPED a_real_score_is_rendered_and_conducted_on_its_beats: {e}");
                return;
            }
        };
        let dir = tempfile::tempdir().unwrap();
        let scores = dir.path().join("scores");
        std::fs::create_dir_all(&scores).unwrap();
        std::fs::write(scores.join("march.mid"), midi_on_the_beat(24)).unwrap();
        let beats: Vec<String> = (0..24).map(|k| format!("{}", 0.5 * k as f64)).collect();
        std::fs::write(
            scores.join("march.beats.json"),
            format!(
                r#"{{"beats": [{}], "time_signatures": [[4, 4, 0.0]]}}"#,
                beats.join(",")
            ),
        )
        .unwrap();
        std::fs::write(scores.join("orphan.mid"), midi_on_the_beat(4)).unwrap();
        let files = super::super::score_files(&scores).unwrap();
        assert_eq!(files.len(), 1, "a MIDI file without beats is not a score");
        let plan = SyntheticPlan {
            splits: vec![],
            seconds: 60.0,
            seed: 2,
            audio_splits: vec![],
        };
        let root = dir.path().join("data");
        let mut extractor = MelExtractor::new();
        write_score_piece(
            &root,
            "train",
            0,
            &files[0],
            &plan,
            &renderer,
            &mut extractor,
        )
        .unwrap();
        let piece = Split::open(&root, "train").unwrap().piece(0).unwrap();
        // 24 beats at 120 BPM; the last chord's release at 11.75 s ends the music: 11 whole s.
        assert_eq!(piece.motion.frames(), 11 * 30);
        let a = beat_alignment(&piece.motion, &piece.beats.unwrap().beats);
        assert!(a.f_measure > 0.95, "{a:?}");

        std::fs::write(scores.join("march.beats.json"), r#"{"beats": [0.0, 40.0]}"#).unwrap();
        let err = write_score_piece(
            &root,
            "train",
            1,
            &files[0],
            &plan,
            &renderer,
            &mut extractor,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("march.beats.json") && err.contains("past the music"),
            "{err}"
        );
    }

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
        // beats.
        let contrast = beat_onset_contrast(&piece.mel, &beats.beats).unwrap();
        assert!(contrast > 2.0, "onset contrast on the beats {contrast}");
    }
}
