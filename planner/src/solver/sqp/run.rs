//! The SQP iteration: measure the point, solve the QP, test convergence and local
//! infeasibility, update the penalty, search along the step, update the model.

use std::time::Instant;

use super::full_space::FullSpaceQp;
use super::line_search::{LineSearch, Trial};
use super::reduced_space::ReducedSpaceQp;
use super::{
    evaluate, inf_norm, infeasibility_l1, lagrangian_gradient, stalled, violation, Bounds,
    Globalization, IterationLog, Point, QpStatus, SqpResult, SqpSettings, SqpStatus, Step,
    StepModel, StepSpace, STALL_FLOOR,
};
use crate::solver::nlp::Nlp;

/// The state of one solve between iterations.
struct Run<'a> {
    nlp: &'a dyn Nlp,
    settings: &'a SqpSettings,
    bounds: Bounds,
    x: Vec<f64>,
    /// Multipliers of g and of the bounds, from the last accepted step's QP.
    w: Vec<f64>,
    bound_z: Vec<f64>,
    have_multipliers: bool,
    p: Point,
    search: LineSearch,
    model: Box<dyn StepModel>,
    log: Vec<IterationLog>,
    /// The Jacobian values' storage of the point before the current one, which the next
    /// accepted point's Jacobian is written into.
    spare: Vec<f64>,
}

/// The point's first-order measures: violation (∞-norm) and relative optimality.
struct Measures {
    violation: f64,
    optimality: f64,
}

/// Solves `nlp` from `x0` (clamped into its bounds); `best` receives the feasible iterate of
/// least objective seen.
pub(super) fn solve_scaled(
    nlp: &dyn Nlp,
    x0: &[f64],
    settings: &SqpSettings,
    best: &mut Option<SqpResult>,
) -> SqpResult {
    let mut run = Run::new(nlp, x0, settings);
    let mut t0 = Instant::now();
    let stall_floor = STALL_FLOOR * settings.tol_feasibility;
    for iteration in 0..settings.max_iterations {
        if let Some(status) = run.iterate(iteration, t0, best) {
            return run.finish(status);
        }
        let history = run.log.iter().map(|l| l.violation);
        if stalled(history, settings.stall_window, stall_floor) {
            return run.finish(SqpStatus::Stalled);
        }
        t0 = Instant::now();
    }
    let m = run.measures(&run.w, &run.bound_z);
    run.finish_with(SqpStatus::IterationLimit, m)
}

impl<'a> Run<'a> {
    fn new(nlp: &'a dyn Nlp, x0: &[f64], settings: &'a SqpSettings) -> Self {
        let n = nlp.n();
        let bounds = nlp.bounds();
        let x: Vec<f64> = (0..n)
            .map(|j| x0[j].clamp(bounds.0[j], bounds.1[j]))
            .collect();
        let p = evaluate(nlp, &x);
        let model: Box<dyn StepModel> = match settings.space {
            StepSpace::Full => Box::new(FullSpaceQp::new(
                nlp,
                &p,
                settings.quasi_newton,
                settings.proximal,
                settings.max_proximal,
            )),
            StepSpace::Reduced => Box::new(ReducedSpaceQp::new(
                nlp,
                settings.quasi_newton,
                settings.proximal,
                settings.reduced_qp,
            )),
        };
        Run {
            nlp,
            settings,
            bounds,
            x,
            w: vec![0.0; nlp.n_eq() + nlp.n_ineq()],
            bound_z: vec![0.0; n],
            have_multipliers: false,
            p,
            search: LineSearch::new(settings),
            model,
            log: Vec::new(),
            spare: Vec::new(),
        }
    }

    /// Violation and optimality at the current point with multipliers (w, bound_z).
    fn measures(&self, w: &[f64], bound_z: &[f64]) -> Measures {
        let grad_l = lagrangian_gradient(&self.p, w, bound_z);
        Measures {
            violation: violation(self.nlp, &self.p.g),
            optimality: inf_norm(&grad_l) / inf_norm(&self.p.grad).max(1.0),
        }
    }

    /// One iteration; the status when the solve ends here.
    fn iterate(
        &mut self,
        iteration: usize,
        t0: Instant,
        best: &mut Option<SqpResult>,
    ) -> Option<SqpStatus> {
        let tol = self.settings.tol_feasibility;
        let m = self.measures(&self.w, &self.bound_z);
        self.keep_if_best(&m, best);
        let entry = IterationLog {
            iteration,
            objective: self.p.f,
            violation: m.violation,
            optimality: m.optimality,
            step: 0.0,
            eval_time: t0.elapsed().as_secs_f64(),
            qp_time: 0.0,
        };
        if self.have_multipliers
            && m.violation <= tol
            && m.optimality <= self.settings.tol_optimality
        {
            self.push_log(entry);
            return Some(SqpStatus::Converged);
        }
        let tq = Instant::now();
        let elastic = (10.0 * self.search.penalty()).clamp(1e3, 1e5);
        let mut qp = self
            .model
            .step(self.nlp, &self.x, &self.p, &self.w, &self.bounds, elastic);
        let entry = IterationLog {
            qp_time: tq.elapsed().as_secs_f64(),
            ..entry
        };
        if let Some(status) = self.qp_verdict(&qp, &m, entry) {
            return Some(status);
        }
        let reduction = self.linear_reduction(&qp);
        if m.violation > tol && !qp.restricted && reduction <= 1e-8 * (1.0 + self.infeasibility()) {
            // A stationary point of the infeasibility: what "locally infeasible" means for the
            // elastic QP ("no step" allows for the interior-point QP's accuracy, 1e-8 relative).
            self.w = std::mem::take(&mut qp.w);
            self.push_log(entry);
            return Some(SqpStatus::LocallyInfeasible);
        }
        self.search
            .update_penalty(self.nlp, &self.p, &qp, reduction);
        let accepted = self.line_search(&mut qp);
        let alpha = accepted
            .as_ref()
            .map_or(self.search.last_alpha(), |t| t.alpha);
        self.push_log(IterationLog {
            step: alpha,
            eval_time: t0.elapsed().as_secs_f64() - entry.qp_time,
            ..entry
        });
        match accepted {
            Some(trial) => {
                self.accept(trial, qp);
                None
            }
            None => Some(SqpStatus::NumericalFailure),
        }
    }

