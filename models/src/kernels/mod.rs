//! CPU kernels for the networks' layers.
//!
//! For inference, the runtime puts them inside tract's plan in place of tract's own (see
//! `conductor_host::inference::fused_layers`): a direct residual 3×3 convolution (AVX-512F or
//! AVX2, [`Simd`]) and a separable max pool. They compute the same layers as the exported ONNX
//! graph, up to the order of f32 sums.
//!
//! For training (the `train` feature), the reflect-padded 3×3 convolution with both backward
//! passes ([`reflect_conv3x3`]) and the max pool with its gradient ([`argmax_pool`]) of the
//! music encoder, batch normalisation with its gradients ([`batch_norm`]), the 1-D convolution
//! ([`dilated_conv1d`]) of the pose decoder, the critic, the beat network and the motion
//! encoder's frame-wise convolutions, the pose decoder's average pool ([`mean_pool`]) and the
//! motion encoder's joint mixing ([`joint_mix`]), which [`flex_ops`] puts under burn's Flex
//! backend.
//! Their matrix products run on AVX-512F kernels of our own where the CPU has it, else on
//! `gemm`'s (`product`).

#[cfg(feature = "train")]
pub mod argmax_pool;
#[cfg(feature = "train")]
pub mod batch_norm;
#[cfg(feature = "train")]
pub mod dilated_conv1d;
#[cfg(feature = "train")]
pub mod flex_ops;
#[cfg(feature = "train")]
mod im2col;
#[cfg(feature = "train")]
pub mod joint_mix;
pub mod max_pool;
#[cfg(feature = "train")]
pub mod mean_pool;
#[cfg(feature = "train")]
mod product;
#[cfg(feature = "train")]
pub mod reflect_conv3x3;
pub mod residual_conv;

/// A training kernel's buffer whose length does not match the kernel's shape.
#[cfg(feature = "train")]
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} holds {len} values where {expected} are needed")]
pub struct LengthError {
    /// Which buffer.
    pub what: &'static str,
    /// Its length.
    pub len: usize,
    /// The length the shape needs.
    pub expected: usize,
}

/// The first of `(what, len, expected)` whose length is not the one expected, as an error.
#[cfg(feature = "train")]
fn check_lengths(buffers: &[(&'static str, usize, usize)]) -> Result<(), LengthError> {
    match buffers.iter().find(|(_, len, expected)| len != expected) {
        Some(&(what, len, expected)) => Err(LengthError {
            what,
            len,
            expected,
        }),
        None => Ok(()),
    }
}

#[cfg(all(test, feature = "train"))]
mod test_values {
    /// Values in [−1, 1) from a fixed sequence (a linear congruential generator), for the
    /// training kernels' tests.
    pub(crate) fn values(len: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..len)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }
}

pub use max_pool::MaxPool2d;
pub use residual_conv::{ResidualConv3x3, SIMD_VARIABLE, Simd, Skip, Unsupported};
