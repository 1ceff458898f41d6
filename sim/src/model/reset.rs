//! Impacts: the reset map of Eq. (5) holding every post-impact contact row (SPEC §3), its
//! impulses and admissibility, and the stance/swing relabel at the end of a step.
#![allow(non_snake_case)]

use nalgebra::{Cholesky, Const, SMatrix, SVector};

use crate::error::{Result, SimError};
use crate::model::domain::cone_margin;
use crate::model::dynamics::{held_rows, mass_matrix_and_bias, MatrixQ, RowValues};
use crate::model::kinematics::Kinematics;
use crate::model::robot::RobotModel;
use crate::topology::{ContactPoint, VectorQ};
use crate::topology::{ContactSet, Domain, OA_CONTACTS, TOE_STRIKE_CONTACTS};
use crate::Scalar;

/// The two impacts of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Impact {
    /// UA → OA: the swing heel lands; held after: st toe (x, z), sw heel (x, z), p = 4.
    HeelStrike,
    /// OA → FA: the swing toe lands and the stance toe is released; held after: sw heel (x, z),
    /// sw toe (z), p = 3. The relabel follows.
    ToeStrike,
}

impl Impact {
    /// Contact rows held right after the impact.
    pub fn held(self) -> &'static ContactSet {
        match self {
            Impact::HeelStrike => &OA_CONTACTS,
            Impact::ToeStrike => &TOE_STRIKE_CONTACTS,
        }
    }

    /// The contact point released by the impact, if any.
    pub fn released(self) -> Option<ContactPoint> {
        match self {
            Impact::HeelStrike => None,
            Impact::ToeStrike => Some(ContactPoint::StToe),
        }
    }

    /// The domain entered (OA, or FA after the relabel).
    pub fn next_domain(self) -> Domain {
        match self {
            Impact::HeelStrike => Domain::OA,
            Impact::ToeStrike => Domain::FA,
        }
    }
}

/// Impulse (N·s) and released-point velocity (m/s) below which an impact's admissibility is not
/// contested: the planner's feasibility tolerance (1e-6 in SI units, SPEC §7), to which a plan
/// holds its impulses inside their cones and the released toe rising. Both can be small on a
/// planned orbit: P1's toe strike releases its stance toe at 1.3e-5 m/s (its 0.05 m/s landing
/// times the toe's rise per m/s of landing, by [`toe_strike_response`]), and a heel impulse may
/// sit on its cone's edge.
pub const IMPULSE_TOLERANCE: f64 = 1e-6;
pub const RELEASE_VELOCITY_TOLERANCE: f64 = 1e-6;

/// Why an impact is not admissible.
#[derive(Clone, Debug, PartialEq)]
pub enum ImpactViolation {
    /// A normal impulse or cone margin is negative (N·s): the ground would have to pull.
    OutsideFrictionCone { margin: f64 },
    /// The released point would keep moving into the ground (m/s, normal velocity < 0).
    ReleasedPenetrates { point: ContactPoint, velocity: f64 },
}

impl std::fmt::Display for ImpactViolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            ImpactViolation::OutsideFrictionCone { margin } => {
                write!(
                    f,
                    "impulse margin {margin:.4e} N·s outside the friction cone"
                )
            }
            ImpactViolation::ReleasedPenetrates { point, velocity } => write!(
                f,
                "the released {} moves into the ground at {velocity:.4e} m/s",
                point.name()
            ),
        }
    }
}

/// Result of applying a reset map.
#[derive(Clone, Debug)]
pub struct ImpactOutcome {
    /// q̇⁺ (dim NQ), before any relabel.
    pub dq_plus: VectorQ,
    /// Impulses δF on the held rows (N·s), order of [`Impact::held`].
    pub impulse: RowValues,
    /// Smallest normal impulse / cone margin of the impulses (N·s); ≥ 0 when admissible.
    pub cone_margin: f64,
    /// Normal velocity of the released point after the impact (m/s), if one is released.
    pub release_velocity: Option<f64>,
    /// Every reason the impact is inadmissible; empty when admissible.
    pub violations: Vec<ImpactViolation>,
}

impl ImpactOutcome {
    pub fn admissible(&self) -> bool {
        self.violations.is_empty()
    }
}

