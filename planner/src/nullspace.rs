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
//! is already nearly in null(J) is projected in correction form without refinement
//! (`reproject`). The symbolic factorization is built once, from the pattern, since the pattern
//! is the same at every iterate; the solves are our own, on many right-hand sides at once, row by
//! row (`Rows`).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Par, Side};
use multiversion::multiversion;
use nalgebra::DMatrix;

/// Shift of the (2,2) block that makes K quasi-definite, and the dynamic regularization of
/// pivots that come out smaller than `PIVOT_EPSILON` with the wrong sign.
const SHIFT: f64 = 1e-12;
const PIVOT_DELTA: f64 = 1e-10;
const PIVOT_EPSILON: f64 = 1e-14;
/// Refinement steps of every solve but the re-projection's.
const REFINEMENT_STEPS: usize = 3;
/// The re-projection's: none. Its error is relative to the small correction; measured on P1,
/// |J_E Z| ≤ 4e-9 without refinement (falling to 4e-12 at the solution), 6e-11 with one step,
/// which made it 2.8 times as costly (28 against 10 ms); the step's null-space part then leaks at most 4e-9 ‖p_z‖₁ into
/// the linearized equalities, far below the 1e-6 feasibility tolerance.
const REPROJECTION_REFINEMENT_STEPS: usize = 0;

/// The factored augmented matrix of one iterate.
pub struct NullSpace {
    n: usize,
    m: usize,
    symbolic: SymbolicCholesky<usize>,
    /// The simplicial factor's pattern: column j's entries are `col_ptr[j]..col_ptr[j + 1]` of
    /// `row_idx` and `values`, its diagonal first (D), then L's entries below it.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// The fill-reducing order: row i of the permuted K is row `order[i]` of K, and row i of K
    /// is row `position[i]` of the permuted K.
    order: Vec<usize>,
    position: Vec<usize>,
    signs: Vec<i8>,
    /// J_E as (row, column, value), for the right-hand sides of the re-projection.
    jacobian: Vec<(usize, usize, f64)>,
    /// J_E's entries at their places in the permuted K: (position of row n + i, position of
    /// column j, value), for the residuals of the refinement.
    permuted_jacobian: Vec<(usize, usize, f64)>,
    /// K's pattern and the order of its values (built once; `refactor` scatters new values).
    pattern: AugmentedPattern,
}

/// The upper triangle of K − δ·diag(0, I): its pattern, and where each of its values goes.
struct AugmentedPattern {
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
}

impl AugmentedPattern {
    fn new(n: usize, m: usize, jacobian: &[(usize, usize, f64)]) -> Result<Self, NullSpaceError> {
        let mut pairs = Vec::with_capacity(jacobian.len() + n + m);
        pairs.extend(jacobian.iter().map(|&(i, j, _)| Pair::new(j, n + i)));
        pairs.extend((0..n + m).map(|j| Pair::new(j, j)));
        let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(n + m, n + m, &pairs)
            .map_err(|e| NullSpaceError::Pattern(format!("{e:?}")))?;
        Ok(AugmentedPattern { symbolic, argsort })
    }

    /// K − δ·diag(0, I) for J_E given by triplets in the pattern's order.
    fn matrix(
        &self,
        n: usize,
        m: usize,
        jacobian: &[(usize, usize, f64)],
    ) -> Result<SparseColMat<usize, f64>, NullSpaceError> {
        let mut values = Vec::with_capacity(jacobian.len() + n + m);
        values.extend(jacobian.iter().map(|t| t.2));
        values.extend((0..n + m).map(|j| if j < n { 1.0 } else { -SHIFT }));
        SparseColMat::new_from_argsort(self.symbolic.clone(), &self.argsort, &values)
            .map_err(|e| NullSpaceError::Pattern(format!("{e:?}")))
    }
}

/// Why the factorization failed.
#[derive(Debug, thiserror::Error)]
pub enum NullSpaceError {
    #[error("the augmented matrix could not be built: {0}")]
    Pattern(String),
    #[error("the LDLᵀ factorization of the augmented matrix failed: {0}")]
    Factorization(String),
}

/// Right-hand sides of K stored row by row (row i's k entries contiguous), so that each entry
/// of the factor updates every column in one contiguous, vectorized pass; faer's column-major
/// solve reads the factor once per four columns. Each column's arithmetic is the same whatever k
/// is, so splitting the columns between threads does not change a bit.
struct Rows {
    k: usize,
    data: Vec<f64>,
}

