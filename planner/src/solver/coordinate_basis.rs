//! The equality Jacobian's null space through a coordinate basis: one sparse LU of a square
//! block of J_E.
//!
//! The variables are split once into m_E basic and r = n − m_E nonbasic ones, J_E = [B N]
//! (columns permuted), with B (m_E × m_E) nonsingular. Then X = B⁻¹N (m_E × r) and
//!
//! ```text
//! Z_s = [ −X ]   (basic rows)
//!       [  I ]   (nonbasic rows),     n × r,
//! ```
//!
//! spans null(J_E). With G = Z_sᵀZ_s = I + XᵀX (r × r, Cholesky) every quantity of the
//! reduced-space step follows from B's LU and r-sized algebra:
//! - the orthogonal projection of v onto null(J_E), P v = Z_s G⁻¹ Z_sᵀ v;
//! - the minimum-norm solution of J_E p = b, p = (I − P) [B⁻¹b; 0];
//! - the least-squares multipliers of c, μ = argmin ‖c + J_Eᵀμ‖: c + J_Eᵀμ = P c, so
//!   Bᵀμ = (P c − c)_basic.
//!
//! B's LU is supernodal, always: faer's automatic choice (by its flop ratio) took the simplicial
//! LU for P1's B (m_E = 2 998 with transversal touch-downs and UA's doubled intervals), whose
//! numeric factorization took 20–30 ms per iteration against 8 ms supernodal (2026-12-19).
//!
//! This replaces the factorization of the augmented matrix [I Jᵀ; J 0] ((n + m_E) square, with
//! its fill) for every iteration: on P1, B's LU takes 3.2–3.5 ms and B⁻¹N 2.7–2.9 ms of one core,
//! against 4.2 ms and 9–10.6 ms for the augmented matrix's factorization and unrefined 77-column
//! solve, and the projections are exact to round-off (along P1 |J_E Z| ≤ 3e-13, where the
//! unrefined re-projection left 4e-9).
//! The split is chosen by Gaussian elimination with partial pivoting on the rows of an
//! approximate basis of null(J_E) ([`choose_nonbasic`]): its r pivot rows form a well-conditioned
//! block, and X = −(Z_s's basic rows) is that basis' basic rows times the block's inverse, so |X|
//! stays small (measured: max |X| 2.4 at P1's seed, 1.5 at the warm start's, at most 86 along P1).
//! It is chosen anew when |X| grows past [`GROWTH_LIMIT`], B turns singular or J_E's pattern
//! changes. J_E must have full row rank (no split gives a nonsingular B otherwise).
//! While one thread factors B, the other scatters N into X, checks J_E's pattern and gathers
//! the basic rows of the basis to be projected ([`CoordinateBasis::refactor`]).
//!
//! The bits of X, and of every iterate after it, depend on faer's and nalgebra's dense kernels,
//! which are chosen by the CPU's instruction set: the same on one thread and on many, and on every
//! machine of one kind.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{
    factorize_symbolic_lu, LuRef, LuSymbolicParams, NumericLu, SymbolicLu,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use crate::solver::nlp::Jacobian;
use crate::solver::nullspace::NullSpace;

/// Largest |X| entry kept before the split is chosen anew. κ(G) grows as its square, and the
/// projections lose about κ(G)ε of accuracy.
pub const GROWTH_LIMIT: f64 = 1e3;

/// An orthonormal basis Z of null(J_E) (n × r) and its transport T = Zᵀv (r × r) from the
/// directions v it was projected from ([`CoordinateBasis::orthonormal_projection`]).
pub type ProjectedBasis = (DMatrix<f64>, DMatrix<f64>);

/// Why the coordinate basis could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BasisError {
    #[error("the basic block's pattern could not be built: {0}")]
    Pattern(String),
    #[error("the basic block B of J_E is singular: {0}")]
    Singular(String),
}

