//! Simulation settings ([`SimOptions`], whose `Default` is `gaitlab simulate`'s) and the hip
//! pushes a run may apply.

use serde::Serialize;

use crate::control::controller::{Gains, TorqueSolver};
use crate::topology::PerDomain;

/// Simulation settings; `Default` is what `gaitlab simulate` uses.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// Steps to walk.
    pub steps: usize,
    /// PD gains per domain (default K_p = 225, K_d = 15 everywhere).
    pub gains: PerDomain<Gains>,
    /// Use the modified desired position x̄_d in OA (SPEC §4).
    pub modified_xd: bool,
    /// How OA's over-actuated torques are chosen.
    pub torque_solver: TorqueSolver,
    /// Integrator tolerances (absolute, relative) and largest step (s).
    pub atol: f64,
    pub rtol: f64,
    pub max_step: f64,
    /// A domain that lasts longer than this many times its nominal duration is a failure.
    pub time_bound_factor: f64,
    /// Fall: hip below this height (m; `None`: [`FALL_HEIGHT`] scaled by the robot's
    /// [`length_scale`](crate::RobotModel::length_scale)) or torso pitch beyond this angle (rad).
    pub fall_height: Option<f64>,
    pub torso_limit: f64,
    /// The normalized phase may leave [0, 1] by this much before it is a violation.
    pub phase_margin: f64,
    /// Tolerance of the contact checks: forces (N) and heights (m).
    pub force_tolerance: f64,
    pub height_tolerance: f64,
    /// Impulses at the hip.
    pub pushes: Vec<Push>,
    /// Height (m) of the ground wherever a foot lands, from the first landing on: a step up
    /// (> 0) or down (< 0) the gait was not planned for. The first stance foot stands on z = 0.
    /// (The planar feet overlap along x, 0.25 m long against 0.2 m steps, so the step is
    /// modelled per foot rather than as an edge at some x.)
    pub ground_offset: f64,
    /// Integration steps (accepted and rejected) allowed per domain before the run stops as a
    /// model failure; a nominal domain takes tens to a few hundred.
    pub max_domain_steps: usize,
    /// Keep every sample in [`SimResult::trace`]; when false only the last one (batches, which
    /// need the per-step records alone, save the 3.8 MB of a 40-step walk of P1).
    pub keep_trace: bool,
    /// Blend x_d from the initial state as x̄_d does in OA, over the whole first domain: a start
    /// off x_d is then brought onto it smoothly instead of by ÿ = −K_p e₀, which at e₀ = 5 cm
    /// asks 11 m/s² of the hip, beyond what friction can give (an extension of SPEC §4).
    pub blend_start: bool,
}

/// planar7's fall height (m): the hip 0.45 m above the ground, 52 % of its standing hip height.
pub const FALL_HEIGHT: f64 = 0.45;

impl SimOptions {
    /// The fall height for `model` (m): [`SimOptions::fall_height`] or the scaled default.
    pub fn fall_height_for(&self, model: &crate::RobotModel) -> f64 {
        self.fall_height
            .unwrap_or_else(|| FALL_HEIGHT * model.length_scale())
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            steps: 40,
            gains: PerDomain {
                fa: Gains::default(),
                ua: Gains::default(),
                oa: Gains::default(),
            },
            modified_xd: true,
            torque_solver: TorqueSolver::Planned,
            atol: 1e-9,
            rtol: 1e-9,
            max_step: 0.03,
            time_bound_factor: 3.0,
            fall_height: None,
            torso_limit: 1.2,
            phase_margin: 0.25,
            force_tolerance: 1e-6,
            height_tolerance: 1e-6,
            pushes: Vec::new(),
            ground_offset: 0.0,
            max_domain_steps: 20_000,
            keep_trace: true,
            blend_start: false,
        }
    }
}

/// An impulse (N·s) applied at the hip at time `time`, with the domain's contacts held.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Push {
    pub time: f64,
    pub impulse: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default fall height is planar7's 0.45 m scaled by the standing hip height, and an
    /// explicit one is taken as given.
    #[test]
    fn the_fall_height_scales_with_the_robot() {
        let opts = SimOptions::default();
        let planar7 = crate::RobotModel::planar7();
        assert_eq!(opts.fall_height_for(&planar7), FALL_HEIGHT);
        let mut short = planar7.clone();
        short.thigh.length *= 0.5;
        short.shank.length *= 0.5;
        let expected = FALL_HEIGHT * short.standing_hip_height() / planar7.standing_hip_height();
        assert!((opts.fall_height_for(&short) - expected).abs() < 1e-15);
        assert!(
            opts.fall_height_for(&short) < 0.3,
            "{}",
            opts.fall_height_for(&short)
        );
        let given = SimOptions {
            fall_height: Some(0.1),
            ..SimOptions::default()
        };
        assert_eq!(given.fall_height_for(&short), 0.1);
    }
}
