//! The pose decoder: a non-causal temporal convolution network (six residual blocks of dilated,
//! weight-normalised convolutions) and a three-layer head with a sigmoid.
//!
//! The official blocks pad each convolution by reflection with `4·d` frames and then trim `2·d`
//! from each end, which is the same as reflect-padding by `2·d`: a centred "same" convolution.
//! Each block ends with a 3-tap average pool that counts its zero padding.

use burn::module::{Module, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::module::{avg_pool1d, conv1d};
use burn::tensor::ops::{AvgPoolOptions, ConvOptions, PadMode};
use burn::tensor::{Device, Distribution, Tensor};

use crate::contract::MOTION_VALUES_PER_FRAME;

/// Kernel size of every TCN convolution.
pub const TCN_KERNEL: usize = 5;
/// Dilation of each block's two convolutions.
pub const TCN_DILATIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];
/// Channels of the TCN.
pub const TCN_CHANNELS: usize = 64;
/// Channels of the decoder input: 64 music codes + 64 noise codes.
pub const DECODER_INPUT: usize = 128;

/// A dilated 1-D convolution with weight normalisation (`w = g · v / ‖v‖`, norm per output
/// channel), centred, with reflect padding.
#[derive(Module, Debug)]
pub struct WeightNormConv1d {
    /// Per-output-channel magnitude `(C_out, 1, 1)`.
    pub weight_g: Param<Tensor<3>>,
    /// Direction `(C_out, C_in, K)`.
    pub weight_v: Param<Tensor<3>>,
    /// Bias `(C_out)`.
    pub bias: Param<Tensor<1>>,
    /// Dilation in frames.
    pub dilation: usize,
}

impl WeightNormConv1d {
    fn new(channels_in: usize, channels_out: usize, dilation: usize, device: &Device) -> Self {
        let v = Tensor::random(
            [channels_out, channels_in, TCN_KERNEL],
            Distribution::Normal(0.0, 0.01),
            device,
        );
        let g = v.clone().powi_scalar(2).sum_dim(2).sum_dim(1).sqrt();
        Self {
            weight_g: Param::from_tensor(g),
            weight_v: Param::from_tensor(v),
            bias: Param::from_tensor(Tensor::zeros([channels_out], device)),
            dilation,
        }
    }

    /// The effective kernel `g · v / ‖v‖`.
    pub fn weight(&self) -> Tensor<3> {
        let v = self.weight_v.val();
        let norm = v.clone().powi_scalar(2).sum_dim(2).sum_dim(1).sqrt();
        v * (self.weight_g.val() / norm)
    }

    /// Frames of reflection on each side.
    pub fn padding(&self) -> usize {
        (TCN_KERNEL - 1) / 2 * self.dilation
    }

    /// `(N, C_in, L)` → `(N, C_out, L)`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let pad = self.padding();
        let padded = x.pad([(pad, pad)], PadMode::Reflect);
        conv1d(
            padded,
            self.weight(),
            Some(self.bias.val()),
            ConvOptions::new([1], [0], [self.dilation], 1),
        )
    }
}

/// One residual block of the TCN.
#[derive(Module, Debug)]
pub struct TemporalBlock {
    /// First dilated convolution.
    pub conv1: WeightNormConv1d,
    /// Batch norm after it.
    pub bn1: BatchNorm,
    /// Second dilated convolution.
    pub conv2: WeightNormConv1d,
    /// Batch norm after it.
    pub bn2: BatchNorm,
    /// 1×1 convolution of the skip path when the channel count changes (first block only).
    pub downsample: Option<Conv1d>,
}

impl TemporalBlock {
    fn new(channels_in: usize, dilation: usize, device: &Device) -> Self {
        Self {
            conv1: WeightNormConv1d::new(channels_in, TCN_CHANNELS, dilation, device),
            bn1: BatchNormConfig::new(TCN_CHANNELS).init(device),
            conv2: WeightNormConv1d::new(TCN_CHANNELS, TCN_CHANNELS, dilation, device),
            bn2: BatchNormConfig::new(TCN_CHANNELS).init(device),
            downsample: (channels_in != TCN_CHANNELS)
                .then(|| Conv1dConfig::new(channels_in, TCN_CHANNELS, 1).init(device)),
        }
    }

    /// `(N, C_in, L)` → `(N, 64, L)`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let h = relu(self.bn1.forward(self.conv1.forward(x.clone())));
        let h = relu(self.bn2.forward(self.conv2.forward(h)));
        // AvgPool1d(3, stride 1, padding 1), zeros counted in the mean.
        let h = avg_pool1d(
            h,
            AvgPoolOptions::new([3])
                .with_stride([1])
                .with_padding([1])
                .with_count_include_pad(true),
        );
        let skip = match &self.downsample {
            Some(conv) => conv.forward(x),
            None => x,
        };
        relu(h + skip)
    }
}

/// Codes `(N, L, 128)` → keypoints `(N, L, 26)` in [0, 1].
#[derive(Module, Debug)]
pub struct PoseDecoder {
    /// The six TCN blocks.
    pub blocks: Vec<TemporalBlock>,
    /// The TCN's output layer (64 → 64).
    pub linear: Linear,
    /// Head: 64 → 64, ReLU, 64 → 64, ReLU, 64 → 26, sigmoid.
    pub head: Vec<Linear>,
}

impl PoseDecoder {
    /// Fresh weights.
    pub fn new(device: &Device) -> Self {
        let blocks = TCN_DILATIONS
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                TemporalBlock::new(if i == 0 { DECODER_INPUT } else { TCN_CHANNELS }, d, device)
            })
            .collect();
        Self {
            blocks,
            linear: LinearConfig::new(TCN_CHANNELS, TCN_CHANNELS).init(device),
            head: vec![
                LinearConfig::new(TCN_CHANNELS, 64).init(device),
                LinearConfig::new(64, 64).init(device),
                LinearConfig::new(64, MOTION_VALUES_PER_FRAME).init(device),
            ],
        }
    }

    /// `(N, L, 128)` → `(N, L, 26)`.
    pub fn forward(&self, codes: Tensor<3>) -> Tensor<3> {
        let mut h = codes.swap_dims(1, 2);
        for block in &self.blocks {
            h = block.forward(h);
        }
        let mut h = self.linear.forward(h.swap_dims(1, 2));
        let last = self.head.len() - 1;
        for (i, layer) in self.head.iter().enumerate() {
            h = layer.forward(h);
            h = if i == last { sigmoid(h) } else { relu(h) };
        }
        h
    }
}
