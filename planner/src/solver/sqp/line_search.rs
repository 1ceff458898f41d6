//! Step acceptance: Armijo backtracking on the ℓ1 merit function
//! φ(x) = f + ν (‖g_E‖₁ + ‖min(g_I, 0)‖₁), ν ≥ 1.1 ‖w‖∞, or the filter of Wächter and Biegler,
//! with a second-order correction of a rejected full step.

use super::{
    evaluate_values, inf_norm, infeasibility_l1, within, Bounds, Globalization, Point, SqpSettings,
    Step, StepModel, Values,
};
use crate::solver::nlp::Nlp;

/// Margin of the filter entries and the sufficient-decrease tests.
const FILTER_GAMMA: f64 = 1e-5;

/// The current point's data for the filter tests of one line search.
struct FilterStep {
    theta: f64,
    f: f64,
    /// ∇fᵀd.
    gd: f64,
    alpha: f64,
}

impl FilterStep {
    /// Switching condition: the model promises enough objective decrease for the infeasibility.
    fn f_type(&self) -> bool {
        self.gd < 0.0 && self.alpha * (-self.gd) > self.theta.powf(1.1)
    }

    fn accepts(
        &self,
        filter: &[(f64, f64)],
        theta_t: f64,
        f_t: f64,
        theta_max: f64,
        armijo: f64,
    ) -> bool {
        if !(theta_t <= theta_max && f_t.is_finite()) {
            return false;
        }
        if filter.iter().any(|&(tj, fj)| theta_t >= tj && f_t >= fj) {
            return false;
        }
        if self.f_type() {
            f_t <= self.f + armijo * self.alpha * self.gd
        } else {
            theta_t <= (1.0 - FILTER_GAMMA) * self.theta
                || f_t <= self.f - FILTER_GAMMA * self.theta
        }
    }
}

/// An accepted trial point: x, its values, and (once evaluated) its derivatives.
pub(super) struct Trial {
    pub x: Vec<f64>,
    pub values: Option<Values>,
    pub point: Option<Point>,
    pub alpha: f64,
}

impl Trial {
    /// The trial with its derivatives, the Jacobian's values written into `storage`.
    pub fn with_derivatives(mut self, nlp: &dyn Nlp, storage: Vec<f64>) -> Trial {
        let values = self.values.take().expect("the trial's values");
        self.point = Some(values.with_derivatives(nlp, &self.x, storage));
        self
    }
}

/// The globalization's state across iterations, and the current iteration's test data.
pub(super) struct LineSearch {
    globalization: Globalization,
    armijo: f64,
    min_step: f64,
    nonmonotone: usize,
    /// ℓ1 penalty ν.
    nu: f64,
    /// (f, ‖violation‖₁) of the last `nonmonotone` iterates.
    history: Vec<(f64, f64)>,
    filter: Vec<(f64, f64)>,
    theta_max: Option<f64>,
    /// This iteration: reference merit, directional derivative of the merit, ‖violation‖₁,
    /// f and ∇fᵀd at the current point; the last step length tried.
    phi0: f64,
    slope: f64,
    theta: f64,
    f: f64,
    gd: f64,
    alpha: f64,
}

impl LineSearch {
    pub fn new(settings: &SqpSettings) -> Self {
        LineSearch {
            globalization: settings.globalization,
            armijo: settings.armijo,
            min_step: settings.min_step,
            nonmonotone: settings.nonmonotone.max(1),
            nu: 1.0,
            history: Vec::new(),
            filter: Vec::new(),
            theta_max: None,
            phi0: 0.0,
            slope: 0.0,
            theta: 0.0,
            f: 0.0,
            gd: 0.0,
            alpha: 1.0,
        }
    }

    pub fn penalty(&self) -> f64 {
        self.nu
    }

    /// The last step length tried (the smallest, when the search failed).
    pub fn last_alpha(&self) -> f64 {
        self.alpha
    }

