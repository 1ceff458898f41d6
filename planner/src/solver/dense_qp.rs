//! Small dense strictly convex QPs by the dual active-set method of Goldfarb and Idnani (1983,
//! "A numerically stable dual method for solving strictly convex quadratic programs").
//!
//! min ½ xᵀ G x + aᵀ x   s.t.   N_iᵀ x ≥ b_i,  i = 1 … m,
//!
//! with G (n × n) symmetric positive definite and the normals N_i the columns of N (n × m).
//! The method starts at the unconstrained minimum −G⁻¹a and adds the most violated row, one
//! at a time; each addition is a sequence of dual steps that drop rows whose multipliers would
//! turn negative, so every iterate is optimal for the rows it has made active. The
//! factorization is J (n × n) with G⁻¹ = J Jᵀ and Jᵀ N_A = [R; 0] (N_A the active normals, R
//! upper triangular), updated by Givens rotations: O(n²) per change of the active set, plus
//! O(mn) per addition to find the next violated row (less: rows that certainly hold since the
//! last full product are skipped). For the reduced SQP's QP (n ≈ 80, m ≈ 2000,
//! a few dozen active rows) that is far below an interior-point method's O(mn²) per iteration.
//!
//! Why not a library: `benches/qp.rs` solves a strictly convex QP of that shape (r = 80,
//! m = 2000, 78 rows active at the solution) both ways. Measured (2 shared cores): this method
//! 70 ms (338 active-set changes), clarabel's interior-point method 2.05 s, the same x to
//! 1.5e-9. clarabel stays the reduced space's fallback ([`solve_by_clarabel`] poses the same QP).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
use nalgebra::{DMatrix, DVector};

use crate::solver::sqp::QpStatus;

/// A row holds when N_iᵀx − b_i ≥ −`FEASIBILITY` · (1 + |b_i| + ‖N_i‖ ‖x‖).
const FEASIBILITY: f64 = 1e-12;
/// The added row's normal counts as dependent on the active ones when the part of Jᵀ N_p
/// outside them is below `DEPENDENT` times the whole.
const DEPENDENT: f64 = 1e-12;

/// The QP's data.
pub struct DenseQp<'a> {
    /// G (n × n), symmetric positive definite.
    pub hessian: &'a DMatrix<f64>,
    /// a (n).
    pub gradient: &'a DVector<f64>,
    /// N (n × m): column i is the normal of row i.
    pub normals: &'a DMatrix<f64>,
    /// b (m).
    pub lower: &'a [f64],
}

/// A solution: x, the multiplier u_i ≥ 0 of every row (0 for the inactive ones; the
/// Lagrangian is ½xᵀGx + aᵀx − uᵀ(Nᵀx − b)) and the number of active-set changes.
#[derive(Clone, Debug)]
pub struct DenseQpSolution {
    pub x: DVector<f64>,
    pub multipliers: Vec<f64>,
    pub changes: usize,
}

/// Why no solution was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DenseQpError {
    #[error("the Hessian is not positive definite (its Cholesky factorization failed)")]
    NotConvex,
    #[error("the rows have no common point (row {0} cannot be satisfied with the active rows)")]
    Infeasible(usize),
    #[error("no solution after {0} changes of the active set")]
    ChangeLimit(usize),
}

/// The active set and its factorization.
struct ActiveSet {
    /// J with G⁻¹ = J Jᵀ; its first q columns span G⁻¹ N_A's range in the G metric.
    j: DMatrix<f64>,
    /// R (q × q upper triangular in the top-left corner of an n × n matrix).
    r: DMatrix<f64>,
    rows: Vec<usize>,
    multipliers: Vec<f64>,
}

impl ActiveSet {
    fn len(&self) -> usize {
        self.rows.len()
    }

    /// Adds the row with normal image d = Jᵀ N_p: rotates d's entries q+1.. into entry q.
    fn add(&mut self, row: usize, mut d: DVector<f64>, multiplier: f64) {
        let (n, q) = (d.len(), self.len());
        for i in (q + 1..n).rev() {
            if d[i] != 0.0 {
                let (c, s, h) = givens(d[i - 1], d[i]);
                d[i - 1] = h;
                d[i] = 0.0;
                rotate_columns(&mut self.j, i - 1, i, c, s);
            }
        }
        for i in 0..=q {
            self.r[(i, q)] = d[i];
        }
        self.rows.push(row);
        self.multipliers.push(multiplier);
    }

