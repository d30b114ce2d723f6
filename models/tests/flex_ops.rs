//! conductor's training kernels (`kernels::flex_ops`) against burn's own `pad` + `conv2d` and
//! `max_pool2d` on the Flex backend: the convolution's output and three gradients, the pools'
//! maxima and input gradient, and a whole M²S-Net training step (four pairings, BCE) from the
//! same weights.
#![cfg(feature = "train")]

use burn::module::{Module, Param};
use burn::nn::conv::Conv2dConfig;
use burn::nn::pool::MaxPool2dConfig;
use burn::nn::{BatchNormConfig, PaddingConfig2d};
use burn::tensor::{Device, Distribution, Tensor};

use conductor_models::kernels::flex_ops::{
    batch_norm, max_pool2d, reflect_conv3x3, use_own_kernels,
};
use conductor_models::train::{Batch, M2SNetTrainer, Pairs};

/// The switch between the two paths is one for the process; the device's random generator too.
static PATHS: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec().unwrap()
}

/// `max |a − b| ≤ 1e-5 · max |b|`.
fn assert_close(ours: &[f32], burns: &[f32], what: &str) {
    assert_eq!(ours.len(), burns.len(), "{what}: lengths");
    let scale = burns.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = ours
        .iter()
        .zip(burns)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(scale > 0.0, "{what}: all zero");
    assert!(
        worst <= 1e-5 * scale,
        "{what}: differs by {worst} where values reach {scale}"
    );
}

/// The layer's output and the gradients of `x`, the weights and the bias under `Σ y · r`.
fn layer_pass(own: bool, shape: [usize; 4], channels_out: usize) -> [Vec<f32>; 4] {
    use_own_kernels(own);
    let device = Device::default().autodiff();
    device.seed(7);
    let conv = Conv2dConfig::new([shape[1], channels_out], [3, 3]).init(&device);
    let x = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device).require_grad();
    let [n, _, t, f] = shape;
    let r = Tensor::<4>::random(
        [n, channels_out, t, f],
        Distribution::Normal(0.0, 1.0),
        &device,
    );
    let y = reflect_conv3x3(x.clone(), &conv);
    let grads = (y.clone() * r).sum().backward();
    let bias = conv.bias.as_ref().expect("Conv2d has a bias by default");
    let grad = |g: Option<Tensor<4>>| values(g.expect("a gradient"));
    [
        values(y),
        grad(x.grad(&grads)),
        grad(conv.weight.val().grad(&grads)),
        values(bias.val().grad(&grads).expect("a bias gradient")),
    ]
}

#[test]
fn the_layer_and_its_gradients_match_burns_convolution() {
    let _turn = PATHS.lock().unwrap_or_else(|e| e.into_inner());
    // The music encoder's first layer (one channel in), a middle one, and an odd shape with a
    // short last tile.
    for (shape, channels_out) in [
        ([2, 1, 50, 128], 16),
        ([2, 16, 40, 64], 32),
        ([3, 5, 97, 7], 4),
    ] {
        let ours = layer_pass(true, shape, channels_out);
        let burns = layer_pass(false, shape, channels_out);
        for (what, (a, b)) in [
            "output",
            "input gradient",
            "weight gradient",
            "bias gradient",
        ]
        .into_iter()
        .zip(ours.iter().zip(&burns))
        {
            assert_close(a, b, &format!("{what} of {shape:?} → {channels_out}"));
        }
    }
    use_own_kernels(true);
}

