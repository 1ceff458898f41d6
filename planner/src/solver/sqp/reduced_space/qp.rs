//! The reduced space's dense QP in p_z (r variables): every inequality and bound row
//! linearized along d = p_y + Z p_z, solved by the dual active-set method ([`dense_qp`]) or,
//! on the rows that can be active within the last step's length, by clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, DVectorViewMut};

use super::super::{Bounds, Point, QpStatus};
use super::ABSOLUTE_FLOOR;
use crate::solver::dense_qp::{self, DenseQp};
use crate::solver::nlp::Nlp;

/// One inequality-type row of the reduced QP: `a_kᵀ p_z + slack ≥ 0`.
#[derive(Clone, Copy, Debug)]
pub(super) enum RowKind {
    /// Inequality row k of g_I: a_k = (J_I Z)_k.
    Inequality(usize),
    /// x_j + d_j ≤ hi_j: a_k = −Z_j.
    Upper(usize),
    /// x_j + d_j ≥ lo_j: a_k = Z_j.
    Lower(usize),
    /// One side of the e-th dropped equality row i: sign · (g_i + J_i d) ≥ 0, a_k = sign ·
    /// (J_i Z). The pair holds g_i + J_i d = 0, elastic where p_z = 0 violates a side (which is
    /// the rule, since p_y does not see the row).
    Equality(usize, f64),
}

/// A dropped row whose part in the null space, ‖J_i Z‖ / ‖J_i‖, exceeds this is independent of
/// the carried rows again (it was dropped at most at the loosest of
/// [`DEPENDENCE_TOLERANCES`], ten times less): the basis is chosen anew.
///
/// [`DEPENDENCE_TOLERANCES`]: crate::solver::dependent_rows::DEPENDENCE_TOLERANCES
const REJOIN_DISTANCE: f64 = 1e-3;

/// The reduced QP's rows and data, before screening.
pub(super) struct ReducedQp<'a> {
    z: &'a DMatrix<f64>,
    /// J_I Z (n_I × r), then the dropped equality rows' J_D Z.
    pub(super) jz: DMatrix<f64>,
    /// The dropped equality rows (J_E rows), and their lengths ‖J_i‖.
    dropped: Vec<usize>,
    dropped_norms: Vec<f64>,
    rows: Vec<(RowKind, f64)>,
    /// B's symmetric part, and its upper triangle as triplets (the same in every screening round).
    hessian: DMatrix<f64>,
    hessian_upper: (Vec<usize>, Vec<usize>, Vec<f64>),
    gradient: DVector<f64>,
    elastic: f64,
    ne: usize,
}

/// The QP's solution: p_z and the multiplier (≥ 0) of every row it kept.
pub(super) struct ReducedSolution {
    pub(super) p_z: DVector<f64>,
    pub(super) status: QpStatus,
    pub(super) multipliers: Vec<(RowKind, f64)>,
}

/// Screening: a row whose slack exceeds ‖a_k‖ · `SCREEN_FACTOR` · ‖p_z,prev‖ cannot be active
/// for a step up to that length (Cauchy–Schwarz) and is left out; a row that the solution
/// violates is added back and the QP solved again.
const SCREEN_FACTOR: f64 = 3.0;
const MAX_SCREEN_ROUNDS: usize = 8;
/// The elastic variables' curvature relative to B's largest diagonal entry (B's own eigenvalue
/// floor, `RELATIVE_FLOOR`, is of the same size).
const ELASTIC_CURVATURE: f64 = 1e-6;
/// Bound on the active-set method's changes, per variable and row, before the step falls back
/// to clarabel (measured: at most 2 430 changes for 364 variables and 2 381 rows, from the
/// seed at 0.35 m/s with many elastic rows; P1 needs 10–100).
const MAX_CHANGES_PER_ROW: usize = 10;

