//! The numerically linearized step-to-step (Poincaré) map of a gait's orbit, its eigenvalues, and
//! the measured step-to-step contraction of a deviation (SPEC §6).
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
use rayon::prelude::*;
use serde::Serialize;

use super::switching::tangent_basis;
use super::StabilityError;
use crate::files::gait::Gait;
use crate::hybrid::{simulate, InitialCondition, SimOptions, Termination};
use crate::model::kinematics::Kinematics;
use crate::model::reset::project_onto_held;
use crate::topology::Domain;
use crate::topology::{ContactPoint, VectorQ};

/// Size of the section's coordinates: 6 + 6 tangent components and the time.
pub const SECTION_DIM: usize = 13;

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

/// The initial condition at tangent deviations (δq, δq̇) and global-position error `e`: the
/// nominal state, on the nominal foothold, at the time when x_d is e behind it. The velocity is
/// projected onto FA's contacts at the perturbed configuration: N b alone would leave
/// J(q + δq) q̇ = J'(q)[δq] q̇, first order in δq, and the foot would slide.
pub(super) fn start(
    gait: &Gait,
    dq_pos: &DVector<f64>,
    dq_vel: &DVector<f64>,
    e: f64,
) -> Result<InitialCondition, StabilityError> {
    let (q0, dq0) = gait.initial();
    let q = q0 + VectorQ::from_column_slice(dq_pos.as_slice());
    let dq = project_onto_held(
        &gait.robot,
        Domain::FA,
        &q,
        &(dq0 + VectorQ::from_column_slice(dq_vel.as_slice())),
    )
    .ok_or(StabilityError::SingularContacts { domain: Domain::FA })?;
    Ok(InitialCondition {
        t: -e / gait.speed,
        q,
        dq,
        domain: Domain::FA,
    })
}

/// [`start`] at the section-basis perturbation z = (a, b, e): δq = N a, δq̇ = N b.
pub(super) fn start_at(
    gait: &Gait,
    basis: &DMatrix<f64>,
    z: &DVector<f64>,
) -> Result<InitialCondition, StabilityError> {
    start(
        gait,
        &(basis * z.rows(0, 6)),
        &(basis * z.rows(6, 6)),
        z[12],
    )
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
) -> Result<DVector<f64>, StabilityError> {
    let (q0, dq0) = gait.initial();
    let init = start_at(gait, basis, z)?;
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
        .ok_or_else(|| StabilityError::NextStepNotReached {
            termination: run.termination.clone(),
        })?;
    if matches!(run.termination, Termination::ModelFailure { .. }) && run.steps.len() < 2 {
        return Err(StabilityError::NextStepNotReached {
            termination: run.termination.clone(),
        });
    }
    Ok(section(gait, basis, &next.q, &next.dq, next.t) - section(gait, basis, &q0, &dq0, 0.0))
}

/// The section coordinates of the start `start(z)` builds from the perturbation `z`, relative to
/// the nominal start's.
fn start_section(
    gait: &Gait,
    basis: &DMatrix<f64>,
    z: &DVector<f64>,
) -> Result<DVector<f64>, StabilityError> {
    let (q0, dq0) = gait.initial();
    let init = start_at(gait, basis, z)?;
    Ok(section(gait, basis, &init.q, &init.dq, init.t) - section(gait, basis, &q0, &dq0, 0.0))
}

/// The 13×13 Jacobian of `f` at z = 0 by central differences with step `h`, columns in
/// parallel and taken in order (the same bytes on any thread count).
fn central_jacobian(
    h: f64,
    f: impl Fn(&DVector<f64>) -> Result<DVector<f64>, StabilityError> + Sync,
) -> Result<DMatrix<f64>, StabilityError> {
    let columns: Vec<Result<DVector<f64>, StabilityError>> = (0..SECTION_DIM)
        .into_par_iter()
        .map(|k| {
            let mut z = DVector::zeros(SECTION_DIM);
            z[k] = h;
            let plus = f(&z)?;
            z[k] = -h;
            let minus = f(&z)?;
            Ok((plus - minus) / (2.0 * h))
        })
        .collect();
    let mut jac = DMatrix::zeros(SECTION_DIM, SECTION_DIM);
    for (k, column) in columns.into_iter().enumerate() {
        jac.set_column(k, &column?);
    }
    Ok(jac)
}

/// The 13×13 Jacobian of the step-to-step map at the nominal start in section coordinates on
/// both sides, by central differences with step `h`: the walks start from perturbations z, whose
/// section coordinates differ from z to first order (the velocity is projected onto the
/// contacts at the perturbed configuration: ∂section(start(z))/∂z has off-diagonal entries up
/// to 3.8 on P1), so the map is ∂section(next)/∂z · (∂section(start(z))/∂z)⁻¹.
pub fn poincare_jacobian(
    gait: &Gait,
    opts: &SimOptions,
    h: f64,
) -> Result<DMatrix<f64>, StabilityError> {
    let (q0, _) = gait.initial();
    let basis = tangent_basis(gait, Domain::FA, &q0);
    let after = central_jacobian(h, |z| step_map(gait, opts, &basis, z))?;
    let before = start_coordinates(gait, h)?;
    let inverse = before
        .try_inverse()
        .ok_or(StabilityError::SingularContacts { domain: Domain::FA })?;
    Ok(after * inverse)
}

