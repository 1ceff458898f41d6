//! The numerically linearized step-to-step (Poincaré) map of a gait's orbit, its eigenvalues, and
//! the measured step-to-step contraction of a deviation (SPEC §6).
//!
//! The section is the start of FA, in the coordinates of [`Section`]: tangent deviations of the
//! state relative to the stance toe and the global-position error (13). Where the footholds lie
//! along the track is left out: a walk shifted along the track by δ and in time by δ/v is the
//! same walk (measured: a torso perturbation of 1e-5 rad leaves the footholds 1.1e-5 m and the
//! step times 5.6e-5 s shifted for good, with every other deviation decaying), so that shift is a
//! neutral mode (eigenvalue 1) of every gait of this controller and says nothing about its
//! stability. The map is 13×13, (a, b, e) at step k ↦ (a, b, e) at step k + 1, by central
//! differences of 26 one-step walks; the same walks, read at the starts of UA and OA, give the
//! three phase maps whose product it is ([`stage_maps`]).
//!
//! Measured on the shipped P1 gait: before the simulator put the landing foot on the ground, a
//! foot landing up to 0.1 mm off stayed held there, and the tracking errors grew ×1.76 per step;
//! a 19-dimensional map over all of (q, q̇, t) showed that mode (1.753). With the foot placed,
//! the errors stay at 1e-8 over 40 steps.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;

use super::section::{entry, step_sections, walk_one_step, Section};
use super::StabilityError;
use crate::files::gait::Gait;
use crate::hybrid::{simulate, SimOptions, SimResult, Termination};
use crate::topology::Domain;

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

/// The linearized maps of one step and of its three phases, each in its sections' coordinates
/// ([`Section`]): K_FU (13×13, rank 12) from FA's start to UA's, K_UO (12×13) from UA's to OA's, K_OF
/// (13×12) from OA's to the next FA's, and the step-to-step map Φ (13×13). They are total
/// derivatives: each walk finds its own switching times, so the guards' timing is in them.
#[derive(Clone, Debug)]
pub struct StageMaps {
    pub fa_ua: DMatrix<f64>,
    pub ua_oa: DMatrix<f64>,
    pub oa_fa: DMatrix<f64>,
    pub step: DMatrix<f64>,
    /// σ_min/σ_next of K_FU: the direction of UA's coordinates no walk reaches (FA's guard, the
    /// heel's normal force reaching zero, is one scalar condition), against the others (≪ 1).
    pub ua_gap: f64,
    /// ‖K_OF K_UO K_FU − Φ‖/‖Φ‖: zero when UA's and OA's coordinates (the foothold among them)
    /// hold all a walk carries from one section to the next.
    pub composition: f64,
}

/// The Jacobian of `f` at z = 0 (dim `n`) by central differences with step `h`, columns in
/// parallel and taken in order (the same bytes on any thread count).
pub(super) fn central_jacobian(
    n: usize,
    h: f64,
    f: impl Fn(&DVector<f64>) -> Result<DVector<f64>, StabilityError> + Sync,
) -> Result<DMatrix<f64>, StabilityError> {
    let columns: Vec<Result<DVector<f64>, StabilityError>> = (0..n)
        .into_par_iter()
        .map(|k| {
            let mut z = DVector::zeros(n);
            z[k] = h;
            let plus = f(&z)?;
            z[k] = -h;
            let minus = f(&z)?;
            Ok((plus - minus) / (2.0 * h))
        })
        .collect();
    let columns = columns.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(DMatrix::from_columns(&columns))
}

/// ∂coordinates(start(z))/∂z at z = 0 for `section`: how the perturbations the walks start
/// from read in the section's own coordinates.
pub(super) fn section_start_coordinates(
    gait: &Gait,
    section: &Section,
    h: f64,
) -> Result<DMatrix<f64>, StabilityError> {
    central_jacobian(section.dim(), h, |z| {
        let init = section.start(gait, z)?;
        Ok(section.coordinates(gait, init.t, &init.q, &init.dq))
    })
}

/// The map from `from`'s coordinates to what `read` takes from the rest of step 0 of a walk
/// started there, by central differences with step `h`: the readings' Jacobian times the inverse
/// of ∂coordinates(start(z))/∂z, so that both sides are in section coordinates.
fn section_map(
    gait: &Gait,
    opts: &SimOptions,
    from: &Section,
    h: f64,
    read: impl Fn(&SimResult) -> Result<DVector<f64>, StabilityError> + Sync,
) -> Result<DMatrix<f64>, StabilityError> {
    let after = central_jacobian(from.dim(), h, |z| {
        read(&walk_one_step(gait, opts, &from.start(gait, z)?))
    })?;
    let inverse = section_start_coordinates(gait, from, h)?
        .try_inverse()
        .ok_or(StabilityError::SingularContacts {
            domain: from.domain,
        })?;
    Ok(after * inverse)
}

/// The coordinates at `to` of the state where `run` enters the domain after `from`.
fn read_entry(
    gait: &Gait,
    run: &SimResult,
    from: Domain,
    to: &Section,
) -> Result<DVector<f64>, StabilityError> {
    let (t, q, dq) = entry(gait, run, from)?;
    Ok(to.coordinates(gait, t, &q, &dq))
}

