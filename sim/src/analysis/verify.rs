//! Verification of a gait from its file alone (issue 5, SPEC §6): the nominal orbit is
//! reconstructed by walking the gait's own controller for one step from its nominal initial
//! state, and every condition is checked on that orbit, independently of the planner's residuals.
//!
//! Conditions: impact invariance, Eq. (12) (y = ẏ = 0 right after each of the three switches and
//! at the step's start); switching at the desired moments τ; periodicity (the state after the
//! toe strike, relabelled, equals the initial one shifted by L); and the simulator's checks over
//! the step: unilateral contact, friction, torque and joint limits, clearance (no foot point below
//! ground), the phase range and admissible impacts.

use serde::Serialize;

use crate::control::controller::TorqueSolver;
use crate::files::gait::{Gait, VerificationRecord};
use crate::hybrid::{simulate, InitialCondition, SimOptions, Termination, ViolationKind};
use crate::topology::Domain;

/// Tolerances of the conditions.
#[derive(Clone, Copy, Debug)]
pub struct VerifyTolerances {
    /// |y|, |ẏ| after a switch (m, rad, m/s, rad/s): the planner's feasibility tolerance.
    pub invariance: f64,
    /// |T − τ| of a switch (s). The planner integrates UA's zero dynamics by Hermite–Simpson;
    /// at 10 intervals its switching times agree with the simulator's to ~1e-6 s (measured).
    pub switching_time: f64,
    /// Periodicity of q and q̇ (m, rad; m/s, rad/s).
    pub periodicity: f64,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        VerifyTolerances {
            invariance: 1e-6,
            switching_time: 1e-4,
            periodicity: 1e-5,
        }
    }
}

/// One verified condition.
#[derive(Clone, Debug, Serialize)]
pub struct Condition {
    pub name: String,
    pub residual: f64,
    pub tolerance: f64,
    pub holds: bool,
}

/// The verdict on a gait.
#[derive(Clone, Debug, Serialize)]
pub struct VerifyReport {
    pub conditions: Vec<Condition>,
    /// How the reconstructing walk ended (a failure is itself a failed condition).
    pub termination: Termination,
}

impl VerifyReport {
    pub fn holds(&self) -> bool {
        self.conditions.iter().all(|c| c.holds)
    }

    /// The verdict as a gait file records it.
    pub fn record(&self) -> VerificationRecord {
        VerificationRecord {
            verified: self.holds(),
            failed: self
                .conditions
                .iter()
                .filter(|c| !c.holds)
                .map(|c| c.name.clone())
                .collect(),
        }
    }
}

fn condition(name: &str, residual: f64, tolerance: f64) -> Condition {
    Condition {
        name: name.into(),
        residual,
        tolerance,
        holds: residual <= tolerance,
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// The simulator options of the reconstructing walk: one step, the gait's nominal controller,
/// OA's torques by the QP (the gait is feasible when some torque distribution keeps every
/// limit; the minimum-norm one is a controller choice, checked by `gaitlab simulate`).
pub fn walk_options(base: &SimOptions) -> SimOptions {
    SimOptions {
        steps: 1,
        torque_solver: TorqueSolver::Qp,
        ..base.clone()
    }
}

/// Verifies `gait` (see the module docs).
pub fn verify(gait: &Gait, base: &SimOptions, tol: &VerifyTolerances) -> VerifyReport {
    let init = InitialCondition::from_gait(gait, 0.0);
    let opts = SimOptions {
        steps: 2,
        ..walk_options(base)
    };
    // Two steps, so that the second step's first row is the state right after the toe strike.
    let run = simulate(gait, &init, &opts);
    let mut conditions = Vec::new();
    let first = |step: usize, d: Domain| run.trace.iter().find(|r| r.step == step && r.domain == d);
    let names = [
        ("step start (FA)", 0, Domain::FA),
        ("FA → UA", 0, Domain::UA),
        ("UA → OA (heel strike)", 0, Domain::OA),
        ("OA → FA (toe strike)", 1, Domain::FA),
    ];
    for (name, step, d) in names {
        let residual =
            first(step, d).map_or(f64::INFINITY, |r| inf_norm(&r.y).max(inf_norm(&r.dy)));
        conditions.push(condition(
            &format!("impact invariance after {name}: |y|, |ẏ|"),
            residual,
            tol.invariance,
        ));
    }
    let record = run.steps.first();
    for (k, name) in ["FA → UA", "UA → OA", "OA → FA"].iter().enumerate() {
        let residual = record
            .and_then(|s| Some((s.switch_times.get(k)?, s.desired_switch_times.get(k)?)))
            .map_or(f64::INFINITY, |(t, tau)| (t - tau).abs());
        conditions.push(condition(
            &format!("{name} at the desired moment: |T − τ| (s)"),
            residual,
            tol.switching_time,
        ));
    }
    let (q0, dq0) = gait.initial();
    let (dq_res, q_res) = first(1, Domain::FA).map_or((f64::INFINITY, f64::INFINITY), |r| {
        let mut dq = r.q - q0;
        dq[0] -= gait.step_length;
        (inf_norm((r.dq - dq0).as_slice()), inf_norm(dq.as_slice()))
    });
    conditions.push(condition(
        "periodicity of q (relabelled, shifted by L)",
        q_res,
        tol.periodicity,
    ));
    conditions.push(condition("periodicity of q̇", dq_res, tol.periodicity));
    let kinds = [
        (ViolationKind::NegativeNormalForce, "unilateral contact (N)"),
        (ViolationKind::FrictionCone, "friction cones (N)"),
        (ViolationKind::TorqueLimit, "torque limits (N·m)"),
        (ViolationKind::JointLimit, "joint limits (rad)"),
        (
            ViolationKind::FootBelowGround,
            "clearance: foot points above ground (m)",
        ),
        (
            ViolationKind::PhaseOutOfRange,
            "phase within its domain's range",
        ),
        (ViolationKind::InadmissibleImpact, "admissible impacts"),
    ];
    let step0: Vec<_> = run
        .steps
        .iter()
        .filter(|s| s.step == 0)
        .flat_map(|s| s.violations.iter())
        .collect();
    for (kind, name) in kinds {
        let residual = step0
            .iter()
            .filter(|v| v.kind == kind)
            .map(|v| (v.value - v.limit).abs())
            .fold(0.0, f64::max);
        conditions.push(condition(name, residual, 0.0));
    }
    let walked = matches!(run.termination, Termination::Completed);
    conditions.push(condition(
        "the step is walked to its end",
        if walked { 0.0 } else { 1.0 },
        0.0,
    ));
    VerifyReport {
        conditions,
        termination: run.termination,
    }
}
