//! Import of the official PyTorch checkpoint (`M2SGAN_official_pretrained.pt`).
//!
//! The checkpoint's keys follow the official module tree (`tcn.TCN.tcn.tcn.network.3.conv1.weight_v`,
//! `noise_convTranspose.4.bias`, ...); they are remapped onto this crate's names. The official
//! TCN blocks register each layer twice (`conv1` and `net.0` share storage), so the `net.*` copies
//! and the batch-norm counters are the only tensors left unused; anything else missing or left
//! over is an error.

use std::path::{Path, PathBuf};

use burn::store::{ModuleSnapshot, PytorchStore};
use burn::tensor::Device;

use super::Generator;

/// Errors importing the official checkpoint; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file does not exist or cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The checkpoint.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a PyTorch checkpoint burn can read.
    #[error("{path}: not a readable PyTorch checkpoint: {reason}")]
    Unreadable {
        /// The checkpoint.
        path: PathBuf,
        /// The reader's message.
        reason: String,
    },
    /// The checkpoint holds another network (for example an M²S-Net).
    #[error(
        "{path}: not an M²S-GAN generator checkpoint: {missing} of its tensors are missing (first: {first_missing}){hint}"
    )]
    NotAGenerator {
        /// The checkpoint.
        path: PathBuf,
        /// How many generator tensors are missing.
        missing: usize,
        /// The first one.
        first_missing: String,
        /// What the file looks like instead, if recognised.
        hint: String,
    },
    /// Tensors with the right names but wrong shapes, or unexpected extra tensors.
    #[error("{path}: checkpoint does not match the generator: {details}")]
    Mismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The offending tensors.
        details: String,
    },
}

/// Key remappings from the official names to this crate's, applied in order.
const KEY_MAP: &[(&str, &str)] = &[
    (
        r"^music_encoder\.(conv[123])\.(\d+)\.conv2d_layer\.0\.",
        "music_encoder.$1.$2.conv.",
    ),
    (
        r"^music_encoder\.(conv[123])\.(\d+)\.conv2d_layer\.1\.",
        "music_encoder.$1.$2.bn.",
    ),
    (
        r"^music_encoder\.(conv[123])\.(\d+)\.residual\.0\.",
        "music_encoder.$1.$2.residual.conv.",
    ),
    (
        r"^music_encoder\.(conv[123])\.(\d+)\.residual\.1\.",
        "music_encoder.$1.$2.residual.bn.",
    ),
    (
        r"^music_encoder\.conv4\.0\.",
        "music_encoder.projection.conv.",
    ),
    (
        r"^music_encoder\.conv4\.1\.",
        "music_encoder.projection.bn.",
    ),
    (r"^tcn\.TCN\.tcn\.tcn\.network\.", "decoder.blocks."),
    (r"^tcn\.TCN\.tcn\.linear\.", "decoder.linear."),
    (r"^tcn\.fc\.0\.", "decoder.head.0."),
    (r"^tcn\.fc\.2\.", "decoder.head.1."),
    (r"^tcn\.fc\.4\.", "decoder.head.2."),
    (r"^noise_convTranspose\.0\.", "noise.upsample.0."),
    (r"^noise_convTranspose\.2\.", "noise.upsample.1."),
    (r"^noise_convTranspose\.4\.", "noise.upsample.2."),
    (r"^noise_convTranspose\.6\.", "noise.upsample.3."),
    (r"^noise_BN\.", "noise.bn."),
];

/// Tensors of the checkpoint that the generator does not use.
fn expected_unused(key: &str) -> bool {
    key.ends_with("num_batches_tracked") || key.contains(".net.")
}

/// Loads the official generator checkpoint into a fresh [`Generator`] on `device`.
pub fn load_official(path: &Path, device: &Device) -> Result<Generator, ImportError> {
    // Check readability first: the store's own error for a missing file is less direct.
    std::fs::metadata(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut store = PytorchStore::from_file(path)
        .map_indices_contiguous(false)
        .allow_partial(true)
        .validate(false);
    for (from, to) in KEY_MAP {
        store = store.with_key_remapping(*from, *to);
    }
    let mut generator = Generator::new(device);
    let result = generator
        .load_from(&mut store)
        .map_err(|e| ImportError::Unreadable {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;

    if let Some((first, _)) = result.missing.first() {
        let hint = if result
            .unused
            .iter()
            .any(|k| k.starts_with("motion_encoder.") || k.starts_with("fuse_layer."))
        {
            " (it looks like an M²S-Net checkpoint)".to_string()
        } else {
            String::new()
        };
        return Err(ImportError::NotAGenerator {
            path: path.to_path_buf(),
            missing: result.missing.len(),
            first_missing: first.clone(),
            hint,
        });
    }
    let mut problems: Vec<String> = result.errors.iter().map(|e| e.to_string()).collect();
    problems.extend(
        result
            .unused
            .iter()
            .filter(|k| !expected_unused(k))
            .map(|k| format!("unexpected tensor {k}")),
    );
    if !problems.is_empty() {
        return Err(ImportError::Mismatch {
            path: path.to_path_buf(),
            details: problems.join("; "),
        });
    }
    Ok(generator)
}
