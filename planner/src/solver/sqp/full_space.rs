//! The full-space QP step: the exact Lagrangian Hessian with every dense block convexified
//! (negative eigenvalues set to 0), partitioned damped BFGS for the rows the problem leaves to
//! quasi-Newton, and an adaptive proximal term, solved by clarabel's interior point.
//!
//! For clarabel the QP is A d + s = b with s in the zero cone (equalities) and the non-negative
//! cone (A = [J_E; −J_I; I; −I], b = [−g_E; g_I; hi − x; x − lo], finite bounds only); its
//! multipliers z satisfy H d + ∇f + Aᵀz = 0, so w = [z_E; −z_I].

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT, ZeroConeT,
};

use super::{Bounds, Point, QpStatus, Step, StepModel};
use crate::solver::bfgs::{clip_eigenvalues, PartitionedBfgs};
use crate::solver::nlp::{HessianBlock, Nlp};

/// The full-space model's state across iterations.
pub(super) struct FullSpaceQp {
    elements: Vec<Option<usize>>,
    bfgs: PartitionedBfgs,
    blocks: Vec<HessianBlock>,
    proximal: f64,
    min_proximal: f64,
    max_proximal: f64,
}

impl FullSpaceQp {
    pub(super) fn new(
        nlp: &dyn Nlp,
        p: &Point,
        quasi_newton: bool,
        proximal: f64,
        max_proximal: f64,
    ) -> Self {
        let elements = if quasi_newton {
            nlp.quasi_newton_elements()
        } else {
            vec![None; nlp.n_eq() + nlp.n_ineq()]
        };
        let bfgs = PartitionedBfgs::new(&elements, &p.jac, |j| nlp.quasi_newton_column(j));
        FullSpaceQp {
            elements,
            bfgs,
            blocks: Vec::new(),
            proximal,
            min_proximal: proximal,
            max_proximal,
        }
    }
}

impl StepModel for FullSpaceQp {
    fn step(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        p: &Point,
        w: &[f64],
        bounds: &Bounds,
        elastic: f64,
    ) -> Step {
        self.blocks.clear();
        nlp.hessian(x, 1.0, w, &mut self.blocks);
        self.bfgs.blocks(&mut self.blocks);
        loop {
            let hessian = convexified_hessian(nlp.n(), &self.blocks, self.proximal);
            let mut step = solve_qp(nlp, x, p, &hessian, bounds, elastic);
            if step.status == QpStatus::Stalled && self.proximal < self.max_proximal {
                self.proximal = (self.proximal * 100.0).min(self.max_proximal);
                continue;
            }
            step.curvature = quadratic_form(&hessian, &step.d);
            return step;
        }
    }

    fn accepted(
        &mut self,
        x: &[f64],
        x_new: &[f64],
        p: &Point,
        p_new: &Point,
        step: &Step,
        alpha: f64,
    ) {
        if alpha == 1.0 {
            self.proximal = (self.proximal / 10.0).max(self.min_proximal);
        }
        if !self.bfgs.is_empty() {
            let s: Vec<f64> = x_new.iter().zip(x).map(|(a, b)| a - b).collect();
            self.bfgs
                .update(&s, &step.w, &p.jac, &p_new.jac, &self.elements);
        }
    }
}

/// Upper triangle of Σ convexified blocks + proximal·I, as triplets.
fn convexified_hessian(n: usize, blocks: &[HessianBlock], proximal: f64) -> CscMatrix<f64> {
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for b in blocks {
        let psd = clip_eigenvalues(b.values.clone(), |_| 0.0);
        for (a, &r) in b.indices.iter().enumerate() {
            for (c, &s) in b.indices.iter().enumerate() {
                if r <= s && psd[(a, c)] != 0.0 {
                    rows.push(r);
                    cols.push(s);
                    vals.push(psd[(a, c)]);
                }
            }
        }
    }
    for i in 0..n {
        rows.push(i);
        cols.push(i);
        vals.push(proximal);
    }
    CscMatrix::new_from_triplets(n, n, rows, cols, vals)
}

/// dᵀ H d for H stored as its upper triangle.
fn quadratic_form(h: &CscMatrix<f64>, d: &[f64]) -> f64 {
    let mut sum = 0.0;
    for j in 0..h.n {
        for k in h.colptr[j]..h.colptr[j + 1] {
            let i = h.rowval[k];
            let v = h.nzval[k] * d[i] * d[j];
            sum += if i == j { v } else { 2.0 * v };
        }
    }
    sum
}

