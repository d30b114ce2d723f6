//! conductor's training kernels as burn operations: the music encoder's reflect-padded 3×3
//! convolution, max pools and batch norms, the 1-D convolutions (the pose decoder's dilated
//! ones, the critic's, the beat network's, the motion encoder's frame-wise ones), the decoder's
//! average pools and the ST-GCN's joint mixing. On the Flex backend (CPU) their forward and
//! backward passes run [`ReflectConv3x3`], [`ArgmaxPool2d`], [`ChannelNorm`], [`DilatedConv1d`],
//! [`MeanPool1d`] and [`JointMix`] in place of burn's own operations and their gradients; on
//! any other backend (wgpu, CUDA), or with [`use_own_kernels`]`(false)`, they are burn's own, so
//! a model trains the same everywhere.
//!
//! burn's extension mechanism ([`backend_extension`]) routes each call to the tensor's backend;
//! the gradients are written by hand for `Autodiff<Flex>` ([`Backward`]), as burn's own
//! operations do for its backends.

use std::borrow::Cow;
use std::marker::PhantomData;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension,
};
use burn::module::RunningState;
use burn::nn::conv::{Conv1d, Conv2d};
use burn::nn::pool::{MaxPool1d, MaxPool2d};
use burn::nn::{BatchNorm, PaddingConfig1d, PaddingConfig2d};
use burn::tensor::module::{avg_pool1d, conv1d};
use burn::tensor::ops::{AvgPoolOptions, ConvOptions, PadMode};
use burn::tensor::{DType, Device, Tensor, TensorData};

use super::argmax_pool::ArgmaxPool2d;
use super::batch_norm::{ChannelNorm, Moments, Statistics};
use super::dilated_conv1d::DilatedConv1d;
use super::joint_mix::JointMix;
use super::mean_pool::MeanPool1d;
use super::reflect_conv3x3::ReflectConv3x3;

/// The operations, routed to the tensor's backend.
#[backend_extension(Flex, Autodiff)]
pub trait TrainingOps: Backend {
    /// `conv(reflect_pad(x, 1), weight) + bias`: `x` `(N, C_in, T, F)`, `weight`
    /// `(C_out, C_in, 3, 3)`, `bias` `(C_out)` → `(N, C_out, T, F)`.
    fn reflect_conv3x3(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// The maximum of each `kernel` window, `stride` apart, of `x` `(N, C, T, F)` padded by
    /// `padding` on both sides of each axis (padded places never win).
    fn max_pool2d(
        x: FloatTensor<Self>,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 2],
    ) -> FloatTensor<Self>;

    /// `conv1d(x, weight) + bias` with the taps `dilation` apart in `groups` groups, `x`
    /// zero-padded by `padding` (before, after), stride 1: `x` `(N, C_in, L)`, `weight`
    /// `(C_out, C_in / groups, K)`, `bias` `(C_out)` → `(N, C_out, L + before + after − (K−1)·d)`.
    fn dilated_conv1d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        dilation: usize,
        groups: usize,
        padding: [usize; 2],
    ) -> FloatTensor<Self>;

    /// The mean of each `kernel` frames, stride 1, of `x` `(N, C, L)` zero-padded by
    /// `padding` (before, after), the zeros counted: `(N, C, L + before + after − kernel + 1)`.
    fn mean_pool1d(x: FloatTensor<Self>, kernel: usize, padding: [usize; 2]) -> FloatTensor<Self>;

    /// `x` `(R, V)` times `matrix` `(V, V)`: the ST-GCN's mixing of each row's joints.
    fn mix_joints(x: FloatTensor<Self>, matrix: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Each channel's mean and biased variance over the batch, `(2, C)`, of `x` `(N, C, ...)`;
    /// not differentiated.
    fn channel_moments(x: FloatTensor<Self>) -> FloatTensor<Self>;

    /// Batch normalisation of `x` `(N, C, ...)` by `moments` `(2, C)`,
    /// `(x − μ) · γ / √(σ² + ε) + β`: differentiated through them when they are the batch's own
    /// (`channel_moments(x)`, training), as constants when `fixed` (running statistics).
    fn normalize_channels(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        moments: FloatTensor<Self>,
        epsilon: f64,
        fixed: bool,
    ) -> FloatTensor<Self>;
}

/// Whether the operations here run conductor's kernels on Flex (the default).
static OWN_KERNELS: AtomicBool = AtomicBool::new(true);

