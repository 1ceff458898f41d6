//! The problem in scaled variables and objective: what the SQP iterates on when
//! [`super::SqpSettings::objective_scale`] or [`super::SqpSettings::scale_variables`] is set.

use std::sync::Arc;

use crate::solver::nlp::{HessianBlock, Jacobian, Nlp};

/// `nlp` seen through scaled variables x = D x̃ (D = `columns`) with its objective multiplied
/// by `objective`.
pub(super) struct Scaled<'a> {
    pub nlp: &'a dyn Nlp,
    pub objective: f64,
    pub columns: Vec<f64>,
}

impl Scaled<'_> {
    pub fn unscale(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.columns).map(|(v, d)| v * d).collect()
    }
}

impl Nlp for Scaled<'_> {
    fn n(&self) -> usize {
        self.nlp.n()
    }
    fn n_eq(&self) -> usize {
        self.nlp.n_eq()
    }
    fn n_ineq(&self) -> usize {
        self.nlp.n_ineq()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (lo, hi) = self.nlp.bounds();
        let div =
            |v: Vec<f64>| -> Vec<f64> { v.iter().zip(&self.columns).map(|(b, d)| b / d).collect() };
        (div(lo), div(hi))
    }
    fn objective(&self, x: &[f64]) -> f64 {
        self.objective * self.nlp.objective(&self.unscale(x))
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        self.nlp.gradient(&self.unscale(x), grad);
        for (g, d) in grad.iter_mut().zip(&self.columns) {
            *g *= self.objective * d;
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        self.nlp.constraints(&self.unscale(x), g)
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        self.nlp.jacobian_pattern()
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        self.nlp.jacobian_values(&self.unscale(x), values);
        for (v, &(_, j)) in values.iter_mut().zip(self.nlp.jacobian_pattern().iter()) {
            *v *= self.columns[j];
        }
    }
    fn hessian(&self, x: &[f64], sigma: f64, w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let start = blocks.len();
        self.nlp
            .hessian(&self.unscale(x), sigma * self.objective, w, blocks);
        for b in &mut blocks[start..] {
            for (a, &i) in b.indices.iter().enumerate() {
                for (c, &j) in b.indices.iter().enumerate() {
                    b.values[(a, c)] *= self.columns[i] * self.columns[j];
                }
            }
        }
    }
    fn quasi_newton_elements(&self) -> Vec<Option<usize>> {
        self.nlp.quasi_newton_elements()
    }
    fn quasi_newton_column(&self, j: usize) -> bool {
        self.nlp.quasi_newton_column(j)
    }
}

/// Column scales D that give every column of the constraint Jacobian at x₀ unit 2-norm, kept
/// within [1e-3, 1e3]; a column without entries keeps scale 1.
pub(super) fn column_scales(nlp: &dyn Nlp, x0: &[f64]) -> Vec<f64> {
    let mut norm = vec![0.0; nlp.n()];
    for (_, j, v) in Jacobian::at(nlp, x0).triplets() {
        norm[j] += v * v;
    }
    norm.iter()
        .map(|&s| {
            if s > 0.0 {
                (1.0 / s.sqrt()).clamp(1e-3, 1e3)
            } else {
                1.0
            }
        })
        .collect()
}
