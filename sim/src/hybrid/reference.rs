//! The reference trajectory of the global position: x_d(t) from the gait
//! ([`crate::files::gait::Gait::desired_position`]) and the modified x̄_d of SPEC §4, which blends
//! from the actual state into x_d over half a domain.

use crate::control::outputs::DesiredPosition;
use crate::files::gait::Gait;
use crate::topology::{Domain, VectorQ};

/// How far past σ = 1 a time still counts as the blend's end. The step that ends at the blend's
/// end lands on it only up to rounding, and its last stage, evaluated past it on x_d's side of
/// the acceleration jump, made its error estimate 10–90 times the tolerance: 5–6 rejections and
/// as many shrinking steps per OA (measured on P1). Then σ ≤ 1 + 1e-9 is still the blend (its
/// left limit there), and the simulator drops the blend once the step has ended.
const BLEND_END_ROUNDING: f64 = 1e-9;

/// A modified desired position (SPEC §4): x̄_d(t) = x_d(t) + (e₀ + ė₀ (t − t₀)) b(σ),
/// σ = (t − t₀)/half, with the cubic blend b(σ) = 1 − 3σ² + 2σ³ on [0, 1] and 0 afterwards
/// (`half` = T_O/2 in OA).
#[derive(Clone, Copy, Debug)]
pub struct ModifiedPosition {
    pub t0: f64,
    pub e0: f64,
    pub de0: f64,
    pub half: f64,
}

impl ModifiedPosition {
    /// The blend that starts at (t, q, q̇): x̄_d meets the actual position and velocity there.
    pub fn anchored(gait: &Gait, t: f64, q: &VectorQ, dq: &VectorQ, half: f64) -> Self {
        let base = gait.desired_position(t);
        ModifiedPosition {
            t0: t,
            e0: q[0] - base.x,
            de0: dq[0] - base.dx,
            half,
        }
    }

    pub fn apply(&self, base: DesiredPosition, t: f64) -> DesiredPosition {
        let tau = t - self.t0;
        let sigma = tau / self.half;
        if sigma > 1.0 + BLEND_END_ROUNDING {
            return base;
        }
        let (b, db, ddb) = (
            1.0 - 3.0 * sigma * sigma + 2.0 * sigma.powi(3),
            (-6.0 * sigma + 6.0 * sigma * sigma) / self.half,
            (-6.0 + 12.0 * sigma) / (self.half * self.half),
        );
        let e = self.e0 + self.de0 * tau;
        DesiredPosition {
            x: base.x + e * b,
            dx: base.dx + self.de0 * b + e * db,
            ddx: base.ddx + 2.0 * self.de0 * db + e * ddb,
        }
    }
}

/// x̄_d(t): x_d(t) with the blend `modified` applied where one is in force.
pub fn desired_at(gait: &Gait, t: f64, modified: Option<ModifiedPosition>) -> DesiredPosition {
    let base = gait.desired_position(t);
    modified.map_or(base, |m| m.apply(base, t))
}

/// The blend in force from the start (t, q, q̇) of `domain`, if any: OA's x̄_d of SPEC §4 over
/// half of T_O when `modified_xd`; with `blend_start`, the first domain of the run over its
/// whole nominal duration (over its first half, the jump of x̄_d's acceleration at σ = 1,
/// e₀·6/(T_F/2)², pulled the stance toe: −47 N at e₀ = 5 cm, measured).
pub fn blend_for(
    gait: &Gait,
    (oa_blend, first_blend): (bool, bool),
    domain: Domain,
    t: f64,
    (q, dq): (&VectorQ, &VectorQ),
) -> Option<ModifiedPosition> {
    let blend = (domain == Domain::OA && oa_blend) || first_blend;
    blend.then(|| {
        let half = if domain == Domain::OA {
            gait.durations.oa / 2.0
        } else {
            *gait.durations.get(domain)
        };
        ModifiedPosition::anchored(gait, t, q, dq, half)
    })
}
