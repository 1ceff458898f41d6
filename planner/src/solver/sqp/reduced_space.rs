//! The reduced-space (null-space) QP step.
//!
//! At x the step is d = p_y + Z p_z. p_y is the minimum-norm solution of J_E p = −g_E and Z
//! (n × r, r = n − m_E) an orthonormal basis of null(J_E), both from one sparse LU of a square
//! block of J_E ([`crate::solver::coordinate_basis`]); where p_y would leave a variable's bounds it is
//! moved back onto them within null(J_E) ([`within_bounds`]). p_z solves the dense QP
//!
//! min ½ p_zᵀ B p_z + (Zᵀ∇f)ᵀ p_z + ρ Σ t
//! s.t. g_I + J_I p_y + J_I Z p_z + t ≥ 0,  lo − t ≤ x + p_y + Z p_z ≤ hi + t,  t ≥ 0,
//!
//! with B ≈ ZᵀWZ the reduced Hessian of the Lagrangian, by the dual active-set method of
//! [`crate::solver::dense_qp`] over every row (or clarabel's interior point on screened rows, also the
//! fallback). Every inequality and bound row is elastic where p_z = 0 violates it, since p_y
//! ignores the bounds and the rows may then contradict each other. The
//! multipliers of the inequalities and bounds come from the QP; those of the equalities are the
//! least-squares multipliers of ∇f + J_Iᵀw_I + z_bounds, so ∇L is exactly the part of the
//! gradient in null(J_E).
//!
//! B: when the problem gives its whole Hessian (no quasi-Newton rows), the exact reduced
//! Hessian with negative eigenvalues raised to a small positive floor; otherwise damped BFGS
//! (Powell) on the reduced Lagrangian gradient, started from the problem's exact part. Z moves
//! continuously: each iteration projects the previous basis onto the new null space and
//! re-orthonormalizes it (Cholesky QR, positive diagonal), and B is carried over as T B Tᵀ with
//! T = Z_newᵀ Z_old (both in r × r algebra, [`CoordinateBasis::orthonormal_projection`]).
//! Curvature pairs: s = Zᵀ(x⁺ − x), y = Zᵀ(∇L(x⁺, w⁺) − ∇L(x, w⁺)).

use clarabel::algebra::CscMatrix;
use clarabel::solver::NonnegativeConeT;
use nalgebra::{DMatrix, DVector};

use super::{Bounds, FullTrial, Point, QpStatus, ReducedQpMethod, Step, StepModel};
use qp::ReducedQp;

use crate::solver::bfgs::{clip_eigenvalues, damped_update};
use crate::solver::coordinate_basis::{random_directions, CoordinateBasis, Transport};
use crate::solver::nlp::{HessianBlock, Nlp};

mod qp;

/// Smallest eigenvalue of B relative to its largest (and absolute, for a zero Hessian).
const RELATIVE_FLOOR: f64 = 1e-6;
const ABSOLUTE_FLOOR: f64 = 1e-8;
/// Smallest trust radius.
const TRUST_FLOOR: f64 = 1e-8;
/// The most a shortened step cuts the trust region by: to α‖p_z‖∞ for α ≥ 1/10, else to a tenth.
/// A bounded cut is the textbook rule (1/4 in Nocedal and Wright, [1/16, 1/2] in Conn, Gould and
/// Toint). Cut to α = 1/256, the region of the light robot's plan took 40 iterations to double
/// back (docs/decisions/049-bounded-trust-region-cut.md).
const TRUST_CUT: f64 = 0.1;
/// Smallest screening radius (so that a zero step does not drop every row).
const RADIUS_FLOOR: f64 = 1e-6;