    /// The penalty for this step: at least what descent needs (Nocedal & Wright 18.36,
    /// ρ = 0.1) and what exactness needs near a solution (ν > ‖w‖∞); then this iteration's
    /// reference values. `reduction` is the model's decrease of the ℓ1 violation.
    pub fn update_penalty(&mut self, nlp: &dyn Nlp, p: &Point, qp: &Step, reduction: f64) {
        let gd: f64 = p.grad.iter().zip(&qp.d).map(|(g, d)| g * d).sum();
        if reduction > 0.0 {
            let need = (gd + 0.5 * qp.curvature) / (0.9 * reduction);
            self.nu = self.nu.max(need);
        }
        self.nu = self.nu.max(1.1 * inf_norm(&qp.w));
        let theta = infeasibility_l1(nlp, &p.g);
        self.history.push((p.f, theta));
        if self.history.len() > self.nonmonotone {
            self.history.remove(0);
        }
        let nu = self.nu;
        self.phi0 = self
            .history
            .iter()
            .map(|&(f, inf)| f + nu * inf)
            .fold(f64::NEG_INFINITY, f64::max);
        self.slope = gd - nu * reduction;
        self.gd = gd;
        self.theta = theta;
        self.f = p.f;
        self.theta_max.get_or_insert(1e4 * theta.max(1.0));
    }

    fn filter_step(&self, alpha: f64) -> FilterStep {
        FilterStep {
            theta: self.theta,
            f: self.f,
            gd: self.gd,
            alpha,
        }
    }

    /// Whether the trial values `pt` at step length `alpha` are acceptable.
    fn accepts(&self, nlp: &dyn Nlp, pt: &Values, alpha: f64) -> bool {
        match self.globalization {
            Globalization::Merit => {
                let merit = pt.f + self.nu * infeasibility_l1(nlp, &pt.g);
                merit <= self.phi0 + self.armijo * alpha * self.slope.min(0.0)
            }
            Globalization::Filter => self.filter_step(alpha).accepts(
                &self.filter,
                infeasibility_l1(nlp, &pt.g),
                pt.f,
                self.theta_max.unwrap_or(f64::INFINITY),
                self.armijo,
            ),
        }
    }

    /// The full step x + d, else its second-order correction, else backtracking by halves
    /// down to the smallest step; `None` when no step is accepted.
    pub fn search(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        p: &Point,
        qp: &mut Step,
        bounds: &Bounds,
        model: &dyn StepModel,
    ) -> Option<Trial> {
        self.alpha = 1.0;
        let (full, full_point, correction) = match qp.full_trial.take() {
            Some(t) => (t.x, t.values, Some(t.correction)),
            None => {
                let full = within(x.iter().zip(&qp.d).map(|(xi, di)| xi + di), bounds);
                let values = evaluate_values(nlp, &full);
                (full, values, None)
            }
        };
        if self.accepts(nlp, &full_point, 1.0) {
            return Some(self.trial(full, full_point));
        }
        let correction = correction.unwrap_or_else(|| model.correction(nlp, p, &full_point.g));
        if let Some(dc) = correction {
            let x_c = within(full.iter().zip(&dc).map(|(a, b)| a + b), bounds);
            let pt = evaluate_values(nlp, &x_c);
            if self.accepts(nlp, &pt, 1.0) {
                return Some(self.trial(x_c, pt));
            }
        }
        self.alpha = 0.5;
        loop {
            let alpha = self.alpha;
            let x_t = within(x.iter().zip(&qp.d).map(|(xi, di)| xi + alpha * di), bounds);
            let pt = evaluate_values(nlp, &x_t);
            if self.accepts(nlp, &pt, alpha) {
                return Some(self.trial(x_t, pt));
            }
            self.alpha *= 0.5;
            if self.alpha < self.min_step {
                return None;
            }
        }
    }

    fn trial(&self, x: Vec<f64>, values: Values) -> Trial {
        Trial {
            x,
            values: Some(values),
            point: None,
            alpha: self.alpha,
        }
    }

    /// After a filter step is accepted: the current point enters the filter unless the step
    /// was an f-type step with sufficient objective decrease to `new`.
    pub fn extend_filter(&mut self, new: &Point, alpha: f64) {
        let step = self.filter_step(alpha);
        if !step.f_type() || new.f > self.f + self.armijo * alpha * self.gd {
            self.filter.push((
                (1.0 - FILTER_GAMMA) * self.theta,
                self.f - FILTER_GAMMA * self.theta,
            ));
        }
    }
}
