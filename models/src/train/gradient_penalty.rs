//! The critic's gradient penalty without a double backward.
//!
//! WGAN-GP penalises `(‖∇ₓ D(x̂)‖ − 1)²` at points `x̂` between real and generated motion. burn
//! has no double backward, so the norm is taken as a directional derivative: one backward pass
//! gives the input gradient `g` (detached) and its direction `u = g / ‖g‖`; then
//! `(D(x̂ + h·u) − D(x̂ − h·u)) / 2h` is `‖g‖` to second order in `h`, and it is an ordinary
//! function of the critic's weights, so its gradient backpropagates in one more pass. Since `u`
//! is parallel to `g`, `d‖g‖ = u · dg`, which is exactly what the directional derivative's
//! gradient is with `u` held fixed. `models/tests/gradient_penalty.rs` checks both against
//! numerical derivatives in f64: exact with a step below the piecewise-linear critic's kinks; at
//! the training step of 1e-3 kinks within the step bend single weights' gradients by up to ~10 %
//! while the layer's gradient keeps its direction (cosine > 0.98).

use burn::tensor::{Distribution, Tensor};

use crate::discriminator::Discriminator;

/// The finite-difference step along the gradient direction, in normalised keypoint units.
pub const PENALTY_STEP: f64 = 1e-3;

/// The penalty of `critic` at random points between `real` and `fake` (one mixing weight per
/// window), averaged over the batch. `real` and `fake` are detached inside.
pub fn gradient_penalty(critic: &Discriminator, real: Tensor<4>, fake: Tensor<4>) -> Tensor<1> {
    let [plus, minus] = penalty_probes(critic, real, fake);
    penalty_of_scores(critic.forward(plus), critic.forward(minus))
}

/// The two points, `x̂ ± h·u`, at which [`gradient_penalty`] scores the critic: `x̂` a random
/// mix of `real` and `fake` (one mixing weight per window), `u` the direction of `∇ₓ D(x̂)`, `h`
/// [`PENALTY_STEP`]. A caller may score them in one batch with other motion (the critic scores
/// each window on its own) and pass the scores to [`penalty_of_scores`].
pub fn penalty_probes(critic: &Discriminator, real: Tensor<4>, fake: Tensor<4>) -> [Tensor<4>; 2] {
    let [n, _, _, _] = real.dims();
    let device = real.device();
    let alpha = Tensor::<4>::random([n, 1, 1, 1], Distribution::Uniform(0.0, 1.0), &device);
    let mixed =
        (real.detach() * alpha.clone() + fake.detach() * (alpha.ones_like() - alpha)).detach();
    slope_probes(critic, mixed, PENALTY_STEP)
}

/// The batch's penalty, `mean((slope − 1)²)`, from the critic's scores at the two points of
/// [`penalty_probes`].
pub fn penalty_of_scores(on_plus: Tensor<1>, on_minus: Tensor<1>) -> Tensor<1> {
    let slope = (on_plus - on_minus) / (2.0 * PENALTY_STEP);
    (slope - 1.0).powi_scalar(2).mean()
}

/// `(D(x + h·u) − D(x − h·u)) / 2h` for each window, with `u` the direction of `∇ₓ D(x)` and
/// `h` = [`PENALTY_STEP`]: the norm of the critic's input gradient, differentiable in the
/// critic's weights.
pub fn directional_slope(critic: &Discriminator, x: Tensor<4>) -> Tensor<1> {
    directional_slope_with_step(critic, x, PENALTY_STEP)
}

/// [`directional_slope`] with the step `h`. The critic is piecewise linear (ReLU, max pooling),
/// so the slope is exact where no kink lies within `h`; kinks crossed cost up to a few per cent of
/// accuracy at the default step, a smaller step costs f32 resolution instead.
pub fn directional_slope_with_step(critic: &Discriminator, x: Tensor<4>, h: f64) -> Tensor<1> {
    let [plus, minus] = slope_probes(critic, x, h);
    (critic.forward(plus) - critic.forward(minus)) / (2.0 * h)
}

/// `x ± h·u`, with `u` the direction of `∇ₓ D(x)` (one backward pass, detached), both detached.
fn slope_probes(critic: &Discriminator, x: Tensor<4>, h: f64) -> [Tensor<4>; 2] {
    let [n, t, j, c] = x.dims();
    let probe = x.clone().detach().require_grad();
    // Only the input's gradient is wanted: the weights' would cost as much again.
    let grads = critic
        .with_fixed_weights()
        .forward(probe.clone())
        .sum()
        .backward();
    let gradient = probe
        .grad(&grads)
        .unwrap_or_else(|| Tensor::zeros([n, t, j, c], &x.device()));
    let norm = gradient
        .clone()
        .powi_scalar(2)
        .reshape([n, t * j * c])
        .sum_dim(1)
        .sqrt()
        .clamp_min(1e-12)
        .reshape([n, 1, 1, 1]);
    let u = (gradient / norm).detach() * h;
    let x = x.detach();
    [x.clone() + u.clone(), x - u]
}
