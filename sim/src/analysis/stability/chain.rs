//! The paper's three-phase chain of (A3) with chosen quadratic Lyapunov functions: V_F = xᵀP_F x
//! at FA's start, V_U = xᵀP_U x at UA's, Ṽ_O = xᵀP̃_O x at OA's (its coordinates holding the swing
//! heel's foothold), and the stage gains γ_k² = maxₓ V_{k+1}(K_k x)/V_k(x) of the phase maps
//! K_FU, K_UO, K_OF of [`stage_maps`](super::stage_maps).
//!
//! The maps are total derivatives taken on the states a walk reaches, so the Eq. (44) ratio's
//! ingredients that inflated it drop out: switching-time partials and their sampled spreads
//! (issue 22, finding 3), Lipschitz constants over unreachable directions (finding 2) and the
//! missing foothold (finding 4). V_F falls over a step by at most ρ_chain = γ_FU² γ_UO² γ_OF².
//!
//! P_F, P_U, P̃_O solve the periodic Stein equations at a level β,
//! P_F = I + β⁻² K_FUᵀ P_U K_FU, P_U = I + β⁻² K_UOᵀ P̃_O K_UO, P̃_O = I + β⁻² K_OFᵀ P_F K_OF,
//! which have positive definite solutions for β³ above the spectral radius r of Φ = K_OF K_UO K_FU
//! (substituting gives a Stein equation of Φ/β³ for P_F). Then K_kᵀ P_{k+1} K_k = β² (P_k − I),
//! so each γ_k < β. This is the discrete-time form of the LMI chain K_kᵀ P_{k+1} K_k ≼ γ² P_k;
//! an SDP could trade the three gains against each other, the Stein solution needs no SDP solver
//! and so no BLAS/LAPACK (see decision 044).

use nalgebra::DMatrix;
use serde::Serialize;

use super::certificate::{gamma_candidates, gamma_grid, quadratic_gain, stein, MAX_CONDITION};
use super::poincare::StageMaps;

/// The certificate of [`phase_chain`].
#[derive(Clone, Debug, Serialize)]
pub struct PhaseChain {
    /// The level β of the periodic Stein equations (β³ is chosen as the composite certificate's γ).
    pub beta: f64,
    /// Dimensions of the FA, UA and OA sections.
    pub dims: [usize; 3],
    /// σ_max of K_FU, K_UO, K_OF: the phases' Euclidean gains on reachable states (the
    /// Lipschitz constants the paper's chain uses, as total derivatives).
    pub euclidean_gains: [f64; 3],
    /// γ_FU², γ_UO², γ_OF²: the largest ratio of the next section's V to this one's per stage.
    pub stage_ratios: [f64; 3],
    /// Their product: V_F at the next step's start over V_F at this one's, at most.
    pub rho_chain: f64,
    /// maxₓ V_F(Φx)/V_F(x) for the same P_F: what the chain gives away by bounding each stage.
    pub rho_step: f64,
    /// λ_max/λ_min of P_F, P_U, P̃_O.
    pub conditions: [f64; 3],
    /// The periodic Stein equations' largest relative residual after the solve.
    pub stein_residual: f64,
    /// ρ_chain < 1: (A3) holds for the linearized phase maps.
    pub certified: bool,
    /// P_F, P_U, P̃_O.
    #[serde(skip)]
    pub p: [DMatrix<f64>; 3],
}

/// P_F, P_U, P̃_O at level β (see the module's documentation); `None` when the Stein solve fails.
fn periodic_stein(maps: &StageMaps, beta: f64) -> Option<[DMatrix<f64>; 3]> {
    let (k1, k2, k3) = (&maps.fa_ua, &maps.ua_oa, &maps.oa_fa);
    let b2 = beta.powi(-2);
    let eye = |n: usize| DMatrix::<f64>::identity(n, n);
    let k21 = k2 * k1;
    let phi = k3 * &k21;
    let q = eye(k1.ncols()) + k1.transpose() * k1 * b2 + k21.transpose() * &k21 * (b2 * b2);
    let p_f = stein(&(phi / beta.powi(3)), &q)?;
    let p_o = eye(k3.ncols()) + k3.transpose() * &p_f * k3 * b2;
    let p_u = eye(k2.ncols()) + k2.transpose() * &p_o * k2 * b2;
    Some([p_f, p_u, p_o])
}