/// The reduced model's state across iterations.
pub(super) struct ReducedSpaceQp {
    coordinates: Option<CoordinateBasis>,
    /// The equality rows the basis does not carry (dependent on the others): the QP holds
    /// them, elastic ([`qp::RowKind::Equality`]).
    dropped: Vec<usize>,
    /// Z at the last step.
    basis: Option<DMatrix<f64>>,
    /// B in the coordinates of `basis`.
    hessian: DMatrix<f64>,
    /// Whether B is the problem's exact reduced Hessian (recomputed each iteration).
    exact: bool,
    /// The last ‖p_z‖, for the screening of the QP's rows (∞ before the first step).
    radius: f64,
    /// Trust region ‖p_z‖∞ ≤ Δ: cut to the accepted length after a shortened step, doubled
    /// after a full step that reached it. B underestimates the constraints' curvature until
    /// BFGS has seen it, and the box keeps the QP's step where the model holds.
    trust: f64,
    /// J_I Z of the last step (n_I × r), for its second-order correction.
    inequality_jacobian: DMatrix<f64>,
    /// ‖p_z‖∞ and ‖p_y‖∞ of the last QP step.
    last_step: f64,
    last_range: f64,
    /// Added to the first B (quasi-Newton) as proximal·I: the curvature the problem's exact part
    /// lacks until BFGS has seen it.
    proximal: f64,
    method: ReducedQpMethod,
}

impl ReducedSpaceQp {
    pub(super) fn new(
        nlp: &dyn Nlp,
        quasi_newton: bool,
        proximal: f64,
        method: ReducedQpMethod,
    ) -> Self {
        let exact = !quasi_newton || nlp.quasi_newton_elements().iter().all(Option::is_none);
        ReducedSpaceQp {
            coordinates: None,
            dropped: Vec::new(),
            basis: None,
            hessian: DMatrix::zeros(0, 0),
            exact,
            proximal,
            method,
            radius: f64::INFINITY,
            trust: f64::INFINITY,
            inequality_jacobian: DMatrix::zeros(0, 0),
            last_step: 0.0,
            last_range: 0.0,
        }
    }

    /// Factors J_E's basic block at p and moves the basis to the new null space; p_y is the
    /// minimum-norm solution of the carried rows' J_E p = −g_E, and `fresh` whether the basis
    /// was built afresh (then B is to be too).
    ///
    /// The first basis projects random directions, from which the split into basic and
    /// nonbasic variables is chosen too, and so does a basis whose dimension changed because
    /// the rows it carries did ([`Transport::Resized`]); later ones project the previous basis,
    /// which the last step moved only slightly off the new null space, and carry the reduced
    /// Hessian B over.
    fn update_basis(&mut self, nlp: &dyn Nlp, p: &Point) -> Result<(Vec<f64>, bool), String> {
        let (n, ne) = (nlp.n(), nlp.n_eq());
        let lost_rank = || "the projected basis lost rank".to_string();
        let mut first_directions = None;
        let moved = match (&mut self.coordinates, &self.basis) {
            (Some(cb), Some(old)) => match cb.refactor(&p.jac, old).map_err(|e| e.to_string())? {
                Transport::Moved((z, t)) => {
                    self.hessian = &t * &self.hessian * t.transpose();
                    Some(z)
                }
                Transport::LostRank => return Err(lost_rank()),
                Transport::Resized => None,
            },
            _ => {
                let random = random_directions(n, n.saturating_sub(ne));
                self.coordinates =
                    Some(CoordinateBasis::new(n, ne, &p.jac, &random).map_err(|e| e.to_string())?);
                first_directions = Some(random);
                None
            }
        };
        let cb = self.coordinates.as_mut().expect("factored above");
        let fresh = moved.is_none();
        let z = match moved {
            Some(z) => z,
            None => {
                // Twice: one pass leaves Z orthonormal only to about κ(G)κ(S)ε, with S the
                // random directions' projected Gram matrix.
                let random = first_directions
                    .filter(|d| d.ncols() == cb.nullity())
                    .unwrap_or_else(|| random_directions(n, cb.nullity()));
                let (z, _) = cb.orthonormal_projection(&random).ok_or_else(lost_rank)?;
                cb.orthonormal_projection(&z).ok_or_else(lost_rank)?.0
            }
        };
        self.basis = Some(z);
        self.dropped = cb.dropped_rows();
        if let (Some(tolerance), true) = (cb.dependence_tolerance(), fresh) {
            tracing::warn!(
                target: "gaitlab::sqp",
                "{} of the {ne} equality rows lie within {tolerance:e} of the others' span (J_E is \
                 nearly rank-deficient); the QP holds them as elastic rows",
                self.dropped.len()
            );
            let rows: Vec<String> = self.dropped.iter().map(|i| i.to_string()).collect();
            tracing::debug!(target: "gaitlab::sqp", "dropped equality rows: {}", rows.join(", "));
        }
        let minus_g: Vec<f64> = cb.carried_rows().iter().map(|&i| -p.g[i]).collect();
        Ok((cb.minimum_norm(&minus_g), fresh))
    }