/// Makes the operations here ([`reflect_conv3x3`], [`batch_norm`], [`grouped_conv1d`], …) run
/// conductor's kernels on Flex (`true`, the default) or burn's own operations everywhere
/// (`false`), for the whole process: to compare the two (`conductor-train bench`, the tests).
pub fn use_own_kernels(on: bool) {
    OWN_KERNELS.store(on, Ordering::Relaxed);
}

/// `conv(reflect_pad(x, 1))` with a 3×3 `conv` (stride 1, no padding of its own): on Flex through
/// [`TrainingOps`], elsewhere (and for a layer or input it does not fit) burn's `pad` and
/// `conv2d`, the same function.
pub fn reflect_conv3x3(x: Tensor<4>, conv: &Conv2d) -> Tensor<4> {
    let [_, channels_in, frames, width] = x.dims();
    let fits = OWN_KERNELS.load(Ordering::Relaxed)
        && conv.kernel_size == [3, 3]
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && matches!(conv.padding, PaddingConfig2d::Valid)
        && conv.weight.dims()[1] == channels_in
        && frames >= 2
        && width >= 2
        && on_flex_f32(&x);
    match (&conv.bias, fits) {
        (Some(bias), true) => Tensor::from_dispatch(<Dispatch as TrainingOps>::reflect_conv3x3(
            x.into_dispatch(),
            conv.weight.val().into_dispatch(),
            bias.val().into_dispatch(),
        )),
        _ => conv.forward(x.pad([(1, 1), (1, 1)], PadMode::Reflect)),
    }
}

/// `pool.forward(x)`: on Flex through [`TrainingOps`] for a pool with symmetric explicit
/// padding and no dilation (the music encoder's), elsewhere burn's own.
pub fn max_pool2d(x: Tensor<4>, pool: &MaxPool2d) -> Tensor<4> {
    let [planes_n, planes_c, frames, width] = x.dims();
    let padding = match pool.padding {
        PaddingConfig2d::Valid => Some([0, 0]),
        PaddingConfig2d::Explicit(top, left, bottom, right) if top == bottom && left == right => {
            Some([top, left])
        }
        _ => None,
    };
    let shape = padding.map(|padding| ArgmaxPool2d {
        planes: planes_n * planes_c,
        size: [frames, width],
        kernel: pool.kernel_size,
        stride: pool.stride,
        padding,
    });
    let plain = pool.dilation == [1, 1] && !pool.ceil_mode;
    match kernel_pool(&x, shape, plain) {
        Some(shape) => argmax_pooled(x, shape),
        None => pool.forward(x),
    }
}

/// `pool.forward(x)` for `(N, C, L)`: the 2-D pool of [`max_pool2d`] over `(N, C, L, 1)` where
/// the pool has symmetric explicit (or no) padding and no dilation (the critic's), elsewhere
/// burn's own (which pools through a 3-D pool with indices: 11 % of the GAN step).
pub fn max_pool1d(x: Tensor<3>, pool: &MaxPool1d) -> Tensor<3> {
    let [n, c, length] = x.dims();
    let padding = match pool.padding {
        PaddingConfig1d::Valid => Some(0),
        PaddingConfig1d::Explicit(left, right) if left == right => Some(left),
        _ => None,
    };
    let shape = padding.map(|padding| ArgmaxPool2d {
        planes: n * c,
        size: [length, 1],
        kernel: [pool.kernel_size, 1],
        stride: [pool.stride, 1],
        padding: [padding, 0],
    });
    let plain = pool.dilation == 1 && !pool.ceil_mode;
    match kernel_pool(&x, shape, plain) {
        Some(shape) => {
            let [out_length, _] = shape.output_size();
            argmax_pooled(x.reshape([n, c, length, 1]), shape).reshape([n, c, out_length])
        }
        None => pool.forward(x),
    }
}

/// `pool`, when the argmax kernel takes it on `x`: the kernels on, `plain` (no dilation, no
/// ceiling mode), a pool that fits, Flex f32.
fn kernel_pool<const D: usize>(
    x: &Tensor<D>,
    pool: Option<ArgmaxPool2d>,
    plain: bool,
) -> Option<ArgmaxPool2d> {
    pool.filter(|pool| {
        OWN_KERNELS.load(Ordering::Relaxed) && plain && pool.fits() && on_flex_f32(x)
    })
}

/// `(N, C, T, F)` max-pooled by the argmax kernel through [`TrainingOps`].
fn argmax_pooled(x: Tensor<4>, pool: ArgmaxPool2d) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as TrainingOps>::max_pool2d(
        x.into_dispatch(),
        pool.kernel,
        pool.stride,
        pool.padding,
    ))
}