/// Where a variable is: its column in B or in N.
#[derive(Clone, Copy, Debug)]
enum Place {
    Basic(usize),
    Nonbasic(usize),
}

/// Where a J_E triplet's value goes: B's value array, or X's column-major array (N before the
/// solve).
#[derive(Clone, Copy, Debug)]
enum Destination {
    B(usize),
    N(usize),
}

/// B's LU and X = B⁻¹N at one iterate.
pub struct CoordinateBasis {
    n: usize,
    m: usize,
    /// Variables in B's column order, then in N's.
    basic: Vec<usize>,
    nonbasic: Vec<usize>,
    /// J_E's triplet pattern (rows < m) in the order the NLP emits it, and where each
    /// triplet's value goes.
    pattern: Vec<(usize, usize)>,
    destinations: Vec<Destination>,
    /// B's pattern (compressed columns) and values.
    b_symbolic: SymbolicSparseColMat<usize>,
    b_values: Vec<f64>,
    /// B's symbolic LU (none when m = 0), its numeric LU, and the scratch of the numeric LU and
    /// of the two halves' solves, allocated once.
    lu_symbolic: Option<SymbolicLu<usize>>,
    lu_numeric: NumericLu<usize, f64>,
    scratch: [MemBuffer; 3],
    /// X = B⁻¹N (m × r) and Xᵀ (for products by nalgebra's blocked kernel, which its
    /// transposed product does not use).
    x: DMatrix<f64>,
    x_t: DMatrix<f64>,
    /// Cholesky factor of G = I + XᵀX.
    gram: Cholesky<f64, Dyn>,
    /// Largest |X| entry.
    growth: f64,
}

impl CoordinateBasis {
    /// Chooses the nonbasic variables from the rough projection of `directions` (n × r, whose
    /// projection onto null(J_E) has full rank, e.g. random ones) through the augmented matrix
    /// ([`NullSpace::rough_projection`]), and factors B, for J_E given by triplets over rows
    /// `0..m` (rows ≥ m are ignored).
    pub fn new(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        directions: &DMatrix<f64>,
    ) -> Result<Self, BasisError> {
        let equalities: Vec<(usize, usize, f64)> =
            jacobian.triplets().filter(|t| t.0 < m).collect();
        let rough = NullSpace::new(n, m, &equalities)
            .map_err(|e| BasisError::Pattern(e.to_string()))?
            .rough_projection(directions);
        Self::with_split(n, m, jacobian, &equalities, choose_nonbasic(&rough))
    }