    /// B for this step: the exact reduced Hessian when the problem gives it all or the basis is
    /// fresh (plus the proximal term under BFGS), floored when round-off left it indefinite.
    fn prepare_hessian(&mut self, nlp: &dyn Nlp, x: &[f64], w: &[f64], fresh: bool) {
        if self.exact || fresh {
            self.hessian = self.exact_reduced_hessian(nlp, x, w);
        }
        if fresh && !self.exact {
            for k in 0..self.hessian.nrows() {
                self.hessian[(k, k)] += self.proximal;
            }
        }
        // Damped BFGS keeps B positive definite in exact arithmetic, but a transport through a
        // nearly rank-deficient basis change can leave it indefinite in round-off. The dense
        // active-set QP then fails its Cholesky factorization and every later QP falls back to
        // clarabel (short-foot's seed: 41 of 75 QPs, 3.6 s of its 6.5 s). Raising B's
        // eigenvalues to the floor once restores it (docs/decisions/052-reduced-hessian-floor.md).
        if self.hessian.clone().cholesky().is_none() {
            self.hessian = convexified(std::mem::take(&mut self.hessian));
        }
    }

    /// Zᵀ H Z (convexified) with H the problem's exact Hessian blocks at (x, w).
    fn exact_reduced_hessian(&self, nlp: &dyn Nlp, x: &[f64], w: &[f64]) -> DMatrix<f64> {
        let z = self.basis.as_ref().expect("basis set before the Hessian");
        let mut blocks: Vec<HessianBlock> = Vec::new();
        nlp.hessian(x, 1.0, w, &mut blocks);
        let mut hz = DMatrix::<f64>::zeros(z.nrows(), z.ncols());
        for b in &blocks {
            for (a, &i) in b.indices.iter().enumerate() {
                for (c, &j) in b.indices.iter().enumerate() {
                    let v = b.values[(a, c)];
                    if v != 0.0 {
                        for k in 0..z.ncols() {
                            hz[(i, k)] += v * z[(j, k)];
                        }
                    }
                }
            }
        }
        convexified(z.transpose() * hz)
    }
}

impl StepModel for ReducedSpaceQp {
    fn step(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        p: &Point,
        w: &[f64],
        bounds: &Bounds,
        elastic: f64,
    ) -> Step {
        let (n, ne, ni) = (nlp.n(), nlp.n_eq(), nlp.n_ineq());
        let (p_y, fresh) = match self.update_basis(nlp, p) {
            Ok(update) => update,
            Err(e) => {
                tracing::warn!(target: "gaitlab::sqp", "no null-space basis: {e}");
                return Step::failed(n, ne + ni, QpStatus::Stalled);
            }
        };
        self.prepare_hessian(nlp, x, w, fresh);
        let cb = self.coordinates.as_ref().expect("factored");
        let z = self.basis.as_ref().expect("basis set");
        let p_y = within_bounds(p_y, z, x, bounds);
        let qp = ReducedQp::new(
            nlp,
            x,
            p,
            z,
            &p_y,
            &self.hessian,
            bounds,
            elastic,
            &self.dropped,
        );
        let solution = match self.method {
            ReducedQpMethod::ActiveSet => qp.solve_active_set(self.trust),
            ReducedQpMethod::InteriorPoint => None,
        };
        let Some(solution) = solution.or_else(|| qp.solve(self.radius, self.trust)) else {
            return Step::failed(n, ne + ni, QpStatus::Stalled);
        };
        let p_z = &solution.p_z;
        self.radius = p_z.norm().max(RADIUS_FLOOR);
        self.last_step = p_z.amax();
        self.last_range = p_y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let restricted = self.last_step >= 0.99 * self.trust;
        let mut d = p_y;
        let dz = z * p_z;
        for (di, v) in d.iter_mut().zip(dz.iter()) {
            *di += v;
        }
        let (mut w_new, bound_z) = qp.multipliers(&solution, n, ni);
        self.inequality_jacobian = qp.jz.clone();
        // The full step's trial and its correction need the factorization but not the
        // multipliers: the other thread evaluates them meanwhile.
        let this = &*self;
        let ((), full_trial) = rayon::join(
            || equality_multipliers(cb, p, ne, &self.dropped, &mut w_new, &bound_z),
            || {
                let x = super::within(x.iter().zip(&d).map(|(xi, di)| xi + di), bounds);
                let values = super::evaluate_values(nlp, &x);
                let correction = this.correction(nlp, p, &values.g);
                FullTrial {
                    x,
                    values,
                    correction,
                }
            },
        );
        if qp.dropped_rows_rejoin() {
            self.coordinates.as_mut().expect("factored").choose_anew();
        }
        Step {
            d,
            w: w_new,
            bound_z,
            curvature: p_z.dot(&(&self.hessian * p_z)),
            restricted,
            status: solution.status,
            full_trial: Some(full_trial),
        }
    }