/// A bound row of the QP: (row, variable, sign of the variable in the row).
type BoundRow = (usize, usize, f64);

/// The QP's constraint rows in clarabel's form A [d; t] + s = b: the equalities (zero cone),
/// then (nonnegative cone) g_I + J_I d + t ≥ 0, t ≥ 0 and the finite bounds of x + d; the
/// bound rows as (row, variable, sign) for their multipliers.
fn elastic_constraints(
    nlp: &dyn Nlp,
    x: &[f64],
    p: &Point,
    bounds: &Bounds,
) -> (CscMatrix<f64>, Vec<f64>, Vec<BoundRow>) {
    let (n, ne, ni) = (nlp.n(), nlp.n_eq(), nlp.n_ineq());
    let (lo, hi) = bounds;
    let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::with_capacity(ne + 2 * ni + 2 * n);
    for (i, j, v) in p.jac.triplets() {
        ar.push(i);
        ac.push(j);
        av.push(if i < ne { v } else { -v });
    }
    b.extend(p.g[..ne].iter().map(|v| -v));
    b.extend_from_slice(&p.g[ne..]);
    for k in 0..ni {
        ar.push(ne + k);
        ac.push(n + k);
        av.push(-1.0);
    }
    let mut row = ne + ni;
    for k in 0..ni {
        ar.push(row);
        ac.push(n + k);
        av.push(-1.0);
        b.push(0.0);
        row += 1;
    }
    let mut bound_rows = Vec::new();
    for j in 0..n {
        if hi[j].is_finite() {
            ar.push(row);
            ac.push(j);
            av.push(1.0);
            b.push(hi[j] - x[j]);
            bound_rows.push((row, j, 1.0));
            row += 1;
        }
        if lo[j].is_finite() {
            ar.push(row);
            ac.push(j);
            av.push(-1.0);
            b.push(x[j] - lo[j]);
            bound_rows.push((row, j, -1.0));
            row += 1;
        }
    }
    let a = CscMatrix::new_from_triplets(row, n + ni, ar, ac, av);
    (a, b, bound_rows)
}

/// The QP in elastic form for the inequality rows: `g_I + J_I d + t ≥ 0`, `t ≥ 0`, with
/// `elastic · Σ t` added to the objective (Sℓ1QP). Far from feasibility the linearized
/// inequalities can contradict each other (P1's seed: the transversal-strike rows against the
/// impact cones); the elastic form still returns the step that reduces their ℓ1 violation, which
/// is what the merit function measures. Equality rows stay hard.
fn solve_qp(
    nlp: &dyn Nlp,
    x: &[f64],
    p: &Point,
    hessian: &CscMatrix<f64>,
    bounds: &Bounds,
    elastic: f64,
) -> Step {
    let (n, ne, ni) = (nlp.n(), nlp.n_eq(), nlp.n_ineq());
    let (a, b, bound_rows) = elastic_constraints(nlp, x, p, bounds);
    let row = a.m;
    let cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(ne), NonnegativeConeT(row - ne)];
    let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for k in hessian.colptr[j]..hessian.colptr[j + 1] {
            pr.push(hessian.rowval[k]);
            pc.push(j);
            pv.push(hessian.nzval[k]);
        }
    }
    let hessian = CscMatrix::new_from_triplets(n + ni, n + ni, pr, pc, pv);
    let mut linear = p.grad.clone();
    linear.extend(std::iter::repeat_n(elastic, ni));
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 200,
        ..DefaultSettings::default()
    };
    let mut qp = match DefaultSolver::new(&hessian, &linear, &a, &b, &cones, settings) {
        Ok(s) => s,
        Err(_) => return Step::failed(n, ne + ni, QpStatus::Stalled),
    };
    qp.solve();
    let z = &qp.solution.z;
    let mut w = vec![0.0; ne + ni];
    w[..ne].copy_from_slice(&z[..ne]);
    for i in 0..ni {
        w[ne + i] = -z[ne + i];
    }
    let mut bound_z = vec![0.0; n];
    for &(r, j, sign) in &bound_rows {
        bound_z[j] += sign * z[r];
    }
    Step {
        d: qp.solution.x[..n].to_vec(),
        w,
        bound_z,
        curvature: 0.0,
        restricted: false,
        status: qp.solution.status.into(),
        full_trial: None,
    }
}
