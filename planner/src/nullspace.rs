//! The equality Jacobian's null space and range space through one sparse factorization.
//!
//! With J = J_E (m_E × n) the augmented matrix
//!
//! K = [ I  Jᵀ ]
//!     [ J  0  ]      ((n + m_E) × (n + m_E))
//!
//! gives, from one solve each: the projection of v onto null(J) (`K [p; μ] = [v; 0]` ⇒
//! p = v − Jᵀ(JJᵀ)⁻¹Jv), the minimum-norm solution of J p = b (`K [p; μ] = [0; b]`) and the
//! least-squares multipliers of a gradient c (`K [r; μ] = [−c; 0]` ⇒ μ = argmin ‖c + Jᵀμ‖,
//! r = −(c + Jᵀμ)). K is factored as LDLᵀ of the quasi-definite K − δ·diag(0, I) (every pivot's
//! sign is known, so the fill-reducing order needs no pivoting); three steps of iterative
//! refinement against K itself remove the δ shift (measured: each step gains 2–3 digits, and
//! three reach the κ(J)²ε accuracy of dense least squares in `tests/nullspace.rs`). A basis that
//! is already nearly in null(J) is projected in correction form with one refinement step
//! (`reproject`). The symbolic factorization is built once, from the pattern, since the pattern
//! is the same at every iterate.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, MatMut, Par, Side};

/// Shift of the (2,2) block that makes K quasi-definite, and the dynamic regularization of
/// pivots that come out smaller than `PIVOT_EPSILON` with the wrong sign.
const SHIFT: f64 = 1e-12;
const PIVOT_DELTA: f64 = 1e-10;
const PIVOT_EPSILON: f64 = 1e-14;
const REFINEMENT_STEPS: usize = 3;
/// Refinement of [`NullSpace::reproject`]'s correction solve.
const REPROJECTION_REFINEMENT_STEPS: usize = 1;

/// The factored augmented matrix of one iterate.
pub struct NullSpace {
    n: usize,
    m: usize,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
    signs: Vec<i8>,
    /// J_E as (row, column, value), for the residuals of the refinement.
    jacobian: Vec<(usize, usize, f64)>,
}

/// Why the factorization failed.
#[derive(Debug, thiserror::Error)]
pub enum NullSpaceError {
    #[error("the augmented matrix could not be built: {0}")]
    Pattern(String),
    #[error("the LDLᵀ factorization of the augmented matrix failed: {0}")]
    Factorization(String),
}

impl NullSpace {
    /// Factors K for J_E given as triplets over rows `0..m` (rows ≥ m are ignored).
    pub fn new(
        n: usize,
        m: usize,
        triplets: &[(usize, usize, f64)],
    ) -> Result<Self, NullSpaceError> {
        let jacobian: Vec<(usize, usize, f64)> =
            triplets.iter().copied().filter(|t| t.0 < m).collect();
        let k = shifted_matrix(n, m, &jacobian)?;
        let symbolic = factorize_symbolic_cholesky(
            k.symbolic(),
            Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| NullSpaceError::Pattern(format!("{e:?}")))?;
        let signs = (0..n + m).map(|i| if i < n { 1 } else { -1 }).collect();
        let mut this = NullSpace {
            n,
            m,
            values: vec![0.0; symbolic.len_val()],
            symbolic,
            signs,
            jacobian,
        };
        this.factor_matrix(&k)?;
        Ok(this)
    }

    /// Refactors K for a new J_E with the same pattern.
    pub fn refactor(&mut self, triplets: &[(usize, usize, f64)]) -> Result<(), NullSpaceError> {
        self.jacobian.clear();
        self.jacobian
            .extend(triplets.iter().copied().filter(|t| t.0 < self.m));
        let k = shifted_matrix(self.n, self.m, &self.jacobian)?;
        self.factor_matrix(&k)
    }

    fn factor_matrix(&mut self, k: &SparseColMat<usize, f64>) -> Result<(), NullSpaceError> {
        let par = Par::Seq;
        let mut mem = MemBuffer::new(
            self.symbolic
                .factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
        );
        let regularization = LdltRegularization {
            dynamic_regularization_signs: Some(&self.signs),
            dynamic_regularization_delta: PIVOT_DELTA,
            dynamic_regularization_epsilon: PIVOT_EPSILON,
        };
        self.symbolic
            .factorize_numeric_ldlt(
                &mut self.values,
                k.as_ref(),
                Side::Upper,
                regularization,
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| NullSpaceError::Factorization(format!("{e:?}")))?;
        Ok(())
    }

    /// Solves K X = B in place for every column of `rhs` ((n + m_E) × k).
    pub fn solve(&self, rhs: MatMut<'_, f64>) {
        self.solve_refined(rhs, REFINEMENT_STEPS);
    }

