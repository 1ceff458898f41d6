//! Step-to-step stability of a gait's orbit: the numerically linearized Poincaré map and its
//! eigenvalues (issue 5, SPEC §6).
//!
//! The section is the start of FA. Its coordinates are the deviations from the nominal state in
//! the tangent space of FA's held contacts, δq = N a and δq̇ = N b with N (9×6) an orthonormal
//! basis of the null space of J_FA(q₀), and the time of the section, δt, because
//! x_d(t) = v t + x₀ is global: arriving late is a position error. The simulator puts the landing
//! foot on the ground at touch-down, so the next start lies on the contact manifold too. The map
//! is 13×13, (a, b, δt) at step k ↦ (a, b, δt) at step k + 1, the next start compared with the
//! nominal one shifted by L and T. Its Jacobian comes from central differences of two-step
//! simulations (the second step's first sample is the state after the toe strike), 26 of them.
//!
//! Measured on the shipped P1 gait: before the simulator put the landing foot on the ground, a
//! foot landing up to 0.1 mm off stayed held there, and the tracking errors grew ×1.76 per step;
//! the 19-dimensional map over all of (q, q̇, t) showed that mode (1.753). With the foot placed,
//! the errors stay at 1e-8 over 40 steps.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::domain::Domain;
use crate::dynamics::held_rows;
use crate::gait::Gait;
use crate::kinematics::{Kinematics, VectorQ};
use crate::simulate::{simulate, InitialCondition, SimOptions, Termination};

/// Size of the section's coordinates: 6 + 6 tangent components and the time.
pub const SECTION_DIM: usize = 13;

fn tangent_basis(gait: &Gait, q: &VectorQ) -> DMatrix<f64> {
    let kin = Kinematics::new(&gait.robot, q, &VectorQ::zeros());
    let (j, _) = held_rows::<f64, 3>(&gait.robot, &kin, Domain::FA.contacts());
    let j = DMatrix::from_fn(3, 9, |r, c| j[(r, c)]);
    // Eigenvectors of JᵀJ with the six zero eigenvalues span the null space.
    let eig = (j.transpose() * &j).symmetric_eigen();
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    DMatrix::from_fn(9, 6, |r, c| eig.eigenvectors[(r, order[c])])
}

/// The linearized step-to-step map.
#[derive(Clone, Debug, Serialize)]
pub struct PoincareReport {
    /// Eigenvalues (re, im), largest modulus first.
    pub eigenvalues: Vec<[f64; 2]>,
    pub spectral_radius: f64,
    /// The perturbation used for the central differences (m, rad, m/s, rad/s, s).
    pub perturbation: f64,
    pub stable: bool,
}

/// Why the map could not be linearized.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PoincareError(pub String);

/// The section coordinates after one step from the perturbed start `z` (dim 13).
fn step_map(
    gait: &Gait,
    opts: &SimOptions,
    basis: &DMatrix<f64>,
    z: &DVector<f64>,
) -> Result<DVector<f64>, PoincareError> {
    let (q0, dq0) = gait.initial();
    let dq_pos = basis * z.rows(0, 6);
    let dq_vel = basis * z.rows(6, 6);
    let init = InitialCondition {
        t: z[12],
        q: q0 + VectorQ::from_column_slice(dq_pos.as_slice()),
        dq: dq0 + VectorQ::from_column_slice(dq_vel.as_slice()),
        domain: Domain::FA,
    };
    let run = simulate(
        gait,
        &init,
        &SimOptions {
            steps: 2,
            ..opts.clone()
        },
    );
    let next = run
        .trace
        .iter()
        .find(|r| r.step == 1 && r.domain == Domain::FA)
        .ok_or_else(|| {
            PoincareError(format!(
                "a perturbed step did not reach the next FA ({:?})",
                run.termination
            ))
        })?;
    if let Termination::ModelFailure { message, .. } = &run.termination {
        if run.steps.len() < 2 {
            return Err(PoincareError(message.clone()));
        }
    }
    let mut dq = next.q - q0;
    dq[0] -= gait.step_length;
    let dv = next.dq - dq0;
    let a = basis.transpose() * DVector::from_column_slice(dq.as_slice());
    let b = basis.transpose() * DVector::from_column_slice(dv.as_slice());
    let mut out = DVector::zeros(SECTION_DIM);
    out.rows_mut(0, 6).copy_from(&a);
    out.rows_mut(6, 6).copy_from(&b);
    out[12] = next.t - gait.period();
    Ok(out)
}

/// The 13×13 Jacobian of the step-to-step map at the nominal start, by central differences with
/// step `h`.
pub fn poincare_jacobian(
    gait: &Gait,
    opts: &SimOptions,
    h: f64,
) -> Result<DMatrix<f64>, PoincareError> {
    let (q0, _) = gait.initial();
    let basis = tangent_basis(gait, &q0);
    let mut jac = DMatrix::zeros(SECTION_DIM, SECTION_DIM);
    for k in 0..SECTION_DIM {
        let mut z = DVector::zeros(SECTION_DIM);
        z[k] = h;
        let plus = step_map(gait, opts, &basis, &z)?;
        z[k] = -h;
        let minus = step_map(gait, opts, &basis, &z)?;
        jac.set_column(k, &((plus - minus) / (2.0 * h)));
    }
    Ok(jac)
}

/// Eigenvalues of the linearized map; stable when all lie inside the unit circle.
pub fn poincare(gait: &Gait, opts: &SimOptions, h: f64) -> Result<PoincareReport, PoincareError> {
    let jac = poincare_jacobian(gait, opts, h)?;
    let mut eig: Vec<[f64; 2]> = jac
        .complex_eigenvalues()
        .iter()
        .map(|c| [c.re, c.im])
        .collect();
    eig.sort_by(|a, b| b[0].hypot(b[1]).total_cmp(&a[0].hypot(a[1])));
    let radius = eig.first().map_or(0.0, |e| e[0].hypot(e[1]));
    Ok(PoincareReport {
        eigenvalues: eig,
        spectral_radius: radius,
        perturbation: h,
        stable: radius < 1.0,
    })
}
