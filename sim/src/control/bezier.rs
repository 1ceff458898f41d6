//! Bézier polynomials of any order, Eq. (8): φ(s) = Σ_k α_k C(M, k) s^k (1 − s)^(M−k).

use crate::model::kinematics::cst;
use crate::Scalar;

/// Value, first and second derivative in s of the Bézier polynomial with coefficients `alpha`
/// (order M = alpha.len() − 1 ≥ 0). Derivatives use the difference form
/// φ' = M Σ (α_{k+1} − α_k) B_{k,M−1}, φ'' = M (M−1) Σ (α_{k+2} − 2α_{k+1} + α_k) B_{k,M−2}.
pub fn bezier<T: Scalar>(alpha: &[f64], s: T) -> (T, T, T) {
    BezierBasis::new(alpha.len() - 1, s).eval(alpha)
}

/// Orders below this keep their basis on the stack.
const STACK_ORDER: usize = 16;

/// The Bernstein bases of orders M, M − 1 and M − 2 at one s, evaluated once and shared by
/// every output of a domain (they all run on the same phase).
#[derive(Clone, Copy, Debug)]
pub struct BezierBasis<T: Scalar> {
    order: usize,
    s: T,
    /// B_{k,M}, B_{k,M−1}, B_{k,M−2} (k = 0..=M, entries past each order zero); unused (zero)
    /// for orders ≥ [`STACK_ORDER`], which evaluate row by row.
    basis: [[T; STACK_ORDER]; 3],
}

impl<T: Scalar> BezierBasis<T> {
    /// The bases at s, by the triangle B_{k,n} = (1 − s) B_{k,n−1} + s B_{k−1,n−1} (stable for
    /// s in and near [0, 1]).
    pub fn new(order: usize, s: T) -> Self {
        let mut out = BezierBasis {
            order,
            s,
            basis: [[T::zero(); STACK_ORDER]; 3],
        };
        if order >= STACK_ORDER {
            return out;
        }
        let one_minus = T::one() - s;
        let mut b = [T::zero(); STACK_ORDER];
        b[0] = T::one();
        for n in 0..=order {
            if n > 0 {
                for k in (1..=n).rev() {
                    b[k] = b[k] * one_minus + b[k - 1] * s;
                }
                b[0] *= one_minus;
            }
            if n + 2 >= order {
                out.basis[order - n] = b;
            }
        }
        out
    }

    /// (φ, φ', φ'') of the polynomial with coefficients `alpha` (order M + 1 of them).
    pub fn eval(&self, alpha: &[f64]) -> (T, T, T) {
        let m = self.order;
        debug_assert_eq!(alpha.len(), m + 1);
        if m >= STACK_ORDER {
            return bezier_by_sums(alpha, self.s);
        }
        let [b0, b1, b2] = &self.basis;
        let mut value = T::zero();
        let (mut d1, mut d2) = (T::zero(), T::zero());
        for k in 0..=m {
            value += b0[k] * cst(alpha[k]);
            if k < m {
                d1 += b1[k] * cst(alpha[k + 1] - alpha[k]);
            }
            if k + 1 < m {
                d2 += b2[k] * cst(alpha[k + 2] - 2.0 * alpha[k + 1] + alpha[k]);
            }
        }
        derivatives_of(m, value, d1, d2)
    }
}

/// Scales the three sums into φ, φ' = M Σ Δα B_{k,M−1}, φ'' = M (M−1) Σ Δ²α B_{k,M−2}.
fn derivatives_of<T: Scalar>(m: usize, value: T, d1: T, d2: T) -> (T, T, T) {
    match m {
        0 => (value, T::zero(), T::zero()),
        1 => (value, d1 * cst(m as f64), T::zero()),
        _ => (value, d1 * cst(m as f64), d2 * cst((m * (m - 1)) as f64)),
    }
}

/// [`bezier`] for orders ≥ [`STACK_ORDER`], one de Casteljau sum at a time.
fn bezier_by_sums<T: Scalar>(alpha: &[f64], s: T) -> (T, T, T) {
    let m = alpha.len() - 1;
    let value = bernstein_sum(m, s, |k| cst(alpha[k]));
    let d1 = bernstein_sum(m - 1, s, |k| cst(alpha[k + 1] - alpha[k]));
    let d2 = bernstein_sum(m - 2, s, |k| {
        cst(alpha[k + 2] - 2.0 * alpha[k + 1] + alpha[k])
    });
    derivatives_of(m, value, d1, d2)
}

/// Σ_k c(k) B_{k,n}(s), by de Casteljau's algorithm (stable for s in and near [0, 1]).
fn bernstein_sum<T: Scalar>(n: usize, s: T, c: impl Fn(usize) -> T) -> T {
    let mut work = vec![T::zero(); n + 1];
    for (k, w) in work.iter_mut().enumerate() {
        *w = c(k);
    }
    let one_minus = T::one() - s;
    for r in 1..=n {
        for k in 0..=n - r {
            work[k] = work[k] * one_minus + work[k + 1] * s;
        }
    }
    work[0]
}