    /// When the full step violates no inequality row, the correction is the minimum-norm
    /// solution of J_E d_c = −g_E(x + d) from the factorization this step already holds (one
    /// solve instead of a QP).
    /// For the inequality rows the full step violates, a null-space part Z q of least norm with
    /// J_I (p_c + Z q) ≥ −g_I(x + d) follows from a dense QP in q (J_I Z is the step's).
    fn correction(&self, nlp: &dyn Nlp, p: &Point, g_trial: &[f64]) -> Option<Vec<f64>> {
        let ne = nlp.n_eq();
        let (Some(cb), Some(z)) = (&self.coordinates, &self.basis) else {
            return super::second_order_correction(nlp, p, g_trial);
        };
        let minus_g: Vec<f64> = cb.carried_rows().iter().map(|&i| -g_trial[i]).collect();
        let mut d = cb.minimum_norm(&minus_g);
        let violated: Vec<usize> = (0..nlp.n_ineq())
            .filter(|&k| g_trial[ne + k] < 0.0)
            .collect();
        if violated.is_empty() {
            return Some(d);
        }
        let mut jd = vec![0.0; nlp.n_ineq()];
        for (i, j, v) in p.jac.triplets() {
            if i >= ne {
                jd[i - ne] += v * d[j];
            }
        }
        // jz_k q ≥ −g_k − (J_I p_c)_k  ⇔  −jz_k q + s = g_k + (J_I p_c)_k.
        let r = z.ncols();
        let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::new();
        for (row, &k) in violated.iter().enumerate() {
            for c in 0..r {
                ar.push(row);
                ac.push(c);
                av.push(-self.inequality_jacobian[(k, c)]);
            }
            b.push(g_trial[ne + k] + jd[k]);
        }
        let a = CscMatrix::new_from_triplets(violated.len(), r, ar, ac, av);
        let q = super::least_norm(&a, &b, &[NonnegativeConeT(violated.len())])?;
        let dz = z * DVector::from_column_slice(&q);
        for (di, v) in d.iter_mut().zip(dz.iter()) {
            *di += v;
        }
        Some(d)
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
        // A shortened step shrinks the region only when the null-space part dominated it; when
        // the range step p_y was the longer, the line search's cut is about the equalities'
        // curvature, and a shrinking region would only stop p_z from mending the inequalities.
        if alpha < 1.0 {
            if self.last_step >= self.last_range {
                self.trust = (alpha.max(TRUST_CUT) * self.last_step).max(TRUST_FLOOR);
            }
        } else if self.last_step >= 0.99 * self.trust {
            self.trust *= 2.0;
        }
        if self.exact {
            return;
        }
        let z = self.basis.as_ref().expect("a step was taken");
        let dx = DVector::from_iterator(x.len(), x_new.iter().zip(x).map(|(a, b)| a - b));
        let mut dg: Vec<f64> = p_new.grad.iter().zip(&p.grad).map(|(a, b)| a - b).collect();
        for (jac, sign) in [(&p_new.jac, 1.0), (&p.jac, -1.0)] {
            for (i, j, v) in jac.triplets() {
                dg[j] += sign * v * step.w[i];
            }
        }
        let s = z.tr_mul(&dx);
        let y = z.tr_mul(&DVector::from_vec(dg));
        damped_update(&mut self.hessian, &s, &y);
    }

