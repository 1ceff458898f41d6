//! faer's sparse LDLᵀ with dynamic regularization, as the augmented matrix
//! ([`crate::solver::nullspace`]) and the rows' Gram matrix ([`crate::solver::dependent_rows`])
//! are factored: AMD order, the upper triangle read, and pivot k of sign s_k replaced by s_k δ
//! where s_k d_k ≤ ε.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::SparseColMatRef;
use faer::{Par, Side};

/// Why the factorization failed.
#[derive(Debug, thiserror::Error)]
pub enum LdltError {
    #[error("its symbolic factorization failed: {0}")]
    Symbolic(String),
    #[error("its numeric factorization failed: {0}")]
    Numeric(String),
}

/// The pivots' signs s_k, their replacement δ and the threshold ε of the regularization.
pub struct Regularization<'a> {
    pub signs: &'a [i8],
    pub delta: f64,
    pub epsilon: f64,
}

/// The symbolic factor of the symmetric `matrix` (simplicial or supernodal as `threshold`
/// forces) and the numeric factor's values in its layout.
pub fn regularized_ldlt(
    matrix: SparseColMatRef<'_, usize, f64>,
    threshold: SupernodalThreshold,
    regularization: Regularization<'_>,
) -> Result<(SymbolicCholesky<usize>, Vec<f64>), LdltError> {
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: threshold,
        ..Default::default()
    };
    let symbolic = factorize_symbolic_cholesky(
        matrix.symbolic(),
        Side::Upper,
        SymmetricOrdering::Amd,
        params,
    )
    .map_err(|e| LdltError::Symbolic(format!("{e:?}")))?;
    let mut values = vec![0.0; symbolic.len_val()];
    let mut mem = MemBuffer::new(
        symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
    );
    symbolic
        .factorize_numeric_ldlt(
            &mut values,
            matrix,
            Side::Upper,
            LdltRegularization {
                dynamic_regularization_signs: Some(regularization.signs),
                dynamic_regularization_delta: regularization.delta,
                dynamic_regularization_epsilon: regularization.epsilon,
            },
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| LdltError::Numeric(format!("{e:?}")))?;
    Ok((symbolic, values))
}
