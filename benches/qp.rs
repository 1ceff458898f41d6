//! Why the reduced SQP's QP has its own solver: the dual active-set method of
//! `gaitlab_planner::solver::dense_qp` against clarabel's interior-point method on a dense QP of the
//! reduced space's shape for P1 (r = 80 variables, m = 2000 inequality rows, strictly convex,
//! a few dozen rows active at the solution). Both must find the same x.

use std::hint::black_box;

use clarabel::solver::DefaultSettings;
use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab_planner::solver::dense_qp::{solve, solve_by_clarabel, DenseQp};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// G (SPD, eigenvalues 1e-3 … 10), a, N (n × m) and b with a random x₀ feasible.
fn reduced_shaped_qp(n: usize, m: usize) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let q = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q();
    let eig = DVector::from_fn(n, |i, _| 10f64.powf(-3.0 + 4.0 * i as f64 / (n - 1) as f64));
    let g = &q * DMatrix::from_diagonal(&eig) * q.transpose();
    let g = (&g + g.transpose()) * 0.5;
    let a = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
    let normals = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
    let x0 = DVector::from_fn(n, |_, _| rng.random_range(-0.1..0.1));
    let at_x0 = normals.tr_mul(&x0);
    let lower = (0..m)
        .map(|i| at_x0[i] - rng.random_range(0.0..2.0))
        .collect();
    (g, a, normals, lower)
}

/// clarabel at its default tolerances, as the SQP's fallback runs it.
fn clarabel_solve(qp: &DenseQp) -> Vec<f64> {
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let x = solve_by_clarabel(qp, settings).expect("clarabel solves it");
    x.iter().copied().collect()
}

fn bench_qp(c: &mut Criterion) {
    let (g, a, normals, lower) = reduced_shaped_qp(80, 2000);
    let qp = DenseQp {
        hessian: &g,
        gradient: &a,
        normals: &normals,
        lower: &lower,
    };
    let active_set = solve(&qp, 100_000).expect("the active-set QP solves");
    let interior = clarabel_solve(&qp);
    let gap = active_set
        .x
        .iter()
        .zip(&interior)
        .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
    let active = active_set.multipliers.iter().filter(|&&u| u > 0.0).count();
    eprintln!(
        "{active} active rows, {} changes; |x_AS − x_IP|∞ = {gap:.1e}",
        active_set.changes
    );
    assert!(gap < 1e-5, "the two solvers disagree by {gap}");
    let mut group = c.benchmark_group("reduced QP (r = 80, m = 2000)");
    group.sample_size(10);
    group.bench_function("dense_qp (Goldfarb–Idnani)", |b| {
        b.iter(|| solve(black_box(&qp), 100_000))
    });
    group.bench_function("clarabel (interior point)", |b| {
        b.iter(|| clarabel_solve(black_box(&qp)))
    });
    group.finish();
}

criterion_group!(benches, bench_qp);
criterion_main!(benches);