    fn dependent_rows(&self) -> Vec<usize> {
        self.dropped.clone()
    }
}

/// Sets the carried rows' w_E to the least-squares multipliers of c = ∇f + J_Iᵀw_I + J_Dᵀw_D +
/// z_bounds (D: the dropped equality rows, whose multipliers are the QP's), so that
/// ∇L = c + J_Eᵀw_E is the part of c in the carried rows' null space.
fn equality_multipliers(
    cb: &CoordinateBasis,
    p: &Point,
    ne: usize,
    dropped: &[usize],
    w: &mut [f64],
    bound_z: &[f64],
) {
    let mut from_qp = vec![false; ne];
    dropped.iter().for_each(|&i| from_qp[i] = true);
    let mut c = p.grad.clone();
    for (i, j, v) in p.jac.triplets() {
        if i >= ne || from_qp[i] {
            c[j] += v * w[i];
        }
    }
    for (ci, zi) in c.iter_mut().zip(bound_z) {
        *ci += zi;
    }
    let (mu, _) = cb.least_squares_multipliers(&c);
    for (&i, m) in cb.carried_rows().iter().zip(mu) {
        w[i] = m;
    }
}

/// Rounds of [`within_bounds`] (each fixes the variables the last one pushed out).
const BOUND_ROUNDS: usize = 4;

/// The range step moved within the variables' bounds: the shortest p with J_E p = −g_E and
/// p_j = (bound − x)_j for every variable j that p_y pushes out, p = p_y + Z q with q the
/// minimum-norm solution of Z_S q = (bound − x − p_y)_S (rows S of Z; Z orthonormal, so ‖p‖² =
/// ‖p_y‖² + ‖q‖²). A round that pushes other variables out adds them to S. Of p_y and the rounds'
/// steps, the one that leaves the bounds least is returned (p_y itself when Z_S loses rank at
/// once). Why: the line search clamps its trials into the bounds, so a range step outside them is
/// not the step taken. The equalities' linear decrease is lost, and the QP, whose p_z the trust
/// region holds short, cannot bring it back (measured: 0.125 → 0.10 m/s stalled at violation
/// 4e-3 with T_F 0.05 s above its upper bound in every step).
fn within_bounds(p_y: Vec<f64>, z: &DMatrix<f64>, x: &[f64], bounds: &Bounds) -> Vec<f64> {
    let (lo, hi) = bounds;
    let excess = |p: &[f64]| -> f64 {
        (0..p.len())
            .map(|j| (x[j] + p[j] - hi[j]).max(lo[j] - x[j] - p[j]).max(0.0))
            .sum()
    };
    let mut fixed: Vec<(usize, f64)> = Vec::new();
    let mut best = (excess(&p_y), p_y.clone());
    let mut p = p_y.clone();
    for _ in 0..BOUND_ROUNDS {
        let before = fixed.len();
        for j in 0..p.len() {
            let v = x[j] + p[j];
            if (v > hi[j] || v < lo[j]) && !fixed.iter().any(|&(k, _)| k == j) {
                fixed.push((j, v.clamp(lo[j], hi[j]) - x[j]));
            }
        }
        if fixed.len() == before {
            break;
        }
        let rows = DMatrix::from_fn(fixed.len(), z.ncols(), |i, c| z[(fixed[i].0, c)]);
        let rhs = DVector::from_iterator(fixed.len(), fixed.iter().map(|&(j, t)| t - p_y[j]));
        let Some(chol) = (&rows * rows.transpose()).cholesky() else {
            break;
        };
        let dz = z * (rows.transpose() * chol.solve(&rhs));
        p = p_y.iter().zip(dz.iter()).map(|(a, b)| a + b).collect();
        let e = excess(&p);
        if e < best.0 {
            best = (e, p.clone());
        }
    }
    best.1
}

