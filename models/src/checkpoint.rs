//! Import of the official PyTorch checkpoints (`M2SGAN_official_pretrained.pt`: the generator;
//! `M2SNet_*official_pretrained.pt`: the M²S-Net).
//!
//! The checkpoints' keys follow the official module trees (`tcn.TCN.tcn.tcn.network.3.conv1.weight_v`,
//! `motion_encoder.st_gcn.st_gcn_networks.4.tcn.2.weight`, ...); they are remapped onto this
//! crate's names. Tensors the networks do not use (batch-norm counters, the official TCN's
//! duplicate `net.*` registrations, the ST-GCN's unused classifier) are expected; anything else
//! missing or left over is an error.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::{ModuleSnapshot, PytorchStore};

/// Errors importing an official checkpoint; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file does not exist or cannot be read.
    #[error("{path}")]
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
    /// The checkpoint holds another network.
    #[error(
        "{path}: not an {network} checkpoint: {missing} of its tensors are missing (first: {first_missing}){hint}"
    )]
    WrongNetwork {
        /// The checkpoint.
        path: PathBuf,
        /// The network expected.
        network: &'static str,
        /// How many of its tensors are missing.
        missing: usize,
        /// The first one.
        first_missing: String,
        /// What the file looks like instead, if recognised.
        hint: String,
    },
    /// Tensors with the right names but wrong shapes, or unexpected extra tensors.
    #[error("{path}: checkpoint does not match the {network}: {details}")]
    Mismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The network expected.
        network: &'static str,
        /// The offending tensors.
        details: String,
    },
}

/// The two kinds of official checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OfficialNetwork {
    /// `M2SGAN_official_pretrained.pt`.
    Generator,
    /// `M2SNet_official_pretrained.pt` and `M2SNet_test_official_pretrained.pt`.
    M2SNet,
}

impl OfficialNetwork {
    /// The network's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            OfficialNetwork::Generator => "M²S-GAN generator",
            OfficialNetwork::M2SNet => "M²S-Net",
        }
    }

    fn key_map(self) -> Vec<(&'static str, &'static str)> {
        let own = match self {
            OfficialNetwork::Generator => GENERATOR_KEY_MAP,
            OfficialNetwork::M2SNet => M2SNET_KEY_MAP,
        };
        MUSIC_ENCODER_KEY_MAP.iter().chain(own).copied().collect()
    }

    /// Tensors of the checkpoint that the network does not use.
    fn expected_unused(self, key: &str) -> bool {
        key.ends_with("num_batches_tracked")
            || match self {
                OfficialNetwork::Generator => key.contains(".net."),
                OfficialNetwork::M2SNet => key.starts_with("motion_encoder.st_gcn.fcn."),
            }
    }

    /// Recognises the other network's checkpoint from its left-over keys.
    fn other(self, unused: &[String]) -> Option<OfficialNetwork> {
        let looks_like = |prefixes: &[&str]| {
            unused
                .iter()
                .any(|k| prefixes.iter().any(|p| k.starts_with(p)))
        };
        match self {
            OfficialNetwork::Generator => {
                looks_like(&["motion_encoder.", "fuse_layer."]).then_some(OfficialNetwork::M2SNet)
            }
            OfficialNetwork::M2SNet => {
                looks_like(&["tcn.", "noise_"]).then_some(OfficialNetwork::Generator)
            }
        }
    }
}

/// The music encoder's keys, shared by both checkpoints.
const MUSIC_ENCODER_KEY_MAP: &[(&str, &str)] = &[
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
];

const GENERATOR_KEY_MAP: &[(&str, &str)] = &[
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

const M2SNET_KEY_MAP: &[(&str, &str)] = &[
    (r"^motion_encoder\.st_gcn\.A$", "motion_encoder.adjacency"),
    (
        r"^motion_encoder\.st_gcn\.data_bn\.",
        "motion_encoder.data_bn.",
    ),
    (
        r"^motion_encoder\.st_gcn\.st_gcn_networks\.(\d+)\.gcn\.conv\.",
        "motion_encoder.layers.$1.gcn.",
    ),
    (
        r"^motion_encoder\.st_gcn\.st_gcn_networks\.(\d+)\.tcn\.0\.",
        "motion_encoder.layers.$1.bn_in.",
    ),
    (
        r"^motion_encoder\.st_gcn\.st_gcn_networks\.(\d+)\.tcn\.2\.",
        "motion_encoder.layers.$1.temporal.",
    ),
    (
        r"^motion_encoder\.st_gcn\.st_gcn_networks\.(\d+)\.tcn\.3\.",
        "motion_encoder.layers.$1.bn_out.",
    ),
    (
        r"^motion_encoder\.st_gcn\.edge_importance\.",
        "motion_encoder.edge_importance.",
    ),
    (r"^motion_encoder\.fc\.0\.", "motion_encoder.projection."),
    (r"^motion_encoder\.fc\.1\.", "motion_encoder.projection_bn."),
    (r"^fuse_layer\.0\.", "fuse.0."),
    (r"^fuse_layer\.2\.", "fuse.1."),
    (r"^fuse_layer\.4\.", "fuse.2."),
];

/// Loads an official checkpoint of `network` into `module` (freshly made on its device).
pub fn load_official_into<M: Module + ModuleSnapshot>(
    path: &Path,
    network: OfficialNetwork,
    module: &mut M,
) -> Result<(), ImportError> {
    // Check readability first: the store's own error for a missing file is less direct.
    std::fs::metadata(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut store = PytorchStore::from_file(path)
        .map_indices_contiguous(false)
        .allow_partial(true)
        .validate(false);
    for (from, to) in network.key_map() {
        store = store.with_key_remapping(from, to);
    }
    let result = module
        .load_from(&mut store)
        .map_err(|e| ImportError::Unreadable {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;

    if let Some((first, _)) = result.missing.first() {
        let hint = network
            .other(&result.unused)
            .map(|other| format!(" (it looks like an {} checkpoint)", other.name()))
            .unwrap_or_default();
        return Err(ImportError::WrongNetwork {
            path: path.to_path_buf(),
            network: network.name(),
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
            .filter(|k| !network.expected_unused(k))
            .map(|k| format!("unexpected tensor {k}")),
    );
    if !problems.is_empty() {
        return Err(ImportError::Mismatch {
            path: path.to_path_buf(),
            network: network.name(),
            details: problems.join("; "),
        });
    }
    Ok(())
}
