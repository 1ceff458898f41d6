//! Verification of a gait from its file alone (issue 5, SPEC §6): the nominal orbit is
//! reconstructed by walking the gait's own controller for one step from its nominal initial
//! state, and every condition is checked on that orbit, independently of the planner's residuals.
//!
//! Conditions: impact invariance, Eq. (12) (y = ẏ = 0 right after each of the three switches and
//! at the step's start); switching at the desired moments τ; periodicity (the state after the
//! toe strike, relabelled, equals the initial one shifted by L); and the simulator's checks over
//! the step: unilateral contact, friction, torque and joint limits, clearance (no foot point below
//! ground), the phase range and admissible impacts.

use serde::{Deserialize, Serialize};

use crate::control::controller::TorqueSolver;
use crate::files::gait::{Gait, VerificationRecord};
use crate::hybrid::{
    simulate, InitialCondition, SimOptions, SimResult, Termination, ViolationKind,
};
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

/// A condition of the verification (the module docs). Serialized in snake_case; its
/// [`label`](ConditionKind::label) is what a gait file's `verification.failed` lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConditionKind {
    InvarianceAtStart,
    InvarianceAfterFaUa,
    InvarianceAfterHeelStrike,
    InvarianceAfterToeStrike,
    SwitchTimeFaUa,
    SwitchTimeUaOa,
    SwitchTimeOaFa,
    PeriodicityQ,
    PeriodicityDq,
    UnilateralContact,
    FrictionCones,
    TorqueLimits,
    JointLimits,
    Clearance,
    PhaseRange,
    AdmissibleImpacts,
    StepWalked,
}

impl ConditionKind {
    /// The condition as a sentence fragment with its unit, as gait files record it.
    pub fn label(self) -> &'static str {
        use ConditionKind::*;
        match self {
            InvarianceAtStart => "impact invariance after step start (FA): |y|, |ẏ|",
            InvarianceAfterFaUa => "impact invariance after FA → UA: |y|, |ẏ|",
            InvarianceAfterHeelStrike => "impact invariance after UA → OA (heel strike): |y|, |ẏ|",
            InvarianceAfterToeStrike => "impact invariance after OA → FA (toe strike): |y|, |ẏ|",
            SwitchTimeFaUa => "FA → UA at the desired moment: |T − τ| (s)",
            SwitchTimeUaOa => "UA → OA at the desired moment: |T − τ| (s)",
            SwitchTimeOaFa => "OA → FA at the desired moment: |T − τ| (s)",
            PeriodicityQ => "periodicity of q (relabelled, shifted by L)",
            PeriodicityDq => "periodicity of q̇",
            UnilateralContact => "unilateral contact (N)",
            FrictionCones => "friction cones (N)",
            TorqueLimits => "torque limits (N·m)",
            JointLimits => "joint limits (rad)",
            Clearance => "clearance: foot points above ground (m)",
            PhaseRange => "phase within its domain's range",
            AdmissibleImpacts => "admissible impacts",
            StepWalked => "the step is walked to its end",
        }
    }
}

impl std::fmt::Display for ConditionKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// One verified condition: its residual against its tolerance (units of the condition).
#[derive(Clone, Debug, Serialize)]
pub struct Condition {
    pub kind: ConditionKind,
    /// [`ConditionKind::label`].
    pub name: String,
    pub residual: f64,
    pub tolerance: f64,
    pub holds: bool,
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verdict = if self.holds { "holds" } else { "fails" };
        write!(
            f,
            "{}: residual {:.3e}, tolerance {:.1e}, {verdict}",
            self.name, self.residual, self.tolerance
        )
    }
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

