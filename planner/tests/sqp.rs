//! The SQP on problems with known optima, each problem's derivatives checked first.

mod common;

use common::nlp::{assert_derivatives, every_step_computation, pattern_of, values_into};
use gaitlab_planner::solver::nlp::{HessianBlock, Nlp};
use gaitlab_planner::solver::sqp::{solve, stalled, SqpSettings, SqpStatus, StepSpace};
use nalgebra::DMatrix;
use std::sync::Arc;

fn hs71_triplets(x: &[f64]) -> Vec<(usize, usize, f64)> {
    let mut t = Vec::new();
    for j in 0..4 {
        t.push((0, j, 2.0 * x[j]));
        let p: f64 = (0..4).filter(|&k| k != j).map(|k| x[k]).product();
        t.push((1, j, p));
    }
    t
}

/// Hock–Schittkowski 71: min x₁x₄(x₁+x₂+x₃) + x₃ s.t. x₁x₂x₃x₄ ≥ 25, Σx² = 40, 1 ≤ x ≤ 5.
/// Optimum f* = 17.0140173 at (1, 4.7430, 3.8211, 1.3794). Non-convex Hessian.
struct Hs71;

impl Nlp for Hs71 {
    fn n(&self) -> usize {
        4
    }
    fn n_eq(&self) -> usize {
        1
    }
    fn n_ineq(&self) -> usize {
        1
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![1.0; 4], vec![5.0; 4])
    }
    fn objective(&self, x: &[f64]) -> f64 {
        x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
        g[1] = x[0] * x[3];
        g[2] = x[0] * x[3] + 1.0;
        g[3] = x[0] * (x[0] + x[1] + x[2]);
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        g[0] = x.iter().map(|v| v * v).sum::<f64>() - 40.0;
        g[1] = x[0] * x[1] * x[2] * x[3] - 25.0;
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        pattern_of(&hs71_triplets(&[1.0; 4]))
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        values_into(&hs71_triplets(x), values)
    }
    fn hessian(&self, x: &[f64], sigma: f64, w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let mut h = DMatrix::zeros(4, 4);
        let s = 2.0 * x[0] + x[1] + x[2];
        let hf = [
            [2.0 * x[3], x[3], x[3], s],
            [x[3], 0.0, 0.0, x[0]],
            [x[3], 0.0, 0.0, x[0]],
            [s, x[0], x[0], 0.0],
        ];
        for i in 0..4 {
            for j in 0..4 {
                h[(i, j)] = sigma * hf[i][j];
                if i == j {
                    h[(i, j)] += 2.0 * w[0];
                } else {
                    let p: f64 = (0..4).filter(|&k| k != i && k != j).map(|k| x[k]).product();
                    h[(i, j)] += w[1] * p;
                }
            }
        }
        blocks.push(HessianBlock {
            indices: vec![0, 1, 2, 3],
            values: h,
        });
    }
}

/// Hock–Schittkowski 35: a convex quadratic with one linear inequality; f* = 1/9 at (4/3, 7/9, 4/9).
struct Hs35;

/// HS35's constraint is linear.
const HS35_TRIPLETS: [(usize, usize, f64); 3] = [(0, 0, -1.0), (0, 1, -1.0), (0, 2, -2.0)];

impl Nlp for Hs35 {
    fn n(&self) -> usize {
        3
    }
    fn n_eq(&self) -> usize {
        0
    }
    fn n_ineq(&self) -> usize {
        1
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![0.0; 3], vec![f64::INFINITY; 3])
    }
    fn objective(&self, x: &[f64]) -> f64 {
        9.0 - 8.0 * x[0] - 6.0 * x[1] - 4.0 * x[2]
            + 2.0 * x[0] * x[0]
            + 2.0 * x[1] * x[1]
            + x[2] * x[2]
            + 2.0 * x[0] * x[1]
            + 2.0 * x[0] * x[2]
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        g[0] = -8.0 + 4.0 * x[0] + 2.0 * x[1] + 2.0 * x[2];
        g[1] = -6.0 + 4.0 * x[1] + 2.0 * x[0];
        g[2] = -4.0 + 2.0 * x[2] + 2.0 * x[0];
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        g[0] = 3.0 - x[0] - x[1] - 2.0 * x[2];
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        pattern_of(&HS35_TRIPLETS)
    }
    fn jacobian_values(&self, _x: &[f64], values: &mut [f64]) {
        values_into(&HS35_TRIPLETS, values)
    }
    fn hessian(&self, _x: &[f64], sigma: f64, _w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let h =
            DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 2.0, 2.0, 4.0, 0.0, 2.0, 0.0, 2.0]) * sigma;
        blocks.push(HessianBlock {
            indices: vec![0, 1, 2],
            values: h,
        });
    }
}