/// Post-impact velocity and impulses for held rows J (P×NQ):
/// `[M −Jᵀ; J 0] [q̇⁺; δF] = [M q̇⁻; 0]` ⇒ δF = −(J M⁻¹ Jᵀ)⁻¹ J q̇⁻, q̇⁺ = q̇⁻ + M⁻¹ Jᵀ δF.
/// Generic in the scalar for exact derivatives; `None` when M or J M⁻¹ Jᵀ is singular.
pub(crate) fn impact_solve<T: Scalar, const P: usize>(
    M: &MatrixQ<T>,
    J: &SMatrix<T, P, 9>,
    dq_minus: &VectorQ<T>,
) -> Option<(VectorQ<T>, SVector<T, P>)> {
    let chol = Cholesky::new(*M)?;
    let MinvJt = chol.solve(&J.transpose());
    let G = Cholesky::<T, Const<P>>::new(J * MinvJt)?;
    let impulse = -G.solve(&(J * dq_minus));
    Some((dq_minus + MinvJt * impulse, impulse))
}

/// Generic reset map: (q̇⁺, δF padded to 4 rows) at (q, q̇⁻).
pub(crate) fn reset_velocity<T: Scalar>(
    model: &RobotModel,
    impact: Impact,
    q: &VectorQ<T>,
    dq_minus: &VectorQ<T>,
) -> Option<(VectorQ<T>, SVector<T, 4>)> {
    let kin = Kinematics::new(model, q, dq_minus);
    let (M, _) = mass_matrix_and_bias(model, &kin);
    let mut padded = SVector::<T, 4>::zeros();
    let dq_plus = match impact {
        Impact::HeelStrike => {
            let (J, _) = held_rows::<T, 4>(model, &kin, impact.held());
            let (v, f) = impact_solve(&M, &J, dq_minus)?;
            padded.copy_from(&f);
            v
        }
        Impact::ToeStrike => {
            let (J, _) = held_rows::<T, 3>(model, &kin, impact.held());
            let (v, f) = impact_solve(&M, &J, dq_minus)?;
            padded.fixed_rows_mut::<3>(0).copy_from(&f);
            v
        }
    };
    Some((dq_plus, padded))
}

/// Reset map, Eq. (5) (SPEC §3: all held rows), with the admissibility verdict.
pub fn reset_map(
    model: &RobotModel,
    impact: Impact,
    q: &VectorQ,
    dq_minus: &VectorQ,
) -> Result<ImpactOutcome> {
    let (dq_plus, padded) =
        reset_velocity(model, impact, q, dq_minus).ok_or_else(|| SimError::Singular {
            what: "impact matrix",
            domain: impact.next_domain(),
            detail: "M or J M⁻¹ Jᵀ of the post-impact rows is not positive definite".into(),
        })?;
    let set = impact.held();
    let impulse = RowValues::from_slice(&padded.as_slice()[..set.rows.len()]);
    let margin = cone_margin(set, impulse.as_slice(), model.friction_coefficient);
    let mut violations = Vec::new();
    if margin < -IMPULSE_TOLERANCE {
        violations.push(ImpactViolation::OutsideFrictionCone { margin });
    }
    let release_velocity = impact.released().map(|point| {
        let kin = Kinematics::new(model, q, &dq_plus);
        let v = kin.contact(model, point).velocity(&dq_plus).y;
        if v < -RELEASE_VELOCITY_TOLERANCE {
            violations.push(ImpactViolation::ReleasedPenetrates { point, velocity: v });
        }
        v
    });
    Ok(ImpactOutcome {
        dq_plus,
        impulse,
        cone_margin: margin,
        release_velocity,
        violations,
    })
}

/// Relabel stance ↔ swing (SPEC §1): swaps the joint triples q3..q5 ↔ q6..q8; the base
/// (x_b, z_b, θ_b), shared by both legs, is unchanged. Applies to q, q̇ and q̈ alike.
pub fn relabel(v: &VectorQ) -> VectorQ {
    VectorQ::from_fn(|i, _| v[relabel_index(i)])
}

