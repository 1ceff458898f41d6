//! Helpers of the SQP tests' small problems.

use gaitlab_planner::solver::check::check_derivatives;
use gaitlab_planner::solver::nlp::Nlp;
use gaitlab_planner::solver::sqp::{ReducedQpMethod, SqpSettings, StepSpace};
use std::sync::Arc;

/// A small problem's Jacobian pattern from its triplets (at a point where none vanish).
pub fn pattern_of(triplets: &[(usize, usize, f64)]) -> Arc<[(usize, usize)]> {
    triplets.iter().map(|&(i, j, _)| (i, j)).collect()
}

/// The values of the triplets, in their order, into `values`.
pub fn values_into(triplets: &[(usize, usize, f64)], values: &mut [f64]) {
    assert_eq!(triplets.len(), values.len());
    for (v, t) in values.iter_mut().zip(triplets) {
        *v = t.2;
    }
}

/// Asserts the derivatives of `nlp` at (x, w) non-zero and equal to central differences.
pub fn assert_derivatives(nlp: &dyn Nlp, x: &[f64], w: &[f64]) {
    // h = 1e-6 on O(1)–O(100) functions: truncation ~1e-10, rounding ~1e-8; tolerance 1e-6.
    let c = check_derivatives(nlp, x, w, 1e-6);
    assert!(c.jacobian_max > 0.1 && c.hessian_max > 0.1, "{c:?}");
    assert!(
        c.gradient_error < 1e-6 && c.jacobian_error < 1e-6 && c.hessian_error < 1e-6,
        "{c:?}"
    );
}

/// Every step computation (the full space; the reduced space with either QP solver), with the
/// default settings otherwise.
pub fn every_step_computation() -> [SqpSettings; 3] {
    [
        (StepSpace::Full, ReducedQpMethod::ActiveSet),
        (StepSpace::Reduced, ReducedQpMethod::ActiveSet),
        (StepSpace::Reduced, ReducedQpMethod::InteriorPoint),
    ]
    .map(|(space, reduced_qp)| SqpSettings {
        space,
        reduced_qp,
        ..SqpSettings::default()
    })
}
