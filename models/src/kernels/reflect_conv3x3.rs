//! The music encoder's 3×3 convolution over its input reflect-padded by one, for training: the
//! forward pass and both backward passes (the input's gradient and the weights'), on
//! channels-first `(N, C, T, F)` batches.
//!
//! Each is one matrix product per tile of frames ([`im2col`](super::im2col)) over an im2col of
//! the reflected input (`C_in · 9` rows, one column per output position), which the reflection
//! is folded into: a reflected edge gets the gradient of both places it was read. burn's default
//! backward passes compute the weights' gradient as a convolution whose kernel is the whole
//! clip, and the input's as a transposed convolution; these products are the same sums in an
//! order a CPU runs fast.

use super::im2col::{self, Im2col};

/// Kernel taps of a 3×3 convolution.
const TAPS: usize = 9;

/// Output positions (frames × bins) of one tile: its im2col (`C_in · 9` × this) stays a few
/// megabytes, within the cache a core shares.
const TILE_POSITIONS: usize = 4096;

/// The shape of one reflect-padded 3×3 convolution: `(N, C_in, T, F)` → `(N, C_out, T, F)`,
/// weights `(C_out, C_in, 3, 3)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReflectConv3x3 {
    /// Samples `N`.
    pub batch: usize,
    /// Input channels `C_in`.
    pub channels_in: usize,
    /// Output channels `C_out`.
    pub channels_out: usize,
    /// Frames `T` (the second-last axis), at least 2.
    pub frames: usize,
    /// Bins `F` (the last axis), at least 2.
    pub width: usize,
}

/// A buffer whose length does not match the shape, or a shape reflection cannot pad.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShapeError {
    /// Reflection by one needs two frames and two bins.
    #[error("{frames} frames × {width} bins: reflect padding by one needs at least 2 of each")]
    TooSmall {
        /// Frames.
        frames: usize,
        /// Bins.
        width: usize,
    },
    /// A buffer of the wrong length.
    #[error("{what} holds {len} values where {shape:?} needs {expected}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length the shape needs.
        expected: usize,
        /// The shape.
        shape: ReflectConv3x3,
    },
}

impl ReflectConv3x3 {
    /// Values of the input `(N, C_in, T, F)`.
    pub fn input_len(&self) -> usize {
        self.batch * self.channels_in * self.frames * self.width
    }

    /// Values of the output `(N, C_out, T, F)`.
    pub fn output_len(&self) -> usize {
        self.batch * self.channels_out * self.frames * self.width
    }

    /// Values of the weights `(C_out, C_in, 3, 3)`.
    pub fn weight_len(&self) -> usize {
        self.channels_out * self.channels_in * TAPS
    }

    /// Multiply-adds of one pass (each of the three has as many).
    pub fn macs(&self) -> usize {
        self.output_len() * self.channels_in * TAPS
    }

