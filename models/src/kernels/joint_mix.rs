//! The ST-GCN's mixing of joints by the weighted adjacency, for training: `y[r, w] = Σ_v x[r, v]
//! · A[v, w]` over every row `r` (a sample, channel and frame) of `V` joints, and its two
//! gradients, `dx = dy · Aᵀ` and `dA = Σ_r x[r]ᵀ · dy[r]`.
//!
//! burn's `matmul` computes it as one `(N·C·T × V) · (V × V)` product on `gemm`, which packs
//! both operands for a product only `V` = 13 wide and deep; its backward pass is two more. Here
//! each is a pass over the rows in parallel chunks, on the products of `product` (AVX-512F where
//! the CPU has it). The adjacency's gradient sums each chunk's own product, then the chunks in
//! order, so that the result does not depend on the threads.

use rayon::prelude::*;

use super::product::{Kernels, Strided, product};
use super::{LengthError, check_lengths};

/// Rows per parallel chunk: a few hundred kilobytes of each operand.
const CHUNK_ROWS: usize = 4096;

/// The shape: `rows` rows of `joints` values, mixed by a `joints × joints` matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JointMix {
    /// Rows `N · C · T`.
    pub rows: usize,
    /// Joints `V`.
    pub joints: usize,
}

impl JointMix {
    /// Values of the input (and output).
    pub fn len(&self) -> usize {
        self.rows * self.joints
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values of the mixing matrix.
    pub fn matrix_len(&self) -> usize {
        self.joints * self.joints
    }

    /// `y = x · A`, both `(rows, V)`.
    pub fn forward(&self, x: &[f32], a: &[f32], y: &mut [f32]) -> Result<(), LengthError> {
        check_lengths(&[
            ("input", x.len(), self.len()),
            ("matrix", a.len(), self.matrix_len()),
            ("output", y.len(), self.len()),
        ])?;
        self.rows_times(Kernels::chosen(), x, a, y);
        Ok(())
    }

    /// The input's gradient, `dx = dy · Aᵀ`.
    pub fn backward_input(&self, a: &[f32], dy: &[f32], dx: &mut [f32]) -> Result<(), LengthError> {
        check_lengths(&[
            ("matrix", a.len(), self.matrix_len()),
            ("output gradient", dy.len(), self.len()),
            ("input gradient", dx.len(), self.len()),
        ])?;
        self.rows_times(Kernels::chosen(), dy, &transposed(a, self.joints), dx);
        Ok(())
    }

    /// The matrix's gradient, `dA = xᵀ · dy`, `(V, V)`.
    pub fn backward_matrix(
        &self,
        x: &[f32],
        dy: &[f32],
        da: &mut [f32],
    ) -> Result<(), LengthError> {
        check_lengths(&[
            ("input", x.len(), self.len()),
            ("output gradient", dy.len(), self.len()),
            ("matrix gradient", da.len(), self.matrix_len()),
        ])?;
        self.matrix_gradient(Kernels::chosen(), x, dy, da);
        Ok(())
    }

    /// `da = xᵀ · dy`, the shapes checked.
    fn matrix_gradient(&self, kernels: Kernels, x: &[f32], dy: &[f32], da: &mut [f32]) {
        let v = self.joints;
        let step = CHUNK_ROWS * v;
        let partials: Vec<Vec<f32>> = x
            .par_chunks(step.max(1))
            .zip(dy.par_chunks(step.max(1)))
            .map(|(x, dy)| {
                let mut part = vec![0.0; v * v];
                // xᵀ of the chunk: element (i, k) at k · V + i.
                let xt = Strided {
                    data: x,
                    row: 1,
                    col: v,
                };
                product(kernels, (v, v, x.len() / v), xt, dy, v, &mut part, v);
                part
            })
            .collect();
        da.fill(0.0);
        for part in &partials {
            for (da, p) in da.iter_mut().zip(part) {
                *da += p;
            }
        }
    }

    /// `out = rows · m` for `(rows, V)` matrices and a `V × V` one, in parallel chunks.
    fn rows_times(&self, kernels: Kernels, rows: &[f32], m: &[f32], out: &mut [f32]) {
        let v = self.joints;
        let step = (CHUNK_ROWS * v).max(1);
        out.par_chunks_mut(step)
            .zip(rows.par_chunks(step))
            .for_each(|(out, rows)| {
                let a = Strided {
                    data: rows,
                    row: v,
                    col: 1,
                };
                product(kernels, (rows.len() / v, v, v), a, m, v, out, v);
            });
    }
}

/// `Aᵀ` of a `V × V` matrix.
fn transposed(a: &[f32], v: usize) -> Vec<f32> {
    (0..v * v).map(|i| a[(i % v) * v + i / v]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Simd;
    use crate::kernels::test_values::values;

    #[test]
    fn mixing_and_its_gradients_match_their_definitions_on_every_kernel() {
        // More rows than a chunk, and a last chunk that is not full.
        let mix = JointMix {
            rows: CHUNK_ROWS * 2 + 37,
            joints: 13,
        };
        let v = mix.joints;
        let (x, a, dy) = (
            values(mix.len(), 1),
            values(mix.matrix_len(), 2),
            values(mix.len(), 3),
        );
        let mut expected_y = vec![0.0f64; mix.len()];
        let mut expected_dx = vec![0.0f64; mix.len()];
        let mut expected_da = vec![0.0f64; mix.matrix_len()];
        for r in 0..mix.rows {
            for w in 0..v {
                for k in 0..v {
                    let (xv, gv) = (f64::from(x[r * v + k]), f64::from(dy[r * v + w]));
                    expected_y[r * v + w] += xv * f64::from(a[k * v + w]);
                    expected_dx[r * v + k] += gv * f64::from(a[k * v + w]);
                    expected_da[k * v + w] += xv * gv;
                }
            }
        }
        let close = |got: &[f32], expected: &[f64], what: &str| {
            let largest = expected.iter().fold(0.0f64, |m, e| m.max(e.abs()));
            for (i, (&g, &e)) in got.iter().zip(expected).enumerate() {
                assert!(
                    (f64::from(g) - e).abs() <= 1e-5 * largest,
                    "{what}[{i}]: {g} against {e}"
                );
            }
        };
        // The public passes on the chosen kernels, then each kernel's.
        let (mut y, mut dx, mut da) = (
            vec![0.0; mix.len()],
            vec![0.0; mix.len()],
            vec![7.0; mix.matrix_len()],
        );
        mix.forward(&x, &a, &mut y).unwrap();
        mix.backward_input(&a, &dy, &mut dx).unwrap();
        mix.backward_matrix(&x, &dy, &mut da).unwrap();
        close(&y, &expected_y, "y");
        close(&dx, &expected_dx, "dx");
        close(&da, &expected_da, "dA");
        let mut kernels = vec![Kernels::Gemm];
        if Simd::Avx512.supported() {
            kernels.push(Kernels::Avx512);
        }
        for kernels in kernels {
            mix.rows_times(kernels, &x, &a, &mut y);
            mix.rows_times(kernels, &dy, &transposed(&a, v), &mut dx);
            mix.matrix_gradient(kernels, &x, &dy, &mut da);
            close(&y, &expected_y, &format!("{kernels:?} y"));
            close(&dx, &expected_dx, &format!("{kernels:?} dx"));
            close(&da, &expected_da, &format!("{kernels:?} dA"));
        }
    }

    #[test]
    fn a_buffer_of_the_wrong_length_is_named() {
        let mix = JointMix {
            rows: 4,
            joints: 13,
        };
        let mut y = vec![0.0; mix.len()];
        let err = mix
            .forward(&vec![0.0; mix.len()], &[0.0; 12], &mut y)
            .unwrap_err();
        assert_eq!(
            err,
            LengthError {
                what: "matrix",
                len: 12,
                expected: 169
            }
        );
    }
}
