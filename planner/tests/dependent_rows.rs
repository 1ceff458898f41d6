//! The SQP on problems whose equality Jacobian is rank-deficient (docs/decisions/057): a row
//! that is a multiple of another, consistent or not, and a pair of rows that turn dependent at
//! the solution only (LICQ fails there).

mod common;

use common::nlp::{assert_derivatives, every_step_computation, pattern_of, values_into};
use gaitlab_planner::solver::nlp::{HessianBlock, Nlp};
use gaitlab_planner::solver::sqp::{solve, SqpStatus, StepSpace};
use nalgebra::DMatrix;
use std::sync::Arc;

/// min (x₀ − 1)² + (x₁ − 2)² + (x₂ − 3)² s.t. c₀ = x₀ + x₁ + x₂ − 3 = 0, c₂ = x₀² − x₁ = 0 and
/// a third row c₁ that depends on c₀:
/// - `Copy(offset)`: c₁ = 2 (x₀ + x₁ + x₂) − 6 − offset (consistent for offset 0);
/// - `Product`: c₁ = c₀ (1 + x₂²), whose gradient is (1 + x₂²) ∇c₀ wherever c₀ = 0.
#[derive(Clone, Copy)]
enum Third {
    Copy(f64),
    Product,
}

struct Dependent(Third);

impl Dependent {
    fn triplets(&self, x: &[f64]) -> Vec<(usize, usize, f64)> {
        let c0 = x[0] + x[1] + x[2] - 3.0;
        let mut t = vec![(0, 0, 1.0), (0, 1, 1.0), (0, 2, 1.0)];
        match self.0 {
            Third::Copy(_) => t.extend([(1, 0, 2.0), (1, 1, 2.0), (1, 2, 2.0)]),
            Third::Product => {
                let s = 1.0 + x[2] * x[2];
                t.extend([(1, 0, s), (1, 1, s), (1, 2, s + 2.0 * x[2] * c0)]);
            }
        }
        t.extend([(2, 0, 2.0 * x[0]), (2, 1, -1.0)]);
        t
    }
}

impl Nlp for Dependent {
    fn n(&self) -> usize {
        3
    }
    fn n_eq(&self) -> usize {
        3
    }
    fn n_ineq(&self) -> usize {
        0
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-10.0; 3], vec![10.0; 3])
    }
    fn objective(&self, x: &[f64]) -> f64 {
        (x[0] - 1.0).powi(2) + (x[1] - 2.0).powi(2) + (x[2] - 3.0).powi(2)
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        for (k, target) in [1.0, 2.0, 3.0].into_iter().enumerate() {
            g[k] = 2.0 * (x[k] - target);
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        let c0 = x[0] + x[1] + x[2] - 3.0;
        g[0] = c0;
        g[1] = match self.0 {
            Third::Copy(offset) => 2.0 * c0 - offset,
            Third::Product => c0 * (1.0 + x[2] * x[2]),
        };
        g[2] = x[0] * x[0] - x[1];
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        pattern_of(&self.triplets(&[1.0; 3]))
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        values_into(&self.triplets(x), values)
    }
    fn hessian(&self, x: &[f64], sigma: f64, w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let mut h = DMatrix::identity(3, 3) * (2.0 * sigma);
        h[(0, 0)] += 2.0 * w[2];
        if let Third::Product = self.0 {
            // c₀ (1 + x₂²): ∂²/∂xᵢ∂x₂ = 2x₂ for i < 2, and 4x₂ + 2c₀ on the diagonal.
            let c0 = x[0] + x[1] + x[2] - 3.0;
            for i in 0..2 {
                h[(i, 2)] += 2.0 * x[2] * w[1];
                h[(2, i)] += 2.0 * x[2] * w[1];
            }
            h[(2, 2)] += (4.0 * x[2] + 2.0 * c0) * w[1];
        }
        blocks.push(HessianBlock {
            indices: vec![0, 1, 2],
            values: h,
        });
    }
}

/// The optimum, derived on the feasible curve x = (t, t², 3 − t − t²): f(t) = (t − 1)² +
/// (t² − 2)² + (t + t²)², f'(t) = 2 (t + 1)(4t² − t − 1). Of its roots f is least at
/// t* = (1 + √17)/8, f(t*) = 3.7606 (f(−1) = 5 and f((1 − √17)/8) = 5.40).
fn optimum() -> ([f64; 3], f64) {
    let t = (1.0 + 17f64.sqrt()) / 8.0;
    let x = [t, t * t, 3.0 - t - t * t];
    let f = (t - 1.0).powi(2) + (t * t - 2.0).powi(2) + (t + t * t).powi(2);
    (x, f)
}

#[test]
fn dependent_equality_rows_converge_to_the_optimum_of_the_independent_ones() {
    let (x_star, f_star) = optimum();
    assert!((f_star - 3.7606).abs() < 1e-4, "f* = {f_star}");
    for third in [Third::Copy(0.0), Third::Product] {
        let nlp = Dependent(third);
        assert_derivatives(&nlp, &[0.4, 0.7, 1.3], &[0.3, -0.6, 0.8]);
        for settings in every_step_computation() {
            let which = (settings.space, settings.reduced_qp);
            let r = solve(&nlp, &[0.5, 0.5, 0.5], &settings);
            assert_eq!(
                r.status,
                SqpStatus::Converged,
                "{which:?}: {:?}",
                r.log.last()
            );
            assert!(r.violation <= 1e-6, "{which:?}: violation {}", r.violation);
            assert!(
                (r.objective - f_star).abs() < 1e-6,
                "{which:?}: f = {}",
                r.objective
            );
            for (x, e) in r.x.iter().zip(x_star) {
                assert!(
                    (x - e).abs() < 1e-4,
                    "{which:?}: {:?} against {x_star:?}",
                    r.x
                );
            }
            // At the optimum the rows are dependent: the reduced step's last basis dropped one.
            let dropped = usize::from(settings.space == StepSpace::Reduced);
            assert_eq!(
                r.dependent_rows.len(),
                dropped,
                "{which:?}: {:?}",
                r.dependent_rows
            );
            eprintln!("{which:?}: {} iterations", r.log.len());
        }
    }
}

#[test]
fn contradicting_dependent_rows_are_locally_infeasible() {
    // c₀ = 0 asks Σx = 3, c₁ = 0 asks Σx = 3.5: no point satisfies both.
    let nlp = Dependent(Third::Copy(1.0));
    for settings in every_step_computation() {
        let which = (settings.space, settings.reduced_qp);
        let r = solve(&nlp, &[0.5, 0.5, 0.5], &settings);
        assert_ne!(r.status, SqpStatus::Converged, "{which:?}");
        assert!(r.violation > 0.1, "{which:?}: violation {}", r.violation);
        eprintln!("{which:?}: {:?} after {} iterations", r.status, r.log.len());
    }
}
