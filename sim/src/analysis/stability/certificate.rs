//! A quadratic certificate of (A3) on the composite step-to-step map: V_F(x) = xᵀ P x with
//! V_F(Φx) ≤ ρ_cert V_F(x) for the linearized map Φ of [`poincare`](super::poincare) (13×13, the
//! section's coordinates on both sides).
//!
//! The paper's (A3) asks that V_F fall from one step's start to the next. Its Eq. (44) bounds that
//! fall by chaining the three phases with P_i = lyap(A_i, I) and Euclidean switching gains, which
//! is conservative by tens of orders of magnitude. Here P is chosen for the composite map: for
//! γ > spectral radius r of Φ, the Stein equation (Φ/γ)ᵀ P (Φ/γ) − P = −I has a positive definite
//! solution, and then V_F(Φx) = γ² (V_F(x) − ‖x‖²) < γ² V_F(x). The certified ratio is the exact
//! maxₓ V_F(Φx)/V_F(x), the largest eigenvalue of L⁻¹ Φᵀ P Φ L⁻ᵀ with P = L Lᵀ, at γ = r √2. No
//! quadratic V_F beats r² (take x an eigenvector), so r² is printed as the floor.
//! The certificate is first order: [`observed_radius`] measures how far from the orbit perturbed
//! walks keep V_F(k+1)/V_F(k) ≤ ρ_cert.
//!
//! The per-phase chain with P_F, P_U, P̃_O is [`phase_chain`](super::phase_chain).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::poincare::{deviation_sequence, SECTION_DIM};
use super::StabilityError;
use crate::files::gait::Gait;
use crate::hybrid::SimOptions;

/// The certificate of [`step_certificate`].
#[derive(Clone, Debug, Serialize)]
pub struct StepCertificate {
    /// The scale γ of the Stein equation that gave the smallest ratio.
    pub gamma: f64,
    /// maxₓ V_F(Φx)/V_F(x): the certified step-to-step ratio of V_F (dimensionless).
    pub rho_cert: f64,
    /// r², the least ratio any quadratic V_F can certify.
    pub floor: f64,
    /// λ_max(P)/λ_min(P).
    pub condition: f64,
    /// ‖(Φ/γ)ᵀP(Φ/γ) − P + I‖_F / ‖P‖_F after the solve.
    pub stein_residual: f64,
    /// ρ_cert < 1: (A3) holds for the linearized map.
    pub certified: bool,
    /// P (13×13, row-major).
    pub p: Vec<Vec<f64>>,
}

/// The P-solutions worse conditioned than this are not used (the Stein equation's solution
/// grows without bound as γ approaches the spectral radius).
pub(super) const MAX_CONDITION: f64 = 1e12;

/// The fractions s of the way from r to 1 at which γ = r + s (1 − r) is tried when γ = r √2
/// is not below 1.
const GAMMA_STEPS: [f64; 9] = [1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 0.6, 0.9];

/// The certificate keeps this factor over the floor r² (γ = r √MARGIN): with γ at r, V_F falls
/// at exactly ρ_cert along the dominant mode, and the linearization's own error (the walk's
/// ratio is r² only to first order) breaks it at once; with the margin it holds on walks up to
/// 3e-2 off P1's orbit.
const MARGIN: f64 = 2.0;

/// P solving Aᵀ P A − P = −Q (Q symmetric), by the Kronecker form (I − Aᵀ ⊗ Aᵀ) vec P = vec Q;
/// `None` when that system is singular (an eigenvalue pair of A with λ_i λ_j = 1).
pub fn stein(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let at = a.transpose();
    let mut k = DMatrix::<f64>::identity(n * n, n * n);
    k -= at.kronecker(&at);
    let vec_q = DVector::from_column_slice(q.as_slice());
    let vec_p = k.lu().solve(&vec_q)?;
    let p = DMatrix::from_column_slice(n, n, vec_p.as_slice());
    Some((&p + p.transpose()) * 0.5)
}

/// maxₓ (xᵀ Φᵀ P Φ x)/(xᵀ P x) for P positive definite; `None` when P is not.
pub fn quadratic_ratio(phi: &DMatrix<f64>, p: &DMatrix<f64>) -> Option<f64> {
    quadratic_gain(phi, p, p)
}

/// maxₓ (xᵀ Kᵀ P_to K x)/(xᵀ P_from x) for a map K from P_from's space to P_to's (K may be
/// rectangular): the largest eigenvalue of L⁻¹ Kᵀ P_to K L⁻ᵀ with P_from = L Lᵀ; `None` when
/// P_from is not positive definite.
pub fn quadratic_gain(k: &DMatrix<f64>, p_from: &DMatrix<f64>, p_to: &DMatrix<f64>) -> Option<f64> {
    let l = p_from.clone().cholesky()?.l();
    let l_inv = l.try_inverse()?;
    let m = &l_inv * k.transpose() * p_to * k * l_inv.transpose();
    let m = (&m + m.transpose()) * 0.5;
    Some(m.symmetric_eigenvalues().max())
}

/// The Stein scales γ tried for a map of spectral radius r < 1: γ = r √[`MARGIN`] when that is
/// below 1, else [`gamma_grid`].
pub(super) fn gamma_candidates(radius: f64) -> Vec<f64> {
    if radius >= 1.0 {
        return Vec::new();
    }
    let with_margin = radius * MARGIN.sqrt();
    if with_margin < 1.0 {
        vec![with_margin]
    } else {
        gamma_grid(radius)
    }
}