    /// `equalities`: J_E's triplets (the rows < m of `jacobian`).
    fn with_split(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        equalities: &[(usize, usize, f64)],
        nonbasic: Vec<usize>,
    ) -> Result<Self, BasisError> {
        let mut is_nonbasic = vec![false; n];
        for &j in &nonbasic {
            is_nonbasic[j] = true;
        }
        let basic: Vec<usize> = (0..n).filter(|&j| !is_nonbasic[j]).collect();
        if basic.len() != m {
            return Err(BasisError::Singular(format!(
                "{} basic variables for {m} equality rows",
                basic.len()
            )));
        }
        let mut place = vec![Place::Basic(0); n];
        for (c, &j) in basic.iter().enumerate() {
            place[j] = Place::Basic(c);
        }
        for (c, &j) in nonbasic.iter().enumerate() {
            place[j] = Place::Nonbasic(c);
        }
        let (b_symbolic, destinations) = basic_pattern(m, equalities, &place);
        let lu_symbolic = match m {
            0 => None,
            _ => Some(
                factorize_symbolic_lu(
                    b_symbolic.as_ref(),
                    LuSymbolicParams {
                        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                        ..Default::default()
                    },
                )
                .map_err(|e| BasisError::Pattern(format!("{e:?}")))?,
            ),
        };
        let r = nonbasic.len();
        let scratch = std::array::from_fn(|k| match &lu_symbolic {
            Some(lu) if k == 0 => {
                MemBuffer::new(lu.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()))
            }
            Some(lu) => MemBuffer::new(lu.solve_in_place_scratch::<f64>(r.div_ceil(2), Par::Seq)),
            None => MemBuffer::new(StackReq::EMPTY),
        });
        let mut this = CoordinateBasis {
            n,
            m,
            basic,
            nonbasic,
            pattern: equalities.iter().map(|&(i, j, _)| (i, j)).collect(),
            destinations,
            b_values: vec![0.0; b_symbolic.row_idx().len()],
            b_symbolic,
            lu_symbolic,
            lu_numeric: NumericLu::new(),
            scratch,
            x: DMatrix::zeros(m, r),
            x_t: DMatrix::zeros(r, m),
            gram: DMatrix::<f64>::identity(r, r)
                .cholesky()
                .expect("the identity is positive definite"),
            growth: 0.0,
        };
        this.factor(jacobian, None)?;
        Ok(this)
    }

    /// Factors B for a new J_E, keeping the split unless J_E's pattern changed, B is singular
    /// or |X| grows past [`GROWTH_LIMIT`]; then the split is chosen anew as in
    /// [`CoordinateBasis::new`], from the directions `current` (the last step's basis). Returns
    /// the orthonormal projection of `current` onto the new null space and its transport
    /// ([`CoordinateBasis::orthonormal_projection`]; `None` when the projection lost rank).
    pub fn refactor(
        &mut self,
        jacobian: &Jacobian,
        current: &DMatrix<f64>,
    ) -> Result<Option<ProjectedBasis>, BasisError> {
        if let Ok(Some(current_basic)) = self.factor(jacobian, Some(current)) {
            if self.growth <= GROWTH_LIMIT {
                return Ok(self.project_gathered(current, &current_basic));
            }
        }
        *self = CoordinateBasis::new(self.n, self.m, jacobian, current)?;
        Ok(self.orthonormal_projection(current))
    }

    /// Largest |X| entry.
    pub fn growth(&self) -> f64 {
        self.growth
    }

    /// The nonbasic variables, in N's column order.
    pub fn nonbasic(&self) -> &[usize] {
        &self.nonbasic
    }

    /// B's numeric LU, X = B⁻¹N (two halves of the columns on two threads) and G's Cholesky,
    /// for J_E's triplets in the stored pattern (rows ≥ m ignored).
    ///
    /// With `current` (from [`CoordinateBasis::refactor`]), the other thread checks during B's
    /// LU that the triplets have the stored pattern and gathers `current`'s basic rows, which
    /// are returned; `None` (and no X) when the pattern differs.
    fn factor(
        &mut self,
        jacobian: &Jacobian,
        current: Option<&DMatrix<f64>>,
    ) -> Result<Option<DMatrix<f64>>, BasisError> {
        let (m, r) = (self.m, self.nonbasic.len());
        let destinations = &self.destinations;
        let rows = || jacobian.triplets().filter(|t| t.0 < m).zip(destinations);
        let (b_values, lu_numeric) = (&mut self.b_values, &mut self.lu_numeric);
        let [lu_scratch, left_scratch, right_scratch] = &mut self.scratch;
        let (symbolic, b_symbolic) = (&self.lu_symbolic, &self.b_symbolic);
        let (pattern, basic) = (&self.pattern, &self.basic);
        let (lu, (mut x, current_basic)) = rayon::join(
            || {
                b_values.iter_mut().for_each(|v| *v = 0.0);
                for (t, destination) in rows() {
                    if let Destination::B(k) = *destination {
                        b_values[k] += t.2;
                    }
                }
                let Some(symbolic) = symbolic else {
                    return Ok(());
                };
                let b = SparseColMatRef::new(b_symbolic.as_ref(), b_values);
                symbolic
                    .factorize_numeric_lu(
                        lu_numeric,
                        b,
                        Par::Seq,
                        MemStack::new(lu_scratch),
                        Default::default(),
                    )
                    .map(|_| ())
                    .map_err(|e| BasisError::Singular(format!("{e:?}")))
            },
            || {
                let mut x = DMatrix::zeros(m, r);
                for (t, destination) in rows() {
                    if let Destination::N(k) = *destination {
                        x.as_mut_slice()[k] += t.2;
                    }
                }
                let gathered = current
                    .filter(|_| same_pattern(pattern, jacobian.pattern(), m))
                    .map(|v| gather_rows(v, basic));
                (x, gathered)
            },
        );
        lu?;
        if current.is_some() && current_basic.is_none() {
            return Ok(None);
        }
        if let Some(symbolic) = &self.lu_symbolic {
            let lu = LuRef::new_unchecked(symbolic, &self.lu_numeric);
            let (left, right) = x.as_mut_slice().split_at_mut(r.div_ceil(2) * m);
            rayon::join(
                || solve_columns(lu, left, m, left_scratch),
                || solve_columns(lu, right, m, right_scratch),
            );
        }
        let mut growth = 0.0f64;
        for v in x.iter() {
            if !v.is_finite() {
                return Err(BasisError::Singular("B⁻¹N is not finite".into()));
            }
            growth = growth.max(v.abs());
        }
        let x_t = x.transpose();
        let mut g = product_by_columns(&x_t, &x);
        for k in 0..r {
            g[(k, k)] += 1.0;
        }
        self.gram = g
            .cholesky()
            .ok_or_else(|| BasisError::Singular("I + XᵀX is not positive definite".into()))?;
        self.x = x;
        self.x_t = x_t;
        self.growth = growth;
        Ok(current_basic)
    }

    /// Solves B y = b (or Bᵀ y = b) in place.
    fn solve_basic(&self, y: &mut [f64], transpose: bool) {
        let Some(symbolic) = &self.lu_symbolic else {
            return;
        };
        let lu = LuRef::new_unchecked(symbolic, &self.lu_numeric);
        let mut mem = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        let rhs = MatMut::from_column_major_slice_mut(y, self.m, 1);
        let stack = MemStack::new(&mut mem);
        if transpose {
            lu.solve_transpose_in_place_with_conj(Conj::No, rhs, Par::Seq, stack);
        } else {
            lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, stack);
        }
    }

    /// Z_sᵀ v (r) for v ∈ ℝⁿ: v_nonbasic − Xᵀ v_basic.
    fn coordinates(&self, v: &[f64]) -> DVector<f64> {
        let v_basic = DVector::from_iterator(self.m, self.basic.iter().map(|&j| v[j]));
        let mut w = -(&self.x_t * v_basic);
        for (c, &j) in self.nonbasic.iter().enumerate() {
            w[c] += v[j];
        }
        w
    }

    /// Z_s q (n) for q ∈ ℝʳ.
    fn expand(&self, q: &DVector<f64>) -> Vec<f64> {
        let xq = &self.x * q;
        let mut out = vec![0.0; self.n];
        for (c, &j) in self.basic.iter().enumerate() {
            out[j] = -xq[c];
        }
        for (c, &j) in self.nonbasic.iter().enumerate() {
            out[j] = q[c];
        }
        out
    }

    /// The orthogonal projection of v onto null(J_E): Z_s G⁻¹ Z_sᵀ v.
    pub fn project_vector(&self, v: &[f64]) -> Vec<f64> {
        self.expand(&self.gram.solve(&self.coordinates(v)))
    }

    /// The minimum-norm p with J_E p = b: p = (I − P) [B⁻¹b; 0].
    pub fn minimum_norm(&self, b: &[f64]) -> Vec<f64> {
        let mut y = b.to_vec();
        self.solve_basic(&mut y, false);
        let mut particular = vec![0.0; self.n];
        for (c, &j) in self.basic.iter().enumerate() {
            particular[j] = y[c];
        }
        let projected = self.project_vector(&particular);
        particular
            .iter()
            .zip(&projected)
            .map(|(a, b)| a - b)
            .collect()
    }

    /// The multipliers μ = argmin ‖c + J_Eᵀμ‖ and the residual c + J_Eᵀμ = P c (the part of c
    /// in null(J_E)).
    pub fn least_squares_multipliers(&self, c: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let residual = self.project_vector(c);
        let mut mu: Vec<f64> = self.basic.iter().map(|&j| residual[j] - c[j]).collect();
        self.solve_basic(&mut mu, true);
        (mu, residual)
    }

    /// An orthonormal basis of null(J_E) from the projection of the columns of `v` (n × r, of
    /// full rank), and the transport T = Z_newᵀ v (r × r).
    ///
    /// With W = Z_sᵀ v and C = G⁻¹W, P v = Z_s C; its Cholesky QR is Z_new = Z_s C R⁻¹ with
    /// RᵀR = (Z_s C)ᵀ(Z_s C) = WᵀC, so that only X·(C R⁻¹) is of size m × r; and T = (C R⁻¹)ᵀW.
    /// R has a positive diagonal, so a basis already in null(J_E) and orthonormal maps to
    /// itself.
    pub fn orthonormal_projection(&self, v: &DMatrix<f64>) -> Option<ProjectedBasis> {
        self.project_gathered(v, &gather_rows(v, &self.basic))
    }

    /// [`CoordinateBasis::orthonormal_projection`] of v with its basic rows `v_basic` gathered.
    fn project_gathered(&self, v: &DMatrix<f64>, v_basic: &DMatrix<f64>) -> Option<ProjectedBasis> {
        let r = self.nonbasic.len();
        let product = product_by_columns(&self.x_t, v_basic);
        let w = DMatrix::from_fn(r, v.ncols(), |c, k| {
            v[(self.nonbasic[c], k)] - product[(c, k)]
        });
        let c = self.gram.solve(&w);
        let s = w.tr_mul(&c);
        let s = (&s + s.transpose()) * 0.5;
        let l = s.cholesky()?.l();
        // M = C R⁻¹ = C L⁻ᵀ, i.e. L Mᵀ = Cᵀ.
        let m_t = l.solve_lower_triangular(&c.transpose())?;
        let m = m_t.transpose();
        // Z's columns in two halves on two threads, each −X M's basic rows and M's nonbasic ones
        // written column by column into its half of Z's column-major storage.
        let (n, k) = (self.n, v.ncols());
        let columns = |first: usize, z: &mut [f64]| {
            if n == 0 {
                return;
            }
            let count = z.len() / n;
            let xm = &self.x * m.columns(first, count);
            for (c, column) in z.chunks_exact_mut(n).enumerate() {
                for (&j, value) in self.basic.iter().zip(xm.column(c).iter()) {
                    column[j] = -value;
                }
                for (&j, value) in self.nonbasic.iter().zip(m.column(first + c).iter()) {
                    column[j] = *value;
                }
            }
        };
        let mut z = DMatrix::zeros(n, k);
        let (left, right) = z.as_mut_slice().split_at_mut(k / 2 * n);
        rayon::join(|| columns(0, left), || columns(k / 2, right));
        let transport = &m_t * &w;
        Some((z, transport))
    }
}