/// `bn.forward(x)` on Flex through [`TrainingOps`]: in training (an autodiff device, the layer
/// not frozen) by the batch's statistics, with the running ones updated as burn updates them;
/// otherwise (a frozen layer, or no autodiff) by the running statistics, as constants. On any
/// other backend burn's own.
pub fn batch_norm<const D: usize>(x: Tensor<D>, bn: &BatchNorm) -> Tensor<D> {
    let channels = bn.gamma.dims()[0];
    let fits =
        OWN_KERNELS.load(Ordering::Relaxed) && D >= 2 && x.dims()[1] == channels && on_flex_f32(&x);
    if !fits {
        return bn.forward(x);
    }
    let device = x.device();
    // burn's rule: a layer trains where a backward pass is possible and it is not frozen.
    if !(device.is_autodiff() && bn.training.is_enabled()) {
        // `value`, not `value_sync`, as burn's own inference reads them.
        let running = |state: &RunningState<Tensor<1>>| state.value().to_device(&device);
        let moments =
            Tensor::stack::<2>(vec![running(&bn.running_mean), running(&bn.running_var)], 0);
        return Tensor::from_dispatch(<Dispatch as TrainingOps>::normalize_channels(
            x.into_dispatch(),
            bn.gamma.val().into_dispatch(),
            bn.beta.val().into_dispatch(),
            moments.detach().into_dispatch(),
            bn.epsilon,
            true,
        ));
    }
    let moments = Tensor::<2>::from_dispatch(<Dispatch as TrainingOps>::channel_moments(
        x.clone().detach().into_dispatch(),
    ));
    let statistic = |row: usize| moments.clone().narrow(0, row, 1).reshape([channels]);
    let update = |state: &RunningState<Tensor<1>>, batch: Tensor<1>| {
        let running = state.value_sync().to_device(&device);
        let running = running
            .mul_scalar(1.0 - bn.momentum)
            .add(batch.mul_scalar(bn.momentum));
        state.update(running.detach());
    };
    update(&bn.running_mean, statistic(0));
    update(&bn.running_var, statistic(1));
    Tensor::from_dispatch(<Dispatch as TrainingOps>::normalize_channels(
        x.into_dispatch(),
        bn.gamma.val().into_dispatch(),
        bn.beta.val().into_dispatch(),
        moments.into_dispatch(),
        bn.epsilon,
        false,
    ))
}

/// `conv1d(x, weight) + bias` with the taps `dilation` apart (no padding, stride 1, one group):
/// on Flex through [`TrainingOps`], elsewhere burn's `conv1d`.
pub fn dilated_conv1d(
    x: Tensor<3>,
    weight: Tensor<3>,
    bias: Tensor<1>,
    dilation: usize,
) -> Tensor<3> {
    grouped_conv1d(x, weight, bias, dilation, 1, [0, 0])
}

/// [`dilated_conv1d`] in `groups` groups (`weight` `(C_out, C_in / groups, K)`), `x`
/// zero-padded by `padding` (before, after), as burn's `conv1d` with that many groups and
/// padding. On the kernels the padding's zeros go into the im2col, not into a copy of `x`.
pub fn grouped_conv1d(
    x: Tensor<3>,
    weight: Tensor<3>,
    bias: Tensor<1>,
    dilation: usize,
    groups: usize,
    padding: [usize; 2],
) -> Tensor<3> {
    let [batch, channels_in, length] = x.dims();
    let [channels_out, weight_in, kernel] = weight.dims();
    let shape = DilatedConv1d {
        batch,
        channels_in,
        channels_out,
        length,
        kernel,
        dilation,
        groups,
        padding,
    };
    if OWN_KERNELS.load(Ordering::Relaxed)
        && shape.fits()
        && weight_in * groups == channels_in
        && bias.dims() == [channels_out]
        && on_flex_f32(&x)
    {
        return Tensor::from_dispatch(<Dispatch as TrainingOps>::dilated_conv1d(
            x.into_dispatch(),
            weight.into_dispatch(),
            bias.into_dispatch(),
            dilation,
            groups,
            padding,
        ));
    }
    let x = if padding != [0, 0] {
        x.pad([(padding[0], padding[1])], PadMode::Constant(0.0))
    } else {
        x
    };
    conv1d(
        x,
        weight,
        Some(bias),
        ConvOptions::new([1], [0], [dilation], groups.max(1)),
    )
}

