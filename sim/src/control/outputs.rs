//! Virtual constraints: the controlled outputs h_c(q), the phase variable θ(q), the desired
//! outputs h_d and the tracking errors y = h_c − h_d with their derivatives (Eqs. 6–11, SPEC §4).
//!
//! One correction to SPEC §4: FA's "sw ankle x" is measured from the stance toe
//! (x_sw_ankle − x_st_toe), like θ. A world-frame x would make the Bézier coefficients differ at
//! every step (the stance toe advances by the step length), so no single α could describe a
//! periodic gait. The stance toe is fixed in every domain of a step, so velocities are unchanged.
#![allow(non_snake_case)]

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::control::bezier::BezierBasis;
use crate::error::{Result, SimError};
use crate::model::kinematics::{cst, pitch_selector, Kinematics, PointKinematics};
use crate::model::robot::RobotModel;
use crate::topology::Domain;
use crate::topology::{Body, ContactPoint, Leg, VectorQ, VectorU, NQ, NU};
use crate::Scalar;

/// Most outputs of any domain.
pub const MAX_OUTPUTS: usize = 6;

/// What one controlled output h_c,i(q) measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// A generalized coordinate q_j.
    Coordinate(usize),
    /// Swing-ankle x relative to the stance toe (m).
    SwingAnkleX,
    /// Swing-ankle height (m).
    SwingAnkleZ,
    /// Absolute pitch of a foot (rad).
    FootPitch(Leg),
}

use OutputKind::{Coordinate, FootPitch, SwingAnkleX, SwingAnkleZ};

const FA_OUTPUTS: [OutputKind; 6] = [
    Coordinate(0),
    Coordinate(1),
    Coordinate(2),
    SwingAnkleX,
    SwingAnkleZ,
    FootPitch(Leg::Swing),
];
const UA_OUTPUTS: [OutputKind; 6] = [
    Coordinate(3),
    Coordinate(4),
    Coordinate(5),
    Coordinate(6),
    Coordinate(7),
    Coordinate(8),
];
const OA_OUTPUTS: [OutputKind; 5] = [
    Coordinate(0),
    Coordinate(1),
    Coordinate(2),
    FootPitch(Leg::Swing),
    FootPitch(Leg::Stance),
];

/// The controlled outputs h_c of a domain: FA Eq. (6), UA Eq. (9), OA Eq. (10).
pub fn output_kinds(domain: Domain) -> &'static [OutputKind] {
    match domain {
        Domain::FA => &FA_OUTPUTS,
        Domain::UA => &UA_OUTPUTS,
        Domain::OA => &OA_OUTPUTS,
    }
}

/// Names of a domain's outputs, as stored in gait files.
pub fn output_names(domain: Domain) -> &'static [&'static str] {
    match domain {
        Domain::FA => &[
            "x_b",
            "z_b",
            "theta_b",
            "sw_ankle_x",
            "sw_ankle_z",
            "sw_foot_pitch",
        ],
        Domain::UA => &[
            "st_hip", "st_knee", "st_ankle", "sw_hip", "sw_knee", "sw_ankle",
        ],
        Domain::OA => &["x_b", "z_b", "theta_b", "sw_foot_pitch", "st_foot_pitch"],
    }
}

/// Whether output 0 of the domain is the global position x_b tracking x_d(t) (FA, OA).
pub fn tracks_global_position(domain: Domain) -> bool {
    !matches!(domain, Domain::UA)
}

/// The desired outputs of one domain: phase range and Bézier coefficients (Eqs. 7, 8, 11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainOutputs {
    /// θ at the domain's nominal start, θ_d⁺ (m).
    pub theta_plus: f64,
    /// θ at the domain's nominal end, θ_d⁻ (m); ≠ θ_d⁺.
    pub theta_minus: f64,
    /// Bézier coefficients, one row of M + 1 per phase-based output (FA 5, UA 6, OA 4 rows),
    /// in the order of [`output_names`] without x_b.
    pub alpha: Vec<Vec<f64>>,
    /// The planned torques against the phase (OA, SPEC §5): what the default controller
    /// reproduces along the decoupling matrix's free direction. Absent in files planned before
    /// the controller followed the plan; the controller then falls back to minimum norm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_torques: Option<PlannedTorques>,
}