    /// [`NullSpace::solve`] with `steps` refinement steps.
    fn solve_refined(&self, mut rhs: MatMut<'_, f64>, steps: usize) {
        let b = rhs.to_owned();
        self.shifted_solve(rhs.as_mut());
        for _ in 0..steps {
            let mut r = b.clone();
            self.subtract_product(rhs.as_ref(), r.as_mut());
            self.shifted_solve(r.as_mut());
            for j in 0..rhs.ncols() {
                for i in 0..rhs.nrows() {
                    rhs[(i, j)] += r[(i, j)];
                }
            }
        }
    }

    /// Projections of the columns of `v` (n × k) onto null(J_E), two halves in parallel.
    pub fn project(&self, v: &Mat<f64>) -> Mat<f64> {
        let mut rhs = Mat::<f64>::zeros(self.n + self.m, v.ncols());
        for j in 0..v.ncols() {
            for i in 0..self.n {
                rhs[(i, j)] = v[(i, j)];
            }
        }
        self.solve_in_halves(rhs.as_mut(), REFINEMENT_STEPS);
        rhs.subrows(0, self.n).to_owned()
    }

    /// Projections of columns `v` (n × k) that are already close to null(J_E), in correction
    /// form: p = v − c with c the minimum-norm solution of J_E c = J_E v. The solve's error is
    /// then relative to the small c, so one refinement step gives what three give in
    /// [`NullSpace::project`] (the SQP's basis moves by O(step) per iteration).
    pub fn reproject(&self, v: &Mat<f64>) -> Mat<f64> {
        let (n, k) = (self.n, v.ncols());
        let mut rhs = Mat::<f64>::zeros(n + self.m, k);
        for j in 0..k {
            for &(row, col, value) in &self.jacobian {
                rhs[(n + row, j)] += value * v[(col, j)];
            }
        }
        self.solve_in_halves(rhs.as_mut(), REPROJECTION_REFINEMENT_STEPS);
        Mat::from_fn(n, k, |i, j| v[(i, j)] - rhs[(i, j)])
    }

    /// [`NullSpace::solve_refined`] on the two halves of the columns in parallel (rayon): the
    /// columns are independent solves, so the bits are those of one thread.
    fn solve_in_halves(&self, mut rhs: MatMut<'_, f64>, steps: usize) {
        let half = rhs.ncols() / 2;
        let (left, right) = rhs.as_mut().split_at_col_mut(half);
        rayon::join(
            || self.solve_refined(left, steps),
            || self.solve_refined(right, steps),
        );
    }

    /// The minimum-norm p with J_E p = b.
    pub fn minimum_norm(&self, b: &[f64]) -> Vec<f64> {
        let mut rhs = Mat::<f64>::zeros(self.n + self.m, 1);
        for (i, v) in b.iter().enumerate() {
            rhs[(self.n + i, 0)] = *v;
        }
        self.solve(rhs.as_mut());
        (0..self.n).map(|i| rhs[(i, 0)]).collect()
    }

    /// The multipliers μ = argmin ‖c + J_Eᵀ μ‖ and the residual c + J_Eᵀ μ (the part of c in
    /// null(J_E)).
    pub fn least_squares_multipliers(&self, c: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut rhs = Mat::<f64>::zeros(self.n + self.m, 1);
        for (i, v) in c.iter().enumerate() {
            rhs[(i, 0)] = -v;
        }
        self.solve(rhs.as_mut());
        let residual = (0..self.n).map(|i| -rhs[(i, 0)]).collect();
        let mu = (0..self.m).map(|i| rhs[(self.n + i, 0)]).collect();
        (mu, residual)
    }

    fn shifted_solve(&self, rhs: MatMut<'_, f64>) {
        let par = Par::Seq;
        let mut mem = MemBuffer::new(
            self.symbolic
                .solve_in_place_scratch::<f64>(rhs.ncols(), par),
        );
        LdltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            par,
            MemStack::new(&mut mem),
        );
    }

    /// r −= K x with the unshifted K.
    fn subtract_product(&self, x: faer::MatRef<'_, f64>, mut r: MatMut<'_, f64>) {
        let n = self.n;
        for j in 0..x.ncols() {
            for i in 0..n {
                r[(i, j)] -= x[(i, j)];
            }
            for &(row, col, v) in &self.jacobian {
                r[(col, j)] -= v * x[(n + row, j)];
                r[(n + row, j)] -= v * x[(col, j)];
            }
        }
    }
}

/// The upper triangle of K − δ·diag(0, I).
fn shifted_matrix(
    n: usize,
    m: usize,
    jacobian: &[(usize, usize, f64)],
) -> Result<SparseColMat<usize, f64>, NullSpaceError> {
    let mut entries = Vec::with_capacity(jacobian.len() + n + m);
    entries.extend(jacobian.iter().map(|&(i, j, v)| Triplet::new(j, n + i, v)));
    entries.extend((0..n).map(|j| Triplet::new(j, j, 1.0)));
    entries.extend((0..m).map(|i| Triplet::new(n + i, n + i, -SHIFT)));
    SparseColMat::try_new_from_triplets(n + m, n + m, &entries)
        .map_err(|e| NullSpaceError::Pattern(format!("{e:?}")))
}
