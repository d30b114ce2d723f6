//! The pose decoder's average pool for training: the mean of each `kernel` frames, stride 1,
//! over rows zero-padded by `left` and `right` frames (the zeros counted in the mean, as
//! PyTorch's `AvgPool1d` with `count_include_pad`): `y[t] = Σ_{j<k} x[t − left + j] / k`.
//!
//! Its gradient is the same pool run over the output's gradient with the padding mirrored,
//! `(k − 1 − left, k − 1 − right)`. burn's CPU backend runs both as a general 3-D pool whose
//! per-window bounds and index arithmetic cost it a quarter of the generator's forward pass;
//! here each row is `k` shifted, vectorised additions.

use rayon::prelude::*;

use super::{LengthError, check_lengths};

/// Rows per parallel chunk.
const CHUNK_ROWS: usize = 64;

/// The shape: `rows` rows of `length` frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeanPool1d {
    /// Rows `N · C`.
    pub rows: usize,
    /// Frames of each input row.
    pub length: usize,
    /// Frames per window.
    pub kernel: usize,
    /// Zero frames before each row.
    pub left: usize,
    /// Zero frames after it.
    pub right: usize,
}

/// A pool that cannot run: a buffer of the wrong length, or padding of a whole window or more.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MeanPoolError {
    /// A buffer's length does not match the shape.
    #[error(transparent)]
    Length(#[from] LengthError),
    /// The kernel is empty, longer than the padded row, or a padding is a whole window.
    #[error("a {kernel}-frame mean over {length} frames padded by ({left}, {right}) is not taken")]
    Shape {
        /// Frames per window.
        kernel: usize,
        /// Frames per row.
        length: usize,
        /// Padding before.
        left: usize,
        /// Padding after.
        right: usize,
    },
}

impl MeanPool1d {
    /// The pool of a `(N, C, L)` batch, zero-padded by `[left, right]` frames.
    pub fn of([n, c, length]: [usize; 3], kernel: usize, [left, right]: [usize; 2]) -> Self {
        Self {
            rows: n * c,
            length,
            kernel,
            left,
            right,
        }
    }

    /// Frames of each output row.
    pub fn output_length(&self) -> usize {
        (self.length + self.left + self.right + 1).saturating_sub(self.kernel)
    }

    /// The pool whose output is this one's input gradient: over the output rows, the padding
    /// mirrored.
    fn adjoint(&self) -> Self {
        Self {
            rows: self.rows,
            length: self.output_length(),
            kernel: self.kernel,
            left: self.kernel - 1 - self.left,
            right: self.kernel - 1 - self.right,
        }
    }

    /// Whether it can run: a window of at least one frame within the padded row, and each
    /// padding less than a window.
    pub fn fits(&self) -> bool {
        self.kernel > self.left.max(self.right)
            && self.length + self.left + self.right >= self.kernel
    }

    fn check(&self, x: &[f32], y: &[f32]) -> Result<(), MeanPoolError> {
        if !self.fits() {
            return Err(MeanPoolError::Shape {
                kernel: self.kernel,
                length: self.length,
                left: self.left,
                right: self.right,
            });
        }
        check_lengths(&[
            ("input", x.len(), self.rows * self.length),
            ("output", y.len(), self.rows * self.output_length()),
        ])?;
        Ok(())
    }

    /// `y` `(rows, output_length)` from `x` `(rows, length)`.
    pub fn forward(&self, x: &[f32], y: &mut [f32]) -> Result<(), MeanPoolError> {
        self.check(x, y)?;
        let (length, out) = (self.length, self.output_length());
        let scale = 1.0 / self.kernel as f32;
        y.par_chunks_mut((CHUNK_ROWS * out).max(1))
            .zip(x.par_chunks((CHUNK_ROWS * length).max(1)))
            .for_each(|(y, x)| {
                for (y, x) in y.chunks_exact_mut(out).zip(x.chunks_exact(length)) {
                    self.row(x, y, scale);
                }
            });
        Ok(())
    }

    /// The input's gradient `dx` `(rows, length)` from the output's `dy`.
    pub fn backward(&self, dy: &[f32], dx: &mut [f32]) -> Result<(), MeanPoolError> {
        self.check(dx, dy)?;
        self.adjoint().forward(dy, dx)
    }

    /// One row: output frame `t` sums input frames `t − left .. t − left + k` that exist.
    fn row(&self, x: &[f32], y: &mut [f32], scale: f32) {
        y.fill(0.0);
        for j in 0..self.kernel {
            // Output frames whose tap j reads input frame t − left + j within 0 .. length.
            let first = self.left.saturating_sub(j);
            let last = (self.length + self.left).saturating_sub(j).min(y.len());
            if first >= last {
                continue;
            }
            let from = first + j - self.left;
            for (y, &x) in y[first..last].iter_mut().zip(&x[from..]) {
                *y += x;
            }
        }
        for y in y.iter_mut() {
            *y *= scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::test_values::values;

    #[test]
    fn the_pool_and_its_gradient_match_their_definitions() {
        // The decoder's two pools, a wider one, and rows shorter than a window.
        for (length, kernel, left, right) in
            [(300, 3, 1, 1), (300, 3, 2, 0), (17, 5, 4, 2), (2, 3, 1, 1)]
        {
            let pool = MeanPool1d {
                rows: 70,
                length,
                kernel,
                left,
                right,
            };
            let out = pool.output_length();
            let (x, dy) = (values(70 * length, 1), values(70 * out, 2));
            let (mut y, mut dx) = (vec![f32::NAN; 70 * out], vec![f32::NAN; 70 * length]);
            pool.forward(&x, &mut y).unwrap();
            pool.backward(&dy, &mut dx).unwrap();
            let padded = |row: &[f32], i: isize| {
                usize::try_from(i)
                    .ok()
                    .and_then(|i| row.get(i))
                    .copied()
                    .unwrap_or(0.0)
            };
            let mut expected_dx = vec![0.0f32; 70 * length];
            for r in 0..70 {
                let row = &x[r * length..][..length];
                for t in 0..out {
                    let window: f32 = (0..kernel)
                        .map(|j| padded(row, (t + j) as isize - left as isize))
                        .sum();
                    let got = y[r * out + t];
                    assert!((got - window / kernel as f32).abs() < 1e-6, "y[{r}, {t}]");
                    for j in 0..kernel {
                        let s = (t + j) as isize - left as isize;
                        if (0..length as isize).contains(&s) {
                            expected_dx[r * length + s as usize] += dy[r * out + t] / kernel as f32;
                        }
                    }
                }
            }
            for (i, (g, e)) in dx.iter().zip(&expected_dx).enumerate() {
                assert!(
                    (g - e).abs() < 1e-6,
                    "{length}/{kernel}/({left}, {right}): dx[{i}] {g} against {e}"
                );
            }
        }
    }

    #[test]
    fn a_padding_of_a_whole_window_is_refused() {
        let pool = MeanPool1d {
            rows: 1,
            length: 10,
            kernel: 3,
            left: 3,
            right: 0,
        };
        let mut y = vec![0.0; pool.output_length()];
        assert!(matches!(
            pool.forward(&[0.0; 10], &mut y),
            Err(MeanPoolError::Shape { .. })
        ));
    }
}