/// Torques u (N·m, SPEC §1 order) at increasing phases s of one domain, linearly interpolated
/// in s and held constant outside the first and last phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedTorques {
    pub s: Vec<f64>,
    pub u: Vec<[f64; NU]>,
}

impl PlannedTorques {
    /// The planned torque at phase `s`.
    pub fn at(&self, s: f64) -> VectorU {
        let k = self.s.partition_point(|&si| si <= s);
        if k == 0 {
            return VectorU::from_row_slice(&self.u[0]);
        }
        if k == self.s.len() {
            return VectorU::from_row_slice(&self.u[k - 1]);
        }
        let w = (s - self.s[k - 1]) / (self.s[k] - self.s[k - 1]);
        let (a, b) = (
            VectorU::from_row_slice(&self.u[k - 1]),
            VectorU::from_row_slice(&self.u[k]),
        );
        a + (b - a) * w
    }

    /// Checks lengths, finiteness and strictly increasing phases; `field` prefixes error names.
    pub fn validate(&self, field: &str) -> Result<()> {
        let bad = |f: String, v: String, e: &str| SimError::InvalidField {
            field: f,
            value: v,
            expected: e.to_string(),
        };
        if self.s.len() < 2 || self.s.len() != self.u.len() {
            return Err(bad(
                format!("{field}.s"),
                format!("{} phases and {} torques", self.s.len(), self.u.len()),
                "at least 2 phases, one torque vector each",
            ));
        }
        if let Some(k) = (1..self.s.len())
            .find(|&k| self.s[k].partial_cmp(&self.s[k - 1]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(bad(
                format!("{field}.s[{k}]"),
                self.s[k].to_string(),
                "phases increasing strictly",
            ));
        }
        let finite =
            self.s.iter().all(|v| v.is_finite()) && self.u.iter().flatten().all(|v| v.is_finite());
        if !finite {
            return Err(bad(
                field.to_string(),
                "NaN or inf".into(),
                "finite numbers",
            ));
        }
        Ok(())
    }
}

impl DomainOutputs {
    /// Checks shapes and values for `domain`; `field` prefixes error names.
    pub fn validate(&self, domain: Domain, field: &str) -> Result<()> {
        let bad = |f: String, v: String, e: &str| SimError::InvalidField {
            field: f,
            value: v,
            expected: e.to_string(),
        };
        let rows = output_kinds(domain).len() - tracks_global_position(domain) as usize;
        if !(self.theta_plus.is_finite() && self.theta_minus.is_finite())
            || self.theta_plus == self.theta_minus
        {
            return Err(bad(
                format!("{field}.theta_minus"),
                format!("{} (theta_plus {})", self.theta_minus, self.theta_plus),
                "finite phase bounds with theta_minus ≠ theta_plus",
            ));
        }
        if self.alpha.len() != rows {
            return Err(bad(
                format!("{field}.alpha"),
                format!("{} rows", self.alpha.len()),
                &format!("{rows} rows for {domain}"),
            ));
        }
        let order = self.alpha[0].len();
        for (i, row) in self.alpha.iter().enumerate() {
            if row.is_empty() || row.len() != order {
                return Err(bad(
                    format!("{field}.alpha[{i}]"),
                    format!("{} coefficients", row.len()),
                    &format!("{order} coefficients like alpha[0], at least 1"),
                ));
            }
            if let Some(k) = row.iter().position(|a| !a.is_finite()) {
                return Err(bad(
                    format!("{field}.alpha[{i}][{k}]"),
                    row[k].to_string(),
                    "a finite number",
                ));
            }
        }
        if let Some(p) = &self.planned_torques {
            p.validate(&format!("{field}.planned_torques"))?;
        }
        Ok(())
    }

