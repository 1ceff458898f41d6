//! The coordinate basis against dense linear algebra (nalgebra's SVD), on a random sparse
//! full-row-rank J (20 × 35, ~20 % dense).

mod common;

use common::{dense, random_jacobian, random_matrix};
use gaitlab_planner::solver::coordinate_basis::CoordinateBasis;
use gaitlab_planner::solver::nlp::Jacobian;
use nalgebra::{DMatrix, DVector};

/// The orthogonal projector onto null(J) and J⁺.
fn projector(j: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let pinv = j.clone().pseudo_inverse(1e-14).expect("SVD");
    (DMatrix::identity(j.ncols(), j.ncols()) - &pinv * j, pinv)
}

/// Asserts that `got` matches a non-trivial `expected` (largest entry above 0.1) to `tol`.
fn assert_matches(got: &[f64], expected: &DVector<f64>, tol: f64, what: &str) {
    let err = (DVector::from_column_slice(got) - expected).amax();
    assert!(
        expected.amax() > 0.1 && err < tol,
        "{what} error {err:e} (tolerance {tol:e})"
    );
}

/// A coordinate basis of J chosen from random directions.
fn basis(m: usize, n: usize, t: &[(usize, usize, f64)]) -> CoordinateBasis {
    CoordinateBasis::new(
        n,
        m,
        &Jacobian::from_triplets(t),
        &random_matrix(n, n - m, 1),
    )
    .expect("factored")
}

/// The random 20 × 35 J, its dense form, projector and pseudo-inverse, and its basis.
struct Case {
    m: usize,
    n: usize,
    j: DMatrix<f64>,
    projector: DMatrix<f64>,
    pinv: DMatrix<f64>,
    cb: CoordinateBasis,
}

fn case() -> Case {
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let j = dense(m, n, &t);
    let (projector, pinv) = projector(&j);
    let cb = basis(m, n, &t);
    Case {
        m,
        n,
        j,
        projector,
        pinv,
        cb,
    }
}

#[test]
fn projections_minimum_norm_steps_and_multipliers_match_dense_algebra() {
    let Case {
        m,
        n,
        j,
        projector,
        pinv,
        cb,
    } = case();
    assert!(
        cb.growth() > 0.0 && cb.growth() < 1e2,
        "growth {}",
        cb.growth()
    );
    // Minimum-norm solution: J⁺ b.
    let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.7).sin()).collect();
    let reference = &pinv * DVector::from_column_slice(&b);
    assert_matches(&cb.minimum_norm(&b), &reference, 1e-12, "min-norm");
    // Projection: (I − J⁺J) v.
    let v: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
    let expected = &projector * DVector::from_column_slice(&v);
    assert_matches(&cb.project_vector(&v), &expected, 1e-12, "projection");
    // Least-squares multipliers: μ = −(J⁺)ᵀ c, residual c + Jᵀμ = (I − J⁺J) c.
    let c: Vec<f64> = (0..n).map(|i| 1.0 + (i as f64).sqrt()).collect();
    let (mu, residual) = cb.least_squares_multipliers(&c);
    let cv = DVector::from_column_slice(&c);
    let mu_ref = -(pinv.transpose() * &cv);
    // Forward error of least-squares multipliers grows like κ(J)² ε (Golub & Van Loan §5.3).
    let sv = j.clone().svd(false, false).singular_values;
    let kappa = sv.max() / sv.min();
    let tol = 10.0 * kappa * kappa * f64::EPSILON * mu_ref.amax();
    assert_matches(&mu, &mu_ref, tol, &format!("multiplier (κ = {kappa:.1})"));
    let err = (DVector::from_column_slice(&residual) - &projector * &cv).amax();
    assert!(err < 1e-11, "residual error {err:e}");
}

