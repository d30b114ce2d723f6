//! The music encoder: three groups of residual 3×3 convolutions with max pooling over
//! (time, frequency), then a 1×1 projection to 64 channels. Time is down-sampled once, by 3,
//! from 90 Hz to 30 Hz.

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::kernels::flex_ops::{
    batch_norm, conv1d_module, frame_conv2d, max_pool2d, reflect_conv3x3,
};

/// A 1×1 convolution and batch norm that matches the channel count of a residual connection.
#[derive(Module, Debug)]
pub struct ResidualProjection {
    /// 1×1 convolution.
    pub conv: Conv2d,
    /// Batch norm after it.
    pub bn: BatchNorm,
}

/// 3×3 convolution (reflect padding) → batch norm → ReLU, plus a skip connection.
#[derive(Module, Debug)]
pub struct ConvResLayer {
    /// The 3×3 convolution, applied after reflect padding by one on both axes.
    pub conv: Conv2d,
    /// Batch norm.
    pub bn: BatchNorm,
    /// Projection of the skip connection, when the channel count changes.
    pub residual: Option<ResidualProjection>,
    /// Whether the layer has a skip connection at all (the first layer has none).
    pub skip: bool,
}

impl ConvResLayer {
    fn new(channels_in: usize, channels_out: usize, skip: bool, device: &Device) -> Self {
        let residual = (skip && channels_in != channels_out).then(|| ResidualProjection {
            conv: Conv2dConfig::new([channels_in, channels_out], [1, 1]).init(device),
            bn: BatchNormConfig::new(channels_out).init(device),
        });
        Self {
            conv: Conv2dConfig::new([channels_in, channels_out], [3, 3]).init(device),
            bn: BatchNormConfig::new(channels_out).init(device),
            residual,
            skip,
        }
    }

    /// `(N, C_in, T, F)` → `(N, C_out, T, F)`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let out = relu(batch_norm(reflect_conv3x3(x.clone(), &self.conv), &self.bn));
        match (&self.residual, self.skip) {
            (Some(projection), _) => {
                out + batch_norm(frame_conv2d(&projection.conv, x), &projection.bn)
            }
            (None, true) => out + x,
            (None, false) => out,
        }
    }
}

/// 1×1 convolution over the flattened (channel, frequency) features, then batch norm.
#[derive(Module, Debug)]
pub struct Projection {
    /// 512 → 64 channels.
    pub conv: Conv1d,
    /// Batch norm.
    pub bn: BatchNorm,
}

/// Mel features `(N, 90·S, 128)` → music codes `(N, 30·S, 64)`.
#[derive(Module, Debug)]
pub struct MusicEncoder {
    /// 1 → 16 channels; pool (5, 5) stride (1, 2).
    pub conv1: Vec<ConvResLayer>,
    /// 16 → 32 channels; pool (5, 5) stride (3, 2): the only time down-sampling.
    pub conv2: Vec<ConvResLayer>,
    /// 32 → 32 channels; pool (3, 3) stride (1, 2).
    pub conv3: Vec<ConvResLayer>,
    /// 32 · 16 → 64.
    pub projection: Projection,
    /// The three max pools.
    pub pools: Vec<MaxPool2d>,
}

/// Channels × frequency bins after the third group (32 channels × 128 / 8 bins).
pub const FLAT_FEATURES: usize = 32 * 16;

impl MusicEncoder {
    /// Fresh weights.
    pub fn new(device: &Device) -> Self {
        let pool = |kernel: usize, stride_t: usize, pad: usize| {
            MaxPool2dConfig::new([kernel, kernel])
                .with_strides([stride_t, 2])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .init()
        };
        Self {
            conv1: vec![
                ConvResLayer::new(1, 16, false, device),
                ConvResLayer::new(16, 16, true, device),
                ConvResLayer::new(16, 16, true, device),
            ],
            conv2: vec![
                ConvResLayer::new(16, 32, true, device),
                ConvResLayer::new(32, 32, true, device),
            ],
            conv3: vec![
                ConvResLayer::new(32, 32, true, device),
                ConvResLayer::new(32, 32, true, device),
            ],
            projection: Projection {
                conv: Conv1dConfig::new(FLAT_FEATURES, 64, 1).init(device),
                bn: BatchNormConfig::new(64).init(device),
            },
            pools: vec![pool(5, 1, 2), pool(5, 3, 2), pool(3, 1, 1)],
        }
    }

    /// `(N, T90, 128)` → `(N, T90 / 3, 64)`.
    pub fn forward(&self, mel: Tensor<3>) -> Tensor<3> {
        let mut h = mel.unsqueeze_dim(1);
        for (group, pool) in [&self.conv1, &self.conv2, &self.conv3]
            .into_iter()
            .zip(&self.pools)
        {
            for layer in group {
                h = layer.forward(h);
            }
            h = max_pool2d(h, pool);
        }
        // (N, 32, T, 16) → (N, T, 32 · 16) → (N, 512, T)
        let [n, _, frames, _] = h.dims();
        let flat = h
            .swap_dims(1, 2)
            .reshape([n, frames, FLAT_FEATURES])
            .swap_dims(1, 2);
        let codes = batch_norm(
            conv1d_module(&self.projection.conv, flat),
            &self.projection.bn,
        );
        codes.swap_dims(1, 2)
    }
}
