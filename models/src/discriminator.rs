//! The discriminator (critic) of M²S-GAN, as the paper describes it (section 4.3.4): it sees only
//! the motion. One branch learns each joint's dynamics with group convolutions (a group per
//! joint), the other the joints' spatial relations with ordinary 1-D convolutions; both down-sample
//! by 3, 2 and 2 with max pooling, so that their features, concatenated and passed through dense
//! layers, score the motion at 2.5 Hz. The score is the mean over time.
//!
//! The official code ships no discriminator weights, and its code has only the second branch;
//! the critic is trained from scratch with the generator.

use burn::module::{Module, ModuleMapper, Param};
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::pool::{MaxPool1d, MaxPool1dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig1d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use firmware_shared::KEYPOINT_COUNT;

use crate::contract::MOTION_VALUES_PER_FRAME;
use crate::kernels::flex_ops::{conv1d_module, max_pool1d};

/// Channels per joint in the joint branch.
pub const JOINT_CHANNELS: usize = 8;
/// Channels of the spatial branch.
pub const SPATIAL_CHANNELS: usize = 64;
/// Time down-sampling of each stage; 30 Hz / 12 = 2.5 Hz.
pub const POOL_STRIDES: [usize; 3] = [3, 2, 2];
/// The shortest motion the critic scores, in 30 Hz frames (each pool needs 5 frames).
pub const MIN_FRAMES: usize = 60;

/// Three (convolution, ReLU, max pool) stages.
#[derive(Module, Debug)]
pub struct ConvStages {
    /// The convolutions, kernel 5, zero padding 2.
    pub convs: Vec<Conv1d>,
    /// Max pools, kernel 5, strides [`POOL_STRIDES`].
    pub pools: Vec<MaxPool1d>,
}

impl ConvStages {
    fn new(channels_in: usize, channels: usize, groups: usize, device: &Device) -> Self {
        Self {
            convs: (0..3)
                .map(|i| {
                    Conv1dConfig::new(if i == 0 { channels_in } else { channels }, channels, 5)
                        .with_padding(PaddingConfig1d::Explicit(2, 2))
                        .with_groups(groups)
                        .init(device)
                })
                .collect(),
            pools: POOL_STRIDES
                .iter()
                .map(|&s| MaxPool1dConfig::new(5).with_stride(s).init())
                .collect(),
        }
    }

    fn forward(&self, mut x: Tensor<3>) -> Tensor<3> {
        for (conv, pool) in self.convs.iter().zip(&self.pools) {
            x = max_pool1d(relu(conv1d_module(conv, x)), pool);
        }
        x
    }
}

/// The two-branch critic: `(N, T, 13, 2)` keypoints → `(N)` scores.
#[derive(Module, Debug)]
pub struct Discriminator {
    /// Per-joint dynamics: 13 groups of 2 → 8 channels.
    pub joints: ConvStages,
    /// Spatial relations: 26 → 64 channels.
    pub spatial: ConvStages,
    /// Dense layers on each 2.5 Hz step: (104 + 64) → 32 → 32 → 1.
    pub dense: Vec<Linear>,
}

impl Discriminator {
    /// Fresh weights.
    pub fn new(device: &Device) -> Self {
        let joint_out = KEYPOINT_COUNT * JOINT_CHANNELS;
        Self {
            joints: ConvStages::new(MOTION_VALUES_PER_FRAME, joint_out, KEYPOINT_COUNT, device),
            spatial: ConvStages::new(MOTION_VALUES_PER_FRAME, SPATIAL_CHANNELS, 1, device),
            dense: [(joint_out + SPATIAL_CHANNELS, 32), (32, 32), (32, 1)]
                .into_iter()
                .map(|(i, o)| LinearConfig::new(i, o).init(device))
                .collect(),
        }
    }

    /// The score of each 2.5 Hz step, `(N, T')`, for a motion of at least [`MIN_FRAMES`].
    pub fn scores(&self, motion: Tensor<4>) -> Tensor<2> {
        let [n, t, _, _] = motion.dims();
        // (N, T, 26) → (N, 26, T): channel 2·joint + xy, so each group of 2 is one joint.
        let x = motion
            .reshape([n, t, MOTION_VALUES_PER_FRAME])
            .swap_dims(1, 2);
        let features = Tensor::cat(
            vec![self.joints.forward(x.clone()), self.spatial.forward(x)],
            1,
        );
        let mut h = features.swap_dims(1, 2);
        for (i, layer) in self.dense.iter().enumerate() {
            h = layer.forward(h);
            if i + 1 < self.dense.len() {
                h = relu(h);
            }
        }
        let [n, steps, _] = h.dims();
        h.reshape([n, steps])
    }

    /// This critic with its weights as constants: gradients flow through it to the motion it
    /// scores, and no pass computes its weights' gradients (where only the motion's are
    /// wanted: the gradient penalty's probe, the generator's update). The weights are shared,
    /// not copied.
    pub fn with_fixed_weights(&self) -> Self {
        self.clone().map(&mut FixedWeights)
    }

    /// The critic's score of each motion: the mean of its 2.5 Hz scores, `(N)`.
    pub fn forward(&self, motion: Tensor<4>) -> Tensor<1> {
        let scores = self.scores(motion);
        let [n, _] = scores.dims();
        scores.mean_dim(1).reshape([n])
    }
}

/// Replaces each weight by its detached value (`Module::no_grad` would also untrack the
/// weights of the module it was cloned from, which share their lazy state).
struct FixedWeights;

impl ModuleMapper for FixedWeights {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        Param::initialized(param.id, param.val().detach()).set_require_grad(false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn thirty_seconds_are_scored_at_two_and_a_half_hertz() {
        let device = Device::default();
        let d = Discriminator::new(&device);
        let motion = Tensor::<4>::random([2, 900, 13, 2], Distribution::Uniform(0.0, 1.0), &device);
        // 900 → 299 → 148 → 72 steps: 2.4 per second.
        assert_eq!(d.scores(motion.clone()).dims(), [2, 72]);
        assert_eq!(d.forward(motion).dims(), [2]);
    }

    #[test]
    fn fixed_weights_score_alike_and_pass_the_gradient_to_the_motion_only() {
        let device = Device::default().autodiff();
        let d = Discriminator::new(&device);
        let fixed = d.with_fixed_weights();
        let motion = Tensor::<4>::random([2, 60, 13, 2], Distribution::Uniform(0.0, 1.0), &device);
        let grad_of = |critic: &Discriminator| {
            let x = motion.clone().require_grad();
            let grads = critic.forward(x.clone()).sum().backward();
            let weight = critic.spatial.convs[0].weight.val().grad(&grads);
            let input: Vec<f32> = x.grad(&grads).unwrap().into_data().try_to_vec().unwrap();
            (input, weight.is_some())
        };
        let (trained, fixed_grads) = (grad_of(&d), grad_of(&fixed));
        assert_eq!(trained.0, fixed_grads.0, "the motion's gradient");
        assert!(trained.1, "the trained critic's weights get gradients");
        assert!(!fixed_grads.1, "the fixed copy's do not");
        // Fixing a copy leaves the critic itself trainable.
        assert!(d.spatial.convs[0].weight.val().is_require_grad());
    }

    #[test]
    fn a_joint_branch_feature_sees_only_its_joint() {
        let device = Device::default();
        let d = Discriminator::new(&device);
        let base = Tensor::<4>::zeros([1, MIN_FRAMES, 13, 2], &device);
        let mut bumped = vec![0.0f32; MIN_FRAMES * 26];
        bumped[30 * 26 + 2 * 4] = 1.0; // joint 4's x at frame 30
        let bumped =
            Tensor::<1>::from_floats(bumped.as_slice(), &device).reshape([1, MIN_FRAMES, 13, 2]);
        let x = |m: Tensor<4>| m.reshape([1, MIN_FRAMES, 26]).swap_dims(1, 2);
        let delta = (d.joints.forward(x(bumped)) - d.joints.forward(x(base))).abs();
        let per_channel: Vec<f32> = delta
            .sum_dim(2)
            .reshape([104])
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (c, v) in per_channel.iter().enumerate() {
            if c / JOINT_CHANNELS != 4 {
                assert_eq!(*v, 0.0, "channel {c} of joint {} moved", c / JOINT_CHANNELS);
            }
        }
    }
}