/// The projection of directions onto null(J) made orthonormal: Z is orthonormal and in
/// null(J), P V = Z R with R upper triangular with a positive diagonal (so Z is P V's Q factor),
/// and the transport is Zᵀ V.
#[test]
fn the_orthonormal_projection_is_the_q_factor_of_the_projected_directions() {
    let Case {
        m,
        n,
        j,
        projector,
        cb,
        ..
    } = case();
    let v = random_matrix(n, n - m, 2);
    let (z, transport) = cb.orthonormal_projection(&v).expect("full rank");
    let r = z.ncols();
    assert_eq!(r, n - m);
    let orthonormality = (z.transpose() * &z - DMatrix::<f64>::identity(r, r)).amax();
    assert!(orthonormality < 1e-12, "ZᵀZ − I = {orthonormality:e}");
    let leak = (&j * &z).amax();
    assert!(leak < 1e-12, "J Z = {leak:e}");
    let pv = &projector * &v;
    let factor = z.transpose() * &pv;
    let err = (&z * &factor - &pv).amax();
    assert!(pv.amax() > 0.1 && err < 1e-11, "P V − Z R = {err:e}");
    for a in 0..r {
        assert!(factor[(a, a)] > 0.0, "R's diagonal {a}: {}", factor[(a, a)]);
        for b in 0..a {
            assert!(
                factor[(a, b)].abs() < 1e-11,
                "R[{a}, {b}] = {:e}",
                factor[(a, b)]
            );
        }
    }
    let err = (&transport - z.transpose() * &v).amax();
    assert!(err < 1e-11, "transport error {err:e}");
}

/// A new J with the same pattern keeps the split; one whose basic block turns singular (a basic
/// column zeroed, its entries kept as explicit zeros, or dropped from the pattern) is split
/// anew, and the results stay those of dense algebra. The projection `refactor` returns is
/// `orthonormal_projection`'s of the same directions, to the bit.
#[test]
fn refactoring_keeps_the_split_until_the_basic_block_turns_singular() {
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let cb = basis(m, n, &t);
    let current = cb
        .orthonormal_projection(&random_matrix(n, n - m, 3))
        .expect("full rank")
        .0;
    let split = cb.nonbasic().to_vec();
    let b = vec![1.0; m];
    let check = |cb: &CoordinateBasis, t: &[(usize, usize, f64)]| {
        let (_, pinv) = projector(&dense(m, n, t));
        let p = DVector::from_vec(cb.minimum_norm(&b));
        let err = (&p - pinv * DVector::from_column_slice(&b)).amax();
        assert!(err < 1e-11, "min-norm error {err:e}");
    };
    let scaled: Vec<_> = t
        .iter()
        .map(|&(i, j, v)| (i, j, v * (1.0 + 0.1 * ((i * j) as f64).cos())))
        .collect();
    let projected = |cb: &mut CoordinateBasis, t: &[(usize, usize, f64)]| {
        let (z, transport) = cb
            .refactor(&Jacobian::from_triplets(t), &current)
            .expect("refactored")
            .expect("rank");
        let (z_again, transport_again) = cb.orthonormal_projection(&current).expect("rank");
        assert_eq!((&z, &transport), (&z_again, &transport_again));
        let j = dense(m, n, t);
        assert!((&j * &z).amax() < 1e-12, "Z spans null(J)");
        assert!((z.transpose() * &z - DMatrix::<f64>::identity(n - m, n - m)).amax() < 1e-12);
    };
    let zeroed_column = (0..n)
        .find(|j| !split.contains(j))
        .expect("a basic variable");
    let singular: Vec<_> = scaled
        .iter()
        .map(|&(i, j, v)| (i, j, if j == zeroed_column { 0.0 } else { v }))
        .collect();
    for singular in [
        singular.clone(),
        singular
            .into_iter()
            .filter(|t| t.1 != zeroed_column)
            .collect(),
    ] {
        let mut cb = basis(m, n, &t);
        projected(&mut cb, &scaled);
        assert_eq!(cb.nonbasic(), split.as_slice());
        check(&cb, &scaled);
        projected(&mut cb, &singular);
        assert!(
            cb.nonbasic().contains(&zeroed_column),
            "{zeroed_column} is not in {:?}",
            cb.nonbasic()
        );
        check(&cb, &singular);
    }
}

/// With no equality rows the null space is everything: the projection is the identity and the
/// minimum-norm step is empty.
#[test]
fn without_equalities_the_basis_is_the_identity() {
    let n = 3;
    let none = Jacobian::from_triplets(&[]);
    let cb = CoordinateBasis::new(n, 0, &none, &DMatrix::identity(n, n)).expect("built");
    let v = vec![1.0, -2.0, 0.5];
    assert_eq!(cb.project_vector(&v), v);
    assert_eq!(cb.minimum_norm(&[]), vec![0.0; n]);
    let (z, _) = cb
        .orthonormal_projection(&random_matrix(n, n, 4))
        .expect("full rank");
    assert!((z.transpose() * &z - DMatrix::<f64>::identity(n, n)).amax() < 1e-12);
}