impl Rows {
    fn zeros(rows: usize, k: usize) -> Self {
        Rows {
            k,
            data: vec![0.0; rows * k],
        }
    }

    fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.k..(i + 1) * self.k]
    }

    fn row_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self.data[i * self.k..(i + 1) * self.k]
    }

    /// Columns `range` of `self` as their own rows, padded with zero columns to a multiple of
    /// [`LANES`] (zero columns stay zero through every solve).
    fn columns(&self, range: std::ops::Range<usize>) -> Rows {
        let k = range.len().div_ceil(LANES) * LANES;
        let mut out = Rows::zeros(self.data.len() / self.k.max(1), k);
        if k > 0 {
            for (dst, src) in out.data.chunks_mut(k).zip(self.data.chunks(self.k)) {
                dst[..range.len()].copy_from_slice(&src[range.clone()]);
            }
        }
        out
    }

    /// Writes the first `width` columns of `part` into columns `start..` of `self`.
    fn set_columns(&mut self, start: usize, width: usize, part: &Rows) {
        if width == 0 {
            return;
        }
        for (dst, src) in self.data.chunks_mut(self.k).zip(part.data.chunks(part.k)) {
            dst[start..start + width].copy_from_slice(&src[..width]);
        }
    }
}

/// The refined minimum-norm solve's cost in columns of the unrefined multi-column solve
/// (measured on P1: 2.3 against 0.12 ms per column). On P1 the split falls at 48 of the 77
/// columns (blocks of [`LANES`]), the other thread taking 29 after p.
const MINIMUM_NORM_COLUMNS: usize = 19;

/// The block width of the row kernels: 8 doubles, so that the compiler's vector code has no
/// remainder loop (the column blocks are padded to it).
const LANES: usize = 8;

