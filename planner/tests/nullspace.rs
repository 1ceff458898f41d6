//! The augmented-matrix factorization against dense linear algebra (nalgebra's SVD), on a
//! random sparse full-row-rank J (20 × 35, ~20 % dense).

use gaitlab_planner::nullspace::NullSpace;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_jacobian(m: usize, n: usize) -> Vec<(usize, usize, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut t = Vec::new();
    for i in 0..m {
        // A diagonal entry keeps the rows independent; the rest is random.
        t.push((i, i, 1.0 + rng.random_range(0.0..1.0)));
        for j in 0..n {
            if j != i && rng.random_range(0.0..1.0) < 0.2 {
                t.push((i, j, rng.random_range(-2.0..2.0)));
            }
        }
    }
    // A duplicate entry adds up, as the Nlp's triplets do.
    t.push((0, 3, 0.5));
    t
}

fn dense(m: usize, n: usize, t: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut a = DMatrix::zeros(m, n);
    for &(i, j, v) in t {
        a[(i, j)] += v;
    }
    a
}

#[test]
fn projections_minimum_norm_steps_and_multipliers_match_dense_algebra() {
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let j = dense(m, n, &t);
    let pinv = j.clone().pseudo_inverse(1e-14).expect("SVD");
    let ns = NullSpace::new(n, m, &t).expect("factored");
    // Minimum-norm solution: J⁺ b.
    let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.7).sin()).collect();
    let p = ns.minimum_norm(&b);
    let reference = &pinv * DVector::from_column_slice(&b);
    let err = (DVector::from_column_slice(&p) - &reference).amax();
    assert!(
        reference.amax() > 0.1 && err < 1e-12,
        "min-norm error {err:e}"
    );
    // Projection: (I − J⁺J) v.
    let v = DMatrix::<f64>::from_fn(n, 3, |i, k| ((i * 3 + k) as f64).cos());
    let projected = ns.project(&v);
    let projector = DMatrix::<f64>::identity(n, n) - &pinv * &j;
    for k in 0..3 {
        let vk = DVector::from_fn(n, |i, _| v[(i, k)]);
        let expected = &projector * vk;
        let got = DVector::from_fn(n, |i, _| projected[(i, k)]);
        let err = (&got - &expected).amax();
        assert!(
            expected.amax() > 0.1 && err < 1e-12,
            "projection error {err:e}"
        );
        assert!((&j * &got).amax() < 1e-12, "J P v ≠ 0");
    }
    // Least-squares multipliers: μ = −(J⁺)ᵀ c, residual c + Jᵀμ = (I − J⁺J) c.
    let c: Vec<f64> = (0..n).map(|i| 1.0 + (i as f64).sqrt()).collect();
    let (mu, residual) = ns.least_squares_multipliers(&c);
    let cv = DVector::from_column_slice(&c);
    let mu_ref = -(pinv.transpose() * &cv);
    // Forward error of least-squares multipliers grows like κ(J)² ε (Golub & Van Loan §5.3).
    let sv = j.clone().svd(false, false).singular_values;
    let kappa = sv.max() / sv.min();
    let tol = 10.0 * kappa * kappa * f64::EPSILON * mu_ref.amax();
    let err = (DVector::from_column_slice(&mu) - &mu_ref).amax();
    assert!(
        mu_ref.amax() > 0.1 && err < tol,
        "multiplier error {err:e} (κ = {kappa:.1}, tolerance {tol:e})"
    );
    let err = (DVector::from_column_slice(&residual) - &projector * &cv).amax();
    assert!(err < 1e-11, "residual error {err:e}");
}

#[test]
fn a_new_jacobian_with_the_same_pattern_is_refactored() {
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let mut ns = NullSpace::new(n, m, &t).expect("factored");
    let scaled: Vec<_> = t.iter().map(|&(i, j, v)| (i, j, 3.0 * v)).collect();
    ns.refactor(&scaled).expect("refactored");
    let b = vec![1.0; m];
    let p = ns.minimum_norm(&b);
    let jp = dense(m, n, &scaled) * DVector::from_column_slice(&p);
    assert!((jp - DVector::from_element(m, 1.0)).amax() < 1e-12);
    // Another pattern (one more entry) is factored from scratch.
    let mut other = scaled.clone();
    other.push((m - 1, n - 1, 2.5));
    ns.refactor(&other).expect("refactored");
    let p = ns.minimum_norm(&b);
    let jp = dense(m, n, &other) * DVector::from_column_slice(&p);
    assert!((jp - DVector::from_element(m, 1.0)).amax() < 1e-12);
}

#[test]
fn reprojecting_a_nearly_null_basis_matches_the_dense_projector() {
    // A basis of null(J₀) for a nearby J₀, as the SQP carries from one iterate to the next,
    // projected onto null(J) in the correction form.
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let j = dense(m, n, &t);
    let projector = DMatrix::<f64>::identity(n, n) - j.clone().pseudo_inverse(1e-14).unwrap() * &j;
    let nearby: Vec<(usize, usize, f64)> = t
        .iter()
        .map(|&(i, k, v)| (i, k, v * (1.0 + 1e-3 * ((i + 2 * k) as f64).sin())))
        .collect();
    let old = NullSpace::new(n, m, &nearby).expect("factored");
    let v = old.project(&DMatrix::<f64>::from_fn(n, 4, |i, k| {
        ((i * 5 + k) as f64).sin()
    }));
    let ns = NullSpace::new(n, m, &t).expect("factored");
    let got = ns.reproject(&v);
    for k in 0..4 {
        let vk = DVector::from_fn(n, |i, _| v[(i, k)]);
        let expected = &projector * &vk;
        let g = DVector::from_fn(n, |i, _| got[(i, k)]);
        // The columns sit O(1e-3) off null(J). Unrefined, the correction c = v − Pv carries the
        // shifted factorization's relative error (a pivot of −1e-12 amplifies rounding by up to
        // 1e12 ε ≈ 1e-4; measured 3e-5 … 7e-5 here), so p is within 1e-3 ‖c‖ of the orthogonal
        // projection; any basis of null(J) serves the SQP, and J p must be as small as a refined
        // solve leaves it (1e-12 here, ~1e-15 measured).
        let correction = (&vk - &expected).amax();
        assert!(
            correction > 1e-5,
            "a non-trivial correction: {correction:e}"
        );
        let err = (&g - &expected).amax();
        assert!(
            err < 1e-3 * correction,
            "reprojection error {err:e} of {correction:e}"
        );
        let leak = (&j * &g).amax();
        assert!(leak < 1e-12, "J P v = {leak:e}");
    }
}