/// Whether `x` is f32 on the Flex backend (with autodiff or not): the kernels' home.
/// `conv`'s forward pass, `(N, C_in, L)` → `(N, C_out, L′)`, through [`grouped_conv1d`] (the
/// input padded with zeros as `conv` says) where `conv` has stride 1 and explicit or no padding,
/// else burn's own (burn's `conv1d` computes the weights' gradient as a convolution whose kernel
/// is the whole input, and a grouped one as a 3-D convolution).
pub fn conv1d_module(conv: &Conv1d, x: Tensor<3>) -> Tensor<3> {
    let (left, right) = match conv.padding {
        PaddingConfig1d::Explicit(left, right) => (left, right),
        PaddingConfig1d::Valid => (0, 0),
        PaddingConfig1d::Same => return conv.forward(x),
    };
    if conv.stride != 1 || !OWN_KERNELS.load(Ordering::Relaxed) {
        return conv.forward(x);
    }
    let weight = conv.weight.val();
    let bias = match &conv.bias {
        Some(bias) => bias.val(),
        None => Tensor::zeros([weight.dims()[0]], &x.device()),
    };
    grouped_conv1d(x, weight, bias, conv.dilation, conv.groups, [left, right])
}

/// `conv`'s forward pass over `(N, C_in, T, V)` where its kernel spans frames only (`[K, 1]`,
/// stride 1, no dilation, one group, zero padding of frames only): the ST-GCN's temporal and
/// 1×1 convolutions. Each frame's `V` values lie together, so over the flattened `T·V` positions
/// this is a 1-D convolution whose taps are `V` apart, padded by `V` zeros per padded frame:
/// [`grouped_conv1d`] on the kernels. Any other `conv` (or input) runs burn's own.
pub fn frame_conv2d(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let (top, bottom) = match conv.padding {
        PaddingConfig2d::Explicit(top, 0, bottom, 0) => (top, bottom),
        PaddingConfig2d::Valid => (0, 0),
        _ => return conv.forward(x),
    };
    let [n, channels_in, frames, joints] = x.dims();
    let [channels_out, weight_in, kernel, width] = conv.weight.dims();
    let padded = frames + top + bottom;
    if !OWN_KERNELS.load(Ordering::Relaxed)
        || conv.stride != [1, 1]
        || conv.dilation != [1, 1]
        || conv.groups != 1
        || width != 1
        || weight_in != channels_in
        || padded < kernel
        || !on_flex_f32(&x)
    {
        return conv.forward(x);
    }
    let weight = conv
        .weight
        .val()
        .reshape([channels_out, channels_in, kernel]);
    let bias = match &conv.bias {
        Some(bias) => bias.val(),
        None => Tensor::zeros([channels_out], &x.device()),
    };
    let x = x.reshape([n, channels_in, frames * joints]);
    let padding = [top * joints, bottom * joints];
    grouped_conv1d(x, weight, bias, joints, 1, padding).reshape([
        n,
        channels_out,
        padded + 1 - kernel,
        joints,
    ])
}

/// The mean of each `kernel` frames, stride 1, of `x` `(N, C, L)` zero-padded by `padding`
/// (before, after) with the zeros counted in the mean (PyTorch's `AvgPool1d` with
/// `count_include_pad`), each padding less than a window: on Flex by [`MeanPool1d`], elsewhere
/// burn's `pad` and `avg_pool1d`, the same function.
pub fn mean_pool1d(x: Tensor<3>, kernel: usize, padding: [usize; 2]) -> Tensor<3> {
    let pool = MeanPool1d::of(x.dims(), kernel, padding);
    if OWN_KERNELS.load(Ordering::Relaxed) && pool.fits() && on_flex_f32(&x) {
        return Tensor::from_dispatch(<Dispatch as TrainingOps>::mean_pool1d(
            x.into_dispatch(),
            kernel,
            padding,
        ));
    }
    let padded = x.pad([(padding[0], padding[1])], PadMode::Constant(0.0));
    avg_pool1d(padded, AvgPoolOptions::new([kernel]).with_stride([1]))
}

