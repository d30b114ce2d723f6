//! The critic's gradient penalty (`conductor_models::train::gradient_penalty`) against numerical
//! derivatives, in f64: the directional slope equals the input gradient's norm, and the penalty's
//! weight gradient equals central differences of the true penalty — to 1e-6 and 1e-3 with a step
//! below the critic's kinks; at the training step the gradient keeps its direction.
//!
//! f64, and so a test binary of its own: burn's device dtype is set once per process, and in f32
//! the critic's internal sums (~10) leave its scores ~1e-6 resolution, which finite differences
//! of a slope taken over 1e-3 cannot resolve.
#![cfg(feature = "train")]

use burn::module::Param;
use burn::tensor::{Device, Distribution, FloatDType, Tensor, TensorData};

use conductor_models::discriminator::Discriminator;
use conductor_models::train::{PENALTY_STEP, directional_slope, directional_slope_with_step};

/// A step small enough that no kink of the piecewise-linear critic lies within it.
const SMALL_STEP: f64 = 1e-7;

/// The device's random generator is one for the process: each test seeds it and draws its
/// input and critic under this lock, so that the two tests running at once do not interleave
/// their draws (they did: a critic drawn from another sequence can have a kink at the training
/// step that turns its gradient, seen once as a cosine of −0.04).
static RANDOM: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The autodiff CPU device computing in f64.
fn device() -> Device {
    let mut device = Device::default();
    // Both tests configure it; the second finds it done.
    let _ = device.configure(FloatDType::F64);
    device.autodiff()
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().convert::<f64>().try_to_vec().unwrap()
}

/// A fresh critic whose last layer is scaled so that its slope at `x` is about `slope`, as
/// training makes it (a fresh critic's is ~0.005), and shifted so that it scores `x` about 0.
fn critic_with_slope(x: &Tensor<4>, slope: f64, device: &Device) -> Discriminator {
    let mut critic = Discriminator::new(device);
    let now = values(directional_slope_with_step(&critic, x.clone(), SMALL_STEP))[0];
    let last = critic.dense[2].weight.val().inner();
    critic.dense[2].weight = Param::from_tensor((last * (slope / now)).autodiff());
    let score = values(critic.forward(x.clone()))[0];
    let bias = critic.dense[2].bias.as_ref().unwrap().val().inner();
    critic.dense[2].bias = Some(Param::from_tensor((bias - score).autodiff()));
    critic
}

/// The critic's score of window 0 at `x + h · r`.
fn score_at(critic: &Discriminator, x: &[f64], r: &[f64], h: f64, device: &Device) -> f64 {
    let v: Vec<f64> = x.iter().zip(r).map(|(a, b)| a + h * b).collect();
    let t = Tensor::<4>::from_data(TensorData::new(v, [1, 60, 13, 2]), device);
    values(critic.forward(t))[0]
}

fn unit(v: Vec<f64>) -> Vec<f64> {
    let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
    v.into_iter().map(|a| a / n).collect()
}

#[test]
fn the_slope_is_the_input_gradient_norm() {
    let _draws = RANDOM.lock().unwrap_or_else(|e| e.into_inner());
    let device = device();
    device.seed(11);
    let x = Tensor::<4>::random([1, 60, 13, 2], Distribution::Uniform(0.3, 0.7), &device);
    let critic = critic_with_slope(&x, 1.0, &device);
    let slope = values(directional_slope_with_step(&critic, x.clone(), SMALL_STEP))[0];
    let training_slope = values(directional_slope(&critic, x.clone()))[0];
    // The input gradient by autodiff ...
    let probe = x.clone().detach().require_grad();
    let g = values(
        probe
            .grad(&critic.forward(probe.clone()).sum().backward())
            .unwrap(),
    );
    let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        (slope - norm).abs() < 1e-6 * norm,
        "slope {slope} vs ‖g‖ {norm}"
    );
    // At the training step, kinks of the critic within the step can bend it by a few per cent.
    assert!(
        (training_slope - norm).abs() < 0.1 * norm,
        "slope at the training step {PENALTY_STEP}: {training_slope} vs ‖g‖ {norm}"
    );
    // ... against central differences along its own direction and along four others (each the
    // gradient's direction plus a random unit vector, so that the difference is large).
    let base = values(x.inner());
    let u = unit(g.clone());
    let noise = values(Tensor::<2>::random(
        [4, g.len()],
        Distribution::Normal(0.0, 1.0),
        &device,
    ));
    let mut directions = vec![u.clone()];
    for v in noise.chunks(g.len()) {
        let v = unit(v.to_vec());
        directions.push(unit(u.iter().zip(&v).map(|(a, b)| a + b).collect()));
    }
    let h = SMALL_STEP;
    for (k, r) in directions.iter().enumerate() {
        let numerical = (score_at(&critic, &base, r, h, &device)
            - score_at(&critic, &base, r, -h, &device))
            / (2.0 * h);
        let analytic: f64 = g.iter().zip(r).map(|(a, b)| a * b).sum();
        assert!(
            (numerical - analytic).abs() < 1e-4 * analytic.abs(),
            "direction {k}: numerical {numerical} vs autodiff {analytic}"
        );
    }
}

