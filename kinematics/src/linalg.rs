//! Dense symmetric positive definite solves on row-major slices, without allocating: the IK's
//! small task systems and the simulator's mass matrix share them.

/// Factorises the row-major n × n symmetric `a` in place into its lower Cholesky factor L
/// (the upper triangle is left as it was); `false` if `a` is not positive definite (or NaN).
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
    }
    true
}

/// The lower Cholesky factor of `matrix` into `factor` (see [`cholesky_in_place`]).
pub fn cholesky(matrix: &[f64], factor: &mut [f64], n: usize) -> bool {
    factor.copy_from_slice(matrix);
    cholesky_in_place(factor, n)
}

/// Solves L Lᵀ x = b in place, L the lower factor in `factor`.
pub fn cholesky_solve(factor: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= factor[i * n + k] * b[k];
        }
        b[i] = v / factor[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= factor[k * n + i] * b[k];
        }
        b[i] = v / factor[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_positive_definite_system_is_solved_and_others_refused() {
        // [[4, 2], [2, 3]] x = [2, 1] → x = [0.5, 0].
        let mut a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        assert!(cholesky_in_place(&mut a, 2));
        cholesky_solve(&a, 2, &mut b);
        assert!((b[0] - 0.5).abs() < 1e-15 && b[1].abs() < 1e-15, "{b:?}");
        assert!(!cholesky_in_place(&mut [1.0, 2.0, 2.0, 1.0], 2));
        assert!(!cholesky_in_place(&mut [f64::NAN], 1));
    }
}