/// `Σ_v h[n, c, t, v] · matrix[v, w]` for `h` `(N, C, T, V)` and `matrix` `(V, V)`: the
/// ST-GCN's mixing of joints by its weighted adjacency, on Flex by [`JointMix`], elsewhere
/// burn's `matmul`, the same function.
pub fn mix_joints(h: Tensor<4>, matrix: Tensor<2>) -> Tensor<4> {
    let [n, c, t, v] = h.dims();
    let h = h.reshape([n * c * t, v]);
    let mixed = if OWN_KERNELS.load(Ordering::Relaxed)
        && matrix.dims() == [v, v]
        && on_flex_f32(&h)
        && on_flex_f32(&matrix)
    {
        Tensor::from_dispatch(<Dispatch as TrainingOps>::mix_joints(
            h.into_dispatch(),
            matrix.into_dispatch(),
        ))
    } else {
        h.matmul(matrix)
    };
    mixed.reshape([n, c, t, v])
}

fn on_flex_f32<const D: usize>(x: &Tensor<D>) -> bool {
    x.dtype() == DType::F32 && x.device().inner() == Device::flex()
}

/// The values of an f32 tensor in row-major order: its own storage where it is contiguous,
/// else a copy.
fn values(tensor: &FlexTensor) -> Cow<'_, [f32]> {
    match tensor.as_slice::<f32>() {
        Some(values) => Cow::Borrowed(values),
        None => Cow::Owned(
            tensor
                .clone()
                .into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap_or_default(),
        ),
    }
}

fn tensor(values: Vec<f32>, shape: impl Into<burn::tensor::Shape>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// Panics on a shape the caller was to check (the public functions here do): like burn's own
/// operations, a backend operation has no error path.
fn checked<T, E: std::fmt::Display>(result: Result<T, E>) -> T {
    result.unwrap_or_else(|e| panic!("a training kernel called with a shape it does not take: {e}"))
}

/// The pool of `x`'s shape.
fn pool_of(
    x: &FlexTensor,
    kernel: [usize; 2],
    stride: [usize; 2],
    padding: [usize; 2],
) -> ArgmaxPool2d {
    let [n, c, frames, width] = x.shape().dims();
    ArgmaxPool2d {
        planes: n * c,
        size: [frames, width],
        kernel,
        stride,
        padding,
    }
}

/// The pool's maxima `(N, C, T', F')` and their places.
fn pool_forward(x: &FlexTensor, pool: &ArgmaxPool2d) -> (FlexTensor, Vec<u32>) {
    let [n, c, _, _] = x.shape().dims();
    let [frames, width] = pool.output_size();
    let (mut y, mut argmax) = (vec![0.0; pool.output_len()], vec![0; pool.output_len()]);
    checked(pool.forward(&values(x), &mut y, &mut argmax));
    (tensor(y, [n, c, frames, width]), argmax)
}

impl TrainingOps for Flex {
    fn reflect_conv3x3(x: FlexTensor, weight: FlexTensor, bias: FlexTensor) -> FlexTensor {
        ReflectConv3x3::of(&x, &weight, ()).output(&x, &weight, &bias)
    }

    fn max_pool2d(
        x: FlexTensor,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 2],
    ) -> FlexTensor {
        pool_forward(&x, &pool_of(&x, kernel, stride, padding)).0
    }

    fn dilated_conv1d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        dilation: usize,
        groups: usize,
        padding: [usize; 2],
    ) -> FlexTensor {
        DilatedConv1d::of(&x, &weight, (dilation, groups, padding)).output(&x, &weight, &bias)
    }

    fn mean_pool1d(x: FlexTensor, kernel: usize, padding: [usize; 2]) -> FlexTensor {
        let pool = mean_pool_of(&x, kernel, padding);
        let mut y = vec![0.0; pool.rows * pool.output_length()];
        checked(pool.forward(&values(&x), &mut y));
        let [n, c, _] = x.shape().dims();
        tensor(y, [n, c, pool.output_length()])
    }

    fn mix_joints(x: FlexTensor, matrix: FlexTensor) -> FlexTensor {
        let mix = mix_of(&x);
        let mut y = vec![0.0; mix.len()];
        checked(mix.forward(&values(&x), &values(&matrix), &mut y));
        tensor(y, x.shape())
    }

    fn channel_moments(x: FlexTensor) -> FlexTensor {
        let norm = norm_of(&x);
        let moments = checked(norm.moments(&values(&x)));
        let mut both = moments.mean;
        both.extend(moments.variance);
        tensor(both, [2, norm.channels])
    }

    fn normalize_channels(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        moments: FlexTensor,
        epsilon: f64,
        _fixed: bool,
    ) -> FlexTensor {
        let norm = norm_of(&x);
        let mut y = vec![0.0; norm.len()];
        let moments = moments_of(&moments, norm.channels);
        checked(norm.forward(
            &values(&x),
            &moments,
            &values(&gamma),
            &values(&beta),
            epsilon,
            &mut y,
        ));
        tensor(y, x.shape())
    }
}

