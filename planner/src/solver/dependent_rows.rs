//! Which rows of a rank-deficient equality Jacobian a coordinate basis can carry.
//!
//! With the rows of J_E (m × n) scaled to unit length, Ĵ = S J_E, the LDLᵀ factorization of the
//! Gram matrix G = Ĵ Ĵᵀ (m × m, in a fill-reducing order) is Gram–Schmidt on the rows: the pivot
//! d_k is the squared distance of row k from the span of the rows eliminated before it. A row
//! with d_k ≤ τ² is within τ of a combination of those rows (τ: [`DEPENDENCE_TOLERANCES`]). Its pivot is
//! replaced by [`DROPPED_PIVOT`], which makes its column of L vanish, so the later pivots are
//! the distances from the span of the rows kept: one pass selects a maximal set of rows that are
//! independent to the tolerance. This is the greedy rule of Heath's rank detection, the one
//! SuiteSparseQR applies to the columns of R; here it runs on the rows of J_E through the
//! sparse Cholesky factorization faer already has.
//!
//! The Gram matrix squares J_E's conditioning, and its pivots are exact to about m ε, so a
//! distance of 1e-6 is the smallest this test can tell from round-off. A row this close to the
//! others has least-squares multipliers up to 1e6 times the gradient's size.
//!
//! The greedy rule is not rank-revealing: J_E can be nearly singular although every row is
//! 1e-6 away from the rows before it (planar7's direct seed at 0.40 m/s: σ_min/σ_max of the
//! row-scaled J_E is 5e-8, and no row is dropped at 1e-6). Looser tolerances then drop the rows
//! that make it so.
//!
//! Cost: the supernodal factor of G, whose fill the domain durations' dense columns set
//! (planar7's transcription at 10 intervals per domain: 0.2–0.3 s, at 20: 1.1 s). It runs only
//! when no split of every row factors well.

use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
use faer::sparse::linalg::matmul::sparse_sparse_matmul;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, Triplet};
use faer::Par;

use crate::solver::ldlt::{regularized_ldlt, Regularization};

/// The tolerances a row's distance from the span of the rows kept before it, relative to its
/// length, is tested against, tightest first ([`crate::solver::coordinate_basis`] takes the
/// first whose rows give a well-conditioned basis). 1e-6 is the smallest this test tells from
/// round-off; 1e-4 drops rows whose least-squares multipliers are up to 1e4 times the
/// gradient's size.
pub const DEPENDENCE_TOLERANCES: [f64; 3] = [1e-6, 1e-5, 1e-4];
/// The pivot a dependent row's is replaced by: large enough that its column of L is zero to
/// round-off, so it takes no part in the later pivots.
const DROPPED_PIVOT: f64 = 1e100;

/// Why the rows could not be examined.
#[derive(Debug, thiserror::Error)]
pub enum DependentRowsError {
    #[error("the equality rows' Gram matrix could not be formed: {0}")]
    Product(String),
    #[error("the Gram matrix's LDLᵀ factorization failed: {0}")]
    Factorization(String),
}

/// For each of the m rows of J_E (given by triplets over rows `0..m`, columns `0..n`; rows ≥ m
/// ignored, duplicates added) whether it is kept: each kept row is more than `tolerance`
/// (relative to its length) from the span of the kept rows before it, and every other row lies
/// within `tolerance` of that span. A zero row is never kept.
pub fn independent_rows(
    n: usize,
    m: usize,
    triplets: &[(usize, usize, f64)],
    tolerance: f64,
) -> Result<Vec<bool>, DependentRowsError> {
    if m == 0 {
        return Ok(Vec::new());
    }
    let gram = scaled_gram(n, m, triplets)?;
    let signs = vec![1i8; m];
    let regularization = Regularization {
        signs: &signs,
        delta: DROPPED_PIVOT,
        epsilon: tolerance * tolerance,
    };
    let (symbolic, values) = regularized_ldlt(
        gram.as_ref(),
        SupernodalThreshold::FORCE_SUPERNODAL,
        regularization,
    )
    .map_err(|e| DependentRowsError::Factorization(e.to_string()))?;
    let SymbolicCholeskyRaw::Supernodal(supernodal) = symbolic.raw() else {
        return Err(DependentRowsError::Factorization(
            "faer chose a simplicial factor".into(),
        ));
    };
    // Where each pivot is in the values: supernode s holds columns begin..end as a column-major
    // block of (its columns + its off-diagonal rows) rows, the pivots on its top square's
    // diagonal.
    let mut pivot_at = Vec::with_capacity(m);
    for s in 0..supernodal.n_supernodes() {
        let (begin, end) = (
            supernodal.supernode_begin()[s],
            supernodal.supernode_end()[s],
        );
        let row_ptr = supernodal.col_ptr_for_row_idx();
        let rows = (end - begin) + (row_ptr[s + 1] - row_ptr[s]);
        let start = supernodal.col_ptr_for_val()[s];
        pivot_at.extend((0..end - begin).map(|c| start + c * rows + c));
    }
    // Pivot k of the factor is row order[k] of G.
    let order: Vec<usize> = match symbolic.perm() {
        Some(perm) => perm.arrays().0.to_vec(),
        None => (0..m).collect(),
    };
    let mut kept = vec![false; m];
    for (k, &row) in order.iter().enumerate() {
        kept[row] = values[pivot_at[k]] < DROPPED_PIVOT;
    }
    Ok(kept)
}