/// Minimum-effort double integrator: ẍ = u on [0, 1], x(0) = v(0) = 0, x(1) = 1, v(1) = 0,
/// min ∫u² dt. Analytic optimum u = 6 − 12t, cost 12. Hermite–Simpson (separated form) with
/// Simpson quadrature is exact for it: the state is cubic and u² quadratic.
struct DoubleIntegrator {
    intervals: usize,
}

impl DoubleIntegrator {
    fn points(&self) -> usize {
        2 * self.intervals + 1
    }
    fn h(&self) -> f64 {
        1.0 / self.intervals as f64
    }
    /// Variables (x, v, u) per point, points in time order (nodes even, midpoints odd).
    fn var(&self, point: usize, k: usize) -> usize {
        3 * point + k
    }
    fn weights(&self) -> Vec<f64> {
        let h = self.h();
        (0..self.points())
            .map(|p| {
                if p % 2 == 1 {
                    4.0 * h / 6.0
                } else if p == 0 || p == self.points() - 1 {
                    h / 6.0
                } else {
                    2.0 * h / 6.0
                }
            })
            .collect()
    }

    /// All constraints are linear: g = A z − b; A's triplets.
    fn triplets(&self) -> Vec<(usize, usize, f64)> {
        let mut t = Vec::new();
        let h = self.h();
        for k in 0..self.intervals {
            let (a, c, b) = (2 * k, 2 * k + 1, 2 * k + 2);
            // State s = (x, v) with ṡ = (v, u); rows 4k..4k+1 midpoint, 4k+2..4k+3 Simpson.
            for (s, ds) in [(0usize, 1usize), (1, 2)] {
                let r = 4 * k + s;
                // s_c − (s_a + s_b)/2 − h/8 (ṡ_a − ṡ_b) = 0
                t.push((r, self.var(c, s), 1.0));
                t.push((r, self.var(a, s), -0.5));
                t.push((r, self.var(b, s), -0.5));
                t.push((r, self.var(a, ds), -h / 8.0));
                t.push((r, self.var(b, ds), h / 8.0));
                let r = 4 * k + 2 + s;
                // s_b − s_a − h/6 (ṡ_a + 4 ṡ_c + ṡ_b) = 0
                t.push((r, self.var(b, s), 1.0));
                t.push((r, self.var(a, s), -1.0));
                t.push((r, self.var(a, ds), -h / 6.0));
                t.push((r, self.var(c, ds), -4.0 * h / 6.0));
                t.push((r, self.var(b, ds), -h / 6.0));
            }
        }
        let r = 4 * self.intervals;
        let last = self.points() - 1;
        t.push((r, self.var(0, 0), 1.0));
        t.push((r + 1, self.var(0, 1), 1.0));
        t.push((r + 2, self.var(last, 0), 1.0));
        t.push((r + 3, self.var(last, 1), 1.0));
        t
    }
}

