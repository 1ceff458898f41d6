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
    /// Fall: hip below this height (m) or torso pitch beyond this angle (rad).
    pub fall_height: f64,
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
            max_step: 0.02,
            time_bound_factor: 3.0,
            fall_height: 0.45,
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