/// a −= s·b, entry by entry, in blocks of [`LANES`]. Each block of b is copied before a's is
/// updated, which tells the compiler that they do not overlap, so the block is one vector
/// operation.
#[inline(always)]
fn subtract_scaled(a: &mut [f64], s: f64, b: &[f64]) {
    let (a_blocks, a_rest) = a.as_chunks_mut::<LANES>();
    let (b_blocks, b_rest) = b.as_chunks::<LANES>();
    for (x, y) in a_blocks.iter_mut().zip(b_blocks) {
        let (y, mut v) = (*y, *x);
        for l in 0..LANES {
            v[l] -= s * y[l];
        }
        *x = v;
    }
    for (x, y) in a_rest.iter_mut().zip(b_rest) {
        *x -= s * y;
    }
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
        let pattern = AugmentedPattern::new(n, m, &jacobian)?;
        let k = pattern.matrix(n, m, &jacobian)?;
        // Simplicial: the row-major solves below read its pattern directly.
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(k.symbolic(), Side::Upper, SymmetricOrdering::Amd, params)
                .map_err(|e| NullSpaceError::Pattern(format!("{e:?}")))?;
        let SymbolicCholeskyRaw::Simplicial(simplicial) = symbolic.raw() else {
            return Err(NullSpaceError::Pattern(
                "faer chose a supernodal factor".into(),
            ));
        };
        let col_ptr = simplicial.col_ptr().to_vec();
        let row_idx = simplicial.row_idx().to_vec();
        let order: Vec<usize> = match symbolic.perm() {
            Some(perm) => perm.arrays().0.to_vec(),
            None => (0..n + m).collect(),
        };
        let mut position = vec![0; n + m];
        for (i, &o) in order.iter().enumerate() {
            position[o] = i;
        }
        let signs = (0..n + m).map(|i| if i < n { 1 } else { -1 }).collect();
        let mut this = NullSpace {
            n,
            m,
            values: vec![0.0; symbolic.len_val()],
            symbolic,
            col_ptr,
            row_idx,
            order,
            position,
            signs,
            jacobian: Vec::new(),
            permuted_jacobian: Vec::new(),
            pattern,
        };
        this.set_jacobian(jacobian);
        this.factor_matrix(&k)?;
        Ok(this)
    }

    fn set_jacobian(&mut self, jacobian: Vec<(usize, usize, f64)>) {
        let (n, position) = (self.n, &self.position);
        self.permuted_jacobian = jacobian
            .iter()
            .map(|&(i, j, v)| (position[n + i], position[j], v))
            .collect();
        self.jacobian = jacobian;
    }

    /// Refactors K for a new J_E: numerically only when its triplets come in the same pattern
    /// and order as before (an NLP's Jacobian code emits them so), from scratch otherwise.
    pub fn refactor(&mut self, triplets: &[(usize, usize, f64)]) -> Result<(), NullSpaceError> {
        if !self.update_values(triplets) {
            *self = NullSpace::new(self.n, self.m, triplets)?;
            return Ok(());
        }
        let k = self.pattern.matrix(self.n, self.m, &self.jacobian)?;
        self.factor_matrix(&k)
    }

    /// Copies the values of J_E's triplets (rows < m_E) into the stored ones, in place; false
    /// when their pattern or order differs from the stored one's (the values are then partly
    /// overwritten, and the caller factors from scratch). In place, because copying the
    /// triplets and rebuilding their permuted copy cost 1–1.4 ms of a 5 ms refactorization on P1.
    fn update_values(&mut self, triplets: &[(usize, usize, f64)]) -> bool {
        let mut rows = triplets.iter().filter(|t| t.0 < self.m);
        for (own, permuted) in self.jacobian.iter_mut().zip(&mut self.permuted_jacobian) {
            match rows.next() {
                Some(&(i, j, v)) if (i, j) == (own.0, own.1) => {
                    own.2 = v;
                    permuted.2 = v;
                }
                _ => return false,
            }
        }
        rows.next().is_none()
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

    /// Solves K X = B for every column of `b` ((n + m_E) × k), with `steps` refinement steps,
    /// all in the factor's order.
    fn solve_refined(&self, b: &Rows, steps: usize) -> Rows {
        let mut permuted = Rows::zeros(self.order.len(), b.k);
        for (i, &from) in self.order.iter().enumerate() {
            permuted.row_mut(i).copy_from_slice(b.row(from));
        }
        let x = self.refined_in_order(permuted, steps);
        let mut out = Rows::zeros(self.order.len(), b.k);
        for (i, &to) in self.order.iter().enumerate() {
            out.row_mut(to).copy_from_slice(x.row(i));
        }
        out
    }

    /// The refined solve of b, in the factor's order.
    fn refined_in_order(&self, mut x: Rows, steps: usize) -> Rows {
        let b = (steps > 0).then(|| x.data.clone());
        self.ldlt_solve(&mut x);
        let Some(b) = b else {
            return x;
        };
        let mut r = Rows::zeros(self.order.len(), x.k);
        for _ in 0..steps {
            r.data.copy_from_slice(&b);
            self.subtract_product(&x, &mut r);
            self.ldlt_solve(&mut r);
            for (xi, di) in x.data.iter_mut().zip(&r.data) {
                *xi += di;
            }
        }
        x
    }

    /// Projections of the columns of `v` (n × k) onto null(J_E), two halves in parallel.
    pub fn project(&self, v: &DMatrix<f64>) -> DMatrix<f64> {
        let mut rhs = Rows::zeros(self.n + self.m, v.ncols());
        for i in 0..self.n {
            for (j, value) in rhs.row_mut(i).iter_mut().enumerate() {
                *value = v[(i, j)];
            }
        }
        let x = self.solve_in_halves(&rhs, REFINEMENT_STEPS);
        DMatrix::from_fn(self.n, v.ncols(), |i, j| x.row(i)[j])
    }

    /// Projections of columns `v` (n × k) that are already close to null(J_E), in correction
    /// form: p = v − c with c the minimum-norm solution of J_E c = J_E v, unrefined. The solve's
    /// error is then relative to the small c (the SQP's basis moves by O(step) per iteration):
    /// J_E p is as small as after three refinement steps of [`NullSpace::project`], and p is
    /// within about 1e-4 ‖c‖ of the orthogonal projection (`tests/nullspace.rs`).
    pub fn reproject(&self, v: &DMatrix<f64>) -> DMatrix<f64> {
        self.reproject_beside(v, v.ncols() / 2, || ()).0
    }

    /// [`NullSpace::reproject`], and the minimum-norm solution of J_E p = b
    /// ([`NullSpace::minimum_norm`]) on the same two threads. The thread that solves for p takes
    /// fewer of the columns: measured on P1, the refined single solve costs about as much as
    /// [`MINIMUM_NORM_COLUMNS`] columns of the unrefined multi-column one.
    pub fn reproject_and_minimum_norm(
        &self,
        v: &DMatrix<f64>,
        b: &[f64],
    ) -> (DMatrix<f64>, Vec<f64>) {
        let split = (v.ncols() + MINIMUM_NORM_COLUMNS).div_ceil(2 * LANES) * LANES;
        self.reproject_beside(v, split.min(v.ncols()), || self.minimum_norm(b))
    }

    /// The re-projection of columns `0..split` on one thread, and of the others after `beside`
    /// on the other.
    fn reproject_beside<T: Send>(
        &self,
        v: &DMatrix<f64>,
        split: usize,
        beside: impl FnOnce() -> T + Send,
    ) -> (DMatrix<f64>, T) {
        let (n, k) = (self.n, v.ncols());
        // Each part builds its right-hand side J_E v directly in the factor's order.
        let corrections = |columns: std::ops::Range<usize>| -> Rows {
            let width = columns.len().div_ceil(LANES) * LANES;
            let mut v_rows = Rows::zeros(n, width);
            for (c, j) in columns.enumerate() {
                for (i, value) in v.column(j).iter().enumerate() {
                    v_rows.data[i * width + c] = *value;
                }
            }
            let mut rhs = Rows::zeros(n + self.m, width);
            add_jacobian_product(&self.jacobian, &self.position[n..], &v_rows, &mut rhs);
            self.refined_in_order(rhs, REPROJECTION_REFINEMENT_STEPS)
        };
        let (left, (right, other)) = rayon::join(
            || corrections(0..split),
            || {
                let other = beside();
                (corrections(split..k), other)
            },
        );
        let projected = DMatrix::from_fn(n, k, |i, j| {
            let row = self.position[i];
            let c = if j < split {
                left.row(row)[j]
            } else {
                right.row(row)[j - split]
            };
            v[(i, j)] - c
        });
        (projected, other)
    }

    /// [`NullSpace::solve_refined`] on the two halves of the columns in parallel (rayon): the
    /// columns are independent solves, so the bits are those of one thread.
    fn solve_in_halves(&self, rhs: &Rows, steps: usize) -> Rows {
        let half = rhs.k / 2;
        let (left, right) = rayon::join(
            || self.solve_refined(&rhs.columns(0..half), steps),
            || self.solve_refined(&rhs.columns(half..rhs.k), steps),
        );
        let mut x = Rows::zeros(self.n + self.m, rhs.k);
        x.set_columns(0, half, &left);
        x.set_columns(half, rhs.k - half, &right);
        x
    }

    /// The minimum-norm p with J_E p = b.
    pub fn minimum_norm(&self, b: &[f64]) -> Vec<f64> {
        let mut rhs = Rows::zeros(self.n + self.m, 1);
        rhs.data[self.n..].copy_from_slice(b);
        let x = self.solve_refined(&rhs, REFINEMENT_STEPS);
        x.data[..self.n].to_vec()
    }

    /// The multipliers μ = argmin ‖c + J_Eᵀ μ‖ and the residual c + J_Eᵀ μ (the part of c in
    /// null(J_E)).
    pub fn least_squares_multipliers(&self, c: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut rhs = Rows::zeros(self.n + self.m, 1);
        for (r, v) in rhs.data.iter_mut().zip(c) {
            *r = -v;
        }
        let x = self.solve_refined(&rhs, REFINEMENT_STEPS);
        let residual = x.data[..self.n].iter().map(|v| -v).collect();
        (x.data[self.n..].to_vec(), residual)
    }

    /// y ← L⁻ᵀ D⁻¹ L⁻¹ y on the factor's own order.
    fn ldlt_solve(&self, y: &mut Rows) {
        if y.k == 1 {
            return self.ldlt_solve_one(&mut y.data);
        }
        ldlt_solve_rows(&self.col_ptr, &self.row_idx, &self.values, y);
    }

    /// [`NullSpace::ldlt_solve`] for one right-hand side, skipping its zero entries in the
    /// forward pass (the minimum-norm solve's first n are zero).
    fn ldlt_solve_one(&self, y: &mut [f64]) {
        let dim = self.order.len();
        for j in 0..dim {
            let yj = y[j];
            if yj != 0.0 {
                for p in self.col_ptr[j] + 1..self.col_ptr[j + 1] {
                    y[self.row_idx[p]] -= self.values[p] * yj;
                }
            }
        }
        for j in (0..dim).rev() {
            let diagonal = self.col_ptr[j];
            let mut v = y[j] / self.values[diagonal];
            for p in diagonal + 1..self.col_ptr[j + 1] {
                v -= self.values[p] * y[self.row_idx[p]];
            }
            y[j] = v;
        }
    }

    /// r −= P K Pᵀ x with the unshifted K, x and r in the factor's order.
    fn subtract_product(&self, x: &Rows, r: &mut Rows) {
        subtract_product_rows(&self.position[..self.n], &self.permuted_jacobian, x, r);
    }
}

