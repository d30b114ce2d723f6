//! The motion encoder `E_motion`: an ST-GCN of ten layers over the 13-joint skeleton (32 channels,
//! temporal kernel 3, no down-sampling, learnable edge importance), then a 1×1 projection of the
//! flattened (channel, joint) features to 64 motion codes per 30 Hz frame.

use burn::module::{Module, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig, Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use firmware_shared::KEYPOINT_COUNT;

use super::graph::normalized_adjacency;
use crate::kernels::flex_ops::{batch_norm, conv1d_module, frame_conv2d, mix_joints};

/// Channels of every ST-GCN layer.
pub const STGCN_CHANNELS: usize = 32;
/// ST-GCN layers.
pub const STGCN_LAYERS: usize = 10;
/// Temporal kernel of each layer, in 30 Hz frames.
pub const STGCN_TEMPORAL_KERNEL: usize = 3;
/// Motion codes per frame.
pub const MOTION_CODES: usize = 64;

/// One ST-GCN layer: graph convolution (1×1 convolution, then mixing joints by the weighted
/// adjacency), then batch norm → ReLU → temporal convolution → batch norm, plus the input
/// (except in the first layer), then ReLU.
#[derive(Module, Debug)]
pub struct StGcnLayer {
    /// The graph convolution's 1×1 convolution.
    pub gcn: Conv2d,
    /// Batch norm before the temporal convolution.
    pub bn_in: BatchNorm,
    /// The temporal convolution, (3, 1) over (time, joint), zero-padded in time.
    pub temporal: Conv2d,
    /// Batch norm after it.
    pub bn_out: BatchNorm,
    /// Whether the input is added back (all layers but the first).
    pub residual: bool,
}

impl StGcnLayer {
    fn new(channels_in: usize, residual: bool, device: &Device) -> Self {
        let c = STGCN_CHANNELS;
        Self {
            gcn: Conv2dConfig::new([channels_in, c], [1, 1]).init(device),
            bn_in: BatchNormConfig::new(c).init(device),
            temporal: Conv2dConfig::new([c, c], [STGCN_TEMPORAL_KERNEL, 1])
                .with_padding(PaddingConfig2d::Explicit(1, 0, 1, 0))
                .init(device),
            bn_out: BatchNormConfig::new(c).init(device),
            residual,
        }
    }

    /// `x`: `(N, C_in, T, 13)`; `adjacency`: `(13, 13)`; returns `(N, 32, T, 13)`.
    pub fn forward(&self, x: Tensor<4>, adjacency: Tensor<2>) -> Tensor<4> {
        // Σ_v h[n, c, t, v] · A[v, w]
        let h = mix_joints(frame_conv2d(&self.gcn, x.clone()), adjacency);
        let h = batch_norm(
            frame_conv2d(&self.temporal, relu(batch_norm(h, &self.bn_in))),
            &self.bn_out,
        );
        relu(if self.residual { h + x } else { h })
    }
}

/// Keypoints `(N, T, 13, 2)` → motion codes `(N, T, 64)`.
#[derive(Module, Debug)]
pub struct MotionEncoder {
    /// Batch norm of the input over its 26 (joint, coordinate) channels.
    pub data_bn: BatchNorm,
    /// The ten layers.
    pub layers: Vec<StGcnLayer>,
    /// Learnable weights of each layer's edges, `(1, 13, 13)`, multiplying the adjacency.
    pub edge_importance: Vec<Param<Tensor<3>>>,
    /// The normalised adjacency `(1, 13, 13)` (a constant: never trained).
    pub adjacency: Param<Tensor<3>>,
    /// 32 · 13 → 64, 1×1.
    pub projection: Conv1d,
    /// Batch norm of the codes.
    pub projection_bn: BatchNorm,
}

impl MotionEncoder {
    /// Fresh weights; edge importance 1, the graph's adjacency.
    pub fn new(device: &Device) -> Self {
        let v = KEYPOINT_COUNT;
        let adjacency: Vec<f32> = normalized_adjacency().iter().flatten().copied().collect();
        let adjacency = Tensor::<1>::from_floats(adjacency.as_slice(), device).reshape([1, v, v]);
        Self {
            data_bn: BatchNormConfig::new(2 * v).init(device),
            layers: (0..STGCN_LAYERS)
                .map(|i| StGcnLayer::new(if i == 0 { 2 } else { STGCN_CHANNELS }, i > 0, device))
                .collect(),
            edge_importance: (0..STGCN_LAYERS)
                .map(|_| Param::from_tensor(Tensor::ones([1, v, v], device)))
                .collect(),
            adjacency: Param::from_tensor(adjacency).set_require_grad(false),
            projection: Conv1dConfig::new(STGCN_CHANNELS * v, MOTION_CODES, 1).init(device),
            projection_bn: BatchNormConfig::new(MOTION_CODES).init(device),
        }
    }

    /// `(N, T, 13, 2)` → `(N, T, 64)`.
    pub fn forward(&self, motion: Tensor<4>) -> Tensor<3> {
        let [n, t, v, c] = motion.dims();
        // Batch norm over the (joint, coordinate) channels: (N, 26, T), channel = 2·joint + xy.
        let x = batch_norm(motion.reshape([n, t, v * c]).swap_dims(1, 2), &self.data_bn);
        // (N, 26, T) → (N, 13, 2, T) → (N, 2, T, 13)
        let mut h = x.reshape([n, v, c, t]).permute([0, 2, 3, 1]);
        let adjacency = self.adjacency.val().detach().reshape([v, v]);
        for (layer, importance) in self.layers.iter().zip(&self.edge_importance) {
            let weighted = adjacency.clone() * importance.val().reshape([v, v]);
            h = layer.forward(h, weighted);
        }
        // (N, 32, T, 13) → (N, T, 32, 13) → (N, T, 416) → (N, 416, T)
        let flat = h
            .swap_dims(1, 2)
            .reshape([n, t, STGCN_CHANNELS * v])
            .swap_dims(1, 2);
        batch_norm(conv1d_module(&self.projection, flat), &self.projection_bn).swap_dims(1, 2)
    }
}