    /// Bézier order M.
    pub fn order(&self) -> usize {
        self.alpha[0].len() - 1
    }
}

/// Desired global position and its derivatives at one time: (x_d, ẋ_d, ẍ_d).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesiredPosition<T = f64> {
    pub x: T,
    pub dx: T,
    pub ddx: T,
}

impl<T: Scalar> DesiredPosition<T> {
    /// x_d(t) = v t + x_0 (SPEC §4): walking at speed v (m/s) from x_0 (m), so ẋ_d = v and
    /// ẍ_d = 0; t (s) in the scalar type (the planner differentiates through it).
    pub fn walking(speed: f64, x0: f64, t: T) -> Self {
        let v: T = nalgebra::convert(speed);
        DesiredPosition {
            x: t * v + nalgebra::convert(x0),
            dx: v,
            ddx: T::zero(),
        }
    }
}

/// Tracking errors of one domain at (t, q, q̇), with what the controller needs:
/// ÿ = H q̈ + drift, H = ∂y/∂q, drift = ∂/∂q(H q̇) q̇ − ∂²h_d/∂t² (Eq. 13).
#[derive(Clone, Copy, Debug)]
pub struct OutputState<T: Scalar = f64> {
    /// Number of outputs n (FA, UA 6; OA 5); rows past n are zero.
    pub n: usize,
    pub y: SVector<T, MAX_OUTPUTS>,
    pub dy: SVector<T, MAX_OUTPUTS>,
    pub H: SMatrix<T, MAX_OUTPUTS, NQ>,
    pub drift: SVector<T, MAX_OUTPUTS>,
    /// θ(q) (m) and the normalized phase s.
    pub theta: T,
    pub s: T,
}

/// Phase variable θ(q) = x_b − x_st_toe(q) with ∇θ and q̇ᵀ∇²θ q̇, from the stance toe's
/// kinematics.
fn phase<T: Scalar>(toe: &PointKinematics<T>, q: &VectorQ<T>) -> (T, SVector<T, NQ>, T) {
    let mut grad = -toe.J.row(0).transpose();
    grad[0] += T::one();
    (q[0] - toe.p.x, grad, -toe.Jdot_qdot.x)
}

/// θ(q) = x_b − x_st_toe(q) (m), SPEC §4.
pub fn phase_variable(model: &RobotModel, q: &VectorQ) -> f64 {
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    phase(&kin.contact(model, ContactPoint::StToe), q).0
}

/// Evaluates the tracking errors of `domain` at (q, q̇) given the desired global position
/// (used by FA and OA only).
pub fn evaluate_outputs<T: Scalar>(
    model: &RobotModel,
    domain: Domain,
    desired: &DomainOutputs,
    q: &VectorQ<T>,
    dq: &VectorQ<T>,
    xd: &DesiredPosition,
) -> OutputState<T> {
    let kin = Kinematics::new(model, q, dq);
    evaluate_outputs_with(model, &kin, domain, desired, q, dq, xd)
}

/// [`evaluate_outputs`] from the kinematics of (q, q̇), already evaluated.
pub fn evaluate_outputs_with<T: Scalar>(
    model: &RobotModel,
    kin: &Kinematics<T>,
    domain: Domain,
    desired: &DomainOutputs,
    q: &VectorQ<T>,
    dq: &VectorQ<T>,
    xd: &DesiredPosition,
) -> OutputState<T> {
    let xd = DesiredPosition {
        x: cst(xd.x),
        dx: cst(xd.dx),
        ddx: cst(xd.ddx),
    };
    let range = (cst(desired.theta_plus), cst(desired.theta_minus));
    outputs_with_kinematics(model, kin, domain, &desired.alpha, range, q, dq, &xd)
}