/// The mean pool of `x` `(N, C, L)`.
fn mean_pool_of(x: &FlexTensor, kernel: usize, padding: [usize; 2]) -> MeanPool1d {
    MeanPool1d::of(x.shape().dims(), kernel, padding)
}

/// The mixing of `x`'s `(R, V)` rows.
fn mix_of(x: &FlexTensor) -> JointMix {
    let [rows, joints] = x.shape().dims();
    JointMix { rows, joints }
}

/// The normalisation of `x` `(N, C, ...)`.
fn norm_of(x: &FlexTensor) -> ChannelNorm {
    let dims = x.shape().to_vec();
    let (batch, channels) = (
        dims.first().copied().unwrap_or(0),
        dims.get(1).copied().unwrap_or(0),
    );
    ChannelNorm {
        batch,
        channels,
        positions: dims.iter().skip(2).product(),
    }
}

/// The `(2, C)` tensor of [`TrainingOps::channel_moments`] as [`Moments`].
fn moments_of(moments: &FlexTensor, channels: usize) -> Moments {
    let mut mean = values(moments).into_owned();
    let variance = mean.split_off(channels.min(mean.len()));
    Moments { mean, variance }
}

impl<C: CheckpointStrategy> TrainingOps for Autodiff<Flex, C> {
    fn reflect_conv3x3(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        conv_tracked::<ReflectConv3x3, C>(x, weight, bias, ())
    }

    fn max_pool2d(
        x: FloatTensor<Self>,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 2],
    ) -> FloatTensor<Self> {
        let pool = pool_of(x.primitive(), kernel, stride, padding);
        match MaxPool2dBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (y, argmax) = pool_forward(x.primitive(), &pool);
                prep.finish((pool, Arc::from(argmax)), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(pool_forward(x.primitive(), &pool).0),
        }
    }

    fn dilated_conv1d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        dilation: usize,
        groups: usize,
        padding: [usize; 2],
    ) -> FloatTensor<Self> {
        conv_tracked::<DilatedConv1d, C>(x, weight, bias, (dilation, groups, padding))
    }

    fn mean_pool1d(x: FloatTensor<Self>, kernel: usize, padding: [usize; 2]) -> FloatTensor<Self> {
        let pool = mean_pool_of(x.primitive(), kernel, padding);
        let y = <Flex as TrainingOps>::mean_pool1d(x.primitive().clone(), kernel, padding);
        match MeanPoolBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(pool, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn mix_joints(x: FloatTensor<Self>, matrix: FloatTensor<Self>) -> FloatTensor<Self> {
        let y =
            <Flex as TrainingOps>::mix_joints(x.primitive().clone(), matrix.primitive().clone());
        match MixJointsBackward
            .prepare::<C>([x.node(), matrix.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let matrix_state = prep.checkpoint(&matrix);
                prep.finish((x_state, matrix_state), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(y),
        }
    }

    fn channel_moments(x: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::from_inner(<Flex as TrainingOps>::channel_moments(x.into_primitive()))
    }

    fn normalize_channels(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        moments: FloatTensor<Self>,
        epsilon: f64,
        fixed: bool,
    ) -> FloatTensor<Self> {
        let moments = moments.into_primitive();
        let forward = |x: &FloatTensor<Self>, g: &FloatTensor<Self>, b: &FloatTensor<Self>| {
            <Flex as TrainingOps>::normalize_channels(
                x.primitive().clone(),
                g.primitive().clone(),
                b.primitive().clone(),
                moments.clone(),
                epsilon,
                fixed,
            )
        };
        let statistics = if fixed {
            Statistics::Fixed
        } else {
            Statistics::Batch
        };
        match BatchNormBackward
            .prepare::<C>([x.node(), gamma.node(), beta.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let gamma_state = prep.checkpoint(&gamma);
                let y = forward(&x, &gamma, &beta);
                let channels = norm_of(x.primitive()).channels;
                let state = (
                    x_state,
                    gamma_state,
                    Arc::new(moments_of(&moments, channels)),
                    epsilon,
                    statistics,
                );
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward(&x, &gamma, &beta)),
        }
    }
}

/// The pool's backward step: each output's gradient to its window's maximum.
#[derive(Debug)]
struct MaxPool2dBackward;

impl Backward<Flex, 1> for MaxPool2dBackward {
    /// The pool and the places of its maxima.
    type State = (ArgmaxPool2d, Arc<[u32]>);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (pool, argmax) = ops.state;
        if let Some(node) = node_x {
            let mut dx = vec![0.0; pool.input_len()];
            checked(pool.backward(&values(&dy), &argmax, &mut dx));
            let [n, c, _, _] = dy.shape().dims();
            grads.register::<Flex>(node.id, tensor(dx, [n, c, pool.size[0], pool.size[1]]));
        }
    }
}

/// The mean pool's backward step: the same pool over the output's gradient, mirrored.
#[derive(Debug)]
struct MeanPoolBackward;

impl Backward<Flex, 1> for MeanPoolBackward {
    /// The pool.
    type State = MeanPool1d;

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let pool = ops.state;
        if let Some(node) = node_x {
            let mut dx = vec![0.0; pool.rows * pool.length];
            checked(pool.backward(&values(&dy), &mut dx));
            let [n, c, _] = dy.shape().dims();
            grads.register::<Flex>(node.id, tensor(dx, [n, c, pool.length]));
        }
    }
}

/// The joint mixing's backward step: the gradients of the rows and of the matrix.
#[derive(Debug)]
struct MixJointsBackward;

impl Backward<Flex, 2> for MixJointsBackward {
    /// The checkpointed rows and matrix.
    type State = (NodeId, NodeId);

    fn backward(
        self,
        ops: Ops<Self::State, 2>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_matrix] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x_state, matrix_state) = ops.state;
        let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
        let matrix: FlexTensor = checkpointer.retrieve_node_output(matrix_state);
        let mix = mix_of(&x);
        let dy = values(&dy);
        if let Some(node) = node_x {
            let mut dx = vec![0.0; mix.len()];
            checked(mix.backward_input(&values(&matrix), &dy, &mut dx));
            grads.register::<Flex>(node.id, tensor(dx, x.shape()));
        }
        if let Some(node) = node_matrix {
            let mut da = vec![0.0; mix.matrix_len()];
            checked(mix.backward_matrix(&values(&x), &dy, &mut da));
            grads.register::<Flex>(node.id, tensor(da, matrix.shape()));
        }
    }
}

