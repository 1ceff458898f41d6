//! Sparse SQP with an ℓ1 merit (or filter) line search and a second-order correction; its QP
//! subproblems go to clarabel, or in the reduced space to [`crate::dense_qp`].
//!
//! At x_k the QP is
//! min_d ½ dᵀ H d + ∇fᵀ d  s.t.  g_E + J_E d = 0,  g_I + J_I d ≥ 0,  lo ≤ x + d ≤ hi.
//! A [`StepModel`] solves it and keeps the second-order information between iterations: in
//! the full space of the variables (`full_space`), or in the null space of J_E (`reduced_space`,
//! d = p_y + Z p_z). Multipliers are w = [z_E; −z_I], so the Lagrangian is f + wᵀg (+ bound
//! terms). The step length comes from backtracking on
//! φ(x) = f + ν (‖g_E‖₁ + ‖min(g_I, 0)‖₁), ν ≥ 1.1 ‖w‖∞, or from the filter.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};

use crate::nlp::{HessianBlock, Nlp};

mod full_space;
mod reduced_space;

use full_space::FullSpaceQp;
use reduced_space::ReducedSpaceQp;

/// Settings of the SQP.
#[derive(Clone, Debug)]
pub struct SqpSettings {
    pub max_iterations: usize,
    /// Constraint violation tolerance (∞-norm, problem units).
    pub tol_feasibility: f64,
    /// First-order optimality tolerance, relative: ‖∇L‖∞ / max(1, ‖∇f‖∞).
    pub tol_optimality: f64,
    /// Proximal term added to every diagonal entry of H: the smallest used, and the largest the
    /// solver raises it to when a QP fails (near-degenerate problems).
    pub proximal: f64,
    pub max_proximal: f64,
    /// Merit values compared against: the largest of the last `nonmonotone` iterates (1 is the
    /// classic monotone Armijo test; more lets full steps through near feasibility).
    pub nonmonotone: usize,
    /// How steps are accepted: an ℓ1 merit function or a filter.
    pub globalization: Globalization,
    /// Where the QP step is computed: in the full space of the variables or in the null space of
    /// the equality Jacobian.
    pub space: StepSpace,
    /// How the reduced space's dense QP is solved (ignored in the full space).
    pub reduced_qp: ReducedQpMethod,
    /// Approximate the curvature of the rows that [`Nlp::quasi_newton_elements`] names by
    /// partitioned damped BFGS; without it those rows contribute no curvature (Gauss–Newton-like).
    pub quasi_newton: bool,
    /// Armijo constant and the smallest step tried.
    pub armijo: f64,
    pub min_step: f64,
    /// The solver works on `objective_scale · f` (reported values are unscaled). The gait cost is
    /// O(1e4) in SI units while the constraint rows are O(1)–O(100); scaling it to O(10) keeps the
    /// multipliers, and with them the penalty and the elastic weights, in a range where the
    /// interior-point QP stays accurate.
    pub objective_scale: f64,
    /// Solve in variables scaled so that every column of the constraint Jacobian at x₀ has unit
    /// norm (the proximal term and the BFGS blocks then act on comparable quantities).
    pub scale_variables: bool,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            max_iterations: 200,
            tol_feasibility: 1e-6,
            tol_optimality: 1e-4,
            proximal: 1e-6,
            max_proximal: 1e2,
            nonmonotone: 1,
            quasi_newton: true,
            space: StepSpace::Full,
            reduced_qp: ReducedQpMethod::ActiveSet,
            globalization: Globalization::Merit,
            armijo: 1e-4,
            min_step: 1e-10,
            objective_scale: 1.0,
            scale_variables: false,
        }
    }
}

/// How the QP step is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepSpace {
    /// The QP over all variables: exact Hessian blocks convexified, partitioned BFGS for the
    /// quasi-Newton rows, an adaptive proximal term (module `full_space`).
    Full,
    /// Reduced (null-space) SQP: the step is d = p_y + Z p_z with p_y the minimum-norm
    /// solution of the linearized equalities and Z an orthonormal basis of null(J_E); p_z
    /// solves a dense QP with a damped BFGS approximation of the reduced Hessian ZᵀWZ
    /// (module `reduced_space`). For problems with few degrees of freedom beside many
    /// equalities, as collocation on the constraint manifold is (P1: 2372 − 2295 = 77).
    Reduced,
}

