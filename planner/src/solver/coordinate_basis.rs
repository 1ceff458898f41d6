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
//! changes. When J_E is rank-deficient no split gives a nonsingular B: the basis then carries a
//! maximal set of independent rows ([`crate::solver::dependent_rows`]) and spans their null
//! space, and the step's QP takes the other rows (docs/decisions/057-dependent-equality-rows.md).
//! While one thread factors B, the other scatters N into X, checks J_E's pattern and gathers
//! the basic rows of the basis to be projected ([`CoordinateBasis::refactor`]).
//!
//! The bits of X, and of every iterate after it, depend on faer's and nalgebra's dense kernels,
//! which are chosen by the CPU's instruction set: the same on one thread and on many, and on every
//! machine of one kind.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use crate::solver::nlp::Jacobian;

mod choice;
pub use choice::{choose_nonbasic, random_directions};

/// Largest |X| entry kept before the split is chosen anew. κ(G) grows as its square, and the
/// projections lose about κ(G)ε of accuracy.
pub const GROWTH_LIMIT: f64 = 1e3;
/// The largest estimate of κ∞(B) of a well-conditioned B
/// ([`CoordinateBasis::condition_estimate`]): 1/ε, beyond which B is singular to working
/// precision (LAPACK's test on its reciprocal condition estimate). Measured along P1's solve:
/// at most 3.5e11 (the variables' units make B's entries span many decades).
const CONDITION_LIMIT: f64 = 1.0 / f64::EPSILON;
/// `row_of`'s mark of a J_E row the basis does not carry.
const DROPPED: usize = usize::MAX;

/// How [`CoordinateBasis::refactor`] moved the basis to a new J_E.
pub enum Transport {
    /// The orthonormal projection of the last basis and its transport.
    Moved(ProjectedBasis),
    /// The projection lost rank.
    LostRank,
    /// The rows carried changed and with them the null space's dimension: a basis of the new
    /// dimension is to be built afresh ([`random_directions`]).
    Resized,
}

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
    /// B's rows: the J_E rows carried.
    m: usize,
    /// Each J_E row's row of B, [`DROPPED`] for a row the basis does not carry.
    row_of: Vec<usize>,
    /// Set by [`CoordinateBasis::choose_anew`]: the next refactorization chooses the split and
    /// the rows anew.
    stale: bool,
    /// The dependence tolerance the rows not carried were dropped at (none when all are).
    tolerance: Option<f64>,
    /// Variables in B's column order, then in N's.
    basic: Vec<usize>,
    nonbasic: Vec<usize>,
    /// J_E's triplet pattern (every row, carried or not) in the order the NLP emits it, and
    /// where each carried triplet's value goes.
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
    /// The estimate of κ∞(B) ([`CoordinateBasis::condition_estimate`]).
    condition: f64,
}

impl CoordinateBasis {
    /// Factors B for a new J_E, keeping the split unless J_E's pattern changed or B is no longer
    /// [`CoordinateBasis::well_conditioned`] or [`CoordinateBasis::choose_anew`] was called; then the
    /// split is chosen anew as in [`CoordinateBasis::new`], from the directions `current` (the
    /// last step's basis). Returns the orthonormal projection of `current` onto the new null
    /// space and its transport ([`CoordinateBasis::orthonormal_projection`]), or why there is
    /// none.
    pub fn refactor(
        &mut self,
        jacobian: &Jacobian,
        current: &DMatrix<f64>,
    ) -> Result<Transport, BasisError> {
        if !self.stale {
            if let Ok(Some(current_basic)) = self.factor(jacobian, Some(current)) {
                if self.well_conditioned() {
                    return Ok(self
                        .project_gathered(current, &current_basic)
                        .map_or(Transport::LostRank, Transport::Moved));
                }
            }
        }
        let previous = (!self.stale && self.m < self.row_of.len()).then(|| self.carried_rows());
        *self = CoordinateBasis::choose(self.n, self.row_of.len(), jacobian, current, previous)?;
        if self.nullity() != current.ncols() {
            return Ok(Transport::Resized);
        }
        Ok(self
            .orthonormal_projection(current)
            .map_or(Transport::LostRank, Transport::Moved))
    }

    /// Makes the next [`CoordinateBasis::refactor`] choose the split and the carried rows anew
    /// (e.g. when a dropped row has moved away from the others' span).
    pub fn choose_anew(&mut self) {
        self.stale = true;
    }

