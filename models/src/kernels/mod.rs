//! CPU kernels for the music encoder's layers, which the runtime puts inside tract's plan in
//! place of tract's own (see `conductor_host::inference::fused_layers`): a direct residual 3×3
//! convolution (AVX-512F or AVX2, [`Simd`]) and a separable max pool. They compute the same layers as the
//! exported ONNX graph, up to the order of f32 sums.

pub mod max_pool;
pub mod residual_conv;

pub use max_pool::MaxPool2d;
pub use residual_conv::{ResidualConv3x3, SIMD_VARIABLE, Simd, Skip, Unsupported};