/// γ = r + s (1 − r) for s in [`GAMMA_STEPS`]: a grid in (r, 1) (empty of valid scales when r ≥ 1).
pub(super) fn gamma_grid(radius: f64) -> Vec<f64> {
    GAMMA_STEPS
        .iter()
        .map(|s| radius + s * (1.0 - radius))
        .collect()
}

/// The quadratic certificate for the map `phi` whose spectral radius is `radius`, from γ = r √2
/// (ρ_cert about twice the floor, see [`MARGIN`]), or the best over a grid of γ in (r, 1) when
/// r √2 ≥ 1; `None` when the map is not stable (no P exists).
pub fn step_certificate(phi: &DMatrix<f64>, radius: f64) -> Option<StepCertificate> {
    let n = phi.nrows();
    let identity = DMatrix::<f64>::identity(n, n);
    let mut best: Option<StepCertificate> = None;
    for gamma in gamma_candidates(radius) {
        let a = phi / gamma;
        let Some(p) = stein(&a, &identity) else {
            continue;
        };
        let eig = p.symmetric_eigenvalues();
        let (lo, hi) = (eig.min(), eig.max());
        if !(lo > 0.0 && hi / lo < MAX_CONDITION) {
            continue;
        }
        let residual = (a.transpose() * &p * &a - &p + &identity).norm() / p.norm();
        let Some(rho) = quadratic_ratio(phi, &p) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| rho < b.rho_cert) {
            best = Some(StepCertificate {
                gamma,
                rho_cert: rho,
                floor: radius * radius,
                condition: hi / lo,
                stein_residual: residual,
                certified: rho < 1.0,
                p: p.row_iter().map(|r| r.iter().copied().collect()).collect(),
            });
        }
    }
    best
}

/// Where the first-order certificate was seen to hold (see [`observed_radius`]).
#[derive(Clone, Debug, Serialize)]
pub struct ObservedRadius {
    /// The largest initial deviation (section-coordinate norm) of the radii tried up to which
    /// every walk kept V_F(k+1) ≤ ρ_cert V_F(k) (1 + [`OBSERVED_TOLERANCE`]); 0 when none did.
    pub radius: f64,
    /// The largest V_F(k+1)/V_F(k) / ρ_cert seen at each radius tried.
    pub worst_by_radius: Vec<[f64; 2]>,
}

/// The radii (section-coordinate norms) tried by [`observed_radius`].
pub const OBSERVED_RADII: [f64; 5] = [1e-5, 1e-4, 1e-3, 1e-2, 3e-2];

/// Steps walked from each perturbation.
const OBSERVED_STEPS: usize = 3;

/// The relative accuracy of the central-difference map Φ (h = 1e-6, integrator tolerances
/// 1e-9/1e-12): along P's stiffest direction V_F(Φx)/V_F(x) is within 1e-3 of ρ_cert by
/// construction, and walks 1e-5 off the orbit measure 1.000–1.002 ρ_cert there, so a walk is
/// judged against ρ_cert (1 + this).
pub const OBSERVED_TOLERANCE: f64 = 1e-2;

/// Walks from perturbations of each radius in [`OBSERVED_RADII`], increasing, along the
/// coordinates' diagonal and P's eigenvectors of its largest and smallest eigenvalue, and checks
/// V_F(k+1) ≤ ρ_cert V_F(k) (1 + [`OBSERVED_TOLERANCE`]) over the first [`OBSERVED_STEPS`]
/// steps of each; a step starting
/// below the integrator's floor (‖deviation‖ ≈ 1e-9, so V_F below 1e-18 λ_max(P)) is not judged.
/// Stops at the first radius where a walk breaks it.
pub fn observed_radius(
    gait: &Gait,
    opts: &SimOptions,
    certificate: &StepCertificate,
) -> Result<ObservedRadius, StabilityError> {
    let n = SECTION_DIM;
    let p = DMatrix::from_fn(n, n, |i, j| certificate.p[i][j]);
    observed_radius_of(gait, opts, &p, certificate.rho_cert)
}

/// [`observed_radius`] for V_F(x) = xᵀ P x (13×13, FA's section) and the claimed ratio `rho`.
pub fn observed_radius_of(
    gait: &Gait,
    opts: &SimOptions,
    p: &DMatrix<f64>,
    rho: f64,
) -> Result<ObservedRadius, StabilityError> {
    let n = SECTION_DIM;
    let eig = p.clone().symmetric_eigen();
    let (imax, imin) = (eig.eigenvalues.imax(), eig.eigenvalues.imin());
    let directions = [
        DVector::from_element(n, 1.0 / (n as f64).sqrt()),
        eig.eigenvectors.column(imax).into_owned(),
        eig.eigenvectors.column(imin).into_owned(),
    ];
    let floor = 1e-18 * eig.eigenvalues.max();
    let v = |x: &DVector<f64>| (x.transpose() * p * x)[0];
    let mut radius = 0.0;
    let mut worst_by_radius = Vec::new();
    for r in OBSERVED_RADII {
        let mut worst: f64 = 0.0;
        for d in &directions {
            let walk = deviation_sequence(gait, opts, &(d * r), OBSERVED_STEPS)?;
            if walk.stopped.is_some() {
                worst = f64::INFINITY;
                continue;
            }
            for w in walk.deviations.windows(2) {
                let (a, b) = (v(&w[0]), v(&w[1]));
                if a > floor {
                    worst = worst.max(b / a / rho);
                }
            }
        }
        worst_by_radius.push([r, worst]);
        if worst > 1.0 + OBSERVED_TOLERANCE {
            break;
        }
        radius = r;
    }
    Ok(ObservedRadius {
        radius,
        worst_by_radius,
    })
}