/// Symmetric part of h with eigenvalues raised to the floor.
fn convexified(h: DMatrix<f64>) -> DMatrix<f64> {
    let sym = (&h + h.transpose()) * 0.5;
    clip_eigenvalues(sym, |top| (RELATIVE_FLOOR * top).max(ABSOLUTE_FLOOR))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An orthonormal Z (n × r) of random directions, and a p_y orthogonal to it scaled so that
    /// its largest entry is `top`.
    fn setup(n: usize, r: usize, top: f64) -> (DMatrix<f64>, Vec<f64>) {
        let z = random_directions(n, r).qr().q();
        let raw = DVector::from_fn(n, |i, _| (i as f64 * 1.3).sin());
        let p_y = &raw - &z * z.tr_mul(&raw);
        let p_y = &p_y * (top / p_y.amax());
        (z, p_y.iter().copied().collect())
    }

    /// x = 0 in the box [−1, 1]¹⁰ and a p_y orthogonal to Z (r = 6) that leaves it in three
    /// variables: the moved step is in the box, differs from p_y only within span(Z) (so
    /// J_E p = −g_E still holds), puts the three variables on their bounds, and its correction is
    /// the minimum-norm one (checked against a least-squares solve by SVD).
    #[test]
    fn within_bounds_moves_the_range_step_onto_the_bounds_within_the_null_space() {
        let (z, p_y) = setup(10, 6, 1.3);
        let out: Vec<usize> = (0..10).filter(|&j| p_y[j].abs() > 1.0).collect();
        assert_eq!(
            out.len(),
            3,
            "the test's p_y leaves the box thrice: {p_y:?}"
        );
        let bounds = (vec![-1.0; 10], vec![1.0; 10]);
        let p = within_bounds(p_y.clone(), &z, &[0.0; 10], &bounds);
        for (j, pj) in p.iter().enumerate() {
            assert!(pj.abs() <= 1.0 + 1e-12, "p[{j}] = {pj}");
        }
        let diff = DVector::from_iterator(10, p.iter().zip(&p_y).map(|(a, b)| a - b));
        assert!(diff.norm() > 0.1, "the step was moved");
        let q = z.tr_mul(&diff);
        assert!(
            (&z * &q - &diff).norm() < 1e-12,
            "the move is within span(Z)"
        );
        let fixed: Vec<usize> = (0..10)
            .filter(|&j| (p[j].abs() - 1.0).abs() < 1e-12)
            .collect();
        assert!(
            out.iter().all(|j| fixed.contains(j)),
            "{fixed:?} holds {out:?}"
        );
        let zs = DMatrix::from_fn(fixed.len(), 6, |i, c| z[(fixed[i], c)]);
        let rhs = DVector::from_iterator(fixed.len(), fixed.iter().map(|&j| p[j] - p_y[j]));
        let least = zs.svd(true, true).solve(&rhs, 1e-12).expect("svd");
        assert!(
            (&least - &q).norm() < 1e-10,
            "minimum-norm correction: {q} against {least}"
        );
    }

    /// A p_y three times the box's half-width with r = 3: the corrections push other variables
    /// out, and more than three cannot be held by three directions. The result leaves the box
    /// no more than p_y did.
    #[test]
    fn within_bounds_never_leaves_the_box_further_than_p_y() {
        let (z, p_y) = setup(6, 3, 3.0);
        let bounds = (vec![-1.0; 6], vec![1.0; 6]);
        let excess = |p: &[f64]| p.iter().map(|v| (v.abs() - 1.0).max(0.0)).sum::<f64>();
        assert!(excess(&p_y) > 0.5);
        let p = within_bounds(p_y.clone(), &z, &[0.0; 6], &bounds);
        assert!(excess(&p) <= excess(&p_y), "{p:?} against {p_y:?}");
    }
}
