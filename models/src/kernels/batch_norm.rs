//! Batch normalisation for training, on channels-first `(N, C, P)` batches (`P` the positions
//! of one channel, `T · F` in the music encoder): each channel's mean and biased variance over
//! the batch, the normalised output, and its gradients — the input's through the statistics
//! too, the scale's and the shift's.
//!
//! burn's default composes these of swaps, reshapes, means and broadcasts, which copy each
//! activation several times; here each is one or two passes over the data. Sums run in f64, in
//! eight independent lanes so that they vectorise.

use rayon::prelude::*;

use super::{LengthError, check_lengths};

/// f64 lanes of the sums: independent chains, so that they vectorise.
const LANES: usize = 8;

/// `Σ f(a, b)` over two slices of one length, and `Σ g(a, b)` beside it, in f64 lanes.
#[inline]
fn lane_sums(
    a: &[f32],
    b: &[f32],
    f: impl Fn(f64, f64) -> f64,
    g: impl Fn(f64, f64) -> f64,
) -> (f64, f64) {
    let (mut lanes_f, mut lanes_g) = ([0.0f64; LANES], [0.0f64; LANES]);
    let ((a_lanes, a_rest), (b_lanes, b_rest)) = (a.as_chunks::<LANES>(), b.as_chunks::<LANES>());
    for (a, b) in a_lanes.iter().zip(b_lanes) {
        for l in 0..LANES {
            let (a, b) = (f64::from(a[l]), f64::from(b[l]));
            lanes_f[l] += f(a, b);
            lanes_g[l] += g(a, b);
        }
    }
    for (&a, &b) in a_rest.iter().zip(b_rest) {
        let (a, b) = (f64::from(a), f64::from(b));
        lanes_f[0] += f(a, b);
        lanes_g[0] += g(a, b);
    }
    (lanes_f.iter().sum(), lanes_g.iter().sum())
}

/// The shape: `batch` samples of `channels` channels of `positions` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelNorm {
    /// Samples `N`.
    pub batch: usize,
    /// Channels `C`.
    pub channels: usize,
    /// Values per sample and channel `P`.
    pub positions: usize,
}

/// Where a normalisation's statistics come from, which decides its input's gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistics {
    /// The batch's own (training): the input's gradient flows through them too.
    Batch,
    /// Given ones, constants (the running statistics of a layer that is not training).
    Fixed,
}

/// Each channel's mean and biased variance.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    /// `(C)`.
    pub mean: Vec<f32>,
    /// `(C)`, divided by `N · P`.
    pub variance: Vec<f32>,
}