/// Batch normalisation's backward step: the gradients of the input, the scale and the shift.
#[derive(Debug)]
struct BatchNormBackward;

impl Backward<Flex, 3> for BatchNormBackward {
    /// The checkpointed input and scale, the moments, ε, and where the moments came from.
    type State = (NodeId, NodeId, Arc<Moments>, f64, Statistics);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x_state, gamma_state, moments, epsilon, statistics) = ops.state;
        let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
        let gamma: FlexTensor = checkpointer.retrieve_node_output(gamma_state);
        let norm = norm_of(&x);
        let mut dx = vec![0.0; norm.len()];
        let (mut dgamma, mut dbeta) = (vec![0.0; norm.channels], vec![0.0; norm.channels]);
        checked(norm.backward(
            &values(&x),
            (&moments, statistics),
            &values(&gamma),
            epsilon,
            &values(&dy),
            &mut dx,
            &mut dgamma,
            &mut dbeta,
        ));
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, tensor(dx, x.shape()));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, tensor(dgamma, [norm.channels]));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, tensor(dbeta, [norm.channels]));
        }
    }
}

/// A convolution the kernels run, as the burn operations see it: its shape read from the input
/// and the weights (and its own parameter: none for the 3×3, the taps' spacing for the 1-D),
/// and its three passes on tensors.
trait KernelConv: Sized + 'static {
    /// What the tensors' shapes do not say.
    type Param: Copy + Send + Sync + std::fmt::Debug + 'static;

    /// The convolution of `x` by `weight`.
    fn of(x: &FlexTensor, weight: &FlexTensor, param: Self::Param) -> Self;
    /// `conv(x, weight) + bias`.
    fn output(&self, x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor) -> FlexTensor;
    /// The input's gradient.
    fn input_gradient(&self, weight: &[f32], dy: &[f32]) -> Vec<f32>;
    /// The weights' and the bias's gradients.
    fn weight_gradients(&self, x: &[f32], dy: &[f32]) -> (Vec<f32>, Vec<f32>);
}

impl KernelConv for ReflectConv3x3 {
    type Param = ();

    fn of(x: &FlexTensor, weight: &FlexTensor, (): ()) -> Self {
        let [batch, channels_in, frames, width] = x.shape().dims();
        Self {
            batch,
            channels_in,
            channels_out: weight.shape().dims::<4>()[0],
            frames,
            width,
        }
    }

