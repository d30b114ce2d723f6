//! The matrix products of the im2col's training passes (see `im2col`): `C = A · B` with `B`'s
//! rows contiguous (the forward pass, the input's gradient), and `C (+)= A · Bᵀ` over contiguous
//! rows of both (the weights' gradient).
//!
//! On AVX-512F (chosen at run time as the inference kernels are, [`Simd::chosen`]) by kernels of
//! our own: a block of `C` stays in the 32 vector registers while `A` and `B` are read where they
//! lie. `gemm` packs both operands into panels first, and on an AVX-512 CPU its stable build
//! keeps to AVX2 (its AVX-512 kernels need a nightly compiler). Elsewhere, or with
//! `CONDUCTOR_SIMD=avx2` (to measure and test that path on an AVX-512 CPU), `gemm` computes them:
//! its AVX2/FMA kernels, or its portable ones.

#![allow(unsafe_code)] // gemm's raw-pointer interface and AVX-512 intrinsics; bounds checked here.

use super::residual_conv::Simd;

/// A row-major view of a matrix within a slice: element `(i, j)` at `i · row + j · col`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Strided<'a> {
    pub data: &'a [f32],
    pub row: usize,
    pub col: usize,
}

/// Whether a `rows × cols` matrix with strides `(row, col)` fits in `len` values.
fn fits(len: usize, (rows, cols): (usize, usize), (row, col): (usize, usize)) -> bool {
    rows == 0 || cols == 0 || (rows - 1) * row + (cols - 1) * col < len
}

/// Which kernels compute the products.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kernels {
    /// Ours, on AVX-512F.
    Avx512,
    /// `gemm`'s (AVX2 with FMA, or portable).
    Gemm,
}

impl Kernels {
    /// The kernels this CPU and [`super::SIMD_VARIABLE`] choose.
    pub(crate) fn chosen() -> Self {
        match Simd::chosen() {
            Some(Simd::Avx512) => Kernels::Avx512,
            _ => Kernels::Gemm,
        }
    }
}

/// `c[i·c_row + j] = Σ_k a(i, k) · b[k·b_row + j]` for `i < m`, `j < n`, `k < depth`: `A` any
/// strides, `B` and `C` row-major with contiguous rows.
///
/// # Panics
/// If a matrix does not fit its slice (a caller's bug: the kernels check their tensors' shapes).
#[allow(clippy::too_many_arguments)]
pub(crate) fn product(
    kernels: Kernels,
    (m, n, depth): (usize, usize, usize),
    a: Strided<'_>,
    b: &[f32],
    b_row: usize,
    c: &mut [f32],
    c_row: usize,
) {
    assert!(
        fits(a.data.len(), (m, depth), (a.row, a.col))
            && fits(b.len(), (depth, n), (b_row, 1))
            && fits(c.len(), (m, n), (c_row, 1)),
        "matrix product out of its slices"
    );
    if m == 0 || n == 0 {
        return;
    }
    match kernels {
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx512 if Simd::Avx512.supported() => {
            // SAFETY: AVX-512F is available; every matrix fits its slice (checked above).
            unsafe { avx512::product(m, n, depth, a, b, b_row, c, c_row) }
        }
        _ => {
            // SAFETY: as above, with gemm's strides: C (row c_row, column 1), A (a.row, a.col),
            // B (b_row, 1), read and written only within the checked extents.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    depth,
                    c.as_mut_ptr(),
                    1,
                    c_row as isize,
                    false,
                    a.data.as_ptr(),
                    a.col as isize,
                    a.row as isize,
                    b.as_ptr(),
                    1,
                    b_row as isize,
                    0.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                )
            }
        }
    }
}