/// ∂section(start(z))/∂z at z = 0 (13×13): how the perturbations the walks start from read in
/// the section's coordinates.
pub fn start_coordinates(gait: &Gait, h: f64) -> Result<DMatrix<f64>, StabilityError> {
    let (q0, _) = gait.initial();
    let basis = tangent_basis(gait, Domain::FA, &q0);
    central_jacobian(h, |z| start_section(gait, &basis, z))
}

/// Eigenvalues of the linearized map; stable when all lie inside the unit circle.
pub fn poincare(gait: &Gait, opts: &SimOptions, h: f64) -> Result<PoincareReport, StabilityError> {
    Ok(PoincareReport::of(&poincare_jacobian(gait, opts, h)?, h))
}

impl PoincareReport {
    /// The report of the map `jac` found with central-difference step `h`.
    pub fn of(jac: &DMatrix<f64>, h: f64) -> PoincareReport {
        let mut eig: Vec<[f64; 2]> = jac
            .complex_eigenvalues()
            .iter()
            .map(|c| [c.re, c.im])
            .collect();
        eig.sort_by(|a, b| b[0].hypot(b[1]).total_cmp(&a[0].hypot(a[1])));
        let radius = eig.first().map_or(0.0, |e| e[0].hypot(e[1]));
        PoincareReport {
            eigenvalues: eig,
            spectral_radius: radius,
            perturbation: h,
            stable: radius < 1.0,
        }
    }
}

/// The measured step-to-step contraction (see [`measured_contraction`]).
#[derive(Clone, Debug, Serialize)]
pub struct Contraction {
    /// The distance at the start of each step both walks reached (step 0 first).
    pub deviations: Vec<f64>,
    /// Why a walk ended before `steps` steps, when one did (a diverging walk can fall or turn
    /// singular); the deviations up to then are kept.
    pub stopped: Option<String>,
}

/// The measured step-to-step contraction: the distance, in the section's coordinates (as in
/// [`poincare`]), between a walk started off the orbit and the unperturbed walk, at the start of
/// each of `steps` steps. The initial deviation has norm `size` along the diagonal direction of
/// the coordinates (it excites every mode).
pub fn measured_contraction(
    gait: &Gait,
    opts: &SimOptions,
    size: f64,
    steps: usize,
) -> Result<Contraction, StabilityError> {
    let diagonal = DVector::from_element(SECTION_DIM, size / (SECTION_DIM as f64).sqrt());
    let walk = deviation_sequence(gait, opts, &diagonal, steps)?;
    Ok(Contraction {
        deviations: walk.deviations.iter().map(|d| d.norm()).collect(),
        stopped: walk.stopped,
    })
}

/// A perturbed walk against the unperturbed one (see [`deviation_sequence`]).
#[derive(Clone, Debug)]
pub struct DeviationSequence {
    /// Section coordinates of the perturbed walk minus the unperturbed walk's at the start of
    /// each step both reached (step 0 first; 13 each).
    pub deviations: Vec<DVector<f64>>,
    /// Why the perturbed walk ended before `steps` steps, when it did.
    pub stopped: Option<String>,
}

/// The deviations, in the section's coordinates, of a walk started from the perturbation `z`
/// (as [`poincare`]'s walks are) from the unperturbed walk, at the start of each of `steps`
/// steps. Comparing with the unperturbed walk rather than the file's state removes the orbit's
/// own small offset (its periodicity residual).
pub fn deviation_sequence(
    gait: &Gait,
    opts: &SimOptions,
    z: &DVector<f64>,
    steps: usize,
) -> Result<DeviationSequence, StabilityError> {
    let (q0, _) = gait.initial();
    let basis = tangent_basis(gait, Domain::FA, &q0);
    let (nominal, nominal_stop) =
        step_sections(gait, opts, &basis, &DVector::zeros(SECTION_DIM), steps)?;
    if let Some(termination) = nominal_stop {
        return Err(StabilityError::NominalWalkStopped { termination });
    }
    let (perturbed, stopped) = step_sections(gait, opts, &basis, z, steps)?;
    Ok(DeviationSequence {
        deviations: nominal.iter().zip(&perturbed).map(|(a, b)| b - a).collect(),
        stopped: stopped.map(|t| t.to_string()),
    })
}

/// The section at the start of each step a walk from perturbation `z` reached, and why it
/// stopped short of `steps` steps.
fn step_sections(
    gait: &Gait,
    opts: &SimOptions,
    basis: &DMatrix<f64>,
    z: &DVector<f64>,
    steps: usize,
) -> Result<(Vec<DVector<f64>>, Option<Termination>), StabilityError> {
    let init = start_at(gait, basis, z)?;
    let run = simulate(
        gait,
        &init,
        &SimOptions {
            steps: steps + 1,
            ..opts.clone()
        },
    );
    let mut sections = Vec::new();
    for k in 0..=steps {
        match run
            .trace
            .iter()
            .find(|r| r.step == k && r.domain == Domain::FA)
        {
            Some(row) => sections.push(section(gait, basis, &row.q, &row.dq, row.t)),
            None => return Ok((sections, Some(run.termination))),
        }
    }
    Ok((sections, None))
}
