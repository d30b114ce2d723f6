//! Where a model comes from: an ONNX file, or one of the three conductor ships.
//!
//! The bundled models (`models/bundled/`, their card in `models/README.md`) are compiled into
//! the binary, so that a fresh install needs no files beside it: the offline generator for whole
//! pieces, its streaming variant (0.47 s of lookahead in place of 8.8 s) for live listening,
//! and the causal beat network that tells the beat tracker where the beats are.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use crate::inference::InferenceError;

/// One of the models conductor ships, trained by the project.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bundled {
    /// The generator as the paper builds it: centred convolutions, 8.8 s of lookahead.
    Offline,
    /// The streaming variant: its convolutions look at most 0.5 s ahead.
    Streaming,
    /// The beat network: beat and downbeat activations per 90 Hz frame, causal.
    BeatNetwork,
}

impl Bundled {
    /// The model's file name in `models/bundled/`.
    pub fn file_name(self) -> &'static str {
        match self {
            Bundled::Offline => "m2sgan-synthetic.onnx",
            Bundled::Streaming => "m2sgan-synthetic-streaming.onnx",
            Bundled::BeatNetwork => "beat-network.onnx",
        }
    }

    fn bytes(self) -> &'static [u8] {
        match self {
            Bundled::Offline => include_bytes!("../../../models/bundled/m2sgan-synthetic.onnx"),
            Bundled::Streaming => {
                include_bytes!("../../../models/bundled/m2sgan-synthetic-streaming.onnx")
            }
            Bundled::BeatNetwork => include_bytes!("../../../models/bundled/beat-network.onnx"),
        }
    }
}

/// A model to load.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelFile {
    /// An ONNX file.
    File(PathBuf),
    /// A model compiled into conductor.
    Bundled(Bundled),
}

impl ModelFile {
    /// The file given on the command line, or else the bundled model `default`.
    pub fn from_arg(path: Option<&Path>, default: Bundled) -> Self {
        path.map_or(ModelFile::Bundled(default), |p| {
            ModelFile::File(p.to_path_buf())
        })
    }

    /// How messages name it: the file's path, or `<bundled NAME>`.
    pub fn label(&self) -> PathBuf {
        match self {
            ModelFile::File(path) => path.clone(),
            ModelFile::Bundled(b) => PathBuf::from(format!("<bundled {}>", b.file_name())),
        }
    }

    /// The ONNX bytes.
    pub fn read(&self) -> Result<Cow<'static, [u8]>, InferenceError> {
        match self {
            ModelFile::File(path) => {
                std::fs::read(path)
                    .map(Cow::Owned)
                    .map_err(|source| InferenceError::Io {
                        path: path.clone(),
                        source,
                    })
            }
            ModelFile::Bundled(b) => Ok(Cow::Borrowed(b.bytes())),
        }
    }
}

impl From<&Path> for ModelFile {
    fn from(path: &Path) -> Self {
        ModelFile::File(path.to_path_buf())
    }
}

impl From<&PathBuf> for ModelFile {
    fn from(path: &PathBuf) -> Self {
        ModelFile::File(path.clone())
    }
}