/// The relabel as a permutation of coordinate indices: component i of a relabelled vector is
/// component `relabel_index(i)` of the original (an involution).
pub fn relabel_index(i: usize) -> usize {
    match i {
        3..=5 => i + 3,
        6..=8 => i - 3,
        _ => i,
    }
}

/// Relabels a torque vector (u0..u2 ↔ u3..u5).
pub fn relabel_torques(u: &crate::topology::VectorU) -> crate::topology::VectorU {
    let mut out = *u;
    for i in 0..3 {
        out[i] = u[3 + i];
        out[3 + i] = u[i];
    }
    out
}

/// The toe strike's velocity jump per m/s of landing speed at the posture `q` (OA's last,
/// before the relabel; dim NQ, (m/s or rad/s) per (m/s)). Before the strike the swing heel is
/// held, so the only non-zero velocity on the rows held after it (swing heel x, z; swing toe z)
/// is the toe's ż⁻, and Eq. (5) makes every jump linear in it: Δq̇ = −ż⁻ · (this response).
/// Its x_b entry k(q) is the hip's change of forward speed. FA's position output needs
/// ẋ_b = v on both sides of the strike (Eq. 12), so a toe strike landing at ż⁻ ≤ −v_td < 0 is
/// impact invariant only where k(q⁻) = 0. `None` where M or the impact matrix is singular.
pub fn toe_strike_response(model: &RobotModel, q: &VectorQ) -> Option<VectorQ> {
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    let (M, _) = mass_matrix_and_bias(model, &kin);
    let (J, _) = held_rows::<f64, 3>(model, &kin, Impact::ToeStrike.held());
    // Any q̇⁻ with J q̇⁻ = (0, 0, −1): the least-norm one.
    let landing = SVector::<f64, 3>::new(0.0, 0.0, -1.0);
    let dq_minus = J.transpose() * (J * J.transpose()).cholesky()?.solve(&landing);
    let (dq_plus, _) = impact_solve(&M, &J, &dq_minus)?;
    Some(dq_plus - dq_minus)
}

/// Projects a velocity onto the held rows of `domain` as an impact would (Eq. 5 with the
/// domain's rows): the closest velocity in the M-metric with J_h q̇ = 0. `None` if singular.
pub fn project_onto_held(
    model: &RobotModel,
    domain: Domain,
    q: &VectorQ,
    dq: &VectorQ,
) -> Option<VectorQ> {
    let kin = Kinematics::new(model, q, dq);
    let (M, _) = mass_matrix_and_bias(model, &kin);
    match domain {
        Domain::FA => impact_solve(
            &M,
            &held_rows::<f64, 3>(model, &kin, domain.contacts()).0,
            dq,
        )
        .map(|(v, _)| v),
        Domain::UA => impact_solve(
            &M,
            &held_rows::<f64, 2>(model, &kin, domain.contacts()).0,
            dq,
        )
        .map(|(v, _)| v),
        Domain::OA => impact_solve(
            &M,
            &held_rows::<f64, 4>(model, &kin, domain.contacts()).0,
            dq,
        )
        .map(|(v, _)| v),
    }
}

/// The state right after the switch that ends `domain` at (q, q̇⁻) (SPEC §3): FA → UA changes
/// nothing (the heel lifts off); UA → OA is the heel strike; OA → FA is the toe strike followed
/// by the relabel stance ↔ swing. The configuration is never changed: q⁺ = q⁻ (relabelled at
/// OA → FA), and only q̇ jumps, by Eq. (5). The simulator and the stability analysis both switch
/// through this function. Returns the post-switch (q, q̇) and the impact's outcome, if there is
/// an impact.
pub fn switch_state(
    model: &RobotModel,
    domain: Domain,
    q: &VectorQ,
    dq: &VectorQ,
) -> Result<(VectorQ, VectorQ, Option<ImpactOutcome>)> {
    let impact = match domain {
        Domain::FA => return Ok((*q, *dq, None)),
        Domain::UA => Impact::HeelStrike,
        Domain::OA => Impact::ToeStrike,
    };
    let q = *q;
    let out = reset_map(model, impact, &q, dq)?;
    Ok(match impact {
        Impact::HeelStrike => (q, out.dq_plus, Some(out)),
        Impact::ToeStrike => (relabel(&q), relabel(&out.dq_plus), Some(out)),
    })
}