#[test]
fn the_penalty_gradient_matches_a_numerical_derivative() {
    let _draws = RANDOM.lock().unwrap_or_else(|e| e.into_inner());
    let device = device();
    device.seed(12);
    let x = Tensor::<4>::random([1, 60, 13, 2], Distribution::Uniform(0.3, 0.7), &device);
    // A slope of 2: the penalty (slope − 1)² is 1 and pulls the weights hard.
    let critic = critic_with_slope(&x, 2.0, &device);
    let penalty_with = |c: &Discriminator, h: f64| {
        (directional_slope_with_step(c, x.clone(), h) - 1.0)
            .powi_scalar(2)
            .mean()
    };
    let penalty = |c: &Discriminator| penalty_with(c, SMALL_STEP);
    let grads = penalty(&critic).backward();
    let training = values(
        critic.dense[0]
            .weight
            .val()
            .grad(&penalty_with(&critic, PENALTY_STEP).backward())
            .unwrap(),
    );
    // The last bias shifts D(x ± h·u) alike: the penalty cannot depend on it.
    let bias = values(
        critic.dense[2]
            .bias
            .as_ref()
            .unwrap()
            .val()
            .grad(&grads)
            .unwrap(),
    );
    assert!(bias[0].abs() < 1e-6, "{bias:?}");
    // First-layer weights: against central differences of the true penalty, whose direction
    // is recomputed at each shifted weight.
    let weight = critic.dense[0].weight.val();
    let analytic = values(weight.grad(&grads).unwrap());
    let [rows, cols] = weight.dims();
    let base = values(weight.clone().inner());
    let mut by_size: Vec<usize> = (0..analytic.len()).collect();
    by_size.sort_by(|a, b| analytic[*b].abs().total_cmp(&analytic[*a].abs()));
    let largest = analytic[by_size[0]].abs();
    assert!(
        largest > 1e-3,
        "the penalty barely depends on the first layer: {largest}"
    );
    // At the training step, kinks within the step bend single weights' gradients by up to ~10 %;
    // the whole layer's gradient keeps its direction.
    let dot: f64 = training.iter().zip(&analytic).map(|(a, b)| a * b).sum();
    let norms = training.iter().map(|a| a * a).sum::<f64>().sqrt()
        * analytic.iter().map(|a| a * a).sum::<f64>().sqrt();
    assert!(
        dot / norms > 0.98,
        "cosine at the training step: {}",
        dot / norms
    );
    for &k in &by_size[..6] {
        let eps = 1e-4;
        let shifted = |sign: f64| {
            let mut v = base.clone();
            v[k] += sign * eps;
            let mut c = critic.clone();
            c.dense[0].weight =
                Param::from_tensor(Tensor::from_data(TensorData::new(v, [rows, cols]), &device));
            values(penalty(&c))[0]
        };
        let numerical = (shifted(1.0) - shifted(-1.0)) / (2.0 * eps);
        assert!(
            (analytic[k] - numerical).abs() < 1e-3 * largest,
            "weight {k}: analytic {} vs numerical {numerical}",
            analytic[k]
        );
    }
}