/// The row kernels below are compiled twice, for the baseline x86-64 (SSE2) and for AVX2, and
/// run as the CPU allows (detected once): their blocks of [`LANES`] are then two 4-wide vector
/// operations instead of four 2-wide ones. The operations and their order are the same, and
/// Rust contracts no a·b + c into an FMA, so the bits are too. Measured on P1's matrix: the
/// re-projection of its 77 columns 5.8 → 3.0 ms (AVX-512 for the solve alone: 4.5–4.9 ms).
///
/// y ← L⁻ᵀ D⁻¹ L⁻¹ y for the simplicial factor (`col_ptr`, `row_idx`, `values`: column j's
/// diagonal D_jj first, then L's entries below it), y's rows in the factor's order.
#[multiversion(targets("x86_64+avx2"))]
fn ldlt_solve_rows(col_ptr: &[usize], row_idx: &[usize], values: &[f64], y: &mut Rows) {
    let k = y.k;
    let dim = col_ptr.len() - 1;
    for j in 0..dim {
        let entries = col_ptr[j] + 1..col_ptr[j + 1];
        let (head, tail) = y.data.split_at_mut((j + 1) * k);
        let yj = &head[j * k..];
        if yj.iter().all(|v| *v == 0.0) {
            continue;
        }
        for p in entries {
            let i = row_idx[p] - j - 1;
            subtract_scaled(&mut tail[i * k..(i + 1) * k], values[p], yj);
        }
    }
    for j in (0..dim).rev() {
        let diagonal = col_ptr[j];
        let (head, tail) = y.data.split_at_mut((j + 1) * k);
        let yj = &mut head[j * k..];
        let d = values[diagonal];
        yj.iter_mut().for_each(|v| *v /= d);
        for p in diagonal + 1..col_ptr[j + 1] {
            let i = row_idx[p] - j - 1;
            subtract_scaled(yj, values[p], &tail[i * k..(i + 1) * k]);
        }
    }
}