/// The solver of the reduced space's dense QP (r variables, every inequality and bound row).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReducedQpMethod {
    /// The dual active-set method of Goldfarb and Idnani ([`crate::dense_qp`]): O(r²) per change
    /// of the active set, all rows at once. When it fails (it needs a positive definite B and
    /// stops at a bound on the changes), the step falls back to clarabel.
    ActiveSet,
    /// clarabel's interior-point method, on the rows that can be active within the last step's
    /// length (the others added back when the solution violates them): O(m r²) per iteration.
    InteriorPoint,
}

/// Step acceptance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Globalization {
    /// Armijo backtracking on f + ν (‖g_E‖₁ + ‖min(g_I, 0)‖₁).
    Merit,
    /// The filter of Wächter and Biegler (IPOPT): a trial point is accepted when no earlier
    /// (infeasibility, objective) pair dominates it and it improves one of the two enough.
    Filter,
}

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

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SqpStatus {
    Converged,
    IterationLimit,
    /// The QP's linearized constraints had no solution while x was infeasible.
    LocallyInfeasible,
    /// The QP solver failed or no step decreased the merit function.
    NumericalFailure,
}

/// One line of the iteration log.
#[derive(Clone, Copy, Debug)]
pub struct IterationLog {
    pub iteration: usize,
    pub objective: f64,
    pub violation: f64,
    pub optimality: f64,
    /// Step length α taken after this line's evaluation (0 on the last line).
    pub step: f64,
    /// Seconds spent evaluating the problem (the line search included) and computing the step:
    /// the QP and, in the reduced space, the factorization and the basis.
    pub eval_time: f64,
    pub qp_time: f64,
}

/// The outcome, whatever the status: the solution when converged; otherwise the feasible iterate
/// of least objective, or the last accepted iterate when none was feasible.
#[derive(Clone, Debug)]
pub struct SqpResult {
    pub status: SqpStatus,
    pub x: Vec<f64>,
    /// Multipliers w = [z_E; −z_I] of g (Lagrangian f + wᵀ g).
    pub multipliers: Vec<f64>,
    pub objective: f64,
    pub violation: f64,
    pub optimality: f64,
    pub log: Vec<IterationLog>,
}

struct Point {
    f: f64,
    grad: Vec<f64>,
    g: Vec<f64>,
    jac: Vec<(usize, usize, f64)>,
}

/// Variable bounds (lower, upper; ±∞ where there is none).
type Bounds = (Vec<f64>, Vec<f64>);

/// A QP step and the multipliers the QP estimates.
struct Step {
    d: Vec<f64>,
    /// Multipliers of g (= [z_E; −z_I]) and of the variables' bounds (z_U − z_L per variable).
    w: Vec<f64>,
    bound_z: Vec<f64>,
    /// dᵀHd with the model's Hessian (for the penalty update).
    curvature: f64,
    /// Whether a trust region of the model limited the step (then a step that does not reduce
    /// the infeasibility does not show local infeasibility).
    restricted: bool,
    status: SolverStatus,
    /// The full step's trial, when the model evaluated it already (beside its multipliers).
    full_trial: Option<FullTrial>,
}

/// The full step's trial point x + d (within the bounds), its values, and the model's
/// second-order correction for them.
struct FullTrial {
    x: Vec<f64>,
    values: Values,
    correction: Option<Vec<f64>>,
}

impl Step {
    fn failed(n: usize, m: usize, status: SolverStatus) -> Step {
        Step {
            d: vec![0.0; n],
            w: vec![0.0; m],
            bound_z: vec![0.0; n],
            curvature: 0.0,
            restricted: false,
            status,
            full_trial: None,
        }
    }
}

/// What computes the SQP step and keeps the second-order model between iterations.
trait StepModel {
    /// The step at x (with the current multipliers w); `elastic` is the penalty of the elastic
    /// inequality variables.
    fn step(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        p: &Point,
        w: &[f64],
        bounds: &Bounds,
        elastic: f64,
    ) -> Step;
    /// The second-order correction after a rejected full step whose constraints are `g_trial`
    /// (see [`second_order_correction`]).
    fn correction(&self, nlp: &dyn Nlp, p: &Point, g_trial: &[f64]) -> Option<Vec<f64>> {
        second_order_correction(nlp, p, g_trial)
    }
    /// Updates the model after the line search accepted x_new = x + α d (+ a correction).
    fn accepted(
        &mut self,
        x: &[f64],
        x_new: &[f64],
        p: &Point,
        p_new: &Point,
        step: &Step,
        alpha: f64,
    );
}