/// [`evaluate_outputs`] with the phase range (θ⁺, θ⁻) and the desired position in the scalar
/// type too, so the planner differentiates through them.
pub fn outputs_at<T: Scalar>(
    model: &RobotModel,
    domain: Domain,
    alpha: &[Vec<f64>],
    (theta_plus, theta_minus): (T, T),
    q: &VectorQ<T>,
    dq: &VectorQ<T>,
    xd: &DesiredPosition<T>,
) -> OutputState<T> {
    let kin = Kinematics::new(model, q, dq);
    outputs_with_kinematics(
        model,
        &kin,
        domain,
        alpha,
        (theta_plus, theta_minus),
        q,
        dq,
        xd,
    )
}

/// [`outputs_at`] from the kinematics of (q, q̇), already evaluated (the controller shares them
/// with the dynamics).
#[allow(clippy::too_many_arguments)]
pub fn outputs_with_kinematics<T: Scalar>(
    model: &RobotModel,
    kin: &Kinematics<T>,
    domain: Domain,
    alpha: &[Vec<f64>],
    (theta_plus, theta_minus): (T, T),
    q: &VectorQ<T>,
    dq: &VectorQ<T>,
    xd: &DesiredPosition<T>,
) -> OutputState<T> {
    let toe = kin.contact(model, ContactPoint::StToe);
    let (theta, grad_theta, curv_theta) = phase(&toe, q);
    let s_theta = T::one() / (theta_minus - theta_plus);
    let s = (theta - theta_plus) * s_theta;
    let ds = grad_theta.dot(dq) * s_theta;
    let mut out = OutputState {
        n: output_kinds(domain).len(),
        y: SVector::zeros(),
        dy: SVector::zeros(),
        H: SMatrix::zeros(),
        drift: SVector::zeros(),
        theta,
        s,
    };
    let basis = BezierBasis::new(alpha[0].len() - 1, s);
    // The swing ankle (an output of FA only), evaluated when first needed.
    let mut ankle_point = None;
    let mut ankle =
        || *ankle_point.get_or_insert_with(|| kin.point(Body::Foot(Leg::Swing), [0.0, 0.0]));
    let offset = tracks_global_position(domain) as usize;
    for (i, kind) in output_kinds(domain).iter().enumerate() {
        // h_c,i: value, gradient and q̇ᵀ∇²h q̇.
        let (a, grad, curv) = match *kind {
            Coordinate(j) => (q[j], unit(j), T::zero()),
            SwingAnkleX => {
                let ankle = ankle();
                (
                    ankle.p.x - toe.p.x,
                    (ankle.J.row(0) - toe.J.row(0)).transpose(),
                    ankle.Jdot_qdot.x - toe.Jdot_qdot.x,
                )
            }
            SwingAnkleZ => {
                let ankle = ankle();
                (ankle.p.y, ankle.J.row(1).transpose(), ankle.Jdot_qdot.y)
            }
            FootPitch(leg) => {
                let sel = pitch_selector(Body::Foot(leg));
                let g = SVector::<T, NQ>::from_fn(|k, _| if sel[k] { T::one() } else { T::zero() });
                (kin.pitch(Body::Foot(leg)), g, T::zero())
            }
        };
        let (yd, dyd, Hd, driftd) = if i == 0 && offset == 1 {
            (xd.x, xd.dx, SVector::zeros(), xd.ddx)
        } else {
            let (phi, dphi, ddphi) = basis.eval(&alpha[i - offset]);
            (
                phi,
                dphi * ds,
                grad_theta * (dphi * s_theta),
                ddphi * ds * ds + dphi * s_theta * curv_theta,
            )
        };
        out.y[i] = a - yd;
        out.dy[i] = grad.dot(dq) - dyd;
        out.H.set_row(i, &(grad - Hd).transpose());
        out.drift[i] = curv - driftd;
    }
    out
}

fn unit<T: Scalar>(j: usize) -> SVector<T, NQ> {
    let mut e = SVector::<T, NQ>::zeros();
    e[j] = T::one();
    e
}