    /// Drops the active row at position k and restores R's triangle by rotations of its rows
    /// (and of J's columns, so that Jᵀ N_A = [R; 0] still holds).
    fn drop(&mut self, k: usize) {
        let q = self.len();
        for c in k..q - 1 {
            for i in 0..=c + 1 {
                self.r[(i, c)] = self.r[(i, c + 1)];
            }
        }
        for i in 0..q {
            self.r[(i, q - 1)] = 0.0;
        }
        for i in k..q - 1 {
            let (c, s, h) = givens(self.r[(i, i)], self.r[(i + 1, i)]);
            self.r[(i, i)] = h;
            self.r[(i + 1, i)] = 0.0;
            for col in i + 1..q - 1 {
                let (a, b) = (self.r[(i, col)], self.r[(i + 1, col)]);
                self.r[(i, col)] = c * a + s * b;
                self.r[(i + 1, col)] = -s * a + c * b;
            }
            rotate_columns(&mut self.j, i, i + 1, c, s);
        }
        self.rows.remove(k);
        self.multipliers.remove(k);
    }

    /// R⁻¹ d[..q] (the active multipliers' rate of change is its negative).
    fn dual_direction(&self, d: &DVector<f64>) -> Vec<f64> {
        let q = self.len();
        let mut r = vec![0.0; q];
        for i in (0..q).rev() {
            let above: f64 = (i + 1..q).map(|k| self.r[(i, k)] * r[k]).sum();
            r[i] = (d[i] - above) / self.r[(i, i)];
        }
        r
    }
}

/// (c, s, h) with [c s; −s c] [a; b] = [h; 0].
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let h = a.hypot(b);
    if h == 0.0 {
        return (1.0, 0.0, 0.0);
    }
    (a / h, b / h, h)
}

/// Columns (i, k) of m ← (c·m_i + s·m_k, −s·m_i + c·m_k).
fn rotate_columns(m: &mut DMatrix<f64>, i: usize, k: usize, c: f64, s: f64) {
    for row in 0..m.nrows() {
        let (a, b) = (m[(row, i)], m[(row, k)]);
        m[(row, i)] = c * a + s * b;
        m[(row, k)] = -s * a + c * b;
    }
}

/// The unconstrained minimum x = −G⁻¹ g and the empty active set with J = L⁻ᵀ (G = L Lᵀ), where
/// the dual method starts. `Err(NotConvex)` when G is not positive definite.
fn unconstrained_start(qp: &DenseQp) -> Result<(DVector<f64>, ActiveSet), DenseQpError> {
    let n = qp.hessian.nrows();
    let cholesky = qp
        .hessian
        .clone()
        .cholesky()
        .ok_or(DenseQpError::NotConvex)?;
    let lt = cholesky.l().transpose();
    let j = lt
        .solve_upper_triangular(&DMatrix::identity(n, n))
        .ok_or(DenseQpError::NotConvex)?;
    let x = -cholesky.solve(qp.gradient);
    let active = ActiveSet {
        j,
        r: DMatrix::zeros(n, n),
        rows: Vec::new(),
        multipliers: Vec::new(),
    };
    Ok((x, active))
}

/// Partial step: the largest t for which every active multiplier u_k − t r_k stays ≥ 0, and the
/// first one to reach zero (`None`, t = ∞, when no r_k is positive).
fn partial_step(rr: &[f64], multipliers: &[f64]) -> (f64, Option<usize>) {
    let (mut t1, mut block) = (f64::INFINITY, None);
    for (k, (&rk, &uk)) in rr.iter().zip(multipliers).enumerate() {
        if rk > 0.0 && uk / rk < t1 {
            t1 = uk / rk;
            block = Some(k);
        }
    }
    (t1, block)
}

/// Solves the QP; `max_changes` bounds the active-set changes (the method is finite, so the
/// bound only catches numerical cycling).
pub fn solve(qp: &DenseQp, max_changes: usize) -> Result<DenseQpSolution, DenseQpError> {
    let n = qp.hessian.nrows();
    let m = qp.normals.ncols();
    let (mut x, mut active) = unconstrained_start(qp)?;
    let norms: Vec<f64> = (0..m).map(|i| qp.normals.column(i).norm()).collect();
    let mut changes = 0;
    let mut reference = None;
    while let Some(p) = most_violated(qp, &norms, &x, &mut reference) {
        let np = qp.normals.column(p);
        let mut up = 0.0;
        loop {
            if changes >= max_changes {
                return Err(DenseQpError::ChangeLimit(changes));
            }
            let q = active.len();
            let d = active.j.tr_mul(&np);
            let outside = d.rows(q, n - q).norm();
            let z = if outside > DEPENDENT * d.norm() {
                active.j.columns(q, n - q) * d.rows(q, n - q)
            } else {
                DVector::zeros(n)
            };
            let rr = active.dual_direction(&d);
            let (t1, block) = partial_step(&rr, &active.multipliers);
            // Full step: row p holds with equality.
            let zn = z.dot(&np);
            let t2 = if zn > 0.0 {
                -(np.dot(&x) - qp.lower[p]) / zn
            } else {
                f64::INFINITY
            };
            let t = t1.min(t2);
            if !t.is_finite() {
                return Err(DenseQpError::Infeasible(p));
            }
            changes += 1;
            if t2.is_finite() {
                x.axpy(t, &z, 1.0);
            }
            for (u, r) in active.multipliers.iter_mut().zip(&rr) {
                *u -= t * r;
            }
            up += t;
            if t2 <= t1 {
                active.add(p, d, up);
                break;
            }
            active.drop(block.expect("t1 is finite"));
        }
    }
    let mut multipliers = vec![0.0; m];
    for (&row, &u) in active.rows.iter().zip(&active.multipliers) {
        multipliers[row] = u;
    }
    Ok(DenseQpSolution {
        x,
        multipliers,
        changes,
    })
}