    /// r = n − (rows carried): the dimension of the null space.
    pub fn nullity(&self) -> usize {
        self.nonbasic.len()
    }

    /// The J_E rows the basis carries, in B's row order: [`CoordinateBasis::minimum_norm`]'s
    /// right-hand side and [`CoordinateBasis::least_squares_multipliers`]' multipliers are
    /// theirs.
    pub fn carried_rows(&self) -> Vec<usize> {
        let mut rows = vec![0; self.m];
        for (i, &c) in self.row_of.iter().enumerate() {
            if c != DROPPED {
                rows[c] = i;
            }
        }
        rows
    }

    /// The J_E rows the basis does not carry (within [`CoordinateBasis::dependence_tolerance`]
    /// of the carried ones' span when it was chosen), ascending.
    pub fn dropped_rows(&self) -> Vec<usize> {
        (0..self.row_of.len())
            .filter(|&i| self.row_of[i] == DROPPED)
            .collect()
    }

    /// The tolerance of [`crate::solver::dependent_rows::independent_rows`] at which the rows
    /// not carried were dropped; none when every row is carried.
    pub fn dependence_tolerance(&self) -> Option<f64> {
        self.tolerance
    }

    /// Records the tolerance the rows were chosen at.
    fn dropped_at(mut self, tolerance: Option<f64>) -> Self {
        self.tolerance = tolerance;
        self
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
        let (m, r, rows_of_je) = (self.m, self.nonbasic.len(), self.row_of.len());
        let (destinations, row_of) = (&self.destinations, &self.row_of);
        let rows = || {
            jacobian
                .triplets()
                .filter(|t| t.0 < rows_of_je && row_of[t.0] != DROPPED)
                .zip(destinations)
        };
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
                    .filter(|_| same_pattern(pattern, jacobian.pattern(), rows_of_je))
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
        self.set_x(x)?;
        self.condition = self.condition_estimate();
        Ok(current_basic)
    }

    /// Takes X = B⁻¹N: its largest entry, Xᵀ and the Cholesky factor of G = I + XᵀX.
    fn set_x(&mut self, x: DMatrix<f64>) -> Result<(), BasisError> {
        let mut growth = 0.0f64;
        for v in x.iter() {
            if !v.is_finite() {
                return Err(BasisError::Singular("B⁻¹N is not finite".into()));
            }
            growth = growth.max(v.abs());
        }
        let x_t = x.transpose();
        let mut g = product_by_columns(&x_t, &x);
        for k in 0..x.ncols() {
            g[(k, k)] += 1.0;
        }
        self.gram = g
            .cholesky()
            .ok_or_else(|| BasisError::Singular("I + XᵀX is not positive definite".into()))?;
        self.x = x;
        self.x_t = x_t;
        self.growth = growth;
        Ok(())
    }

    /// An estimate of κ∞(B), ‖B‖∞ ‖y‖∞ / ‖b‖∞ ≤ κ∞(B), from one solve B y = b with a fixed b
    /// (∞ when y is not finite). faer's LU of an exactly singular B can return finite factors
    /// whose solves have a small backward error, and X = B⁻¹N stays small when N lies in B's
    /// range, as it does when J_E itself is rank-deficient (a 23 × 23 B of rank 20 gave
    /// |X| = 10 and |y| = 2e16 in `tests/coordinate_basis.rs`); a right-hand side outside that
    /// range shows it.
    fn condition_estimate(&self) -> f64 {
        let b: Vec<f64> = (0..self.m).map(|i| ((i + 1) as f64).sin()).collect();
        let mut y = b.clone();
        self.solve_basic(&mut y, false);
        let mut row_sums = vec![0.0; self.m];
        for (&i, value) in self.b_symbolic.row_idx().iter().zip(&self.b_values) {
            row_sums[i] += value.abs();
        }
        let norm = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let estimate = norm(&row_sums) * norm(&y) / norm(&b).max(f64::MIN_POSITIVE);
        if estimate.is_nan() {
            f64::INFINITY
        } else {
            estimate
        }
    }

    /// Whether B is well conditioned: |X| ≤ [`GROWTH_LIMIT`] and κ∞(B) not above
    /// [`CONDITION_LIMIT`] by its estimate.
    pub fn well_conditioned(&self) -> bool {
        self.growth <= GROWTH_LIMIT && self.condition <= CONDITION_LIMIT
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