/// A batch norm's output (in training) and the gradients of its input, scale and shift under
/// `Σ y · r`, and the running statistics after it.
fn norm_pass(own: bool, shape: [usize; 4]) -> [Vec<f32>; 6] {
    use_own_kernels(own);
    let device = Device::default().autodiff();
    device.seed(5);
    let bn = BatchNormConfig::new(shape[1]).init(&device);
    // Channels with a mean far from zero, as a convolution's outputs can have.
    let x = (Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device) * 2.0 + 3.0)
        .detach()
        .require_grad();
    let y = batch_norm(x.clone(), &bn);
    let r = Tensor::random(y.dims(), Distribution::Normal(0.0, 1.0), &device);
    let grads = (y.clone() * r).sum().backward();
    let grad = |g: Option<Tensor<1>>| values(g.expect("a gradient"));
    [
        values(y),
        values(x.grad(&grads).expect("a gradient")),
        grad(bn.gamma.val().grad(&grads)),
        grad(bn.beta.val().grad(&grads)),
        values(bn.running_mean.value_sync()),
        values(bn.running_var.value_sync()),
    ]
}

#[test]
fn batch_norm_and_its_gradients_match_burns() {
    let _turn = PATHS.lock().unwrap_or_else(|e| e.into_inner());
    for shape in [[4, 16, 45, 128], [3, 5, 7, 2]] {
        let ours = norm_pass(true, shape);
        let burns = norm_pass(false, shape);
        for (what, (a, b)) in [
            "output",
            "input gradient",
            "scale gradient",
            "shift gradient",
            "running mean",
            "running variance",
        ]
        .into_iter()
        .zip(ours.iter().zip(&burns))
        {
            assert_close(a, b, &format!("batch norm's {what} of {shape:?}"));
        }
    }
    use_own_kernels(true);
}

/// A pool's maxima and the input's gradient under `Σ y · r`.
fn pool_pass(own: bool, kernel: usize, stride: [usize; 2], padding: usize) -> [Vec<f32>; 2] {
    use_own_kernels(own);
    let device = Device::default().autodiff();
    device.seed(3);
    let pool = MaxPool2dConfig::new([kernel, kernel])
        .with_strides(stride)
        .with_padding(PaddingConfig2d::Explicit(
            padding, padding, padding, padding,
        ))
        .init();
    // After a ReLU, as in the encoder: many exact zeros, so ties are met.
    let x = burn::tensor::activation::relu(Tensor::<4>::random(
        [2, 3, 61, 32],
        Distribution::Normal(0.0, 1.0),
        &device,
    ))
    .detach()
    .require_grad();
    let y = max_pool2d(x.clone(), &pool);
    let r = Tensor::random(y.dims(), Distribution::Normal(0.0, 1.0), &device);
    let grads = (y.clone() * r).sum().backward();
    [values(y), values(x.grad(&grads).expect("a gradient"))]
}

#[test]
fn the_pools_and_their_gradients_match_burns() {
    let _turn = PATHS.lock().unwrap_or_else(|e| e.into_inner());
    // The music encoder's three pools.
    for (kernel, stride, padding) in [(5, [1, 2], 2), (5, [3, 2], 2), (3, [1, 2], 1)] {
        let [y_ours, dx_ours] = pool_pass(true, kernel, stride, padding);
        let [y_burns, dx_burns] = pool_pass(false, kernel, stride, padding);
        assert_eq!(y_ours, y_burns, "maxima of pool {kernel} {stride:?}");
        // The same gradients to the same places; where several windows share a maximum, their
        // sum may be added in another order.
        assert_close(
            &dx_ours,
            &dx_burns,
            &format!("gradient of pool {kernel} {stride:?}"),
        );
    }
    use_own_kernels(true);
}

/// The loss of one M²S-Net step (four pairings of two clips of two windows) and the gradient of
/// every parameter, from the same weights and batch, the music scaled by `scale`.
fn m2snet_gradients(own: bool, scale: f32) -> (f32, Vec<Vec<f32>>) {
    use_own_kernels(own);
    let device = Device::default().autodiff();
    device.seed(11);
    let uniform = Distribution::Uniform(0.0, 1.0);
    let clip = || Batch {
        mel: Tensor::<3>::random([2, 90 * 2, 128], uniform, &device) * scale,
        motion: Tensor::<4>::random([2, 30 * 2, 13, 2], uniform, &device),
    };
    let pairs = Pairs {
        first: clip(),
        second: clip(),
    };
    let trainer = M2SNetTrainer::new(&device, 1e-3);
    let (loss, losses) = trainer.loss(pairs);
    let grads = loss.backward();
    struct Collect<'a>(&'a burn::tensor::Gradients, Vec<Vec<f32>>);
    impl burn::module::ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = param.val().grad(self.0) {
                self.1.push(values(g));
            }
        }
    }
    let mut collect = Collect(&grads, Vec::new());
    trainer.net.visit(&mut collect);
    (losses.loss, collect.1)
}

