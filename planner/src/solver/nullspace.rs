//! A rough projection onto the equality Jacobian's null space, through one sparse factorization
//! of the augmented matrix: what [`crate::solver::coordinate_basis`] chooses its basic and nonbasic
//! variables from (at the first iterate, and whenever it chooses them anew).
//!
//! With J = J_E (m_E × n) the augmented matrix
//!
//! K = [ I  Jᵀ ]
//!     [ J  0  ]      ((n + m_E) × (n + m_E))
//!
//! gives the projection of v onto null(J) in correction form: v − c, with c the minimum-norm
//! solution of J c = J v (`K [c; μ] = [0; J v]`). K is factored as LDLᵀ of the quasi-definite
//! K − δ·diag(0, I) (every pivot's sign is known, so the fill-reducing order needs no pivoting),
//! without refinement: the shift leaves c with a relative error of about 1e-4 (measured in
//! `tests/nullspace.rs`), which is plenty for choosing pivots, while J(v − c) is as small as an
//! exact solve leaves it. The solves are our own, on many right-hand sides at once, row by row
//! (`Rows`).

use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use multiversion::multiversion;
use nalgebra::DMatrix;

use crate::solver::ldlt::{regularized_ldlt, Regularization};

/// Shift of the (2,2) block that makes K quasi-definite, and the dynamic regularization of
/// pivots that come out smaller than `PIVOT_EPSILON` with the wrong sign.
const SHIFT: f64 = 1e-12;
const PIVOT_DELTA: f64 = 1e-10;
const PIVOT_EPSILON: f64 = 1e-14;

/// The factored augmented matrix.
pub struct NullSpace {
    n: usize,
    m: usize,
    /// The simplicial factor's pattern: column j's entries are `col_ptr[j]..col_ptr[j + 1]` of
    /// `row_idx` and `values`, its diagonal first (D), then L's entries below it.
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// The fill-reducing order: row i of K is row `position[i]` of the permuted K.
    position: Vec<usize>,
    /// J_E as (row, column, value), for the right-hand sides J_E v.
    jacobian: Vec<(usize, usize, f64)>,
}

/// The upper triangle of K − δ·diag(0, I) for J_E given by triplets, in compressed columns:
/// column j < n holds the identity's 1, column n + i row i of J_E (its entries sorted by column,
/// duplicates added in the order given) and −δ on the diagonal.
fn augmented_matrix(
    n: usize,
    m: usize,
    jacobian: &[(usize, usize, f64)],
) -> Result<SparseColMat<usize, f64>, NullSpaceError> {
    if let Some(&(i, j, _)) = jacobian.iter().find(|t| t.0 >= m || t.1 >= n) {
        return Err(NullSpaceError::Pattern(format!(
            "entry ({i}, {j}) outside J_E's {m} × {n}"
        )));
    }
    let mut start = vec![0usize; m + 1];
    for &(i, _, _) in jacobian {
        start[i + 1] += 1;
    }
    for i in 0..m {
        start[i + 1] += start[i];
    }
    let mut next = start.clone();
    let mut by_row = vec![(0usize, 0.0); jacobian.len()];
    for &(i, j, v) in jacobian {
        by_row[next[i]] = (j, v);
        next[i] += 1;
    }
    let (mut col_ptr, mut row_idx, mut values) =
        (Vec::with_capacity(n + m + 1), Vec::new(), Vec::new());
    col_ptr.push(0);
    for j in 0..n {
        row_idx.push(j);
        values.push(1.0);
        col_ptr.push(row_idx.len());
    }
    for i in 0..m {
        let row = &mut by_row[start[i]..start[i + 1]];
        row.sort_by_key(|&(j, _)| j);
        for (k, &(j, v)) in row.iter().enumerate() {
            if k > 0 && row[k - 1].0 == j {
                *values.last_mut().expect("an entry of this column") += v;
            } else {
                row_idx.push(j);
                values.push(v);
            }
        }
        row_idx.push(n + i);
        values.push(-SHIFT);
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(n + m, n + m, col_ptr, None, row_idx);
    Ok(SparseColMat::new(symbolic, values))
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
}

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
        let k = augmented_matrix(n, m, &jacobian)?;
        // Simplicial: the row-major solves below read its pattern directly.
        let signs: Vec<i8> = (0..n + m).map(|i| if i < n { 1 } else { -1 }).collect();
        let regularization = Regularization {
            signs: &signs,
            delta: PIVOT_DELTA,
            epsilon: PIVOT_EPSILON,
        };
        let (symbolic, values) = regularized_ldlt(
            k.as_ref(),
            SupernodalThreshold::FORCE_SIMPLICIAL,
            regularization,
        )
        .map_err(|e| NullSpaceError::Factorization(e.to_string()))?;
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
        Ok(NullSpace {
            n,
            m,
            col_ptr,
            row_idx,
            values,
            position,
            jacobian,
        })
    }

    /// The projections of the columns of `v` (n × k) onto null(J_E) in correction form,
    /// v − c with c the unrefined minimum-norm solution of J_E c = J_E v; the two halves of the
    /// columns on two threads.
    pub fn rough_projection(&self, v: &DMatrix<f64>) -> DMatrix<f64> {
        let (n, k) = (self.n, v.ncols());
        // Each half builds its right-hand side J_E v directly in the factor's order.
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
            ldlt_solve_rows(&self.col_ptr, &self.row_idx, &self.values, &mut rhs);
            rhs
        };
        let split = k / 2;
        let (left, right) = rayon::join(|| corrections(0..split), || corrections(split..k));
        DMatrix::from_fn(n, k, |i, j| {
            let row = self.position[i];
            let c = if j < split {
                left.row(row)[j]
            } else {
                right.row(row)[j - split]
            };
            v[(i, j)] - c
        })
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
