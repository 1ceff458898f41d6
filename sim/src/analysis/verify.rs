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

use crate::control::controller::control_with;
use crate::control::controller::TorqueSolver;
use crate::control::outputs::phase_variable;
use crate::files::gait::{Gait, VerificationRecord, TOUCHDOWN_SPEED};
use crate::hybrid::reference::{blend_for, desired_at};
use crate::hybrid::TraceRow;
use crate::hybrid::{
    simulate, InitialCondition, SimOptions, SimResult, Termination, ViolationKind,
};
use crate::model::kinematics::Kinematics;
use crate::topology::ContactPoint;
use crate::topology::Domain;
use crate::topology::VectorQ;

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
    /// How far the walked landing speed may fall short of the planned v_td (m/s): the walk
    /// crosses the guard where the collocation's last point is, up to the periodicity error.
    pub touchdown_speed: f64,
    /// maxᵢ |uᵢ − u_p,i(s)| / u_max,i over OA of the orbit (a fraction of each joint's torque
    /// limit): the plan-following rule's correction of the planned torque, nonzero only by the
    /// collocation error (which falls as h⁴: 0.23 → 0.015 N·m from 10 to 20 intervals for a
    /// robot with its torso COM 0.6 m above the hip) and the interpolation of u_p between
    /// collocation points. Relative, because an absolute N·m tolerance would ask a heavy robot
    /// for a finer transcription than a light one (docs/decisions/041).
    pub planned_torques: f64,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        VerifyTolerances {
            invariance: 1e-6,
            switching_time: 1e-4,
            periodicity: 1e-5,
            touchdown_speed: 1e-4,
            planned_torques: 1e-3,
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
    TransversalHeelStrike,
    TransversalToeStrike,
    PlannedTorques,
    StableOrbit,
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
            TransversalHeelStrike => "transversal heel strike: v_td − (−ż) of the sw heel (m/s)",
            TransversalToeStrike => "transversal toe strike: v_td − (−ż) of the sw toe (m/s)",
            PlannedTorques => "OA torques reproduce the plan: |u − u_p(s)| / u_max",
            StableOrbit => "stable orbit: Poincaré spectral radius (< 1)",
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

    /// Adds the stability condition (`verify --stability`, `library build`): the Poincaré
    /// map's spectral radius at the fixed point is below 1.
    pub fn add_stability(&mut self, spectral_radius: f64) {
        let mut c = condition(ConditionKind::StableOrbit, spectral_radius, 1.0);
        c.holds = spectral_radius < 1.0;
        self.conditions.push(c);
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
        torque_solver: TorqueSolver::Planned,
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
    conditions.extend(touchdowns(gait, &run, tol));
    conditions.push(planned_torques(gait, base, tol));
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

/// The last trace row of `domain` in step `step`: at a guard, the pre-impact state.
fn last_row(run: &SimResult, step: usize, d: Domain) -> Option<&crate::hybrid::TraceRow> {
    run.trace
        .iter()
        .rev()
        .find(|r| r.step == step && r.domain == d)
}

/// The least landing speed (m/s) that is not grazing, whatever v_td a gait was planned with: a
/// plan with `--touchdown-speed 0` may touch down at zero speed, which the height guards cannot
/// resolve robustly (SPEC §3).
pub const GRAZING_SPEED: f64 = 1e-3;

/// SPEC §3: the landing point's downward speed just before each planned impact of the first
/// step, against the v_td the gait was planned with ([`TOUCHDOWN_SPEED`] for older files), and
/// never below [`GRAZING_SPEED`].
fn touchdowns(gait: &Gait, run: &SimResult, tol: &VerifyTolerances) -> [Condition; 2] {
    let v_td = gait
        .planner
        .as_ref()
        .and_then(|p| p.touchdown_speed)
        .unwrap_or(TOUCHDOWN_SPEED)
        .max(GRAZING_SPEED);
    let shortfall = |d: Domain, point: ContactPoint| {
        last_row(run, 0, d).map_or(f64::INFINITY, |r| {
            let kin = Kinematics::new(&gait.robot, &r.q, &r.dq);
            let dz = (kin.contact(&gait.robot, point).J * r.dq)[1];
            (v_td + dz).max(0.0)
        })
    };
    [
        condition(
            ConditionKind::TransversalHeelStrike,
            shortfall(Domain::UA, ContactPoint::SwHeel),
            tol.touchdown_speed,
        ),
        condition(
            ConditionKind::TransversalToeStrike,
            shortfall(Domain::OA, ContactPoint::SwToe),
            tol.touchdown_speed,
        ),
    ]
}

/// The integrator's largest step in the walk that samples OA (s): the walked state at a planned
/// phase is interpolated linearly between two samples, exact to ~Δt² q̈/8 ≈ 5e-8 rad.
const TORQUE_SAMPLING_STEP: f64 = 2e-4;

/// SPEC §5: the default controller's OA torques on the walked orbit at the phases s_k of the
/// gait's collocation points against the planned u_p(s_k) (∞ when the file stores none: no plan
/// for the controller to follow). The walked state at s_k is interpolated between the two trace
/// samples that bracket it (the state is smooth; u_p has kinks at the s_k) and the controller
/// evaluated there, with OA's blend of x̄_d anchored where the walk entered OA.
fn planned_torques(gait: &Gait, base: &SimOptions, tol: &VerifyTolerances) -> Condition {
    let oa = &gait.outputs.get(Domain::OA).outputs;
    let Some(plan) = oa.planned_torques.as_ref() else {
        return condition(
            ConditionKind::PlannedTorques,
            f64::INFINITY,
            tol.planned_torques,
        );
    };
    let opts = SimOptions {
        steps: 1,
        max_step: TORQUE_SAMPLING_STEP,
        ..walk_options(base)
    };
    let run = simulate(gait, &InitialCondition::from_gait(gait, 0.0), &opts);
    let rows: Vec<&TraceRow> = run
        .trace
        .iter()
        .filter(|r| r.step == 0 && r.domain == Domain::OA)
        .collect();
    let Some(first) = rows.first() else {
        return condition(
            ConditionKind::PlannedTorques,
            f64::INFINITY,
            tol.planned_torques,
        );
    };
    let blend = blend_for(
        gait,
        (opts.modified_xd, false),
        Domain::OA,
        first.t,
        (&first.q, &first.dq),
    );
    let limits = gait.robot.torque_limits_u();
    let span = oa.theta_minus - oa.theta_plus;
    let phases: Vec<f64> = rows
        .iter()
        .map(|r| (phase_variable(&gait.robot, &r.q) - oa.theta_plus) / span)
        .collect();
    let residual = plan
        .s
        .iter()
        .zip(&plan.u)
        .map(|(&s, u_p)| {
            let Some((t, q, dq)) = state_at_phase(&rows, &phases, s) else {
                return f64::INFINITY;
            };
            let xd = desired_at(gait, t, blend);
            let law = control_with(
                &gait.robot,
                Domain::OA,
                oa,
                *opts.gains.get(Domain::OA),
                opts.torque_solver,
                &q,
                &dq,
                &xd,
            );
            law.map_or(f64::INFINITY, |c| {
                (0..6).fold(0.0, |m: f64, i| m.max((c.u[i] - u_p[i]).abs() / limits[i]))
            })
        })
        .fold(0.0, f64::max);
    condition(ConditionKind::PlannedTorques, residual, tol.planned_torques)
}

/// (t, q, q̇) of the walk at phase `s`, linear between the two samples whose phases bracket it;
/// a phase up to [`PHASE_REACH`] outside the walked range takes the nearest pair's line.
fn state_at_phase(rows: &[&TraceRow], phases: &[f64], s: f64) -> Option<(f64, VectorQ, VectorQ)> {
    let k = phases
        .windows(2)
        .position(|w| w[0] <= s && s <= w[1])
        .or_else(|| {
            let n = phases.len();
            if n >= 2 && s < phases[0] && phases[0] - s <= PHASE_REACH {
                Some(0)
            } else if n >= 2 && s > phases[n - 1] && s - phases[n - 1] <= PHASE_REACH {
                Some(n - 2)
            } else {
                None
            }
        })?;
    let (a, b) = (rows[k], rows[k + 1]);
    let ds = phases[k + 1] - phases[k];
    if ds.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let w = (s - phases[k]) / ds;
    Some((
        a.t + w * (b.t - a.t),
        a.q + (b.q - a.q) * w,
        a.dq + (b.dq - a.dq) * w,
    ))
}

/// How far (in OA's normalized phase) a planned phase may lie outside the walked OA: the walked
/// guard crossings differ from the plan's by the switching-time tolerance.
const PHASE_REACH: f64 = 1e-3;
