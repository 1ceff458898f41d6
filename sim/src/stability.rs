//! Step-to-step stability of a gait's orbit: the numerically linearized Poincaré map and its
//! eigenvalues (issue 5, SPEC §6).
//!
//! The section is the start of FA. Its coordinates are the state relative to the stance toe (x_b
//! measured from it), as deviations from the nominal state in the tangent space of FA's held
//! contacts, δq = N a and δq̇ = N b with N (9×6) an orthonormal basis of the null space of
//! J_FA(q₀), and the global-position error at the section, e = x_b − x_d(t), because x_d(t) is
//! global. Where the footholds lie along the track is left out: a walk shifted along the track
//! by δ and in time by δ/v is the same walk (measured: a torso perturbation of 1e-5 rad leaves the
//! footholds 1.1e-5 m and the step times 5.6e-5 s shifted for good, with every other deviation
//! decaying), so that shift is a neutral mode (eigenvalue 1) of every gait of this controller
//! and says nothing about its stability. The map is 13×13, (a, b, e) at step k ↦ (a, b, e) at
//! step k + 1, by central differences of two-step simulations (the second step's first sample
//! is the state after the toe strike), 26 of them.
//!
//! Measured on the shipped P1 gait: before the simulator put the landing foot on the ground, a
//! foot landing up to 0.1 mm off stayed held there, and the tracking errors grew ×1.76 per step;
//! a 19-dimensional map over all of (q, q̇, t) showed that mode (1.753). With the foot placed,
//! the errors stay at 1e-8 over 40 steps.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::domain::Domain;
use crate::dynamics::held_rows;
use crate::gait::Gait;
use crate::kinematics::{ContactPoint, Kinematics, VectorQ};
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

/// The initial condition at tangent deviations (δq, δq̇) and global-position error `e`: the
/// nominal state at the time when x_d is e behind it.
fn start(gait: &Gait, dq_pos: &DVector<f64>, dq_vel: &DVector<f64>, e: f64) -> InitialCondition {
    let (q0, dq0) = gait.initial();
    InitialCondition {
        t: -e / gait.speed,
        q: q0 + VectorQ::from_column_slice(dq_pos.as_slice()),
        dq: dq0 + VectorQ::from_column_slice(dq_vel.as_slice()),
        domain: Domain::FA,
    }
}

/// Section coordinates (N ᵀ q_rel, N ᵀ q̇, e) of a start-of-FA state at time t, with q_rel the
/// configuration whose x_b is measured from the stance toe.
fn section(gait: &Gait, basis: &DMatrix<f64>, q: &VectorQ, dq: &VectorQ, t: f64) -> DVector<f64> {
    let kin = Kinematics::new(&gait.robot, q, dq);
    let toe = kin.contact(&gait.robot, ContactPoint::StToe).p.x;
    let mut rel = *q;
    rel[0] -= toe;
    let mut out = DVector::zeros(SECTION_DIM);
    out.rows_mut(0, 6)
        .copy_from(&(basis.transpose() * DVector::from_column_slice(rel.as_slice())));
    out.rows_mut(6, 6)
        .copy_from(&(basis.transpose() * DVector::from_column_slice(dq.as_slice())));
    out[12] = q[0] - gait.desired_position(t).x;
    out
}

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
    Ok(section(gait, basis, &next.q, &next.dq, next.t) - section(gait, basis, &q0, &dq0, 0.0))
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

/// The measured step-to-step contraction: the distance, in the section's coordinates (as in
/// [`poincare`]), between a walk started off the orbit and the unperturbed walk, at the start of
/// each of `steps` steps. The initial deviation has norm `size` along the diagonal direction of
/// the coordinates (it excites every mode). Comparing with the unperturbed walk rather than the
/// file's state removes the orbit's own small offset (its periodicity residual).
pub fn measured_contraction(
    gait: &Gait,
    opts: &SimOptions,
    size: f64,
    steps: usize,
) -> Result<Vec<f64>, PoincareError> {
    let (q0, _) = gait.initial();
    let basis = tangent_basis(gait, &q0);
    let starts = |z: &DVector<f64>| -> Result<Vec<DVector<f64>>, PoincareError> {
        let dq_pos = &basis * z.rows(0, 6);
        let dq_vel = &basis * z.rows(6, 6);
        let init = start(gait, &dq_pos, &dq_vel, z[12]);
        let run = simulate(
            gait,
            &init,
            &SimOptions {
                steps: steps + 1,
                ..opts.clone()
            },
        );
        (0..=steps)
            .map(|k| {
                let row = run
                    .trace
                    .iter()
                    .find(|r| r.step == k && r.domain == Domain::FA)
                    .ok_or_else(|| {
                        PoincareError(format!("step {k} not reached ({:?})", run.termination))
                    })?;
                Ok(section(gait, &basis, &row.q, &row.dq, row.t))
            })
            .collect()
    };
    let nominal = starts(&DVector::zeros(SECTION_DIM))?;
    let perturbed = starts(&DVector::from_element(
        SECTION_DIM,
        size / (SECTION_DIM as f64).sqrt(),
    ))?;
    Ok(nominal
        .iter()
        .zip(&perturbed)
        .map(|(a, b)| (b - a).norm())
        .collect())
}