fn evaluate(nlp: &dyn Nlp, x: &[f64]) -> Point {
    evaluate_values(nlp, x).with_derivatives(nlp, x)
}

/// The objective and the constraints at a line-search trial; the derivatives follow only for
/// the trial that is accepted.
struct Values {
    f: f64,
    g: Vec<f64>,
}

impl Values {
    fn with_derivatives(self, nlp: &dyn Nlp, x: &[f64]) -> Point {
        let mut grad = vec![0.0; nlp.n()];
        let mut jac = Vec::new();
        nlp.gradient(x, &mut grad);
        nlp.jacobian(x, &mut jac);
        Point {
            f: self.f,
            grad,
            g: self.g,
            jac,
        }
    }
}

/// The point `x` clamped into the bounds.
fn within(x: impl Iterator<Item = f64>, bounds: &Bounds) -> Vec<f64> {
    x.enumerate()
        .map(|(j, xi)| xi.clamp(bounds.0[j], bounds.1[j]))
        .collect()
}

fn evaluate_values(nlp: &dyn Nlp, x: &[f64]) -> Values {
    let mut g = vec![0.0; nlp.n_eq() + nlp.n_ineq()];
    nlp.constraints(x, &mut g);
    Values {
        f: nlp.objective(x),
        g,
    }
}

fn violation(nlp: &dyn Nlp, g: &[f64]) -> f64 {
    let ne = nlp.n_eq();
    g[..ne]
        .iter()
        .map(|v| v.abs())
        .chain(g[ne..].iter().map(|v| (-v).max(0.0)))
        .fold(0.0, f64::max)
}

fn infeasibility_l1(nlp: &dyn Nlp, g: &[f64]) -> f64 {
    let ne = nlp.n_eq();
    g[..ne].iter().map(|v| v.abs()).sum::<f64>()
        + g[ne..].iter().map(|v| (-v).max(0.0)).sum::<f64>()
}

/// ∇f + Jᵀ w + (bound multipliers): the gradient of the Lagrangian.
fn lagrangian_gradient(p: &Point, w: &[f64], bound_z: &[f64]) -> Vec<f64> {
    let mut r = p.grad.clone();
    for &(i, j, v) in &p.jac {
        r[j] += v * w[i];
    }
    for (ri, zi) in r.iter_mut().zip(bound_z) {
        *ri += zi;
    }
    r
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Second-order correction: the minimum-norm d_c with J_E(x) d_c = −g_E(x + d) and, for the
/// inequality rows that the full step violates, J_I(x) d_c ≥ −g_I(x + d), so that x + d + d_c
/// removes the second-order constraint error of a full step (against the Maratos effect of the
/// ℓ1 merit function and the filter alike). `None` if the projection fails.
fn second_order_correction(nlp: &dyn Nlp, p: &Point, g_trial: &[f64]) -> Option<Vec<f64>> {
    let (n, ne) = (nlp.n(), nlp.n_eq());
    let violated: Vec<usize> = (ne..g_trial.len()).filter(|&i| g_trial[i] < 0.0).collect();
    let mut row_of = vec![usize::MAX; g_trial.len()];
    for (k, &i) in violated.iter().enumerate() {
        row_of[i] = ne + k;
    }
    let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for &(i, j, v) in &p.jac {
        if i < ne {
            ar.push(i);
            ac.push(j);
            av.push(v);
        } else if row_of[i] != usize::MAX {
            // g_I + J_I d_c ≥ 0 as −J_I d_c + s = g_I, s ≥ 0.
            ar.push(row_of[i]);
            ac.push(j);
            av.push(-v);
        }
    }
    let a = CscMatrix::new_from_triplets(ne + violated.len(), n, ar, ac, av);
    let mut b: Vec<f64> = g_trial[..ne].iter().map(|v| -v).collect();
    b.extend(violated.iter().map(|&i| g_trial[i]));
    least_norm(&a, &b, &[ZeroConeT(ne), NonnegativeConeT(violated.len())])
}

/// The shortest d with A d + s = b, s in `cones` (clarabel); None when the QP fails.
fn least_norm(a: &CscMatrix<f64>, b: &[f64], cones: &[SupportedConeT<f64>]) -> Option<Vec<f64>> {
    let n = a.n;
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let identity = CscMatrix::identity(n);
    let mut qp = DefaultSolver::new(&identity, &vec![0.0; n], a, b, cones, settings).ok()?;
    qp.solve();
    matches!(
        qp.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| qp.solution.x.clone())
}

/// `nlp` seen through scaled variables x = D x̃ (D = `columns`) with its objective multiplied
/// by `objective`.
struct Scaled<'a> {
    nlp: &'a dyn Nlp,
    objective: f64,
    columns: Vec<f64>,
}