/// The step's and its phases' maps at the nominal orbit, by central differences with step `h`.
/// Φ and K_FU come from 26 one-step walks from FA's section, read at the next FA's and at UA's;
/// K_UO and K_OF from walks started at UA's and OA's own sections ([`phase_map`]), so that
/// K_OF K_UO K_FU = Φ is a check, not an identity. The walks start from perturbations z whose
/// section coordinates differ from z to first order (the velocity is projected onto the contacts
/// at the perturbed configuration: ∂section(start(z))/∂z =: C has off-diagonal entries up to 3.8
/// on P1), so each map is the readings' Jacobian times C⁻¹ of its own section. The UA starts a
/// walk reaches satisfy FA's guard, so K_FU has rank 12 in UA's 13 coordinates; K_UO is kept on
/// that range (a UA start off the guard is no walk's state).
pub fn stage_maps(gait: &Gait, opts: &SimOptions, h: f64) -> Result<StageMaps, StabilityError> {
    let sections = step_sections(gait, opts)?;
    // The readings at the next UA and FA sections (13 + 13), stacked.
    let both = section_map(gait, opts, &sections[0], h, |run| {
        let ua = read_entry(gait, run, Domain::FA, &sections[1])?;
        let fa = read_entry(gait, run, Domain::OA, &sections[0])?;
        Ok(DVector::from_iterator(
            ua.len() + fa.len(),
            ua.iter().chain(fa.iter()).copied(),
        ))
    })?;
    let nu = sections[1].dim();
    let fa_ua = both.rows(0, nu).into_owned();
    let step = both.rows(nu, sections[0].dim()).into_owned();
    let svd = fa_ua.clone().svd(true, false);
    let u = svd
        .u
        .ok_or(StabilityError::NotReached { domain: Domain::UA })?;
    let sigma = &svd.singular_values;
    let mut order: Vec<usize> = (0..sigma.len()).collect();
    order.sort_by(|&i, &j| sigma[j].total_cmp(&sigma[i]));
    let (last, kept) = order
        .split_last()
        .ok_or(StabilityError::NotReached { domain: Domain::UA })?;
    let reached = DMatrix::from_columns(&kept.iter().map(|&k| u.column(k)).collect::<Vec<_>>());
    let projector = &reached * reached.transpose();
    let ua_oa = phase_map(gait, opts, &sections, 1, h)? * projector;
    let oa_fa = phase_map(gait, opts, &sections, 2, h)?;
    let composition = (&oa_fa * &ua_oa * &fa_ua - &step).norm() / step.norm();
    Ok(StageMaps {
        ua_gap: sigma[*last] / sigma[*kept.last().unwrap_or(last)],
        fa_ua,
        ua_oa,
        oa_fa,
        step,
        composition,
    })
}

/// The map of the phase that starts at `sections[k]` (k = 0, 1, 2 for FA, UA, OA) from walks
/// started at that section's own perturbations, by central differences with step `h`: the next
/// section's readings' Jacobian times the inverse of the start's ([`stage_maps`] reads all
/// three from walks started at FA instead). A UA start off FA's guard is a state no walk
/// reaches, so K_UO agrees with this map on the directions K_FU reaches.
pub fn phase_map(
    gait: &Gait,
    opts: &SimOptions,
    sections: &[Section; 3],
    k: usize,
    h: f64,
) -> Result<DMatrix<f64>, StabilityError> {
    let (from, to) = (&sections[k], &sections[(k + 1) % 3]);
    section_map(gait, opts, from, h, |run| {
        read_entry(gait, run, from.domain, to)
    })
}

/// The 13×13 Jacobian of the step-to-step map at the nominal start in section coordinates on
/// both sides, by central differences with step `h`: [`stage_maps`]'s Φ from the same 26 walks,
/// without the phase maps' walks.
pub fn poincare_jacobian(
    gait: &Gait,
    opts: &SimOptions,
    h: f64,
) -> Result<DMatrix<f64>, StabilityError> {
    let section = Section::of_gait(gait);
    section_map(gait, opts, &section, h, |run| {
        read_entry(gait, run, Domain::OA, &section)
    })
}

/// ∂section(start(z))/∂z at z = 0 (13×13) for FA's section.
pub fn start_coordinates(gait: &Gait, h: f64) -> Result<DMatrix<f64>, StabilityError> {
    section_start_coordinates(gait, &Section::of_gait(gait), h)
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
    let section = Section::of_gait(gait);
    let (nominal, nominal_stop) =
        walk_sections(gait, opts, &section, &DVector::zeros(SECTION_DIM), steps)?;
    if let Some(termination) = nominal_stop {
        return Err(StabilityError::NominalWalkStopped { termination });
    }
    let (perturbed, stopped) = walk_sections(gait, opts, &section, z, steps)?;
    Ok(DeviationSequence {
        deviations: nominal.iter().zip(&perturbed).map(|(a, b)| b - a).collect(),
        stopped: stopped.map(|t| t.to_string()),
    })
}

/// The section at the start of each step a walk from perturbation `z` reached, and why it
/// stopped short of `steps` steps.
fn walk_sections(
    gait: &Gait,
    opts: &SimOptions,
    section: &Section,
    z: &DVector<f64>,
    steps: usize,
) -> Result<(Vec<DVector<f64>>, Option<Termination>), StabilityError> {
    let init = section.start(gait, z)?;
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
            Some(row) => sections.push(section.coordinates(gait, row.t, &row.q, &row.dq)),
            None => return Ok((sections, Some(run.termination))),
        }
    }
    Ok((sections, None))
}