/// `c(i, j) (+)= Σ_p a[i·a_row + p] · b[j·b_row + p]` for `i < m`, `j < n`, `p < length`
/// (added to `c` when `accumulate`, else written): dot products of contiguous rows, `C` any
/// strides.
///
/// # Panics
/// If a matrix does not fit its slice.
#[allow(clippy::too_many_arguments)]
pub(crate) fn product_transposed(
    kernels: Kernels,
    (m, n, length): (usize, usize, usize),
    a: &[f32],
    a_row: usize,
    b: &[f32],
    b_row: usize,
    c: &mut [f32],
    (c_row, c_col): (usize, usize),
    accumulate: bool,
) {
    assert!(
        fits(a.len(), (m, length), (a_row, 1))
            && fits(b.len(), (n, length), (b_row, 1))
            && fits(c.len(), (m, n), (c_row, c_col)),
        "matrix product out of its slices"
    );
    if m == 0 || n == 0 {
        return;
    }
    match kernels {
        #[cfg(target_arch = "x86_64")]
        Kernels::Avx512 if Simd::Avx512.supported() => {
            // SAFETY: AVX-512F is available; every matrix fits its slice (checked above).
            unsafe {
                avx512::product_transposed(
                    m, n, length, a, a_row, b, b_row, c, c_row, c_col, accumulate,
                )
            }
        }
        _ => {
            // SAFETY: as above, with gemm's strides: C (c_col, c_row), A (1, a_row), Bᵀ
            // (b_row, 1), read and written only within the checked extents.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    length,
                    c.as_mut_ptr(),
                    c_col as isize,
                    c_row as isize,
                    accumulate,
                    a.as_ptr(),
                    1,
                    a_row as isize,
                    b.as_ptr(),
                    b_row as isize,
                    1,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                )
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::Strided;

    /// f32 lanes of a register.
    const LANES: usize = 16;
    /// Rows of `C` per block of [`product`]: 8 rows × 3 vectors = 24 accumulators, with the
    /// three rows of `B` and a broadcast of `A` in the other 8 registers.
    const ROWS: usize = 8;
    /// Vectors of `C`'s columns per block of [`product`].
    const VECTORS: usize = 3;

    /// The lanes of the vector at `left` columns from a row's end that hold columns.
    fn mask(left: usize) -> __mmask16 {
        if left >= LANES {
            u16::MAX
        } else {
            (1u16 << left) - 1
        }
    }

    /// See [`super::product`].
    ///
    /// # Safety
    /// AVX-512F must be available and every matrix fit its slice, `m, n ≥ 1`.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn product(
        m: usize,
        n: usize,
        depth: usize,
        a: Strided<'_>,
        b: &[f32],
        b_row: usize,
        c: &mut [f32],
        c_row: usize,
    ) {
        let mut j = 0;
        while j < n {
            let wide = n - j >= VECTORS * LANES;
            let mut i = 0;
            while i < m {
                let rows = m - i;
                // SAFETY: rows i .. i + R of A and C, columns j .. (masked to n) of B and C,
                // within the extents the caller checked.
                unsafe {
                    match (rows >= ROWS, rows >= 4, rows >= 2, wide) {
                        (true, _, _, true) => {
                            block::<ROWS, VECTORS>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (true, _, _, false) => {
                            block::<ROWS, 1>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, true, _, true) => {
                            block::<4, VECTORS>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, true, _, false) => {
                            block::<4, 1>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, false, true, true) => {
                            block::<2, VECTORS>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, false, true, false) => {
                            block::<2, 1>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, false, false, true) => {
                            block::<1, VECTORS>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                        (false, false, false, false) => {
                            block::<1, 1>(i, j, n, depth, a, b, b_row, c, c_row)
                        }
                    }
                }
                i += match rows {
                    r if r >= ROWS => ROWS,
                    r if r >= 4 => 4,
                    r if r >= 2 => 2,
                    _ => 1,
                };
            }
            j += if wide { VECTORS * LANES } else { LANES };
        }
    }

    /// Rows `i .. i + R`, columns `j .. j + 16·V` (the last vector masked at `n`) of `C`.
    ///
    /// # Safety
    /// As [`product`], with `i + R ≤ m` and `j < n`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn block<const R: usize, const V: usize>(
        i: usize,
        j: usize,
        n: usize,
        depth: usize,
        a: Strided<'_>,
        b: &[f32],
        b_row: usize,
        c: &mut [f32],
        c_row: usize,
    ) {
        let last = mask(n - j - (V - 1) * LANES);
        let mut acc = [[_mm512_setzero_ps(); V]; R];
        let (ap, bp) = (a.data.as_ptr(), b.as_ptr());
        for k in 0..depth {
            // SAFETY: row k of B, columns j .. j + 16·V with the lanes past n masked off; the
            // vectors before the last lie wholly before n.
            let row = unsafe { bp.add(k * b_row + j) };
            let mut bv = [_mm512_setzero_ps(); V];
            for (v, bv) in bv.iter_mut().enumerate() {
                // SAFETY: as above.
                *bv = unsafe {
                    if v + 1 == V {
                        _mm512_maskz_loadu_ps(last, row.add(v * LANES))
                    } else {
                        _mm512_loadu_ps(row.add(v * LANES))
                    }
                };
            }
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: A(i + r, k), within the checked extent.
                let av = _mm512_set1_ps(unsafe { *ap.add((i + r) * a.row + k * a.col) });
                for (acc, bv) in acc.iter_mut().zip(&bv) {
                    *acc = _mm512_fmadd_ps(av, *bv, *acc);
                }
            }
        }
        let cp = c.as_mut_ptr();
        for (r, acc) in acc.iter().enumerate() {
            for (v, acc) in acc.iter().enumerate() {
                // SAFETY: C(i + r, j + 16·v ..), masked at n.
                unsafe {
                    let at = cp.add((i + r) * c_row + j + v * LANES);
                    if v + 1 == V {
                        _mm512_mask_storeu_ps(at, last, *acc);
                    } else {
                        _mm512_storeu_ps(at, *acc);
                    }
                }
            }
        }
    }

    /// Rows of `A` and of `B` per block of [`product_transposed`]: 4 × 4 dot products in
    /// registers, eight loads per sixteen multiply-adds.
    const DOTS: usize = 4;

    /// See [`super::product_transposed`].
    ///
    /// # Safety
    /// AVX-512F must be available and every matrix fit its slice, `m, n ≥ 1`.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn product_transposed(
        m: usize,
        n: usize,
        length: usize,
        a: &[f32],
        a_row: usize,
        b: &[f32],
        b_row: usize,
        c: &mut [f32],
        c_row: usize,
        c_col: usize,
        accumulate: bool,
    ) {
        let mut i = 0;
        while i < m {
            let full_i = m - i >= DOTS;
            let mut j = 0;
            while j < n {
                let full_j = n - j >= DOTS;
                let at = (i, j, length, a, a_row, b, b_row);
                let out = (c_row, c_col, accumulate);
                // SAFETY: rows i .. of A, j .. of B and the block of C they make, within the
                // extents the caller checked.
                unsafe {
                    match (full_i, full_j) {
                        (true, true) => dots::<DOTS, DOTS>(at, c, out),
                        (true, false) => dots::<DOTS, 1>(at, c, out),
                        (false, true) => dots::<1, DOTS>(at, c, out),
                        (false, false) => dots::<1, 1>(at, c, out),
                    }
                }
                j += if full_j { DOTS } else { 1 };
            }
            i += if full_i { DOTS } else { 1 };
        }
    }

    /// Rows `i .. i + R` of `A`, `j .. j + S` of `B`, and their dot products.
    type Operands<'a> = (usize, usize, usize, &'a [f32], usize, &'a [f32], usize);

    /// `C(i + r, j + s)` for `r < R`, `s < S`.
    ///
    /// # Safety
    /// As [`product_transposed`], with `i + R ≤ m`, `j + S ≤ n`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn dots<const R: usize, const S: usize>(
        (i, j, length, a, a_row, b, b_row): Operands<'_>,
        c: &mut [f32],
        (c_row, c_col, accumulate): (usize, usize, bool),
    ) {
        let mut acc = [[_mm512_setzero_ps(); S]; R];
        let (ap, bp) = (a.as_ptr(), b.as_ptr());
        let mut p = 0;
        while p < length {
            let lanes = mask(length - p);
            // SAFETY: rows i + r of A and j + s of B, elements p .. p + 16 masked at length.
            let (mut av, mut bv) = ([_mm512_setzero_ps(); R], [_mm512_setzero_ps(); S]);
            for (r, av) in av.iter_mut().enumerate() {
                // SAFETY: as above.
                *av = unsafe { _mm512_maskz_loadu_ps(lanes, ap.add((i + r) * a_row + p)) };
            }
            for (s, bv) in bv.iter_mut().enumerate() {
                // SAFETY: as above.
                *bv = unsafe { _mm512_maskz_loadu_ps(lanes, bp.add((j + s) * b_row + p)) };
            }
            for (acc, av) in acc.iter_mut().zip(&av) {
                for (acc, bv) in acc.iter_mut().zip(&bv) {
                    *acc = _mm512_fmadd_ps(*av, *bv, *acc);
                }
            }
            p += LANES;
        }
        let cp = c.as_mut_ptr();
        for (r, acc) in acc.iter().enumerate() {
            for (s, acc) in acc.iter().enumerate() {
                let sum = _mm512_reduce_add_ps(*acc);
                // SAFETY: C(i + r, j + s), within the checked extent.
                unsafe {
                    let at = cp.add((i + r) * c_row + (j + s) * c_col);
                    *at = if accumulate { *at + sum } else { sum };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(len: usize, seed: u32) -> Vec<f32> {
        (0..len)
            .map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0)
            .collect()
    }

    fn close(ours: &[f32], exact: &[f64], what: &str) {
        let scale = exact.iter().fold(1e-6f64, |m, v| m.max(v.abs()));
        for (k, (o, e)) in ours.iter().zip(exact).enumerate() {
            assert!(
                (f64::from(*o) - e).abs() <= 1e-5 * scale,
                "{what}: element {k}: {o} against {e}"
            );
        }
    }

    /// Every shape class the blocks have: full and partial blocks of rows and of columns.
    const SHAPES: [(usize, usize, usize); 6] = [
        (16, 130, 144),
        (9, 47, 16),
        (1, 1, 1),
        (33, 200, 7),
        (8, 48, 3),
        (14, 30, 5),
    ];

    #[test]
    fn both_products_match_their_definition_on_every_kernel() {
        let mut kernels = vec![Kernels::Gemm];
        if Simd::Avx512.supported() {
            kernels.push(Kernels::Avx512);
        } else {
            eprintln!("no AVX-512F here: only gemm's kernels are tested");
        }
        for kernel in kernels {
            for (m, n, k) in SHAPES {
                // A transposed (column-major) and B with padding between rows; C's rows padded.
                let a = values(m * k, 1);
                let b_row = n + 3;
                let b = values(k * b_row, 2);
                let c_row = n + 5;
                let mut c = vec![f32::NAN; (m - 1) * c_row + n];
                product(
                    kernel,
                    (m, n, k),
                    Strided {
                        data: &a,
                        row: 1,
                        col: m,
                    },
                    &b,
                    b_row,
                    &mut c,
                    c_row,
                );
                let exact: Vec<f64> = (0..m)
                    .flat_map(|i| {
                        let (a, b) = (&a, &b);
                        (0..n).map(move |j| {
                            (0..k)
                                .map(|p| f64::from(a[i + p * m]) * f64::from(b[p * b_row + j]))
                                .sum()
                        })
                    })
                    .collect();
                let ours: Vec<f32> = (0..m).flat_map(|i| c[i * c_row..][..n].to_vec()).collect();
                close(&ours, &exact, &format!("{kernel:?} A·B {m}×{n}×{k}"));

                // Dot products of rows: A (m × k), B (n × k), C written transposed, then added to.
                let a_row = k + 1;
                let a = values(m * a_row, 3);
                let b = values(n * b_row.max(k), 4);
                let b_row = b_row.max(k);
                let mut c = vec![0.5f32; m * n];
                for accumulate in [false, true] {
                    product_transposed(
                        kernel,
                        (m, n, k),
                        &a,
                        a_row,
                        &b,
                        b_row,
                        &mut c,
                        (1, m),
                        accumulate,
                    );
                }
                let exact: Vec<f64> = (0..n)
                    .flat_map(|j| {
                        let (a, b) = (&a, &b);
                        (0..m).map(move |i| {
                            2.0 * (0..k)
                                .map(|p| f64::from(a[i * a_row + p]) * f64::from(b[j * b_row + p]))
                                .sum::<f64>()
                        })
                    })
                    .collect();
                close(&c, &exact, &format!("{kernel:?} A·Bᵀ {m}×{n}×{k}"));
            }
        }
    }
}