/// The rows `rows` of v, in that order.
fn gather_rows(v: &DMatrix<f64>, rows: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), v.ncols(), |c, k| v[(rows[c], k)])
}

/// Whether J_E's part (the rows < m) of the Jacobian pattern `jacobian` is `pattern`.
fn same_pattern(pattern: &[(usize, usize)], jacobian: &[(usize, usize)], m: usize) -> bool {
    let mut rows = jacobian.iter().filter(|t| t.0 < m);
    pattern.iter().all(|e| rows.next() == Some(e)) && rows.next().is_none()
}

/// a·b with b's columns in two halves on two threads. Each entry's sum runs in the same order
/// as in one product, so the bits are those of `a * b`.
fn product_by_columns(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let half = b.ncols() / 2;
    let (left, right) = rayon::join(
        || a * b.columns(0, half),
        || a * b.columns(half, b.ncols() - half),
    );
    let mut out = DMatrix::zeros(a.nrows(), b.ncols());
    out.columns_mut(0, half).copy_from(&left);
    out.columns_mut(half, b.ncols() - half).copy_from(&right);
    out
}

/// Solves B X = N in place for the columns of `x` (column-major, m rows).
fn solve_columns(lu: LuRef<'_, usize, f64>, x: &mut [f64], m: usize, scratch: &mut MemBuffer) {
    let k = x.len() / m.max(1);
    if k > 0 {
        let rhs = MatMut::from_column_major_slice_mut(x, m, k);
        lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(scratch));
    }
}

