//! The pose decoder: a non-causal temporal convolution network (six residual blocks of dilated,
//! weight-normalised convolutions) and a three-layer head with a sigmoid.
//!
//! The official blocks pad each convolution by reflection with `4·d` frames and then trim `2·d`
//! from each end, which is the same as reflect-padding by `2·d`: a centred "same" convolution.
//! Each block ends with a 3-tap average pool that counts its zero padding.
//!
//! The streaming variant ([`PoseDecoder::with_lookahead`]) pads with zeros and mostly in the
//! past: its convolutions together look at most a given number of frames ahead, and its pools
//! none, so that live conducting waits for little future music.

use burn::module::{Module, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::ops::PadMode;
use burn::tensor::{Device, Distribution, Tensor};

use crate::contract::MOTION_VALUES_PER_FRAME;
use crate::kernels::flex_ops::{
    batch_norm, conv1d_module, dilated_conv1d, grouped_conv1d, mean_pool1d,
};

/// Kernel size of every TCN convolution.
pub const TCN_KERNEL: usize = 5;
/// Dilation of each block's two convolutions.
pub const TCN_DILATIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];
/// Channels of the TCN.
pub const TCN_CHANNELS: usize = 64;
/// Channels of the decoder input: 64 music codes + 64 noise codes.
pub const DECODER_INPUT: usize = 128;

/// A dilated 1-D convolution with weight normalisation (`w = g · v / ‖v‖`, norm per output
/// channel): centred with reflect padding (the official), or zero-padded `pad_left` frames
/// before and `pad_right` after (the streaming variant).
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
    /// Frames of padding before the sequence.
    pub pad_left: usize,
    /// Frames of padding after it: how far the convolution looks ahead.
    pub pad_right: usize,
    /// Zero padding instead of reflection.
    pub zero_padded: bool,
}

impl WeightNormConv1d {
    fn new(channels_in: usize, channels_out: usize, dilation: usize, device: &Device) -> Self {
        let v = Tensor::random(
            [channels_out, channels_in, TCN_KERNEL],
            Distribution::Normal(0.0, 0.01),
            device,
        );
        let g = v.clone().powi_scalar(2).sum_dim(2).sum_dim(1).sqrt();
        let centred = (TCN_KERNEL - 1) / 2 * dilation;
        Self {
            weight_g: Param::from_tensor(g),
            weight_v: Param::from_tensor(v),
            bias: Param::from_tensor(Tensor::zeros([channels_out], device)),
            dilation,
            pad_left: centred,
            pad_right: centred,
            zero_padded: false,
        }
    }

    /// Zero-pads the convolution to look `ahead` frames into the future (at most its whole
    /// reach) and the rest of its reach into the past.
    fn look_ahead(&mut self, ahead: usize) {
        let reach = (TCN_KERNEL - 1) * self.dilation;
        self.pad_right = ahead.min(reach);
        self.pad_left = reach - self.pad_right;
        self.zero_padded = true;
    }

    /// The effective kernel `g · v / ‖v‖`.
    pub fn weight(&self) -> Tensor<3> {
        let v = self.weight_v.val();
        let norm = v.clone().powi_scalar(2).sum_dim(2).sum_dim(1).sqrt();
        v * (self.weight_g.val() / norm)
    }

    /// `(N, C_in, L)` → `(N, C_out, L)`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let padding = [self.pad_left, self.pad_right];
        if self.zero_padded {
            return grouped_conv1d(x, self.weight(), self.bias.val(), self.dilation, 1, padding);
        }
        let padded = x.pad([(padding[0], padding[1])], PadMode::Reflect);
        dilated_conv1d(padded, self.weight(), self.bias.val(), self.dilation)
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
    /// The average pool takes the frame and the two before it (streaming), not the frames on
    /// either side.
    pub causal_pool: bool,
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
            causal_pool: false,
        }
    }

    /// Frames the block looks ahead.
    pub fn lookahead_frames(&self) -> usize {
        self.conv1.pad_right + self.conv2.pad_right + usize::from(!self.causal_pool)
    }

    /// `(N, C_in, L)` → `(N, 64, L)`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let h = relu(batch_norm(self.conv1.forward(x.clone()), &self.bn1));
        let h = relu(batch_norm(self.conv2.forward(h), &self.bn2));
        // AvgPool1d(3, stride 1), zeros counted in the mean: padding 1 on each side (official),
        // or 2 before (streaming).
        let h = mean_pool1d(h, 3, if self.causal_pool { [2, 0] } else { [1, 1] });
        let skip = match &self.downsample {
            Some(conv) => conv1d_module(conv, x),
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

    /// The streaming variant: zero padding, causal pools, and convolutions that together look
    /// at most `lookahead_frames` ahead (given to the first, least dilated, convolutions first).
    pub fn with_lookahead(device: &Device, lookahead_frames: usize) -> Self {
        let mut decoder = Self::new(device);
        let mut budget = lookahead_frames;
        for block in &mut decoder.blocks {
            for conv in [&mut block.conv1, &mut block.conv2] {
                let reach = (TCN_KERNEL - 1) / 2 * conv.dilation;
                let ahead = budget.min(reach);
                budget -= ahead;
                conv.look_ahead(ahead);
            }
            block.causal_pool = true;
        }
        decoder
    }

    /// Frames the decoder looks ahead (258 for the official one, 8.6 s).
    pub fn lookahead_frames(&self) -> usize {
        self.blocks
            .iter()
            .map(TemporalBlock::lookahead_frames)
            .sum()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_streaming_decoder_never_looks_further_than_its_lookahead() {
        let device = Device::default();
        let decoder = PoseDecoder::with_lookahead(&device, 8);
        assert_eq!(decoder.lookahead_frames(), 8);
        assert_eq!(PoseDecoder::new(&device).lookahead_frames(), 258);
        let codes = Tensor::<3>::random(
            [1, 120, DECODER_INPUT],
            Distribution::Normal(0.0, 1.0),
            &device,
        );
        let base: Vec<f32> = decoder
            .forward(codes.clone())
            .into_data()
            .try_to_vec()
            .unwrap();
        // Change the codes from frame 60 on: frames up to 60 − 8 − 1 must not move, frame 60 − 8 may.
        let mut changed: Vec<f32> = codes.into_data().try_to_vec().unwrap();
        for v in &mut changed[60 * DECODER_INPUT..] {
            *v += 1.0;
        }
        let changed =
            Tensor::<1>::from_floats(changed.as_slice(), &device).reshape([1, 120, DECODER_INPUT]);
        let moved: Vec<f32> = decoder.forward(changed).into_data().try_to_vec().unwrap();
        let frame_moved = |t: usize| {
            (0..MOTION_VALUES_PER_FRAME).any(|k| {
                let i = t * MOTION_VALUES_PER_FRAME + k;
                (base[i] - moved[i]).abs() > 0.0
            })
        };
        assert!(
            (0..60 - 8).all(|t| !frame_moved(t)),
            "a frame moved before its lookahead"
        );
        assert!(frame_moved(60 - 8), "the lookahead is used");
    }
}