    /// Records the point as the best feasible one so far when it is.
    fn keep_if_best(&self, m: &Measures, best: &mut Option<SqpResult>) {
        let feasible = m.violation <= self.settings.tol_feasibility;
        if feasible && best.as_ref().is_none_or(|b| self.p.f < b.objective) {
            *best = Some(SqpResult {
                status: SqpStatus::IterationLimit,
                x: self.x.clone(),
                multipliers: self.w.clone(),
                objective: self.p.f,
                violation: m.violation,
                optimality: m.optimality,
                log: Vec::new(),
                dependent_rows: Vec::new(),
            });
        }
    }

    /// Ends the solve on a failed QP, or when the QP's multipliers show the point optimal
    /// (or its step negligible) at a feasible point.
    fn qp_verdict(&mut self, qp: &Step, m: &Measures, entry: IterationLog) -> Option<SqpStatus> {
        let failed = match qp.status {
            QpStatus::Solved | QpStatus::AlmostSolved => None,
            QpStatus::Infeasible => Some(SqpStatus::LocallyInfeasible),
            QpStatus::Stalled | QpStatus::Failed => Some(SqpStatus::NumericalFailure),
        };
        if failed.is_some() {
            self.push_log(entry);
            return failed;
        }
        let new = self.measures(&qp.w, &qp.bound_z);
        let step_small = inf_norm(&qp.d) <= 1e-12 * (1.0 + inf_norm(&self.x));
        let optimal = new.optimality <= self.settings.tol_optimality || step_small;
        if m.violation <= self.settings.tol_feasibility && optimal {
            self.w = qp.w.clone();
            self.push_log(IterationLog {
                optimality: new.optimality,
                ..entry
            });
            return Some(SqpStatus::Converged);
        }
        None
    }

    fn infeasibility(&self) -> f64 {
        infeasibility_l1(self.nlp, &self.p.g)
    }

    /// The model's decrease of the ℓ1 violation along the step: the current violation less
    /// what the linearization leaves (non-zero when the elastic variables are used).
    fn linear_reduction(&self, qp: &Step) -> f64 {
        let mut linear = self.p.g.clone();
        for (i, j, v) in self.p.jac.triplets() {
            linear[i] += v * qp.d[j];
        }
        (self.infeasibility() - infeasibility_l1(self.nlp, &linear)).max(0.0)
    }

    /// The full step (or the model's evaluation of it), its second-order correction, then
    /// backtracking; the accepted trial with its derivatives.
    fn line_search(&mut self, qp: &mut Step) -> Option<Trial> {
        let (nlp, bounds) = (self.nlp, &self.bounds);
        let trial = self
            .search
            .search(nlp, &self.x, &self.p, qp, bounds, &*self.model)?;
        Some(trial.with_derivatives(nlp, std::mem::take(&mut self.spare)))
    }

    /// Moves to the accepted trial and updates the model and the filter.
    fn accept(&mut self, trial: Trial, qp: Step) {
        let point = trial.point.expect("derivatives evaluated");
        if self.settings.globalization == Globalization::Filter {
            self.search.extend_filter(&point, trial.alpha);
        }
        self.model
            .accepted(&self.x, &trial.x, &self.p, &point, &qp, trial.alpha);
        self.x = trial.x;
        self.spare = std::mem::replace(&mut self.p, point).jac.into_values();
        self.w = qp.w;
        self.bound_z = qp.bound_z;
        self.have_multipliers = true;
    }

    /// Appends a line to the log and emits it as a `tracing` event (target `gaitlab::sqp`), its
    /// objective in the problem's own units (the solver works on `objective_scale · f`).
    fn push_log(&mut self, l: IterationLog) {
        tracing::info!(
            target: "gaitlab::sqp",
            iteration = l.iteration,
            objective = l.objective / self.settings.objective_scale,
            violation = l.violation,
            optimality = l.optimality,
            step = l.step,
            eval_s = l.eval_time,
            qp_s = l.qp_time,
        );
        self.log.push(l);
    }

    fn finish(self, status: SqpStatus) -> SqpResult {
        let last = self.log.last().expect("a line per iteration");
        let m = Measures {
            violation: last.violation,
            optimality: last.optimality,
        };
        self.finish_with(status, m)
    }

    fn finish_with(self, status: SqpStatus, m: Measures) -> SqpResult {
        SqpResult {
            status,
            x: self.x,
            multipliers: self.w,
            objective: self.p.f,
            violation: m.violation,
            optimality: m.optimality,
            dependent_rows: self.model.dependent_rows(),
            log: self.log,
        }
    }
}