/// B's compressed-column pattern from J_E's triplets of basic columns, and each triplet's
/// destination (duplicates share a slot and add up).
fn basic_pattern(
    m: usize,
    jacobian: &[(usize, usize, f64)],
    place: &[Place],
) -> (SymbolicSparseColMat<usize>, Vec<Destination>) {
    // The triplets of each basic column, bucketed, then sorted by row within the column.
    let mut start = vec![0usize; m + 1];
    for &(_, j, _) in jacobian {
        if let Place::Basic(c) = place[j] {
            start[c + 1] += 1;
        }
    }
    for c in 0..m {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut bucket = vec![(0usize, 0usize); start[m]];
    for (t, &(i, j, _)) in jacobian.iter().enumerate() {
        if let Place::Basic(c) = place[j] {
            bucket[next[c]] = (i, t);
            next[c] += 1;
        }
    }
    let mut destinations = vec![Destination::B(0); jacobian.len()];
    let (mut col_ptr, mut row_idx) = (Vec::with_capacity(m + 1), Vec::new());
    col_ptr.push(0);
    for c in 0..m {
        let column = &mut bucket[start[c]..start[c + 1]];
        column.sort_unstable();
        for (k, &(i, t)) in column.iter().enumerate() {
            if k == 0 || column[k - 1].0 != i {
                row_idx.push(i);
            }
            destinations[t] = Destination::B(row_idx.len() - 1);
        }
        col_ptr.push(row_idx.len());
    }
    for (t, &(i, j, _)) in jacobian.iter().enumerate() {
        if let Place::Nonbasic(c) = place[j] {
            destinations[t] = Destination::N(c * m + i);
        }
    }
    let symbolic = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
    (symbolic, destinations)
}

/// The nonbasic variables: the r pivot rows of the LU with partial pivoting of `z` (n × r, of
/// full rank), in pivot order.
pub fn choose_nonbasic(z: &DMatrix<f64>) -> Vec<usize> {
    let (n, r) = z.shape();
    let mut order = DMatrix::from_fn(n, 1, |i, _| i as f64);
    z.clone().lu().p().permute_rows(&mut order);
    order.iter().take(r).map(|&i| i as usize).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two-thread product gives the bits of the one-thread product (X's Gram matrix and
    /// the basis transport, and with them every iterate, depend on it).
    #[test]
    fn the_split_product_equals_the_plain_product_to_the_bit() {
        let a = DMatrix::from_fn(77, 301, |i, j| ((i * 31 + j * 17) % 23) as f64 / 7.0 - 1.5);
        let b = DMatrix::from_fn(301, 77, |i, j| ((i * 13 + j * 29) % 19) as f64 / 5.0 - 1.7);
        let plain = &a * &b;
        assert!(plain.amax() > 1.0);
        assert_eq!(product_by_columns(&a, &b), plain);
    }
}