impl Nlp for DoubleIntegrator {
    fn n(&self) -> usize {
        3 * self.points()
    }
    fn n_eq(&self) -> usize {
        4 * self.intervals + 4
    }
    fn n_ineq(&self) -> usize {
        0
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (
            vec![f64::NEG_INFINITY; self.n()],
            vec![f64::INFINITY; self.n()],
        )
    }
    fn objective(&self, x: &[f64]) -> f64 {
        self.weights()
            .iter()
            .enumerate()
            .map(|(p, w)| w * x[self.var(p, 2)].powi(2))
            .sum()
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        g.iter_mut().for_each(|v| *v = 0.0);
        for (p, w) in self.weights().iter().enumerate() {
            g[self.var(p, 2)] = 2.0 * w * x[self.var(p, 2)];
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        let t = self.triplets();
        g.iter_mut().for_each(|v| *v = 0.0);
        for (i, j, v) in t {
            g[i] += v * x[j];
        }
        g[4 * self.intervals + 2] -= 1.0; // x(1) = 1
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        pattern_of(&self.triplets())
    }
    fn jacobian_values(&self, _x: &[f64], values: &mut [f64]) {
        values_into(&self.triplets(), values)
    }
    fn hessian(&self, _x: &[f64], sigma: f64, _w: &[f64], blocks: &mut Vec<HessianBlock>) {
        for (p, w) in self.weights().iter().enumerate() {
            blocks.push(HessianBlock {
                indices: vec![self.var(p, 2)],
                values: DMatrix::from_element(1, 1, 2.0 * w * sigma),
            });
        }
    }
}

#[test]
fn hs71_converges_to_its_known_optimum() {
    assert_derivatives(&Hs71, &[1.5, 4.0, 3.5, 1.2], &[0.3, -0.7]);
    for settings in every_step_computation() {
        let r = solve(&Hs71, &[1.0, 5.0, 5.0, 1.0], &settings);
        assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
        assert!(
            (r.objective - 17.0140173).abs() < 1e-5,
            "{:?}: f = {}",
            (settings.space, settings.reduced_qp),
            r.objective
        );
        for (x, e) in r.x.iter().zip([1.0, 4.7429994, 3.8211503, 1.3794082]) {
            assert!(
                (x - e).abs() < 1e-4,
                "{:?}: {:?}",
                (settings.space, settings.reduced_qp),
                r.x
            );
        }
        assert!(r.violation <= 1e-6);
        eprintln!(
            "HS71 ({:?}): {} iterations",
            (settings.space, settings.reduced_qp),
            r.log.len()
        );
    }
}

#[test]
fn hs35_converges_to_its_known_optimum() {
    assert_derivatives(&Hs35, &[0.5, 0.5, 0.5], &[0.2]);
    for settings in every_step_computation() {
        let r = solve(&Hs35, &[0.5, 0.5, 0.5], &settings);
        assert_eq!(
            r.status,
            SqpStatus::Converged,
            "{:?}",
            (settings.space, settings.reduced_qp)
        );
        assert!(
            (r.objective - 1.0 / 9.0).abs() < 1e-6,
            "{:?}: f = {}",
            (settings.space, settings.reduced_qp),
            r.objective
        );
        for (x, e) in r.x.iter().zip([4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0]) {
            assert!((x - e).abs() < 1e-4);
        }
        eprintln!(
            "HS35 ({:?}): {} iterations",
            (settings.space, settings.reduced_qp),
            r.log.len()
        );
    }
}

#[test]
fn minimum_effort_double_integrator_matches_the_analytic_answer() {
    let p = DoubleIntegrator { intervals: 5 };
    let x0 = vec![0.3; p.n()];
    assert_derivatives(&p, &x0, &vec![0.1; p.n_eq()]);
    // Solved tightly: the point is that the transcription is exact, not the default tolerance.
    for settings in every_step_computation() {
        let settings = SqpSettings {
            tol_optimality: 1e-10,
            ..settings
        };
        let r = solve(&p, &vec![0.0; p.n()], &settings);
        assert_eq!(
            r.status,
            SqpStatus::Converged,
            "{:?}",
            (settings.space, settings.reduced_qp)
        );
        assert!((r.objective - 12.0).abs() < 1e-6, "cost {}", r.objective);
        for point in 0..p.points() {
            let t = point as f64 * p.h() / 2.0;
            assert!(
                (r.x[p.var(point, 2)] - (6.0 - 12.0 * t)).abs() < 1e-5,
                "{:?}: u({t})",
                (settings.space, settings.reduced_qp)
            );
        }
    }
}

#[test]
fn an_infeasible_problem_is_reported_as_such() {
    // HS35 with an added bound that contradicts its inequality: x ≥ 2 and x₁ + x₂ + 2x₃ ≤ 3.
    struct Impossible;
    impl Nlp for Impossible {
        fn n(&self) -> usize {
            3
        }
        fn n_eq(&self) -> usize {
            0
        }
        fn n_ineq(&self) -> usize {
            1
        }
        fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
            (vec![2.0; 3], vec![f64::INFINITY; 3])
        }
        fn objective(&self, x: &[f64]) -> f64 {
            Hs35.objective(x)
        }
        fn gradient(&self, x: &[f64], g: &mut [f64]) {
            Hs35.gradient(x, g)
        }
        fn constraints(&self, x: &[f64], g: &mut [f64]) {
            Hs35.constraints(x, g)
        }
        fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
            Hs35.jacobian_pattern()
        }
        fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
            Hs35.jacobian_values(x, values)
        }
        fn hessian(&self, x: &[f64], s: f64, w: &[f64], b: &mut Vec<HessianBlock>) {
            Hs35.hessian(x, s, w, b)
        }
    }
    for settings in every_step_computation() {
        let r = solve(&Impossible, &[2.0; 3], &settings);
        assert_eq!(
            r.status,
            SqpStatus::LocallyInfeasible,
            "{:?} {:?}",
            (settings.space, settings.reduced_qp),
            &r.log[..r.log.len().min(6)]
        );
        assert!(r.violation > 1.0);
    }
}