/// S J_E J_Eᵀ S with S = diag(1/‖row_i‖) (0 for a zero row), both triangles.
fn scaled_gram(
    n: usize,
    m: usize,
    triplets: &[(usize, usize, f64)],
) -> Result<SparseColMat<usize, f64>, DependentRowsError> {
    let rows: Vec<&(usize, usize, f64)> = triplets.iter().filter(|t| t.0 < m).collect();
    let product = |e: faer::sparse::CreationError| DependentRowsError::Product(format!("{e:?}"));
    let entries: Vec<Triplet<usize, usize, f64>> = rows
        .iter()
        .map(|&&(i, j, v)| Triplet::new(i, j, v))
        .collect();
    let j = SparseColMat::try_new_from_triplets(m, n, &entries).map_err(product)?;
    let transposed: Vec<Triplet<usize, usize, f64>> = rows
        .iter()
        .map(|&&(i, j, v)| Triplet::new(j, i, v))
        .collect();
    let j_t = SparseColMat::try_new_from_triplets(n, m, &transposed).map_err(product)?;
    let mut gram = sparse_sparse_matmul(j.as_ref(), j_t.as_ref(), 1.0, Par::Seq)
        .map_err(|e| DependentRowsError::Product(format!("{e:?}")))?;
    let col_ptr = gram.col_ptr().to_vec();
    let row_idx = gram.row_idx().to_vec();
    let mut scale = vec![0.0; m];
    for (c, s) in scale.iter_mut().enumerate() {
        let range = col_ptr[c]..col_ptr[c + 1];
        for (&i, &v) in row_idx[range.clone()].iter().zip(&gram.val()[range]) {
            if i == c && v > 0.0 {
                *s = 1.0 / v.sqrt();
            }
        }
    }
    let values = gram.val_mut();
    for c in 0..m {
        for k in col_ptr[c]..col_ptr[c + 1] {
            values[k] *= scale[row_idx[k]] * scale[c];
        }
    }
    Ok(gram)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_copy_and_a_combination_of_rows_are_dropped() {
        // Rows 0, 1 independent; row 2 = 3·row 0; row 3 = row 0 − 2·row 1 + 1e-9 e₂ (within
        // the tolerance); row 4 = row 1 + 1e-3 e₂ (far outside it); row 5 zero.
        let triplets = [
            (0, 0, 1.0),
            (0, 1, 2.0),
            (1, 1, 1.0),
            (1, 3, -1.0),
            (2, 0, 3.0),
            (2, 1, 6.0),
            (3, 0, 1.0),
            (3, 3, 2.0),
            (3, 2, 1e-9),
            (4, 1, 1.0),
            (4, 3, -1.0),
            (4, 2, 1e-3),
            (5, 2, 0.0),
        ];
        let kept = independent_rows(4, 6, &triplets, DEPENDENCE_TOLERANCES[0]).expect("factored");
        assert_eq!(kept.iter().filter(|k| **k).count(), 3, "{kept:?}");
        assert!(!kept[5], "a zero row is dependent");
        // At most one of {0, 2} is kept, and row 4 always: it alone reaches e₂ beyond 1e-6.
        assert!(!(kept[0] && kept[2]), "{kept:?}");
        assert!(kept[4], "{kept:?}");
    }

    #[test]
    fn a_full_rank_jacobian_keeps_every_row() {
        let triplets = [(0, 0, 1.0), (0, 1, 1.0), (1, 1, 1.0), (1, 2, 1e-3)];
        assert_eq!(
            independent_rows(3, 2, &triplets, DEPENDENCE_TOLERANCES[0]).expect("factored"),
            [true, true]
        );
    }
}
