//! Lyapunov functions of the closed-loop output dynamics (Eqs. 16, 20): P from AᵀP + PA = −Q
//! and the constants c₁, c₂, c₃ (SPEC §6).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// The Lyapunov matrix P of a Hurwitz A: the solution of Aᵀ P + P A = −Q (n×n, by the
/// Kronecker-form linear system of size n²). `None` if that system is singular (A has two
/// eigenvalues summing to zero, e.g. A not Hurwitz).
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let identity = DMatrix::<f64>::identity(n, n);
    let at = a.transpose();
    // vec(Aᵀ P + P A) = (I ⊗ Aᵀ + Aᵀ ⊗ I) vec(P) for column-major vec.
    let k = identity.kronecker(&at) + at.kronecker(&identity);
    let rhs = DVector::from_iterator(n * n, q.iter().map(|v| -v));
    let p = k.lu().solve(&rhs)?;
    let p = DMatrix::from_column_slice(n, n, p.as_slice());
    Some((&p + p.transpose()) * 0.5)
}

/// The Lyapunov constants of one domain's closed-loop error dynamics ÿ = −K_p y − K_d ẏ (SPEC §6):
/// c₁ = λ_min(P), c₂ = λ_max(P), c₃ = λ_min(Q)/λ_max(P), with Q = I, so that
/// c₁‖e‖² ≤ V ≤ c₂‖e‖² and V̇ ≤ −c₃ V for V = eᵀPe, e = (y, ẏ).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LyapunovConstants {
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
}

/// The constants for gains (K_p, K_d) and `outputs` outputs; `None` unless both gains are > 0.
pub fn lyapunov_constants(kp: f64, kd: f64, outputs: usize) -> Option<LyapunovConstants> {
    if !(kp > 0.0 && kd > 0.0) {
        return None;
    }
    let n = 2 * outputs;
    let mut a = DMatrix::zeros(n, n);
    for i in 0..outputs {
        a[(i, outputs + i)] = 1.0;
        a[(outputs + i, i)] = -kp;
        a[(outputs + i, outputs + i)] = -kd;
    }
    let p = lyapunov(&a, &DMatrix::identity(n, n))?;
    let eig = p.symmetric_eigenvalues();
    let (c1, c2) = (eig.min(), eig.max());
    Some(LyapunovConstants {
        c1,
        c2,
        c3: 1.0 / c2,
    })
}