#[test]
fn the_filter_line_search_solves_the_same_problems() {
    use gaitlab_planner::solver::sqp::Globalization;
    let settings = SqpSettings {
        globalization: Globalization::Filter,
        ..SqpSettings::default()
    };
    let r = solve(&Hs71, &[1.0, 5.0, 5.0, 1.0], &settings);
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
    assert!((r.objective - 17.0140173).abs() < 1e-5);
    let r = solve(&Hs35, &[0.5, 0.5, 0.5], &settings);
    assert_eq!(r.status, SqpStatus::Converged);
    assert!((r.objective - 1.0 / 9.0).abs() < 1e-6);
    eprintln!("filter: HS71 and HS35 converged");
}

/// The reduced-space step runs on rayon's threads (the re-projection's columns, p_y, the
/// multipliers beside the full step's trial, the split products, the output rows' Jacobian);
/// each thread's share is computed as one thread would, so the iterates are the same bits on
/// one thread and on three.
#[test]
fn the_iterates_do_not_depend_on_the_thread_count() {
    use gaitlab_planner::seed::{simulated_seed, SeedShape};
    use gaitlab_planner::transcription::problem::GaitProblem;
    use gaitlab_sim::RobotModel;
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 4, 5);
    let x0 = simulated_seed(&p, &SeedShape::for_problem(&p)).expect("the seed walks");
    let settings = GaitProblem::sqp_settings(StepSpace::Reduced, 6);
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(|| solve(&p, &x0, &settings))
    };
    let (one, three) = (on(1), on(3));
    assert_eq!(one.log.len(), 6, "six iterations taken");
    assert!(one.x != x0, "the iterates moved");
    assert_eq!(one.x, three.x);
    let objectives = |r: &gaitlab_planner::solver::sqp::SqpResult| -> Vec<f64> {
        r.log.iter().map(|l| l.objective).collect()
    };
    assert_eq!(objectives(&one), objectives(&three));
}

/// The stall test of the SQP: a plateau far from feasibility stalls; a violation that halves
/// once per window, one below the floor, or a history no longer than the window does not.
#[test]
fn a_plateau_of_the_violation_is_a_stall() {
    let floor = 1e-4;
    // Long-foot-wide-ankle's shape: falling to 0.0646, then 0.05 for good.
    let mut plateau = vec![548.0, 30.0, 5.9, 1.3, 0.14, 0.0646];
    plateau.extend(std::iter::repeat_n(0.05, 14));
    assert!(!stalled(plateau.iter().copied(), 15, floor));
    plateau.push(0.05);
    assert!(stalled(plateau.iter().copied(), 15, floor));
    assert!(!stalled(plateau.iter().copied(), 0, floor));
    // 5 % per iteration (0.46 per 15) is progress, however slow.
    let slow: Vec<f64> = (0..60).map(|k| 0.95f64.powi(k)).collect();
    assert!(!stalled(slow.iter().copied(), 15, floor));
    // 2 % per iteration is not.
    let slower: Vec<f64> = (0..60).map(|k| 0.98f64.powi(k)).collect();
    assert!(stalled(slower.iter().copied(), 15, floor));
    // Near feasibility (within 100 tolerances) a plateau is left to the other tests.
    let near: Vec<f64> = (0..60).map(|k| if k < 5 { 1.0 } else { 5e-5 }).collect();
    assert!(!stalled(near.iter().copied(), 15, floor));
}
