//! The noise branch: four transposed convolutions that up-sample one 8-d vector per second to
//! 30 frames per second (×1, ×5, ×3, ×2), then batch norm.

use burn::module::Module;
use burn::nn::conv::{ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::contract::NOISE_DIM;
use crate::kernels::flex_ops::batch_norm;

/// `(channels_in, channels_out, kernel, stride, padding)` of each transposed convolution.
pub const UPSAMPLING_LAYERS: [(usize, usize, usize, usize, usize); 4] = [
    (NOISE_DIM, 16, 3, 1, 1),
    (16, 16, 11, 5, 3),
    (16, 32, 5, 3, 1),
    (32, 64, 6, 2, 2),
];

/// Noise `(N, S, 8)` → noise codes `(N, 30·S, 64)`.
#[derive(Module, Debug)]
pub struct NoiseUpsampler {
    /// The transposed convolutions, each followed by ReLU.
    pub upsample: Vec<ConvTranspose1d>,
    /// Batch norm of the result.
    pub bn: BatchNorm,
}

impl NoiseUpsampler {
    /// Fresh weights.
    pub fn new(device: &Device) -> Self {
        let upsample = UPSAMPLING_LAYERS
            .iter()
            .map(|&(c_in, c_out, kernel, stride, padding)| {
                ConvTranspose1dConfig::new([c_in, c_out], kernel)
                    .with_stride(stride)
                    .with_padding(padding)
                    .init(device)
            })
            .collect();
        Self {
            upsample,
            bn: BatchNormConfig::new(64).init(device),
        }
    }

    /// `(N, S, 8)` → `(N, 30·S, 64)`.
    pub fn forward(&self, noise: Tensor<3>) -> Tensor<3> {
        let mut h = noise.swap_dims(1, 2);
        for layer in &self.upsample {
            h = relu(layer.forward(h));
        }
        batch_norm(h, &self.bn).swap_dims(1, 2)
    }
}