    fn check(&self, buffers: &[(&'static str, usize, usize)]) -> Result<(), ShapeError> {
        if self.frames < 2 || self.width < 2 {
            return Err(ShapeError::TooSmall {
                frames: self.frames,
                width: self.width,
            });
        }
        for &(what, len, expected) in buffers {
            if len != expected {
                return Err(ShapeError::Length {
                    what,
                    len,
                    expected,
                    shape: *self,
                });
            }
        }
        Ok(())
    }

    /// `y = conv(reflect_pad(x), w) + bias`.
    pub fn forward(
        &self,
        x: &[f32],
        weight: &[f32],
        bias: Option<&[f32]>,
        y: &mut [f32],
    ) -> Result<(), ShapeError> {
        self.check(&[
            ("input", x.len(), self.input_len()),
            ("weights", weight.len(), self.weight_len()),
            ("output", y.len(), self.output_len()),
        ])?;
        if let Some(bias) = bias {
            self.check(&[("bias", bias.len(), self.channels_out)])?;
        }
        im2col::forward(self, x, weight, bias, y);
        Ok(())
    }

    /// The input's gradient: `dx = ∂⟨dy, conv(reflect_pad(x), w)⟩ / ∂x`.
    pub fn backward_input(
        &self,
        weight: &[f32],
        dy: &[f32],
        dx: &mut [f32],
    ) -> Result<(), ShapeError> {
        self.check(&[
            ("weights", weight.len(), self.weight_len()),
            ("output gradient", dy.len(), self.output_len()),
            ("input gradient", dx.len(), self.input_len()),
        ])?;
        im2col::backward_input(self, weight, dy, dx);
        Ok(())
    }

    /// The weights' gradient `(C_out, C_in, 3, 3)` and the bias's `(C_out)`, summed over the
    /// batch.
    pub fn backward_weight(
        &self,
        x: &[f32],
        dy: &[f32],
        dweight: &mut [f32],
        dbias: Option<&mut [f32]>,
    ) -> Result<(), ShapeError> {
        self.check(&[
            ("input", x.len(), self.input_len()),
            ("output gradient", dy.len(), self.output_len()),
            ("weight gradient", dweight.len(), self.weight_len()),
        ])?;
        if let Some(dbias) = &dbias {
            self.check(&[("bias gradient", dbias.len(), self.channels_out)])?;
        }
        im2col::backward_weight(self, x, dy, dweight, dbias);
        Ok(())
    }
}

impl Im2col for ReflectConv3x3 {
    fn channels_out(&self) -> usize {
        self.channels_out
    }

    fn input_plane(&self) -> usize {
        self.channels_in * self.frames * self.width
    }

    fn positions(&self) -> usize {
        self.frames * self.width
    }

    fn depth(&self) -> usize {
        self.channels_in * TAPS
    }

    /// Whole frames: `TILE_POSITIONS / F` of them (at least one).
    fn tiles(&self) -> Vec<(usize, usize)> {
        let step = (TILE_POSITIONS / self.width).clamp(1, self.frames);
        (0..self.frames)
            .step_by(step)
            .map(|t0| (t0 * self.width, step.min(self.frames - t0) * self.width))
            .collect()
    }

    /// Row `ci·9 + ky·3 + kx`, column `(t − t0)·F + f` holds
    /// `x[ci][reflect(t + ky − 1)][reflect(f + kx − 1)]`, for the tile's frames `t0 ..`.
    fn im2col(&self, x: &[f32], first: usize, count: usize, col: &mut [f32]) {
        let (t_n, f) = (self.frames, self.width);
        let (t0, frames, p) = (first / f, count / f, count);
        for ci in 0..self.channels_in {
            for ky in 0..3 {
                for dt in 0..frames {
                    let src_t = reflect(t0 + dt, ky, t_n);
                    let src = &x[(ci * t_n + src_t) * f..][..f];
                    for kx in 0..3 {
                        let row = (ci * TAPS + ky * 3 + kx) * p;
                        let dst = &mut col[row + dt * f..][..f];
                        match kx {
                            0 => {
                                dst[0] = src[1];
                                dst[1..].copy_from_slice(&src[..f - 1]);
                            }
                            1 => dst.copy_from_slice(src),
                            _ => {
                                dst[..f - 1].copy_from_slice(&src[1..]);
                                dst[f - 1] = src[f - 2];
                            }
                        }
                    }
                }
            }
        }
    }

    fn col2im_add(&self, col: &[f32], first: usize, count: usize, dx: &mut [f32]) {
        let (t_n, f) = (self.frames, self.width);
        let (t0, frames, p) = (first / f, count / f, count);
        for ci in 0..self.channels_in {
            for ky in 0..3 {
                for dt in 0..frames {
                    let dst_t = reflect(t0 + dt, ky, t_n);
                    let dst = &mut dx[(ci * t_n + dst_t) * f..][..f];
                    for kx in 0..3 {
                        let row = (ci * TAPS + ky * 3 + kx) * p;
                        let src = &col[row + dt * f..][..f];
                        match kx {
                            0 => {
                                dst[1] += src[0];
                                add(&mut dst[..f - 1], &src[1..]);
                            }
                            1 => add(dst, src),
                            _ => {
                                add(&mut dst[1..], &src[..f - 1]);
                                dst[f - 2] += src[f - 1];
                            }
                        }
                    }
                }
            }
        }
    }
}

fn add(dst: &mut [f32], src: &[f32]) {
    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
}

/// The index read by output position `i` at tap `k` (0..3) along an axis of `n` after reflect
/// padding by one: `i + k − 1`, with −1 read as 1 and `n` as `n − 2`.
fn reflect(i: usize, k: usize, n: usize) -> usize {
    match (i + k).checked_sub(1) {
        None => 1,
        Some(j) if j >= n => n - 2,
        Some(j) => j,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, in f64: `y[n][o][t][f] = b[o] + Σ w[o][i][ky][kx] x[n][i][r(t+ky−1)][r(f+kx−1)]`.
    fn naive_forward(s: &ReflectConv3x3, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f64> {
        let (ci_n, co_n, t_n, f_n) = (s.channels_in, s.channels_out, s.frames, s.width);
        let mut y = vec![0.0; s.output_len()];
        for n in 0..s.batch {
            for o in 0..co_n {
                for t in 0..t_n {
                    for f in 0..f_n {
                        let mut acc = b[o] as f64;
                        for i in 0..ci_n {
                            for ky in 0..3 {
                                for kx in 0..3 {
                                    let xv = x[((n * ci_n + i) * t_n + reflect(t, ky, t_n)) * f_n
                                        + reflect(f, kx, f_n)];
                                    acc += w[((o * ci_n + i) * 3 + ky) * 3 + kx] as f64 * xv as f64;
                                }
                            }
                        }
                        y[((n * co_n + o) * t_n + t) * f_n + f] = acc;
                    }
                }
            }
        }
        y
    }

    fn values(len: usize, seed: u64) -> Vec<f32> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
            })
            .collect()
    }

    fn assert_close(got: &[f32], want: &[f64], what: &str) {
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (*g as f64 - w).abs() <= 1e-5 * scale.max(1.0),
                "{what}[{i}]: {g} vs {w} (scale {scale})"
            );
        }
    }

    /// Shapes with one tile, several tiles with a short last one, and the smallest reflection.
    fn shapes() -> Vec<ReflectConv3x3> {
        [
            (2, 3, 5, 7, 9),
            (1, 2, 4, 70, 64),
            (3, 1, 16, 2, 2),
            (2, 16, 8, 9, 128),
        ]
        .into_iter()
        .map(
            |(batch, channels_in, channels_out, frames, width)| ReflectConv3x3 {
                batch,
                channels_in,
                channels_out,
                frames,
                width,
            },
        )
        .collect()
    }

    #[test]
    fn forward_is_the_reflect_padded_convolution() {
        for s in shapes() {
            let (x, w, b) = (
                values(s.input_len(), 1),
                values(s.weight_len(), 2),
                values(s.channels_out, 3),
            );
            let mut y = vec![f32::NAN; s.output_len()];
            s.forward(&x, &w, Some(&b), &mut y).unwrap();
            assert_close(&y, &naive_forward(&s, &x, &w, &b), "y");
        }
    }

    /// Both gradients against the definition's: the forward pass is linear in `x` and in `w`,
    /// so `⟨dy, y(x)⟩`'s gradient in `x` at unit vectors is the forward pass of each unit, and
    /// likewise in `w`. Checked entry by entry on small shapes.
    #[test]
    fn gradients_are_the_adjoints_of_the_forward_pass() {
        for s in shapes().into_iter().filter(|s| s.input_len() <= 2000) {
            let (x, w, dy) = (
                values(s.input_len(), 4),
                values(s.weight_len(), 5),
                values(s.output_len(), 6),
            );
            let zero_bias = vec![0.0; s.channels_out];
            let mut dx = vec![f32::NAN; s.input_len()];
            s.backward_input(&w, &dy, &mut dx).unwrap();
            let mut dw = vec![f32::NAN; s.weight_len()];
            let mut db = vec![f32::NAN; s.channels_out];
            s.backward_weight(&x, &dy, &mut dw, Some(&mut db)).unwrap();
            let dot = |y: &[f64]| y.iter().zip(&dy).map(|(a, b)| a * *b as f64).sum::<f64>();
            let want_dx: Vec<f64> = (0..s.input_len())
                .map(|i| {
                    let mut unit = vec![0.0; s.input_len()];
                    unit[i] = 1.0;
                    dot(&naive_forward(&s, &unit, &w, &zero_bias))
                })
                .collect();
            assert_close(&dx, &want_dx, "dx");
            let want_dw: Vec<f64> = (0..s.weight_len())
                .map(|i| {
                    let mut unit = vec![0.0; s.weight_len()];
                    unit[i] = 1.0;
                    dot(&naive_forward(&s, &x, &unit, &zero_bias))
                })
                .collect();
            assert_close(&dw, &want_dw, "dw");
            let positions = s.frames * s.width;
            let want_db: Vec<f64> = (0..s.channels_out)
                .map(|o| {
                    (0..s.batch)
                        .flat_map(|n| {
                            dy[(n * s.channels_out + o) * positions..][..positions].iter()
                        })
                        .map(|v| *v as f64)
                        .sum()
                })
                .collect();
            assert_close(&db, &want_db, "db");
        }
    }

    #[test]
    fn wrong_buffers_and_tiny_shapes_are_refused() {
        let s = ReflectConv3x3 {
            batch: 1,
            channels_in: 2,
            channels_out: 4,
            frames: 3,
            width: 8,
        };
        let (x, w) = (vec![0.0; s.input_len()], vec![0.0; s.weight_len()]);
        let mut y = vec![0.0; s.output_len() - 1];
        assert!(matches!(
            s.forward(&x, &w, None, &mut y),
            Err(ShapeError::Length { what: "output", .. })
        ));
        let tiny = ReflectConv3x3 { frames: 1, ..s };
        assert!(matches!(
            tiny.forward(&[0.0; 16], &w, None, &mut [0.0; 32]),
            Err(ShapeError::TooSmall { .. })
        ));
    }
}