impl<'a> ReducedQp<'a> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        nlp: &dyn Nlp,
        x: &[f64],
        p: &Point,
        z: &'a DMatrix<f64>,
        p_y: &[f64],
        hessian: &DMatrix<f64>,
        bounds: &Bounds,
        elastic: f64,
        dropped: &[usize],
    ) -> Self {
        let (n, ne, ni) = (nlp.n(), nlp.n_eq(), nlp.n_ineq());
        let r = z.ncols();
        let (lo, hi) = bounds;
        // Row of jz of each constraint row: inequality k at k, dropped equality e at n_I + e.
        let mut row_in_jz = vec![None; ne];
        for (e, &i) in dropped.iter().enumerate() {
            row_in_jz[i] = Some(ni + e);
        }
        let nd = dropped.len();
        let mut jz = DMatrix::<f64>::zeros(ni + nd, r);
        let mut jpy = vec![0.0; ni + nd];
        let mut dropped_norms = vec![0.0; nd];
        for (i, j, v) in p.jac.triplets() {
            let row = if i >= ne { Some(i - ne) } else { row_in_jz[i] };
            if let Some(row) = row {
                for k in 0..r {
                    jz[(row, k)] += v * z[(j, k)];
                }
                jpy[row] += v * p_y[j];
                if row >= ni {
                    dropped_norms[row - ni] += v * v;
                }
            }
        }
        dropped_norms.iter_mut().for_each(|v| *v = v.sqrt());
        let mut rows: Vec<(RowKind, f64)> = (0..ni)
            .map(|k| (RowKind::Inequality(k), p.g[ne + k] + jpy[k]))
            .collect();
        for (e, &i) in dropped.iter().enumerate() {
            let residual = p.g[i] + jpy[ni + e];
            rows.push((RowKind::Equality(e, 1.0), residual));
            rows.push((RowKind::Equality(e, -1.0), -residual));
        }
        for j in 0..n {
            if hi[j].is_finite() {
                rows.push((RowKind::Upper(j), hi[j] - x[j] - p_y[j]));
            }
            if lo[j].is_finite() {
                rows.push((RowKind::Lower(j), x[j] + p_y[j] - lo[j]));
            }
        }
        let hessian = (hessian + hessian.transpose()) * 0.5;
        let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..r {
            for i in 0..=j {
                let v = hessian[(i, j)];
                if v != 0.0 {
                    pr.push(i);
                    pc.push(j);
                    pv.push(v);
                }
            }
        }
        ReducedQp {
            z,
            jz,
            rows,
            hessian,
            hessian_upper: (pr, pc, pv),
            gradient: z.tr_mul(&DVector::from_column_slice(&p.grad)),
            elastic,
            ne,
            dropped: dropped.to_vec(),
            dropped_norms,
        }
    }

    /// Whether a dropped equality row has a part in the null space above [`REJOIN_DISTANCE`]
    /// of its length (Z orthonormal: ‖J_i Z‖ is its distance from the carried rows' span).
    pub(super) fn dropped_rows_rejoin(&self) -> bool {
        (0..self.dropped.len())
            .any(|e| self.dropped_jz(e).norm() > REJOIN_DISTANCE * self.dropped_norms[e])
    }

    /// J_i Z of the e-th dropped equality row (jz's rows after the inequalities').
    fn dropped_jz(&self, e: usize) -> nalgebra::DMatrixView<'_, f64> {
        let ni = self.jz.nrows() - self.dropped.len();
        self.jz.rows(ni + e, 1)
    }

    fn coefficients(&self, kind: RowKind) -> DVector<f64> {
        let mut a = DVector::zeros(self.z.ncols());
        self.copy_coefficients(kind, a.rows_mut(0, self.z.ncols()));
        a
    }

    /// a_k written into `to` (r entries).
    fn copy_coefficients(&self, kind: RowKind, mut to: DVectorViewMut<f64>) {
        match kind {
            RowKind::Inequality(k) => to.tr_copy_from(&self.jz.row(k)),
            RowKind::Upper(j) => {
                to.tr_copy_from(&self.z.row(j));
                to.neg_mut();
            }
            RowKind::Lower(j) => to.tr_copy_from(&self.z.row(j)),
            RowKind::Equality(e, sign) => {
                to.tr_copy_from(&self.dropped_jz(e));
                to.scale_mut(sign);
            }
        }
    }

    /// Solves with the rows that can be active within `radius` of p_z = 0, adding any row the
    /// solution violates. None when clarabel fails.
    pub(super) fn solve(&self, radius: f64, trust: f64) -> Option<ReducedSolution> {
        let coefficients: Vec<DVector<f64>> = self
            .rows
            .iter()
            .map(|&(k, _)| self.coefficients(k))
            .collect();
        let mut kept: Vec<bool> = self
            .rows
            .iter()
            .zip(&coefficients)
            .map(|(&(_, slack), a)| slack < SCREEN_FACTOR * radius * a.norm())
            .collect();
        for _ in 0..MAX_SCREEN_ROUNDS {
            let (solution, violated) = self.solve_kept(&kept, &coefficients, trust)?;
            if violated.is_empty() {
                return Some(solution);
            }
            for k in violated {
                kept[k] = true;
            }
        }
        kept.iter_mut().for_each(|k| *k = true);
        self.solve_kept(&kept, &coefficients, trust).map(|s| s.0)
    }

    /// The QP over every row by the dual active-set method. An elastic variable t_k (for the rows
    /// that p_z = 0 violates) gets the curvature `ELASTIC_CURVATURE` · max B_ii beside its cost
    /// ρ, since the method needs a positive definite Hessian; at the solution that changes its
    /// marginal cost from ρ to ρ + εt_k, with t_k ≤ the row's violation. None when the method
    /// fails.
    ///
    /// The QP without elastic variables comes first. When it is feasible and no violated row's
    /// multiplier exceeds ρ, its solution with t = 0 satisfies the elastic QP's conditions too
    /// (t_k's multiplier ρ − u_k ≥ 0), so it is the elastic QP's unique solution, found in r
    /// variables instead of r + (violated rows): from P1's seed 77 instead of 181.
    pub(super) fn solve_active_set(&self, trust: f64) -> Option<ReducedSolution> {
        let elastic = self.violated_rows();
        let plain = (!elastic.is_empty())
            .then(|| self.active_set_with(trust, &[]))
            .flatten()
            .filter(|s| elastic.iter().all(|&k| s.multipliers[k] <= self.elastic));
        let solution = match plain {
            Some(s) => s,
            None => self.active_set_with(trust, &elastic)?,
        };
        let r = self.z.ncols();
        let multipliers = self
            .rows
            .iter()
            .zip(&solution.multipliers)
            .map(|(&(kind, _), &u)| (kind, u))
            .collect();
        Some(ReducedSolution {
            p_z: solution.x.rows(0, r).into_owned(),
            status: QpStatus::Solved,
            multipliers,
        })
    }

    /// The rows that p_z = 0 violates, which get elastic variables.
    fn violated_rows(&self) -> Vec<usize> {
        (0..self.rows.len())
            .filter(|&k| self.rows[k].1 < 0.0)
            .collect()
    }

    /// The dual active-set QP over every row, with an elastic variable for each row in `elastic`.
    fn active_set_with(&self, trust: f64, elastic: &[usize]) -> Option<dense_qp::DenseQpSolution> {
        let r = self.z.ncols();
        let nv = r + elastic.len();
        let boxed = if trust.is_finite() { 2 * r } else { 0 };
        let m = self.rows.len() + elastic.len() + boxed;
        let mut hessian = DMatrix::zeros(nv, nv);
        hessian.view_mut((0, 0), (r, r)).copy_from(&self.hessian);
        let top = self.hessian.diagonal().amax();
        for t in r..nv {
            hessian[(t, t)] = (ELASTIC_CURVATURE * top).max(ABSOLUTE_FLOOR);
        }
        let mut gradient = DVector::from_element(nv, self.elastic);
        gradient.rows_mut(0, r).copy_from(&self.gradient);
        // a_kᵀ p_z + t_k ≥ −slack_k;  t ≥ 0;  −Δ ≤ p_z ≤ Δ.
        let mut normals = DMatrix::zeros(nv, m);
        let mut lower = Vec::with_capacity(m);
        for (k, &(kind, slack)) in self.rows.iter().enumerate() {
            self.copy_coefficients(kind, normals.column_mut(k).rows_mut(0, r));
            lower.push(-slack);
        }
        for (e, &k) in elastic.iter().enumerate() {
            normals[(r + e, k)] = 1.0;
            normals[(r + e, self.rows.len() + e)] = 1.0;
            lower.push(0.0);
        }
        let first_box = self.rows.len() + elastic.len();
        for c in 0..boxed / 2 {
            normals[(c, first_box + 2 * c)] = 1.0;
            normals[(c, first_box + 2 * c + 1)] = -1.0;
            lower.extend([-trust, -trust]);
        }
        let qp = DenseQp {
            hessian: &hessian,
            gradient: &gradient,
            normals: &normals,
            lower: &lower,
        };
        dense_qp::solve(&qp, MAX_CHANGES_PER_ROW * (nv + m)).ok()
    }

    /// The kept rows in clarabel's form A [p_z; t] + s = b, s ≥ 0: each row with its elastic
    /// variable t_k (where it has one), t ≥ 0, and the trust region |p_z|∞ ≤ `trust`.
    fn kept_constraints(
        &self,
        active: &[usize],
        elastic_of: &[Option<usize>],
        coefficients: &[DVector<f64>],
        trust: f64,
        nv: usize,
    ) -> (CscMatrix<f64>, Vec<f64>) {
        let r = self.z.ncols();
        let (mut ar, mut ac, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // a_kᵀ p_z + t_k + slack_k ≥ 0  ⇔  −a_kᵀ p_z − t_k + s = slack_k, s ≥ 0.
        for (row, (&k, t)) in active.iter().zip(elastic_of).enumerate() {
            for (c, v) in coefficients[k].iter().enumerate() {
                if *v != 0.0 {
                    ar.push(row);
                    ac.push(c);
                    av.push(-v);
                }
            }
            if let Some(t) = t {
                ar.push(row);
                ac.push(*t);
                av.push(-1.0);
            }
            b.push(self.rows[k].1);
        }
        let mut row = active.len();
        for t in r..nv {
            ar.push(row);
            ac.push(t);
            av.push(-1.0);
            b.push(0.0);
            row += 1;
        }
        if trust.is_finite() {
            for c in 0..r {
                for sign in [1.0, -1.0] {
                    ar.push(row);
                    ac.push(c);
                    av.push(sign);
                    b.push(trust);
                    row += 1;
                }
            }
        }
        let a = CscMatrix::new_from_triplets(row, nv, ar, ac, av);
        (a, b)
    }

    /// The QP over the kept rows; also the left-out rows its solution violates.
    fn solve_kept(
        &self,
        kept: &[bool],
        coefficients: &[DVector<f64>],
        trust: f64,
    ) -> Option<(ReducedSolution, Vec<usize>)> {
        let r = self.z.ncols();
        let active: Vec<usize> = (0..self.rows.len()).filter(|&k| kept[k]).collect();
        // Elastic variables only where p_z = 0 violates the row.
        let elastic_of: Vec<Option<usize>> = {
            let mut next = r;
            active
                .iter()
                .map(|&k| {
                    (self.rows[k].1 < 0.0).then(|| {
                        next += 1;
                        next - 1
                    })
                })
                .collect()
        };
        let nv = r + elastic_of.iter().flatten().count();
        if nv == 0 {
            // No freedom and every kept row held at p_z = 0 (clarabel cannot take a problem
            // without variables): the step is p_y alone, at no price.
            let solution = ReducedSolution {
                p_z: DVector::zeros(0),
                status: QpStatus::Solved,
                multipliers: active.iter().map(|&k| (self.rows[k].0, 0.0)).collect(),
            };
            let violated = (0..self.rows.len())
                .filter(|&k| !kept[k] && self.rows[k].1 < 0.0)
                .collect();
            return Some((solution, violated));
        }
        let (a, b) = self.kept_constraints(&active, &elastic_of, coefficients, trust, nv);
        let row = a.m;
        let (pr, pc, pv) = self.hessian_upper.clone();
        let pm = CscMatrix::new_from_triplets(nv, nv, pr, pc, pv);
        let mut q: Vec<f64> = self.gradient.iter().copied().collect();
        q.resize(nv, self.elastic);
        let cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(row)];
        let settings = DefaultSettings {
            verbose: false,
            max_iter: 200,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings).ok()?;
        solver.solve();
        let status = QpStatus::from(solver.solution.status);
        if !status.solved() {
            return None;
        }
        let p_z = DVector::from_column_slice(&solver.solution.x[..r]);
        let violated = (0..self.rows.len())
            .filter(|&k| !kept[k])
            .filter(|&k| coefficients[k].dot(&p_z) + self.rows[k].1 < 0.0)
            .collect();
        let multipliers = active
            .iter()
            .enumerate()
            .map(|(i, &k)| (self.rows[k].0, solver.solution.z[i]))
            .collect();
        Some((
            ReducedSolution {
                p_z,
                status,
                multipliers,
            },
            violated,
        ))
    }

    /// w_I = −z of the inequality rows, w_i = −Σ sign · z of a dropped equality row's two sides
    /// (the carried equality rows' entries are left 0), and the bound multipliers z_U − z_L per
    /// variable.
    pub(super) fn multipliers(
        &self,
        solution: &ReducedSolution,
        n: usize,
        ni: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut w = vec![0.0; self.ne + ni];
        let mut bound_z = vec![0.0; n];
        for &(kind, z) in &solution.multipliers {
            match kind {
                RowKind::Inequality(k) => w[self.ne + k] = -z,
                RowKind::Equality(e, sign) => w[self.dropped[e]] -= sign * z,
                RowKind::Upper(j) => bound_z[j] += z,
                RowKind::Lower(j) => bound_z[j] -= z,
            }
        }
        (w, bound_z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The QP min ½|p|² + gᵀp, s.t. a_kᵀ p + slack_k ≥ 0 (rows of `normals`), with elastic cost ρ.
    fn qp<'a>(
        z: &'a DMatrix<f64>,
        normals: DMatrix<f64>,
        slacks: &[f64],
        gradient: &[f64],
        rho: f64,
    ) -> ReducedQp<'a> {
        let r = z.ncols();
        ReducedQp {
            z,
            jz: normals,
            rows: (0..slacks.len())
                .map(|k| (RowKind::Inequality(k), slacks[k]))
                .collect(),
            hessian: DMatrix::identity(r, r),
            hessian_upper: (Vec::new(), Vec::new(), Vec::new()),
            gradient: DVector::from_column_slice(gradient),
            elastic: rho,
            ne: 0,
            dropped: Vec::new(),
            dropped_norms: Vec::new(),
        }
    }

    #[test]
    fn a_feasible_row_priced_below_rho_is_solved_without_its_elastic_variable() {
        let z = DMatrix::identity(2, 2);
        // p₁ ≥ 1 (violated at p = 0), p₂ ≥ −5; the first row's multiplier is 1 < ρ.
        let normals = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let qp = qp(&z, normals, &[-1.0, 5.0], &[0.0, 0.0], 1e3);
        let two_stage = qp.solve_active_set(f64::INFINITY).expect("solved");
        let elastic = qp
            .active_set_with(f64::INFINITY, &qp.violated_rows())
            .expect("solved");
        assert!((two_stage.p_z[0] - 1.0).abs() < 1e-12, "{}", two_stage.p_z);
        assert!(two_stage.p_z[1].abs() < 1e-12);
        // The elastic QP's solution has t = 0 and the same p_z and multipliers.
        assert!((elastic.x.rows(0, 2) - &two_stage.p_z).amax() < 1e-9);
        assert!(elastic.x[2].abs() < 1e-9, "t = {}", elastic.x[2]);
        assert!((two_stage.multipliers[0].1 - 1.0).abs() < 1e-9);
        assert!((elastic.multipliers[0] - two_stage.multipliers[0].1).abs() < 1e-9);
    }

    #[test]
    fn a_row_priced_above_rho_stays_elastic() {
        let z = DMatrix::identity(1, 1);
        // min ½p² + ρt s.t. p + t ≥ 1, t ≥ 0 with ρ = 0.5: p = ρ, t = 1 − ρ (up to the elastic
        // variable's curvature 1e-6), where the hard row alone would give p = 1 at price 1 > ρ.
        let qp = qp(&z, DMatrix::from_element(1, 1, 1.0), &[-1.0], &[0.0], 0.5);
        let solution = qp.solve_active_set(f64::INFINITY).expect("solved");
        assert!((solution.p_z[0] - 0.5).abs() < 1e-5, "{}", solution.p_z);
        assert!((solution.multipliers[0].1 - 0.5).abs() < 1e-5);
    }

    #[test]
    fn contradicting_rows_fall_back_to_the_elastic_qp() {
        let z = DMatrix::identity(1, 1);
        // p ≥ 1 (violated at p = 0, elastic) and p ≤ 0 (held at p = 0, hard): only the elastic
        // QP is feasible, with p = 0 and t = 1.
        let normals = DMatrix::from_column_slice(2, 1, &[1.0, -1.0]);
        let qp = qp(&z, normals, &[-1.0, 0.0], &[0.0], 1e3);
        assert!(qp.active_set_with(f64::INFINITY, &[]).is_none());
        let solution = qp.solve_active_set(f64::INFINITY).expect("solved");
        assert!(solution.p_z[0].abs() < 1e-9, "{}", solution.p_z);
        assert!((solution.multipliers[0].1 - 1e3).abs() < 1e-3);
    }
}