/// Nᵀx at some earlier x of the same solve: a row whose product there exceeds b_i by more than
/// ‖N_i‖ ‖x − x_ref‖ (and a margin for round-off) holds at x too and need not be multiplied again.
struct Reference {
    x: DVector<f64>,
    norm: f64,
    products: DVector<f64>,
}

impl Reference {
    fn at(qp: &DenseQp, x: &DVector<f64>) -> Reference {
        Reference {
            x: x.clone(),
            norm: x.norm(),
            products: qp.normals.tr_mul(x),
        }
    }
}

/// The rows [`most_violated`] recomputes before it takes a new reference point, as a fraction
/// of all rows.
const RECOMPUTED_FRACTION: usize = 4;

/// The row with the most negative N_iᵀx − b_i relative to ‖N_i‖, if any violates its
/// tolerance. Rows that certainly hold (by `reference`) are skipped; every other row's N_iᵀx is
/// the column's dot product, as in Nᵀx, so the row found is the one a full product would give.
fn most_violated(
    qp: &DenseQp,
    norms: &[f64],
    x: &DVector<f64>,
    reference: &mut Option<Reference>,
) -> Option<usize> {
    let m = qp.lower.len();
    let xn = x.norm();
    let mut candidates = Vec::new();
    if let Some(r) = reference.as_ref() {
        let moved = (x - &r.x).norm();
        for (i, (&si, &bi)) in r.products.iter().zip(qp.lower).enumerate() {
            // fl(N_iᵀx) ≥ fl(N_iᵀx_ref) − ‖N_i‖ (‖x − x_ref‖ + γ (‖x‖ + ‖x_ref‖)), γ ≥ nε.
            let reach = norms[i] * (moved + ROUND_OFF * (xn + r.norm));
            let lower = si - bi - reach;
            let margin = ROUND_OFF * (si.abs() + bi.abs() + reach);
            // A NaN leaves the row a candidate.
            let certainly_holds = lower > margin;
            if !certainly_holds {
                candidates.push(i);
            }
        }
    }
    if reference.is_none() || candidates.len() * RECOMPUTED_FRACTION > m {
        *reference = Some(Reference::at(qp, x));
        candidates = (0..m).collect();
    }
    let r = reference.as_ref().expect("set above");
    let same_point = r.x == *x;
    let mut worst: Option<(usize, f64)> = None;
    for i in candidates {
        let bi = qp.lower[i];
        let si = if same_point {
            r.products[i]
        } else {
            qp.normals.column(i).dot(x)
        };
        let slack = si - bi;
        if slack >= -FEASIBILITY * (1.0 + bi.abs() + norms[i] * xn) {
            continue;
        }
        // A violated zero row comes first: no step can mend it, and `solve` reports it.
        let scaled = if norms[i] == 0.0 {
            f64::NEG_INFINITY
        } else {
            slack / norms[i]
        };
        if worst.is_none_or(|(_, w)| scaled < w) {
            worst = Some((i, scaled));
        }
    }
    worst.map(|(i, _)| i)
}

/// Bound on the relative round-off of a dot product of the QP's size (n ε for n up to ~10⁴),
/// with room to spare; it only decides which rows are recomputed.
const ROUND_OFF: f64 = 1e-11;

/// The same QP by clarabel's interior-point method (`settings` its tolerances): the reference
/// the tests check [`solve`] against and the alternative `benches/qp.rs` times it against.
/// Nᵀx ≥ b is posed as −Nᵀx + s = −b, s ≥ 0. `None` unless clarabel reports it solved.
pub fn solve_by_clarabel(qp: &DenseQp, settings: DefaultSettings<f64>) -> Option<DVector<f64>> {
    let (n, m) = qp.normals.shape();
    let (mut pr, mut pc, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            pr.push(i);
            pc.push(j);
            pv.push(qp.hessian[(i, j)]);
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, pr, pc, pv);
    let (mut ar, mut ac, mut av) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..m {
        for j in 0..n {
            ar.push(i);
            ac.push(j);
            av.push(-qp.normals[(j, i)]);
        }
    }
    let a = CscMatrix::new_from_triplets(m, n, ar, ac, av);
    let b: Vec<f64> = qp.lower.iter().map(|v| -v).collect();
    let q: Vec<f64> = qp.gradient.iter().copied().collect();
    let cones = [NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    QpStatus::from(solver.solution.status)
        .solved()
        .then(|| DVector::from_column_slice(&solver.solution.x))
}