/// r −= P K Pᵀ x for the unshifted K: its identity block on the rows `identity`, and J_E's
/// entries (row, column, value) at their permuted places in both of K's off-diagonal blocks.
#[multiversion(targets("x86_64+avx2"))]
fn subtract_product_rows(
    identity: &[usize],
    permuted_jacobian: &[(usize, usize, f64)],
    x: &Rows,
    r: &mut Rows,
) {
    if x.k == 1 {
        let (x, r) = (&x.data, &mut r.data);
        for &i in identity {
            r[i] -= x[i];
        }
        for &(row, col, v) in permuted_jacobian {
            r[col] -= v * x[row];
            r[row] -= v * x[col];
        }
        return;
    }
    for &i in identity {
        subtract_scaled(r.row_mut(i), 1.0, x.row(i));
    }
    for &(row, col, v) in permuted_jacobian {
        subtract_scaled(r.row_mut(col), v, x.row(row));
        subtract_scaled(r.row_mut(row), v, x.row(col));
    }
}

/// rhs += J_E v, row i of J_E v going to rhs's row `rows[i]` (J_E as (i, j, value), v by rows).
#[multiversion(targets("x86_64+avx2"))]
fn add_jacobian_product(
    jacobian: &[(usize, usize, f64)],
    rows: &[usize],
    v: &Rows,
    rhs: &mut Rows,
) {
    for &(row, col, value) in jacobian {
        subtract_scaled(rhs.row_mut(rows[row]), -value, v.row(col));
    }
}
