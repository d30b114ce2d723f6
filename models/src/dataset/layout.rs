//! One split of a dataset on disk: its pieces, read and written in the ConductorMotion100 layout.

use std::path::{Path, PathBuf};

use super::BeatTimes;
use crate::contract::{MEL_FRAMES_PER_MOTION_FRAME, N_MELS};
use crate::npy::{self, NpyError};
use crate::{MelSpectrogram, Motion};

/// Errors reading or writing a dataset; each names the file or folder.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or folder could not be read or written.
    #[error("{path}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An array file is unreadable or misshapen.
    #[error(transparent)]
    Array(#[from] NpyError),
    /// A file's content is wrong.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The split has no pieces.
    #[error("{path}: no pieces (expected folders N/ holding mel.npy and motion.npy)")]
    Empty {
        /// The split's folder.
        path: PathBuf,
    },
}

/// One piece: its features, motion and (when known) beats.
#[derive(Debug, Clone)]
pub struct Piece {
    /// The piece's folder.
    pub dir: PathBuf,
    /// `(T90, 128)` features.
    pub mel: MelSpectrogram,
    /// `(T30, 13, 2)` keypoints, `T90 = 3 · T30` (the official layout; a longer mel is cut).
    pub motion: Motion,
    /// The score's beats, from `beats.json` when present.
    pub beats: Option<BeatTimes>,
}

/// One split (`train`, `val`, `test`) of a dataset: the piece folders, in numeric order.
#[derive(Debug, Clone)]
pub struct Split {
    /// `ROOT/SPLIT`.
    pub dir: PathBuf,
    /// The piece folders.
    pub pieces: Vec<PathBuf>,
}

impl Split {
    /// Lists `root/split/N/` folders that hold `mel.npy` and `motion.npy`.
    pub fn open(root: &Path, split: &str) -> Result<Self, DatasetError> {
        let dir = root.join(split);
        let io = |source| DatasetError::Io {
            path: dir.clone(),
            source,
        };
        let mut pieces: Vec<(u64, PathBuf)> = std::fs::read_dir(&dir)
            .map_err(io)?
            .filter_map(Result::ok)
            .filter_map(|entry| {
                let number = entry.file_name().to_str()?.parse::<u64>().ok()?;
                let path = entry.path();
                (path.join("mel.npy").is_file() && path.join("motion.npy").is_file())
                    .then_some((number, path))
            })
            .collect();
        if pieces.is_empty() {
            return Err(DatasetError::Empty { path: dir });
        }
        pieces.sort();
        Ok(Self {
            dir,
            pieces: pieces.into_iter().map(|(_, p)| p).collect(),
        })
    }

    /// Reads piece `index` (in [`Split::pieces`] order).
    pub fn piece(&self, index: usize) -> Result<Piece, DatasetError> {
        let dir = self
            .pieces
            .get(index)
            .cloned()
            .ok_or_else(|| DatasetError::Format {
                path: self.dir.clone(),
                reason: format!("no piece {index} (the split has {})", self.pieces.len()),
            })?;
        read_piece(&dir)
    }
}

fn read_piece(dir: &Path) -> Result<Piece, DatasetError> {
    let mel_path = dir.join("mel.npy");
    let mel = npy::read_f32(&mel_path)?.expect_shape(&mel_path, &[None, Some(N_MELS as u64)])?;
    let motion_path = dir.join("motion.npy");
    let motion = npy::read_motion(&motion_path)?;
    let needed = motion.frames() * MEL_FRAMES_PER_MOTION_FRAME;
    if (mel.shape[0] as usize) < needed {
        return Err(DatasetError::Format {
            path: mel_path,
            reason: format!(
                "{} mel frames for {} motion frames: need {needed} (90 Hz against 30 Hz)",
                mel.shape[0],
                motion.frames()
            ),
        });
    }
    let mut values = mel.values;
    values.truncate(needed * N_MELS);
    let mel = MelSpectrogram::from_flat(values).ok_or_else(|| DatasetError::Format {
        path: mel_path.clone(),
        reason: "mel values are not whole frames".into(),
    })?;
    let beats_path = dir.join("beats.json");
    let beats = beats_path
        .is_file()
        .then(|| BeatTimes::read(&beats_path))
        .transpose()?;
    Ok(Piece {
        dir: dir.to_path_buf(),
        mel,
        motion,
        beats,
    })
}

/// Writes a piece into `dir` (created), in the layout [`Split::open`] reads.
pub fn write_piece(
    dir: &Path,
    mel: &MelSpectrogram,
    motion: &Motion,
    beats: Option<&BeatTimes>,
) -> Result<(), DatasetError> {
    std::fs::create_dir_all(dir).map_err(|source| DatasetError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    npy::write_f32(
        &dir.join("mel.npy"),
        &[mel.frames() as u64, N_MELS as u64],
        mel.as_flat(),
    )?;
    npy::write_motion(&dir.join("motion.npy"), motion)?;
    if let Some(beats) = beats {
        beats.write(&dir.join("beats.json"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn piece(frames30: usize) -> (MelSpectrogram, Motion) {
        let mel = MelSpectrogram::from_flat(vec![0.25; frames30 * 3 * N_MELS]).unwrap();
        let motion = Motion::from_flat(vec![0.5; frames30 * 26]).unwrap();
        (mel, motion)
    }

    #[test]
    fn writes_and_reads_pieces_in_numeric_order() {
        let root = tempfile::tempdir().unwrap();
        for (n, frames) in [(10, 90), (2, 60), (1, 30)] {
            let (mel, motion) = piece(frames);
            let beats = BeatTimes {
                beats: vec![0.0, 0.5],
                ..Default::default()
            };
            write_piece(
                &root.path().join(format!("train/{n}")),
                &mel,
                &motion,
                Some(&beats),
            )
            .unwrap();
        }
        std::fs::create_dir_all(root.path().join("train/notes")).unwrap();
        let split = Split::open(root.path(), "train").unwrap();
        let names: Vec<_> = split
            .pieces
            .iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect();
        assert_eq!(names, ["1", "2", "10"]);
        let p = split.piece(2).unwrap();
        assert_eq!((p.mel.frames(), p.motion.frames()), (270, 90));
        assert_eq!(p.beats.unwrap().beats, vec![0.0, 0.5]);
        assert!(split.piece(3).is_err());
    }

    #[test]
    fn an_empty_split_or_a_short_mel_is_named() {
        let root = tempfile::tempdir().unwrap();
        let err = Split::open(root.path(), "test").unwrap_err().to_string();
        assert!(err.contains("test"), "{err}");
        std::fs::create_dir_all(root.path().join("test")).unwrap();
        assert!(matches!(
            Split::open(root.path(), "test"),
            Err(DatasetError::Empty { .. })
        ));
        let (mel, _) = piece(10);
        let (_, motion) = piece(11);
        write_piece(&root.path().join("test/1"), &mel, &motion, None).unwrap();
        let err = Split::open(root.path(), "test")
            .unwrap()
            .piece(0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("mel.npy") && err.contains("need 33"), "{err}");
    }
}
