//! The dual active-set QP: a textbook optimum, the KKT conditions and clarabel's answer on random
//! QPs, degenerate rows, and infeasible rows.

use clarabel::solver::DefaultSettings;
use gaitlab_planner::solver::dense_qp::{solve, solve_by_clarabel, DenseQp, DenseQpError};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn a_single_active_row_gives_the_lagrange_solution() {
    // min ½(x² + y²) + x  s.t.  x + 2y ≥ 1. By hand: x + 1 = u, y = 2u, x + 2y = 1, so u = 0.4,
    // (x, y) = (−0.6, 0.8).
    let g = DMatrix::identity(2, 2);
    let a = DVector::from_vec(vec![1.0, 0.0]);
    let normals = DMatrix::from_column_slice(2, 1, &[1.0, 2.0]);
    let s = solve(
        &DenseQp {
            hessian: &g,
            gradient: &a,
            normals: &normals,
            lower: &[1.0],
        },
        100,
    )
    .expect("solved");
    assert!(
        (s.x[0] + 0.6).abs() < 1e-14 && (s.x[1] - 0.8).abs() < 1e-14,
        "{}",
        s.x
    );
    assert!((s.multipliers[0] - 0.4).abs() < 1e-14);
}

/// A random SPD G (eigenvalues 1e-3 … 10), a, and m rows that a random x₀ satisfies (so the QP
/// is feasible); `duplicate` repeats row 0 and adds the sum of rows 1 and 2.
fn random_qp(
    n: usize,
    m: usize,
    seed: u64,
    duplicate: bool,
) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q();
    let eig = DVector::from_fn(n, |i, _| 10f64.powf(-3.0 + 4.0 * i as f64 / (n - 1) as f64));
    let g = &q * DMatrix::from_diagonal(&eig) * q.transpose();
    let g = (&g + g.transpose()) * 0.5;
    let a = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
    let mut normals = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
    let x0 = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
    let at_x0 = normals.tr_mul(&x0);
    let mut lower: Vec<f64> = (0..m)
        .map(|i| at_x0[i] - rng.random_range(0.0..0.5))
        .collect();
    if duplicate {
        let c0 = normals.column(0).into_owned();
        let c12 = normals.column(1) + normals.column(2);
        normals = normals.insert_columns(m, 2, 0.0);
        normals.set_column(m, &c0);
        normals.set_column(m + 1, &c12);
        lower.push(lower[0]);
        lower.push(lower[1] + lower[2]);
    }
    (g, a, normals, lower)
}

fn clarabel_reference(
    g: &DMatrix<f64>,
    a: &DVector<f64>,
    normals: &DMatrix<f64>,
    lower: &[f64],
) -> DVector<f64> {
    let qp = DenseQp {
        hessian: g,
        gradient: a,
        normals,
        lower,
    };
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        ..DefaultSettings::default()
    };
    solve_by_clarabel(&qp, settings).expect("clarabel solves it")
}

/// Asserts the KKT conditions of `solve`'s answer to 1e-11 and a non-trivial active set
/// (`min_active` rows), then that clarabel finds the same x (unique: G is positive definite;
/// clarabel's accuracy here is about 1e-9).
fn assert_solves(
    label: &str,
    (g, a, normals, lower): &(DMatrix<f64>, DVector<f64>, DMatrix<f64>, Vec<f64>),
    min_active: usize,
) {
    let s = solve(
        &DenseQp {
            hessian: g,
            gradient: a,
            normals,
            lower,
        },
        10 * (g.nrows() + lower.len()),
    )
    .expect("solved");
    let u = DVector::from_column_slice(&s.multipliers);
    let slack = normals.tr_mul(&s.x) - DVector::from_column_slice(lower);
    let active = u.iter().filter(|&&v| v > 0.0).count();
    assert!(
        active >= min_active,
        "{label}: a non-trivial active set ({active})"
    );
    // Stationarity Gx + a − N u = 0, dual feasibility, primal feasibility, complementarity.
    let stationarity = (g * &s.x + a - normals * &u).amax();
    assert!(
        stationarity < 1e-11,
        "{label}: stationarity {stationarity:e}"
    );
    assert!(u.iter().all(|&v| v >= 0.0), "{label}: u ≥ 0");
    assert!(
        slack.min() > -1e-11,
        "{label}: feasibility {:e}",
        slack.min()
    );
    let complementarity = u.component_mul(&slack).amax();
    assert!(
        complementarity < 1e-11,
        "{label}: complementarity {complementarity:e}"
    );
    let reference = clarabel_reference(g, a, normals, lower);
    let err = (&s.x - &reference).amax();
    assert!(err < 1e-6, "{label}: |x − x_clarabel| = {err:e}");
}

#[test]
fn random_qps_meet_their_kkt_conditions_and_match_clarabel() {
    for (seed, duplicate) in [(1, false), (2, false), (3, true), (4, true)] {
        let qp = random_qp(12, 40, seed, duplicate);
        assert_solves(&format!("seed {seed}"), &qp, 2);
    }
}

/// Like the reduced SQP's QPs: many rows, most far from active, so that most rows are skipped
/// by the reference product between additions (see `most_violated`).
#[test]
fn qps_with_many_slack_rows_meet_their_kkt_conditions() {
    for seed in [5, 6] {
        let (g, a, normals, mut lower) = random_qp(20, 2000, seed, false);
        for (i, b) in lower.iter_mut().enumerate() {
            if i % 20 != 0 {
                *b -= 3.0;
            }
        }
        assert_solves(&format!("seed {seed}"), &(g, a, normals, lower), 2);
    }
}

#[test]
fn contradicting_rows_are_reported_infeasible() {
    // x ≥ 1 and −x ≥ 0.
    let g = DMatrix::identity(1, 1);
    let a = DVector::zeros(1);
    let normals = DMatrix::from_row_slice(1, 2, &[1.0, -1.0]);
    let qp = DenseQp {
        hessian: &g,
        gradient: &a,
        normals: &normals,
        lower: &[1.0, 0.0],
    };
    assert!(matches!(solve(&qp, 100), Err(DenseQpError::Infeasible(_))));
    // A zero row that asks for 0 ≥ 1.
    let zero = DMatrix::zeros(1, 1);
    let qp = DenseQp {
        normals: &zero,
        lower: &[1.0],
        ..qp
    };
    assert_eq!(solve(&qp, 100).unwrap_err(), DenseQpError::Infeasible(0));
    // An indefinite Hessian.
    let g = DMatrix::from_row_slice(1, 1, &[-1.0]);
    let qp = DenseQp { hessian: &g, ..qp };
    assert_eq!(solve(&qp, 100).unwrap_err(), DenseQpError::NotConvex);
}
