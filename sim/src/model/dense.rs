//! Small dense linear solves on the stack, for the simulator's hot path.
//!
//! Why a kernel of our own: a whole walk (40 steps of P1, `gaitlab simulate … --no-stability`)
//! executes 396 M instructions with this elimination and 415 M with nalgebra's `LU` at the two
//! call sites (callgrind, 2026-12-22; an instruction count does not depend on the machine's
//! load, and the walk's output differs in its last digits). The isolated solves (`cargo bench
//! --bench model -- "dense LU"`, the 9×9 system of FA and OA and the 11×11 of UA) were within
//! noise of nalgebra's on 2 shared cores. Swapping only the uneliminated columns of the pivot
//! rows saved 0.4–1.3 % of the walk's instructions (the more with index loops), too little to
//! keep.

/// Solves A x = b (N×N) by Gaussian elimination with partial (row) pivoting, in place: `a` is
/// destroyed and `b` becomes x. Returns `false` when a pivot is zero or not finite (A singular
/// to working precision), leaving `b` unspecified.
pub fn solve_in_place<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N]) -> bool {
    for col in 0..N {
        let mut pivot = col;
        for row in col + 1..N {
            if a[row][col].abs() > a[pivot][col].abs() {
                pivot = row;
            }
        }
        let p = a[pivot][col];
        if p == 0.0 || !p.is_finite() {
            return false;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        let inv = 1.0 / p;
        let pivot_row = a[col];
        let b_col = b[col];
        for row in col + 1..N {
            let factor = a[row][col] * inv;
            for (x, &y) in a[row].iter_mut().zip(&pivot_row) {
                *x -= factor * y;
            }
            b[row] -= factor * b_col;
        }
    }
    for col in (0..N).rev() {
        let row = &a[col];
        let tail: f64 = row[col + 1..]
            .iter()
            .zip(&b[col + 1..])
            .map(|(x, y)| x * y)
            .sum();
        b[col] = (b[col] - tail) / row[col];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, SVector};

    /// A well-conditioned matrix whose first column is zero on the diagonal, so pivoting is
    /// needed from the first step.
    fn matrix(seed: f64) -> SMatrix<f64, 9, 9> {
        SMatrix::from_fn(|i, j| {
            let v = ((i * 9 + j) as f64 * 0.731 + seed).sin();
            if i == 0 && j == 0 {
                0.0
            } else if i == j {
                v + 3.0
            } else {
                v
            }
        })
    }

    #[test]
    fn matches_nalgebra_lu_and_the_residual_vanishes() {
        for seed in [0.1, 0.7, 2.3] {
            let m = matrix(seed);
            let rhs = SVector::<f64, 9>::from_fn(|i, _| (i as f64 * 1.3 + seed).cos());
            let reference = m.lu().solve(&rhs).unwrap();
            let mut a = [[0.0; 9]; 9];
            for (i, row) in a.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = m[(i, j)];
                }
            }
            let mut b: [f64; 9] = rhs.into();
            assert!(solve_in_place(&mut a, &mut b));
            let x = SVector::<f64, 9>::from(b);
            // κ(A) ≈ 10 here, so both solutions agree to ~10 ε |x|.
            assert!((x - reference).amax() < 1e-13, "{x} vs {reference}");
            assert!((m * x - rhs).amax() < 1e-13);
        }
    }

    #[test]
    fn a_singular_matrix_is_reported() {
        let mut a = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]];
        let mut b = [1.0, 2.0, 3.0];
        let mut a2 = a;
        a2[1] = [0.0; 3];
        let mut b2 = b;
        // Rows 0 and 1 are dependent: elimination meets an exact zero pivot.
        assert!(!solve_in_place(&mut a, &mut b));
        assert!(!solve_in_place(&mut a2, &mut b2));
        let mut n = [[f64::NAN, 0.0], [0.0, 1.0]];
        assert!(!solve_in_place(&mut n, &mut [1.0, 1.0]));
    }
}