fn condition(kind: ConditionKind, residual: f64, tolerance: f64) -> Condition {
    Condition {
        kind,
        name: kind.label().into(),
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
    let mut conditions = invariance(&run, tol);
    conditions.extend(switching_times(&run, tol));
    conditions.extend(periodicity(gait, &run, tol));
    conditions.extend(step_violations(&run));
    let walked = matches!(run.termination, Termination::Completed);
    let residual = if walked { 0.0 } else { 1.0 };
    conditions.push(condition(ConditionKind::StepWalked, residual, 0.0));
    VerifyReport {
        conditions,
        termination: run.termination,
    }
}

/// The first trace row of `domain` in step `step`.
fn first_row(run: &SimResult, step: usize, d: Domain) -> Option<&crate::hybrid::TraceRow> {
    run.trace.iter().find(|r| r.step == step && r.domain == d)
}

/// Eq. (12): |y|, |ẏ| at the step's start and right after each of its three switches.
fn invariance(run: &SimResult, tol: &VerifyTolerances) -> Vec<Condition> {
    [
        (ConditionKind::InvarianceAtStart, 0, Domain::FA),
        (ConditionKind::InvarianceAfterFaUa, 0, Domain::UA),
        (ConditionKind::InvarianceAfterHeelStrike, 0, Domain::OA),
        (ConditionKind::InvarianceAfterToeStrike, 1, Domain::FA),
    ]
    .into_iter()
    .map(|(kind, step, d)| {
        let residual =
            first_row(run, step, d).map_or(f64::INFINITY, |r| inf_norm(&r.y).max(inf_norm(&r.dy)));
        condition(kind, residual, tol.invariance)
    })
    .collect()
}

/// |T − τ| of each switch of the first step (s).
fn switching_times(run: &SimResult, tol: &VerifyTolerances) -> Vec<Condition> {
    let record = run.steps.first();
    [
        ConditionKind::SwitchTimeFaUa,
        ConditionKind::SwitchTimeUaOa,
        ConditionKind::SwitchTimeOaFa,
    ]
    .into_iter()
    .enumerate()
    .map(|(k, kind)| {
        let residual = record
            .and_then(|s| Some((s.switch_times.get(k)?, s.desired_switch_times.get(k)?)))
            .map_or(f64::INFINITY, |(t, tau)| (t - tau).abs());
        condition(kind, residual, tol.switching_time)
    })
    .collect()
}

/// The state after the toe strike, relabelled, against the initial one shifted by L.
fn periodicity(gait: &Gait, run: &SimResult, tol: &VerifyTolerances) -> [Condition; 2] {
    let (q0, dq0) = gait.initial();
    let (dq_res, q_res) =
        first_row(run, 1, Domain::FA).map_or((f64::INFINITY, f64::INFINITY), |r| {
            let mut dq = r.q - q0;
            dq[0] -= gait.step_length;
            (inf_norm((r.dq - dq0).as_slice()), inf_norm(dq.as_slice()))
        });
    [
        condition(ConditionKind::PeriodicityQ, q_res, tol.periodicity),
        condition(ConditionKind::PeriodicityDq, dq_res, tol.periodicity),
    ]
}

/// The simulator's checks over the first step: the worst |value − limit| of each kind.
fn step_violations(run: &SimResult) -> Vec<Condition> {
    let kinds = [
        (
            ViolationKind::NegativeNormalForce,
            ConditionKind::UnilateralContact,
        ),
        (ViolationKind::FrictionCone, ConditionKind::FrictionCones),
        (ViolationKind::TorqueLimit, ConditionKind::TorqueLimits),
        (ViolationKind::JointLimit, ConditionKind::JointLimits),
        (ViolationKind::FootBelowGround, ConditionKind::Clearance),
        (ViolationKind::PhaseOutOfRange, ConditionKind::PhaseRange),
        (
            ViolationKind::InadmissibleImpact,
            ConditionKind::AdmissibleImpacts,
        ),
    ];
    let step0: Vec<_> = run
        .steps
        .iter()
        .filter(|s| s.step == 0)
        .flat_map(|s| s.violations.iter())
        .collect();
    kinds
        .into_iter()
        .map(|(violation, kind)| {
            let residual = step0
                .iter()
                .filter(|v| v.kind == violation)
                .map(|v| (v.value - v.limit).abs())
                .fold(0.0, f64::max);
            condition(kind, residual, 0.0)
        })
        .collect()
}
