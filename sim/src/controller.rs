//! Input-output linearizing control, Eq. (13) in FA and OA, Eq. (14) in UA (SPEC §5):
//! with q̈ = M⁻¹ (B̄ u − c̄) (Eq. 4) and ÿ = H q̈ + drift, choosing
//! `u = A⁺ (v + H M⁻¹ c̄ − drift)`, A = H M⁻¹ B̄, v = −K_p y − K_d ẏ, gives ÿ = v.
//! A is 6×6 in FA and UA; in OA it is 5×6 and A⁺ is the Moore–Penrose (minimum-norm) inverse.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::domain::Domain;
use crate::dynamics::{constrained_dynamics, reduced_dynamics, ConstrainedDynamics};
use crate::error::{Result, SimError};
use crate::kinematics::{VectorQ, VectorU, NU};
use crate::outputs::{evaluate_outputs, DesiredPosition, DomainOutputs, OutputState};
use crate::robot::RobotModel;

/// Condition number of the decoupling matrix above which it counts as singular.
pub const MAX_DECOUPLING_CONDITION: f64 = 1e10;

/// PD gains of one domain (the same for every output), SPEC §5.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub kp: f64,
    pub kd: f64,
}

impl Default for Gains {
    /// The paper's K_p = 225, K_d = 15.
    fn default() -> Self {
        Gains {
            kp: 225.0,
            kd: 15.0,
        }
    }
}

/// Outcome of one controller evaluation.
#[derive(Clone, Copy, Debug)]
pub struct ControlOutput {
    pub u: VectorU,
    /// The closed-loop constrained dynamics under u (q̈, λ).
    pub dynamics: ConstrainedDynamics,
    pub outputs: OutputState,
    /// Condition number of the decoupling matrix A.
    pub condition: f64,
}

/// Evaluates the controller of `domain` at (q, q̇) and the closed-loop dynamics it produces.
pub fn control(
    model: &RobotModel,
    domain: Domain,
    desired: &DomainOutputs,
    gains: Gains,
    q: &VectorQ,
    dq: &VectorQ,
    xd: &DesiredPosition,
) -> Result<ControlOutput> {
    let red = reduced_dynamics(model, domain, q, dq)?;
    let out = evaluate_outputs(model, domain, desired, q, dq, xd);
    let n = out.n;
    let chol = crate::dynamics::cholesky(&red.M, domain)?;
    let Minv_Bbar = chol.solve(&red.B_bar);
    let Minv_cbar = chol.solve(&red.c_bar);
    let H = out.H.rows(0, n);
    let A = DMatrix::from_fn(n, NU, |i, j| (H.row(i) * Minv_Bbar.column(j))[0]);
    let rhs = DVector::from_fn(n, |i, _| {
        -gains.kp * out.y[i] - gains.kd * out.dy[i] + (H.row(i) * Minv_cbar)[0] - out.drift[i]
    });
    let svd = A.clone().svd(true, true);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    let condition = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    if condition.is_nan() || condition > MAX_DECOUPLING_CONDITION {
        return Err(SimError::SingularDecoupling { domain, condition });
    }
    let u = svd
        .solve(&rhs, 0.0)
        .map_err(|_| SimError::SingularDecoupling { domain, condition })?;
    let u = VectorU::from_column_slice(u.as_slice());
    let dynamics = constrained_dynamics(model, domain, q, dq, &u)?;
    Ok(ControlOutput {
        u,
        dynamics,
        outputs: out,
        condition,
    })
}