/// The Bernstein basis B_{k,M}(s), k = 0..=M: ∂φ/∂α_k (φ is linear in α).
pub fn bernstein_basis(order: usize, s: f64) -> Vec<f64> {
    (0..=order)
        .map(|k| bernstein_sum(order, s, |j| if j == k { 1.0 } else { 0.0 }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_interpolate_first_and_last_coefficients() {
        let a = [0.3, -1.0, 2.0, 0.5, 1.5, -0.7];
        let (v0, d0, dd0) = bezier(&a, 0.0f64);
        let (v1, d1, dd1) = bezier(&a, 1.0f64);
        assert!((v0 - 0.3).abs() < 1e-15 && (v1 + 0.7).abs() < 1e-15);
        // φ'(0) = M (α₁ − α₀), φ''(0) = M (M−1)(α₂ − 2α₁ + α₀).
        assert!((d0 - 5.0 * (-1.3)).abs() < 1e-12);
        assert!((d1 - 5.0 * (-0.7 - 1.5)).abs() < 1e-12);
        assert!((dd0 - 20.0 * (2.0 + 2.0 + 0.3)).abs() < 1e-12);
        assert!((dd1 - 20.0 * (-0.7 - 3.0 + 0.5)).abs() < 1e-12);
    }

    #[test]
    fn matches_the_power_form_and_its_derivatives() {
        // With α_k = k/M, φ(s) = s for any order (linear precision); orders 16 and 20 take
        // the heap path.
        for m in (1..9).chain([16, 20]) {
            let a: Vec<f64> = (0..=m).map(|k| k as f64 / m as f64).collect();
            for s in [0.0f64, 0.1, 0.5, 0.77, 1.0, 1.2] {
                let (v, d, dd) = bezier(&a, s);
                assert!((v - s).abs() < 1e-13 && (d - 1.0).abs() < 1e-12 && dd.abs() < 1e-10);
            }
        }
        // Order 3 with α = [1, 0, 0, 0] is (1 − s)³.
        let (v, d, dd) = bezier(&[1.0, 0.0, 0.0, 0.0], 0.3f64);
        assert!((v - 0.343).abs() < 1e-15);
        assert!((d + 3.0 * 0.49).abs() < 1e-14);
        assert!((dd - 6.0 * 0.7).abs() < 1e-14);
    }

    #[test]
    fn derivatives_match_differences() {
        let a = [0.3, -1.0, 2.0, 0.5, 1.5, -0.7];
        let h = 1e-6;
        for s in [0.05f64, 0.4, 0.93] {
            let (_, d, dd) = bezier(&a, s);
            let (vp, dp, _) = bezier(&a, s + h);
            let (vm, dm, _) = bezier(&a, s - h);
            assert!(d.abs() > 1e-3 && dd.abs() > 1e-3);
            assert!((d - (vp - vm) / (2.0 * h)).abs() < 1e-7);
            assert!((dd - (dp - dm) / (2.0 * h)).abs() < 1e-6);
        }
    }

    #[test]
    fn the_shared_basis_equals_de_casteljau_on_every_row() {
        // Two independent evaluations of the same polynomial: the triangle of basis values
        // against de Casteljau's recursion on the coefficients (both O(M) rounding steps).
        for m in 0..=8usize {
            let a: Vec<f64> = (0..=m).map(|k| ((k * 7 + m) as f64 * 0.61).sin()).collect();
            for s in [0.0f64, 0.13, 0.5, 0.91, 1.0, -0.1, 1.1] {
                let (v, d1, d2) = BezierBasis::new(m, s).eval(&a);
                let v_ref = bernstein_sum(m, s, |k| a[k]);
                assert!((v - v_ref).abs() < 1e-14, "order {m} s {s}: {v} vs {v_ref}");
                if m >= 2 {
                    let (_, d1_ref, d2_ref) = bezier_by_sums(&a, s);
                    assert!((d1 - d1_ref).abs() < 1e-13 && (d2 - d2_ref).abs() < 1e-12);
                    assert!(d1.abs() + d2.abs() > 1e-6);
                }
            }
        }
    }

    #[test]
    fn basis_sums_to_one_and_reproduces_the_polynomial() {
        let a = [0.3, -1.0, 2.0, 0.5, 1.5, -0.7];
        let b = bernstein_basis(5, 0.37);
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        let v: f64 = b.iter().zip(&a).map(|(b, a)| b * a).sum();
        assert!((v - bezier(&a, 0.37f64).0).abs() < 1e-15);
    }
}
