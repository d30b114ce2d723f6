//! M²S-Net, the music–motion synchronisation network of the contrastive stage: the music encoder
//! `E_music` (the generator's), the motion encoder `E_motion` (an ST-GCN) and three 1×1 fuse
//! layers that say, for each 30 Hz frame, how likely the music and the motion are in sync.
//!
//! Trained, its two encoders are frozen and carried into M²S-GAN: `E_music` feeds the
//! generator, `E_motion` measures the sync loss (and, trained on the test split, the sync error).

mod graph;
mod motion_encoder;

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::{Device, Tensor};

pub use graph::{BONES, normalized_adjacency};
pub use motion_encoder::{
    MOTION_CODES, MotionEncoder, STGCN_CHANNELS, STGCN_LAYERS, STGCN_TEMPORAL_KERNEL, StGcnLayer,
};

use crate::checkpoint::{ImportError, OfficialNetwork, load_official_into};
use crate::generator::MusicEncoder;

/// The M²S-Net.
#[derive(Module, Debug)]
pub struct M2SNet {
    /// Mel features → music codes `(N, T, 64)`.
    pub music_encoder: MusicEncoder,
    /// Keypoints → motion codes `(N, T, 64)`.
    pub motion_encoder: MotionEncoder,
    /// 128 → 64 → 64 → 1, 1×1, ReLU between.
    pub fuse: Vec<Conv1d>,
}

impl M2SNet {
    /// Fresh weights.
    pub fn new(device: &Device) -> Self {
        Self {
            music_encoder: MusicEncoder::new(device),
            motion_encoder: MotionEncoder::new(device),
            fuse: [(128, 64), (64, 64), (64, 1)]
                .into_iter()
                .map(|(i, o)| Conv1dConfig::new(i, o, 1).init(device))
                .collect(),
        }
    }

    /// `mel`: `(N, 3·T, 128)`; `motion`: `(N, T, 13, 2)`; returns the sync probability of each
    /// frame, `(N, T)`.
    pub fn forward(&self, mel: Tensor<3>, motion: Tensor<4>) -> Tensor<2> {
        let music = self.music_encoder.forward(mel);
        let moves = self.motion_encoder.forward(motion);
        self.fuse(music, moves)
    }

    /// The sync probability of each frame, `(N, T)`, from music codes and motion codes (both
    /// `(N, T, 64)`): the encoders run once for several pairings.
    pub fn fuse(&self, music: Tensor<3>, moves: Tensor<3>) -> Tensor<2> {
        let mut h = Tensor::cat(vec![music, moves], 2).swap_dims(1, 2);
        for (i, layer) in self.fuse.iter().enumerate() {
            h = layer.forward(h);
            if i + 1 < self.fuse.len() {
                h = relu(h);
            }
        }
        let [n, _, t] = h.dims();
        sigmoid(h.reshape([n, t]))
    }
}

/// Loads an official M²S-Net checkpoint (`M2SNet_official_pretrained.pt` or
/// `M2SNet_test_official_pretrained.pt`) on `device`.
pub fn load_official(path: &std::path::Path, device: &Device) -> Result<M2SNet, ImportError> {
    let mut net = M2SNet::new(device);
    load_official_into(path, OfficialNetwork::M2SNet, &mut net)?;
    Ok(net)
}