fn largest(g: &[f32]) -> f32 {
    g.iter().fold(0.0f32, |m, v| m.max(v.abs()))
}

fn worst_difference(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}

/// The whole step's forward and backward pass: the loss within 1e-5, and every parameter's
/// gradient within 5e-3 of its largest value, or twice what burn's own step moves when its
/// music is rounded by an ulp or two, whichever is more. Both are limits of comparing two f32
/// steps, not of the kernels (each operation meets 1e-5 in the tests above; a wrong gradient
/// is off by its own size): the music encoder's overlapping max pools route each gradient to
/// one maximum of its window, and an ulp moves a few of them, which changes every gradient
/// below that pool by up to ~1.6e-3 of its largest value in burn's own step; and batch norm's
/// sums run in f64 here and in f32 in burn — sums of ~600 000 terms that mostly cancel, whose
/// difference reaches the convolutions before each norm at up to ~2e-3 (measured). Most
/// gradients (the motion encoder's, the fusion's) meet 1e-5.
/// Gradients that are rounding noise (the biases of convolutions a batch norm follows, which
/// removes their mean: below 1e-4 of the network's largest) are held to the network's largest.
#[test]
fn an_m2snet_training_step_matches_burns_operations() {
    let _turn = PATHS.lock().unwrap_or_else(|e| e.into_inner());
    let (loss_ours, ours) = m2snet_gradients(true, 1.0);
    let (loss_burns, burns) = m2snet_gradients(false, 1.0);
    let rounded: Vec<_> = [
        1.0 + f32::EPSILON,
        1.0 - f32::EPSILON / 2.0,
        1.0 + 2.0 * f32::EPSILON,
    ]
    .into_iter()
    .map(|scale| m2snet_gradients(false, scale).1)
    .collect();
    use_own_kernels(true);
    assert!(
        (loss_ours - loss_burns).abs() <= 1e-5 * loss_burns.abs(),
        "loss {loss_ours} vs {loss_burns}"
    );
    assert_eq!(ours.len(), burns.len(), "gradients");
    assert!(ours.len() > 20, "{} gradients", ours.len());
    let network = burns.iter().map(|g| largest(g)).fold(0.0f32, f32::max);
    let mut within_1e5 = 0;
    for (i, (a, b)) in ours.iter().zip(&burns).enumerate() {
        let noise = largest(b) < 1e-4 * network;
        let scale = if noise { network } else { largest(b) };
        let sensitivity = rounded
            .iter()
            .map(|r| worst_difference(&r[i], b))
            .fold(0.0f32, f32::max);
        // The bound stays a bound: burn's own step keeps 1 % of every gradient under rounding.
        assert!(
            sensitivity <= 1e-2 * scale,
            "gradient {i}: burn's own step moves by {sensitivity} of {scale}"
        );
        let worst = worst_difference(a, b);
        assert!(
            worst <= (5e-3 * scale).max(2.0 * sensitivity),
            "gradient {i}: differs by {worst} where it reaches {scale}; \
             rounding the music moves burn's own by {sensitivity}"
        );
        within_1e5 += usize::from(worst <= 1e-5 * scale);
    }
    // The motion encoder, the fusion and the music encoder where nothing cancels.
    assert!(
        within_1e5 * 2 > ours.len(),
        "{within_1e5} of {} gradients within 1e-5",
        ours.len()
    );
}