impl ChannelNorm {
    /// Values of the input (and output).
    pub fn len(&self) -> usize {
        self.batch * self.channels * self.positions
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Channel `c`'s values of sample `n`.
    fn chunk<'a>(&self, x: &'a [f32], n: usize, c: usize) -> &'a [f32] {
        &x[(n * self.channels + c) * self.positions..][..self.positions]
    }

    /// Each channel's mean and biased variance (two passes, so that a large mean does not
    /// cancel the variance).
    pub fn moments(&self, x: &[f32]) -> Result<Moments, LengthError> {
        check_lengths(&[("input", x.len(), self.len())])?;
        let count = (self.batch * self.positions).max(1) as f64;
        let (mean, variance) = (0..self.channels)
            .into_par_iter()
            .map(|c| {
                let chunks = || (0..self.batch).map(move |n| self.chunk(x, n, c));
                let sum: f64 = chunks()
                    .map(|x| lane_sums(x, x, |v, _| v, |_, _| 0.0).0)
                    .sum();
                let mean = sum / count;
                let squares: f64 = chunks()
                    .map(|x| lane_sums(x, x, |v, _| (v - mean).powi(2), |_, _| 0.0).0)
                    .sum();
                (mean as f32, (squares / count) as f32)
            })
            .unzip();
        Ok(Moments { mean, variance })
    }

    /// `γ / √(σ² + ε)` per channel.
    fn scales(moments: &Moments, gamma: &[f32], epsilon: f64) -> Vec<f64> {
        moments
            .variance
            .iter()
            .zip(gamma)
            .map(|(&v, &g)| f64::from(g) / (f64::from(v) + epsilon).sqrt())
            .collect()
    }

    /// `y = (x − μ) · γ / √(σ² + ε) + β`.
    pub fn forward(
        &self,
        x: &[f32],
        moments: &Moments,
        gamma: &[f32],
        beta: &[f32],
        epsilon: f64,
        y: &mut [f32],
    ) -> Result<(), LengthError> {
        let c_n = self.channels;
        check_lengths(&[
            ("input", x.len(), self.len()),
            ("output", y.len(), self.len()),
            ("mean", moments.mean.len(), c_n),
            ("variance", moments.variance.len(), c_n),
            ("scale", gamma.len(), c_n),
            ("shift", beta.len(), c_n),
        ])?;
        let scales = Self::scales(moments, gamma, epsilon);
        y.par_chunks_mut(self.positions.max(1))
            .zip(x.par_chunks(self.positions.max(1)))
            .enumerate()
            .for_each(|(i, (y, x))| {
                let c = i % c_n;
                let (mean, scale, shift) = (moments.mean[c], scales[c] as f32, beta[c]);
                for (y, &x) in y.iter_mut().zip(x) {
                    *y = (x - mean) * scale + shift;
                }
            });
        Ok(())
    }

    /// The gradients of the input, the scale and the shift (`(C)` each), given the output's
    /// `dy`: `dγ = Σ dy · x̂`, `dβ = Σ dy`, and through the batch's statistics
    /// `dx = γ/√(σ² + ε) · (dy − mean(dy) − x̂ · mean(dy · x̂))`, or by fixed ones
    /// `dx = γ/√(σ² + ε) · dy`.
    #[allow(clippy::too_many_arguments)] // the statistics' inputs and the three gradients
    pub fn backward(
        &self,
        x: &[f32],
        (moments, statistics): (&Moments, Statistics),
        gamma: &[f32],
        epsilon: f64,
        dy: &[f32],
        dx: &mut [f32],
        dgamma: &mut [f32],
        dbeta: &mut [f32],
    ) -> Result<(), LengthError> {
        let c_n = self.channels;
        check_lengths(&[
            ("input", x.len(), self.len()),
            ("output gradient", dy.len(), self.len()),
            ("input gradient", dx.len(), self.len()),
            ("mean", moments.mean.len(), c_n),
            ("variance", moments.variance.len(), c_n),
            ("scale", gamma.len(), c_n),
            ("scale gradient", dgamma.len(), c_n),
            ("shift gradient", dbeta.len(), c_n),
        ])?;
        let inv_std: Vec<f64> = moments
            .variance
            .iter()
            .map(|&v| 1.0 / (f64::from(v) + epsilon).sqrt())
            .collect();
        // Per channel: Σ dy and Σ dy · x̂.
        let sums: Vec<(f64, f64)> = (0..c_n)
            .into_par_iter()
            .map(|c| {
                let (mean, inv) = (f64::from(moments.mean[c]), inv_std[c]);
                (0..self.batch).fold((0.0, 0.0), |(s, sx), n| {
                    let (x, dy) = (self.chunk(x, n, c), self.chunk(dy, n, c));
                    let (ds, dsx) = lane_sums(x, dy, |_, g| g, |x, g| g * (x - mean) * inv);
                    (s + ds, sx + dsx)
                })
            })
            .collect();
        let count = (self.batch * self.positions).max(1) as f64;
        for (c, &(s, sx)) in sums.iter().enumerate() {
            dbeta[c] = s as f32;
            dgamma[c] = sx as f32;
        }
        dx.par_chunks_mut(self.positions.max(1))
            .zip(x.par_chunks(self.positions.max(1)))
            .zip(dy.par_chunks(self.positions.max(1)))
            .enumerate()
            .for_each(|(i, ((dx, x), dy))| {
                let c = i % c_n;
                let (s, sx) = sums[c];
                let mean = moments.mean[c];
                let inv = inv_std[c] as f32;
                let scale = (f64::from(gamma[c]) * inv_std[c]) as f32;
                let (mean_dy, mean_dy_xhat) = match statistics {
                    Statistics::Batch => ((s / count) as f32, (sx / count) as f32),
                    Statistics::Fixed => (0.0, 0.0),
                };
                for ((dx, &x), &g) in dx.iter_mut().zip(x).zip(dy) {
                    let xhat = (x - mean) * inv;
                    *dx = scale * (g - mean_dy - xhat * mean_dy_xhat);
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(len: usize, seed: u32) -> Vec<f32> {
        (0..len)
            .map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 1000) as f32 / 250.0 - 1.5)
            .collect()
    }

    /// The normalisation's loss `Σ y · r` at `x`, in f64.
    fn loss(s: &ChannelNorm, x: &[f64], gamma: &[f64], beta: &[f64], r: &[f32], eps: f64) -> f64 {
        let mut total = 0.0;
        for c in 0..s.channels {
            let idx = |n: usize, p: usize| (n * s.channels + c) * s.positions + p;
            let all: Vec<usize> = (0..s.batch)
                .flat_map(|n| (0..s.positions).map(move |p| idx(n, p)))
                .collect();
            let mean = all.iter().map(|&i| x[i]).sum::<f64>() / all.len() as f64;
            let var = all.iter().map(|&i| (x[i] - mean).powi(2)).sum::<f64>() / all.len() as f64;
            for &i in &all {
                total += ((x[i] - mean) / (var + eps).sqrt() * gamma[c] + beta[c]) * r[i] as f64;
            }
        }
        total
    }

    #[test]
    fn forward_and_gradients_match_the_definition() {
        let s = ChannelNorm {
            batch: 3,
            channels: 4,
            positions: 5,
        };
        let (x, r) = (values(s.len(), 7), values(s.len(), 99));
        let (gamma, beta) = (vec![0.5, 1.0, 1.5, -2.0], vec![0.1, -0.2, 0.3, 0.0]);
        let eps = 1e-5;
        let moments = s.moments(&x).unwrap();
        let mut y = vec![0.0; s.len()];
        s.forward(&x, &moments, &gamma, &beta, eps, &mut y).unwrap();
        let f64s = |v: &[f32]| v.iter().map(|&a| a as f64).collect::<Vec<_>>();
        let (xd, gd, bd) = (f64s(&x), f64s(&gamma), f64s(&beta));
        let total: f64 = y
            .iter()
            .zip(&r)
            .map(|(a, b)| (*a as f64) * (*b as f64))
            .sum();
        assert!((total - loss(&s, &xd, &gd, &bd, &r, eps)).abs() < 1e-4);
        let (mut dx, mut dg, mut db) = (vec![0.0; s.len()], vec![0.0; 4], vec![0.0; 4]);
        s.backward(
            &x,
            (&moments, Statistics::Batch),
            &gamma,
            eps,
            &r,
            &mut dx,
            &mut dg,
            &mut db,
        )
        .unwrap();
        let h = 1e-6;
        let central = |f: &dyn Fn(f64) -> f64| (f(h) - f(-h)) / (2.0 * h);
        for i in 0..s.len() {
            let want = central(&|d| {
                let mut x = xd.clone();
                x[i] += d;
                loss(&s, &x, &gd, &bd, &r, eps)
            });
            assert!(
                (dx[i] as f64 - want).abs() < 1e-3,
                "dx[{i}] {} vs {want}",
                dx[i]
            );
        }
        for c in 0..4 {
            let want_g = central(&|d| {
                let mut g = gd.clone();
                g[c] += d;
                loss(&s, &xd, &g, &bd, &r, eps)
            });
            let want_b = central(&|d| {
                let mut b = bd.clone();
                b[c] += d;
                loss(&s, &xd, &gd, &b, &r, eps)
            });
            assert!(
                (dg[c] as f64 - want_g).abs() < 1e-3,
                "dγ[{c}] {} vs {want_g}",
                dg[c]
            );
            assert!(
                (db[c] as f64 - want_b).abs() < 1e-3,
                "dβ[{c}] {} vs {want_b}",
                db[c]
            );
        }
    }
}
