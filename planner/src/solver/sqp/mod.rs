//! Sparse SQP with an ℓ1 merit (or filter) line search and a second-order correction; its QP
//! subproblems go to clarabel, or in the reduced space to [`crate::solver::dense_qp`].
//!
//! At x_k the QP is
//! min_d ½ dᵀ H d + ∇fᵀ d  s.t.  g_E + J_E d = 0,  g_I + J_I d ≥ 0,  lo ≤ x + d ≤ hi.
//! A [`StepModel`] solves it and keeps the second-order information between iterations: in
//! the full space of the variables (`full_space`), or in the null space of J_E (`reduced_space`,
//! d = p_y + Z p_z). Multipliers are w = [z_E; −z_I], so the Lagrangian is f + wᵀg (+ bound
//! terms). The step length comes from backtracking on
//! φ(x) = f + ν (‖g_E‖₁ + ‖min(g_I, 0)‖₁), ν ≥ 1.1 ‖w‖∞, or from the filter.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use serde::{Deserialize, Serialize};

use crate::solver::nlp::{Jacobian, Nlp};

mod full_space;
mod line_search;
mod reduced_space;
mod run;
mod scaled;

use run::solve_scaled;
use scaled::{column_scales, Scaled};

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
    /// The solve ends as [`SqpStatus::Stalled`] when the violation has not halved in this many
    /// iterations while above [`STALL_FLOOR`] × `tol_feasibility` ([`stalled`]); 0 never.
    pub stall_window: usize,
}

/// The violation, in feasibility tolerances, above which a solve that makes no progress on it
/// counts as stalled: far enough from feasible that the plateau is not a converging phase
/// whose violation hovers near the tolerance while the objective moves.
pub const STALL_FLOOR: f64 = 100.0;

/// Whether the violations `history` (one per iteration, oldest first) show a stall: the
/// smallest of the last `window` is above `floor` and above half the smallest before them.
/// A solve that halves its violation at least once every `window` iterations is never
/// stalled.
pub fn stalled<I>(history: I, window: usize, floor: f64) -> bool
where
    I: IntoIterator<Item = f64>,
    I::IntoIter: ExactSizeIterator + Clone,
{
    let history = history.into_iter();
    let n = history.len();
    if window == 0 || n <= window {
        return false;
    }
    let before = history
        .clone()
        .take(n - window)
        .fold(f64::INFINITY, f64::min);
    let recent = history.skip(n - window).fold(f64::INFINITY, f64::min);
    recent > floor && recent > 0.5 * before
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
            stall_window: 15,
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
    /// The dual active-set method of Goldfarb and Idnani ([`crate::solver::dense_qp`]): O(r²) per change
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

/// How a solve ended; serialized as the gait file's `planner.status` (`converged`,
/// `iteration_limit`, `locally_infeasible`, `numerical_failure`, `stalled`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SqpStatus {
    Converged,
    IterationLimit,
    /// The QP's linearized constraints had no solution while x was infeasible.
    LocallyInfeasible,
    /// The QP solver failed or no step decreased the merit function.
    NumericalFailure,
    /// The violation stopped falling far from feasibility ([`stalled`]): the most violated
    /// rows say where.
    Stalled,
}

impl SqpStatus {
    /// The name in the gait file and in `gaitlab plan`'s summary.
    pub fn as_str(self) -> &'static str {
        match self {
            SqpStatus::Converged => "converged",
            SqpStatus::IterationLimit => "iteration_limit",
            SqpStatus::LocallyInfeasible => "locally_infeasible",
            SqpStatus::NumericalFailure => "numerical_failure",
            SqpStatus::Stalled => "stalled",
        }
    }
}

impl std::fmt::Display for SqpStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How a QP subproblem ended, whichever method solved it: what the SQP decides on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the method's tolerances.
    Solved,
    /// Solved to reduced tolerances (an interior-point method near its accuracy limit).
    AlmostSolved,
    /// The linearized constraints have no solution.
    Infeasible,
    /// The method stopped without an answer (numerical error, no progress, iteration limit):
    /// a better conditioned QP (a larger proximal term) may succeed.
    Stalled,
    /// Any other failure (e.g. an unbounded QP).
    Failed,
}

impl QpStatus {
    /// Whether the step can be used.
    pub fn solved(self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::AlmostSolved)
    }
}

impl From<SolverStatus> for QpStatus {
    fn from(s: SolverStatus) -> QpStatus {
        match s {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::NumericalError
            | SolverStatus::InsufficientProgress
            | SolverStatus::MaxIterations => QpStatus::Stalled,
            _ => QpStatus::Failed,
        }
    }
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
    /// The equality rows the reduced step's last basis did not carry: within its dependence
    /// tolerance of the other rows' span, so the QP held them (docs/decisions/057). Empty when
    /// the rows were independent, and in the full space.
    pub dependent_rows: Vec<usize>,
}

struct Point {
    f: f64,
    grad: Vec<f64>,
    g: Vec<f64>,
    jac: Jacobian,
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
    status: QpStatus,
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
    fn failed(n: usize, m: usize, status: QpStatus) -> Step {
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
    /// The equality rows the model's last step did not treat as independent.
    fn dependent_rows(&self) -> Vec<usize> {
        Vec::new()
    }
}

fn evaluate(nlp: &dyn Nlp, x: &[f64]) -> Point {
    evaluate_values(nlp, x).with_derivatives(nlp, x, Vec::new())
}

/// The objective and the constraints at a line-search trial; the derivatives follow only for
/// the trial that is accepted.
struct Values {
    f: f64,
    g: Vec<f64>,
}

impl Values {
    /// The point with its gradient and Jacobian, the Jacobian's values written into `storage`.
    fn with_derivatives(self, nlp: &dyn Nlp, x: &[f64], storage: Vec<f64>) -> Point {
        let mut grad = vec![0.0; nlp.n()];
        nlp.gradient(x, &mut grad);
        Point {
            f: self.f,
            grad,
            g: self.g,
            jac: Jacobian::at_into(nlp, x, storage),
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
    for (i, j, v) in p.jac.triplets() {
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
    for (i, j, v) in p.jac.triplets() {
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
    QpStatus::from(qp.solution.status)
        .solved()
        .then(|| qp.solution.x.clone())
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
                dependent_rows: r.dependent_rows,
                ..b
            };
        }
    }
    r
}