    fn output(&self, x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor) -> FlexTensor {
        let mut y = vec![0.0; self.output_len()];
        checked(self.forward(&values(x), &values(weight), Some(&values(bias)), &mut y));
        tensor(y, [self.batch, self.channels_out, self.frames, self.width])
    }

    fn input_gradient(&self, weight: &[f32], dy: &[f32]) -> Vec<f32> {
        let mut dx = vec![0.0; self.input_len()];
        checked(self.backward_input(weight, dy, &mut dx));
        dx
    }

    fn weight_gradients(&self, x: &[f32], dy: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (mut dw, mut db) = (vec![0.0; self.weight_len()], vec![0.0; self.channels_out]);
        checked(self.backward_weight(x, dy, &mut dw, Some(&mut db)));
        (dw, db)
    }
}

impl KernelConv for DilatedConv1d {
    /// The taps' spacing, the groups and the zero padding.
    type Param = (usize, usize, [usize; 2]);

    fn of(
        x: &FlexTensor,
        weight: &FlexTensor,
        (dilation, groups, padding): (usize, usize, [usize; 2]),
    ) -> Self {
        let [batch, channels_in, length] = x.shape().dims();
        let [channels_out, _, kernel] = weight.shape().dims();
        Self {
            batch,
            channels_in,
            channels_out,
            length,
            kernel,
            dilation,
            groups,
            padding,
        }
    }

    fn output(&self, x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor) -> FlexTensor {
        let mut y = vec![0.0; self.output_len()];
        checked(self.forward(&values(x), &values(weight), Some(&values(bias)), &mut y));
        tensor(y, [self.batch, self.channels_out, self.output_length()])
    }

    fn input_gradient(&self, weight: &[f32], dy: &[f32]) -> Vec<f32> {
        let mut dx = vec![0.0; self.input_len()];
        checked(self.backward_input(weight, dy, &mut dx));
        dx
    }

    fn weight_gradients(&self, x: &[f32], dy: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (mut dw, mut db) = (vec![0.0; self.weight_len()], vec![0.0; self.channels_out]);
        checked(self.backward_weight(x, dy, &mut dw, &mut db));
        (dw, db)
    }
}

/// `conv(x, weight) + bias` on `Autodiff<Flex>`: the forward pass recorded with its
/// [`ConvBackward`] step where any input is tracked.
fn conv_tracked<K: KernelConv, C: CheckpointStrategy>(
    x: FloatTensor<Autodiff<Flex, C>>,
    weight: FloatTensor<Autodiff<Flex, C>>,
    bias: FloatTensor<Autodiff<Flex, C>>,
    param: K::Param,
) -> FloatTensor<Autodiff<Flex, C>> {
    let output = K::of(x.primitive(), weight.primitive(), param).output(
        x.primitive(),
        weight.primitive(),
        bias.primitive(),
    );
    match ConvBackward::<K>(PhantomData)
        .prepare::<C>([x.node(), weight.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let x_state = prep.checkpoint(&x);
            let weight_state = prep.checkpoint(&weight);
            prep.finish((x_state, weight_state, param), output)
        }
        OpsKind::UnTracked(prep) => prep.finish(output),
    }
}

/// A convolution's backward step: the gradients of `x`, the weights and the bias.
struct ConvBackward<K>(PhantomData<fn() -> K>);

impl<K> std::fmt::Debug for ConvBackward<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ConvBackward<{}>", std::any::type_name::<K>())
    }
}

impl<K: KernelConv> Backward<Flex, 3> for ConvBackward<K> {
    /// The checkpointed input and weights, and the convolution's own parameter.
    type State = (NodeId, NodeId, K::Param);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x_state, weight_state, param) = ops.state;
        let x: FlexTensor = checkpointer.retrieve_node_output(x_state);
        let weight: FlexTensor = checkpointer.retrieve_node_output(weight_state);
        let conv = K::of(&x, &weight, param);
        let dy = values(&dy);
        if let Some(node) = node_x {
            let dx = conv.input_gradient(&values(&weight), &dy);
            grads.register::<Flex>(node.id, tensor(dx, x.shape()));
        }
        if node_weight.is_some() || node_bias.is_some() {
            let (dw, db) = conv.weight_gradients(&values(&x), &dy);
            if let Some(node) = node_weight {
                grads.register::<Flex>(node.id, tensor(dw, weight.shape()));
            }
            if let Some(node) = node_bias {
                let channels = db.len();
                grads.register::<Flex>(node.id, tensor(db, [channels]));
            }
        }
    }
}