/// The largest relative residual of the three periodic Stein equations.
fn residual(maps: &StageMaps, p: &[DMatrix<f64>; 3], beta: f64) -> f64 {
    let ks = [&maps.fa_ua, &maps.ua_oa, &maps.oa_fa];
    (0..3)
        .map(|k| {
            let next = &p[(k + 1) % 3];
            let n = p[k].nrows();
            let rhs =
                DMatrix::<f64>::identity(n, n) + ks[k].transpose() * next * ks[k] / (beta * beta);
            (&p[k] - rhs).norm() / p[k].norm()
        })
        .fold(0.0, f64::max)
}

fn condition(p: &DMatrix<f64>) -> f64 {
    let eig = p.symmetric_eigenvalues();
    if eig.min() > 0.0 {
        eig.max() / eig.min()
    } else {
        f64::INFINITY
    }
}

/// The chain certificate of the phase maps `maps`, at the β whose product of stage ratios is
/// smallest among β³ = r √2 (as the composite certificate) and a grid in (r, 1), r being Φ's
/// spectral radius, with every P conditioned below 1e12; `None` when Φ is not stable (no
/// positive definite solution exists) or no β gives such P.
pub fn phase_chain(maps: &StageMaps) -> Option<PhaseChain> {
    let ks = [&maps.fa_ua, &maps.ua_oa, &maps.oa_fa];
    let phi = ks[2] * ks[1] * ks[0];
    let radius = phi
        .complex_eigenvalues()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max);
    // β³ = r √2 as the composite certificate, for the same margin against the linearization's
    // error; past it P is better conditioned: at very strong gains (r ≈ 1e-7) the phase maps are
    // ~1e3 against β ~ 1e-2 and r √2 gives cond P > 1e12.
    best_chain(maps, &phi, &gamma_candidates(radius))
        .or_else(|| best_chain(maps, &phi, &gamma_grid(radius)))
}

/// The chain with the smallest ρ_chain over the levels β³ = `gammas` (those below 1) whose P
/// are conditioned below [`MAX_CONDITION`].
fn best_chain(maps: &StageMaps, phi: &DMatrix<f64>, gammas: &[f64]) -> Option<PhaseChain> {
    let ks = [&maps.fa_ua, &maps.ua_oa, &maps.oa_fa];
    let mut best: Option<PhaseChain> = None;
    for &gamma in gammas.iter().filter(|g| **g < 1.0) {
        let beta = gamma.cbrt();
        let Some(p) = periodic_stein(maps, beta) else {
            continue;
        };
        let conditions = [condition(&p[0]), condition(&p[1]), condition(&p[2])];
        if !conditions
            .iter()
            .all(|c| c.is_finite() && *c < MAX_CONDITION)
        {
            continue;
        }
        let gains: Option<Vec<f64>> = (0..3)
            .map(|k| quadratic_gain(ks[k], &p[k], &p[(k + 1) % 3]))
            .collect();
        let Some(gains) = gains else {
            continue;
        };
        let stage_ratios = [gains[0], gains[1], gains[2]];
        let rho_chain: f64 = stage_ratios.iter().product();
        let Some(rho_step) = quadratic_gain(phi, &p[0], &p[0]) else {
            continue;
        };
        if best.as_ref().is_none_or(|b| rho_chain < b.rho_chain) {
            best = Some(PhaseChain {
                beta,
                dims: [ks[0].ncols(), ks[1].ncols(), ks[2].ncols()],
                euclidean_gains: ks.map(|k| k.singular_values().max()),
                stage_ratios,
                rho_chain,
                rho_step,
                conditions,
                stein_residual: residual(maps, &p, beta),
                certified: rho_chain < 1.0,
                p,
            });
        }
    }
    best
}