impl Scaled<'_> {
    fn unscale(&self, x: &[f64]) -> Vec<f64> {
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
    fn jacobian(&self, x: &[f64], triplets: &mut Vec<(usize, usize, f64)>) {
        self.nlp.jacobian(&self.unscale(x), triplets);
        for t in triplets.iter_mut() {
            t.2 *= self.columns[t.1];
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
fn column_scales(nlp: &dyn Nlp, x0: &[f64]) -> Vec<f64> {
    let mut t = Vec::new();
    nlp.jacobian(x0, &mut t);
    let mut norm = vec![0.0; nlp.n()];
    for &(_, j, v) in &t {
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

/// Solves `nlp` from `x0` (clamped into the bounds).
pub fn solve(nlp: &dyn Nlp, x0: &[f64], settings: &SqpSettings) -> SqpResult {
    rayon::scope(|_| solve_on_worker(nlp, x0, settings))
}

fn solve_on_worker(nlp: &dyn Nlp, x0: &[f64], settings: &SqpSettings) -> SqpResult {
    let scale = settings.objective_scale;
    if scale == 1.0 && !settings.scale_variables {
        return solve_keeping_best(nlp, x0, settings);
    }
    let columns = if settings.scale_variables {
        column_scales(nlp, x0)
    } else {
        vec![1.0; nlp.n()]
    };
    let scaled = Scaled {
        nlp,
        objective: scale,
        columns,
    };
    let x0s: Vec<f64> = x0.iter().zip(&scaled.columns).map(|(v, d)| v / d).collect();
    let mut r = solve_keeping_best(&scaled, &x0s, settings);
    r.x = scaled.unscale(&r.x);
    r.objective /= scale;
    r.multipliers.iter_mut().for_each(|w| *w /= scale);
    r.log.iter_mut().for_each(|l| l.objective /= scale);
    r
}

/// The solve, returning on failure the feasible iterate (violation within tolerance) of least
/// objective when there is one; otherwise the last accepted iterate.
fn solve_keeping_best(nlp: &dyn Nlp, x0: &[f64], settings: &SqpSettings) -> SqpResult {
    let mut best: Option<SqpResult> = None;
    let mut r = solve_scaled(nlp, x0, settings, &mut best);
    if let Some(b) = best {
        let last_feasible = r.violation <= settings.tol_feasibility;
        let better = !last_feasible || b.objective < r.objective;
        if r.status != SqpStatus::Converged && better {
            r = SqpResult {
                status: r.status,
                log: r.log,
                ..b
            };
        }
    }
    r
}

fn solve_scaled(
    nlp: &dyn Nlp,
    x0: &[f64],
    settings: &SqpSettings,
    best: &mut Option<SqpResult>,
) -> SqpResult {
    let n = nlp.n();
    let bounds = nlp.bounds();
    let mut x: Vec<f64> = (0..n)
        .map(|j| x0[j].clamp(bounds.0[j], bounds.1[j]))
        .collect();
    let mut w = vec![0.0; nlp.n_eq() + nlp.n_ineq()];
    let mut bound_z = vec![0.0; n];
    let mut nu: f64 = 1.0;
    let mut history: Vec<(f64, f64)> = Vec::new();
    let mut filter: Vec<(f64, f64)> = Vec::new();
    let mut theta_max: Option<f64> = None;
    let mut log = Vec::new();
    let mut t0 = Instant::now();
    let mut p = evaluate(nlp, &x);
    let mut have_multipliers = false;
    let mut model: Box<dyn StepModel> = match settings.space {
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
    for iteration in 0..settings.max_iterations {
        let viol = violation(nlp, &p.g);
        let grad_l = lagrangian_gradient(&p, &w, &bound_z);
        let optimality = inf_norm(&grad_l) / inf_norm(&p.grad).max(1.0);
        if viol <= settings.tol_feasibility && best.as_ref().is_none_or(|b| p.f < b.objective) {
            *best = Some(SqpResult {
                status: SqpStatus::IterationLimit,
                x: x.clone(),
                multipliers: w.clone(),
                objective: p.f,
                violation: viol,
                optimality,
                log: Vec::new(),
            });
        }
        let eval_time = t0.elapsed().as_secs_f64();
        let entry = IterationLog {
            iteration,
            objective: p.f,
            violation: viol,
            optimality,
            step: 0.0,
            eval_time,
            qp_time: 0.0,
        };
        if have_multipliers
            && viol <= settings.tol_feasibility
            && optimality <= settings.tol_optimality
        {
            log.push(entry);
            return finish(SqpStatus::Converged, x, w, &p, viol, optimality, log);
        }
        let tq = Instant::now();
        let mut qp = model.step(nlp, &x, &p, &w, &bounds, (10.0 * nu).clamp(1e3, 1e5));
        let qp_time = tq.elapsed().as_secs_f64();
        match qp.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                log.push(IterationLog { qp_time, ..entry });
                return finish(
                    SqpStatus::LocallyInfeasible,
                    x,
                    w,
                    &p,
                    viol,
                    optimality,
                    log,
                );
            }
            _ => {
                log.push(IterationLog { qp_time, ..entry });
                return finish(SqpStatus::NumericalFailure, x, w, &p, viol, optimality, log);
            }
        }
        // First-order measure with the new multipliers at the current point.
        let grad_new = lagrangian_gradient(&p, &qp.w, &qp.bound_z);
        let optimality_new = inf_norm(&grad_new) / inf_norm(&p.grad).max(1.0);
        let step_small = inf_norm(&qp.d) <= 1e-12 * (1.0 + inf_norm(&x));
        if viol <= settings.tol_feasibility
            && (optimality_new <= settings.tol_optimality || step_small)
        {
            log.push(IterationLog {
                qp_time,
                optimality: optimality_new,
                ..entry
            });
            return finish(SqpStatus::Converged, x, qp.w, &p, viol, optimality_new, log);
        }
        // Penalty: at least what descent needs (Nocedal & Wright 18.36, ρ = 0.1) and what
        // exactness needs near a solution (ν > ‖w‖∞).
        let infeasibility = infeasibility_l1(nlp, &p.g);
        // The ℓ1 violation the step leaves in the linearization (non-zero when the elastic
        // variables are used); the model's decrease of the violation is the difference.
        let mut linear = p.g.clone();
        for &(i, j, v) in &p.jac {
            linear[i] += v * qp.d[j];
        }
        let reduction = (infeasibility - infeasibility_l1(nlp, &linear)).max(0.0);
        // Infeasible, and no step reduces the linearized violation: a stationary point of the
        // infeasibility, which is what "locally infeasible" means for the elastic QP. "No step"
        // allows for the interior-point QP's accuracy (1e-8, relative).
        if viol > settings.tol_feasibility
            && !qp.restricted
            && reduction <= 1e-8 * (1.0 + infeasibility)
        {
            log.push(IterationLog { qp_time, ..entry });
            return finish(
                SqpStatus::LocallyInfeasible,
                x,
                qp.w,
                &p,
                viol,
                optimality,
                log,
            );
        }
        if reduction > 0.0 {
            let gd: f64 = p.grad.iter().zip(&qp.d).map(|(g, d)| g * d).sum();
            let need = (gd + 0.5 * qp.curvature) / (0.9 * reduction);
            nu = nu.max(need);
        }
        nu = nu.max(1.1 * inf_norm(&qp.w));
        let merit = |pt: &Values| pt.f + nu * infeasibility_l1(nlp, &pt.g);
        history.push((p.f, infeasibility_l1(nlp, &p.g)));
        if history.len() > settings.nonmonotone.max(1) {
            history.remove(0);
        }
        let phi0 = history
            .iter()
            .map(|&(f, inf)| f + nu * inf)
            .fold(f64::NEG_INFINITY, f64::max);
        let slope = p.grad.iter().zip(&qp.d).map(|(g, d)| g * d).sum::<f64>() - nu * reduction;
        let gd: f64 = p.grad.iter().zip(&qp.d).map(|(g, d)| g * d).sum();
        let theta = infeasibility_l1(nlp, &p.g);
        theta_max.get_or_insert(1e4 * theta.max(1.0));
        let accept = |pt: &Values, alpha: f64| -> bool {
            match settings.globalization {
                Globalization::Merit => {
                    merit(pt) <= phi0 + settings.armijo * alpha * slope.min(0.0)
                }
                Globalization::Filter => {
                    let step = FilterStep {
                        theta,
                        f: p.f,
                        gd,
                        alpha,
                    };
                    step.accepts(
                        &filter,
                        infeasibility_l1(nlp, &pt.g),
                        pt.f,
                        theta_max.unwrap_or(f64::INFINITY),
                        settings.armijo,
                    )
                }
            }
        };
        let mut alpha = 1.0;
        let (full, full_point, correction) = match qp.full_trial.take() {
            Some(t) => (t.x, t.values, Some(t.correction)),
            None => {
                let full = within(x.iter().zip(&qp.d).map(|(xi, di)| xi + di), &bounds);
                let values = evaluate_values(nlp, &full);
                (full, values, None)
            }
        };
        let mut corrected = None;
        if !accept(&full_point, 1.0) {
            let correction = correction.unwrap_or_else(|| model.correction(nlp, &p, &full_point.g));
            if let Some(dc) = correction {
                let trial = within(full.iter().zip(&dc).map(|(a, b)| a + b), &bounds);
                let pt = evaluate_values(nlp, &trial);
                if accept(&pt, 1.0) {
                    corrected = Some((trial, pt));
                }
            }
        } else {
            corrected = Some((full, full_point));
        }
        let accepted = if corrected.is_some() {
            corrected
        } else {
            alpha = 0.5;
            loop {
                let trial = within(x.iter().zip(&qp.d).map(|(xi, di)| xi + alpha * di), &bounds);
                let pt = evaluate_values(nlp, &trial);
                if accept(&pt, alpha) {
                    break Some((trial, pt));
                }
                alpha *= 0.5;
                if alpha < settings.min_step {
                    break None;
                }
            }
        };
        let accepted = accepted.map(|(trial, values)| {
            let point = values.with_derivatives(nlp, &trial);
            (trial, point)
        });
        // Evaluation time: everything in this iteration but the QP (line search included).
        let eval_time = t0.elapsed().as_secs_f64() - qp_time;
        log.push(IterationLog {
            step: alpha,
            qp_time,
            eval_time,
            ..entry
        });
        match accepted {
            Some((trial, pt)) => {
                if settings.globalization == Globalization::Filter {
                    let step = FilterStep {
                        theta,
                        f: p.f,
                        gd,
                        alpha,
                    };
                    if !step.f_type() || pt.f > p.f + settings.armijo * alpha * gd {
                        filter.push(((1.0 - FILTER_GAMMA) * theta, p.f - FILTER_GAMMA * theta));
                    }
                }
                model.accepted(&x, &trial, &p, &pt, &qp, alpha);
                x = trial;
                p = pt;
                w = qp.w;
                bound_z = qp.bound_z;
                have_multipliers = true;
            }
            None => return finish(SqpStatus::NumericalFailure, x, w, &p, viol, optimality, log),
        }
        t0 = Instant::now();
    }
    let viol = violation(nlp, &p.g);
    let optimality = inf_norm(&lagrangian_gradient(&p, &w, &bound_z)) / inf_norm(&p.grad).max(1.0);
    finish(SqpStatus::IterationLimit, x, w, &p, viol, optimality, log)
}

fn finish(
    status: SqpStatus,
    x: Vec<f64>,
    w: Vec<f64>,
    p: &Point,
    violation: f64,
    optimality: f64,
    log: Vec<IterationLog>,
) -> SqpResult {
    SqpResult {
        status,
        x,
        multipliers: w,
        objective: p.f,
        violation,
        optimality,
        log,
    }
}
