//! The coordinate basis against dense linear algebra (nalgebra's SVD), on a random sparse
//! full-row-rank J (20 × 35, ~20 % dense).

mod common;

use common::{dense, random_jacobian, random_matrix};
use gaitlab_planner::solver::coordinate_basis::{CoordinateBasis, Transport};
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
        let Transport::Moved((z, transport)) = cb
            .refactor(&Jacobian::from_triplets(t), &current)
            .expect("refactored")
        else {
            panic!("the basis kept its dimension and rank");
        };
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

/// The random 20 × 35 J with three more rows: 2·row 0 − row 5, row 3 + row 7 + 1e-9 e₁₀ (within
/// the dependence tolerance) and row 1 − 3·row 2; with `dependent` false, three rows of other
/// random entries instead.
fn with_extra_rows(dependent: bool) -> Vec<(usize, usize, f64)> {
    let base = random_jacobian(20, 35);
    let mut t = base.clone();
    let combine = |t: &mut Vec<_>, row: usize, parts: &[(usize, f64)]| {
        for &(i, j, v) in &base {
            if let Some(&(_, c)) = parts.iter().find(|p| p.0 == i) {
                t.push((row, j, c * v));
            }
        }
    };
    if dependent {
        combine(&mut t, 20, &[(0, 2.0), (5, -1.0)]);
        combine(&mut t, 21, &[(3, 1.0), (7, 1.0)]);
        t.push((21, 10, 1e-9));
        combine(&mut t, 22, &[(1, 1.0), (2, -3.0)]);
    } else {
        let other = random_matrix(3, 35, 9);
        for i in 0..3 {
            t.extend((0..35).map(|j| (20 + i, j, other[(i, j)])));
        }
    }
    t
}

/// A rank-deficient J gets a basis of its independent rows: three rows dropped, Z of dimension
/// 35 − 20 orthonormal and in null(J) for every row (the dropped ones to their 1e-9), and the
/// minimum-norm step and multipliers of the carried rows those of the dense pseudo-inverse.
#[test]
fn a_rank_deficient_jacobian_is_carried_by_its_independent_rows() {
    let (m, n) = (23, 35);
    let t = with_extra_rows(true);
    let j = dense(m, n, &t);
    assert_eq!(j.rank(1e-8), 20, "the test matrix has three dependent rows");
    let cb = CoordinateBasis::new(n, m, &Jacobian::from_triplets(&t), &random_matrix(n, 12, 1))
        .expect("a basis of the independent rows");
    let dropped = cb.dropped_rows();
    assert_eq!(dropped.len(), 3, "dropped {dropped:?}");
    assert_eq!(cb.nullity(), 15);
    assert!(cb.dependence_tolerance().is_some());
    let (z, _) = cb
        .orthonormal_projection(&random_matrix(n, 15, 2))
        .expect("full rank");
    assert!((z.transpose() * &z - DMatrix::<f64>::identity(15, 15)).amax() < 1e-12);
    let residual = (&j * &z).amax();
    assert!(residual < 1e-8, "J Z = {residual:e}");
    let carried = cb.carried_rows();
    assert_eq!(carried.len() + dropped.len(), m);
    let j_carried = DMatrix::from_fn(carried.len(), n, |r, c| j[(carried[r], c)]);
    let (_, pinv) = projector(&j_carried);
    let b = DVector::from_fn(carried.len(), |i, _| 1.0 + i as f64 / 10.0);
    let p = cb.minimum_norm(b.as_slice());
    assert_matches(&p, &(&pinv * &b), 1e-10, "minimum-norm step");
    let c: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
    let (mu, _) = cb.least_squares_multipliers(&c);
    let expected = -(pinv.transpose() * DVector::from_column_slice(&c));
    assert_matches(&mu, &expected, 1e-10, "least-squares multipliers");
}

/// Rows turning dependent change the null space's dimension, and so does their return after
/// `choose_anew`: `refactor` says so instead of projecting the old basis.
#[test]
fn rows_turning_dependent_and_back_resize_the_basis() {
    let (m, n) = (23, 35);
    let (full, deficient) = (with_extra_rows(false), with_extra_rows(true));
    let mut cb = CoordinateBasis::new(
        n,
        m,
        &Jacobian::from_triplets(&full),
        &random_matrix(n, 12, 1),
    )
    .expect("full rank");
    assert!(cb.dropped_rows().is_empty() && cb.dependence_tolerance().is_none());
    let (z, _) = cb
        .orthonormal_projection(&random_matrix(n, 12, 2))
        .expect("full rank");
    let moved = cb.refactor(&Jacobian::from_triplets(&deficient), &z);
    assert!(matches!(moved, Ok(Transport::Resized)));
    assert_eq!((cb.nullity(), cb.dropped_rows().len()), (15, 3));
    let (z, _) = cb
        .orthonormal_projection(&random_matrix(n, 15, 2))
        .expect("full rank");
    // Without `choose_anew` the dropped rows stay dropped: the split of the same rows is kept.
    let kept = cb.refactor(&Jacobian::from_triplets(&full), &z);
    assert!(matches!(kept, Ok(Transport::Moved(_))));
    assert_eq!(cb.nullity(), 15);
    cb.choose_anew();
    let back = cb.refactor(&Jacobian::from_triplets(&full), &z);
    assert!(matches!(back, Ok(Transport::Resized)));
    assert_eq!((cb.nullity(), cb.dropped_rows().len()), (12, 0));
}
