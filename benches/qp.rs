//! Why the reduced SQP's QP has its own solver: the dual active-set method of
//! `gaitlab_planner::dense_qp` against clarabel's interior-point method on a dense QP of the
//! reduced space's shape for P1 (r = 80 variables, m = 2000 inequality rows, strictly convex,
//! a few dozen rows active at the solution). Both must find the same x.

use std::hint::black_box;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab_planner::dense_qp::{solve, DenseQp};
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

/// clarabel on min ½xᵀGx + aᵀx s.t. Nᵀx ≥ b, as −Nᵀx + s = −b, s ≥ 0.
fn clarabel_solve(
    g: &DMatrix<f64>,
    a: &DVector<f64>,
    normals: &DMatrix<f64>,
    lower: &[f64],
) -> Vec<f64> {
    let (n, m) = normals.shape();
    let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            pr.push(i);
            pc.push(j);
            pv.push(g[(i, j)]);
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, pr, pc, pv);
    let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..m {
        for j in 0..n {
            ar.push(k);
            ac.push(j);
            av.push(-normals[(j, k)]);
        }
    }
    let am = CscMatrix::new_from_triplets(m, n, ar, ac, av);
    let b: Vec<f64> = lower.iter().map(|v| -v).collect();
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let q: Vec<f64> = a.iter().copied().collect();
    let mut solver =
        DefaultSolver::new(&p, &q, &am, &b, &[NonnegativeConeT(m)], settings).expect("set up");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    solver.solution.x.clone()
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
    let interior = clarabel_solve(&g, &a, &normals, &lower);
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
        b.iter(|| clarabel_solve(black_box(&g), &a, &normals, &lower))
    });
    group.finish();
}

criterion_group!(benches, bench_qp);
criterion_main!(benches);
