//! What a run reports: the trace rows (SPEC §8), the per-step records with their violations, and
//! how the run ended. Every type a user reads has a `Display` that is a sentence with units.

use serde::Serialize;

use crate::control::controller::ControlOutput;
use crate::topology::{Axis, Domain, VectorQ};

/// What went wrong, where and when.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Violation {
    pub kind: ViolationKind,
    pub step: usize,
    pub domain: Domain,
    pub t: f64,
    /// The offending value (N, m, N·m or 1) and what it was compared with.
    pub value: f64,
    pub limit: f64,
    pub detail: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum ViolationKind {
    NegativeNormalForce,
    FrictionCone,
    FootBelowGround,
    TorqueLimit,
    JointLimit,
    PhaseOutOfRange,
    InadmissibleImpact,
}

/// Why a walk counts as a fall (thresholds of [`crate::hybrid::SimOptions`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallReason {
    /// The hip height z_b (m) went below the fall height (m).
    HipTooLow { height: f64, limit: f64 },
    /// The torso pitch θ_b (rad) went beyond ±limit (rad).
    TorsoPitch { pitch: f64, limit: f64 },
}

impl std::fmt::Display for FallReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            FallReason::HipTooLow { height, limit } => {
                write!(f, "hip height {height:.4} m below {limit} m")
            }
            FallReason::TorsoPitch { pitch, limit } => {
                write!(f, "torso pitch {pitch:.4} rad beyond ±{limit} rad")
            }
        }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Termination {
    Completed,
    Fell {
        step: usize,
        t: f64,
        reason: FallReason,
    },
    GuardNotReached {
        step: usize,
        domain: Domain,
        t: f64,
    },
    ModelFailure {
        step: usize,
        domain: Domain,
        t: f64,
        message: String,
    },
}

/// One trace sample (SPEC §8's CSV row).
#[derive(Clone, Debug)]
pub struct TraceRow {
    pub t: f64,
    pub step: usize,
    pub domain: Domain,
    pub q: VectorQ,
    pub dq: VectorQ,
    pub ddq: VectorQ,
    pub u: [f64; 6],
    /// st heel x, z; st toe x, z; sw heel x, z; sw toe x, z (0 where not held).
    pub lambda: [f64; 8],
    pub y: Vec<f64>,
    pub dy: Vec<f64>,
}

impl TraceRow {
    /// The row of the sample at (t, q, q̇) with the controller's output `ctrl` there; the
    /// contact forces go to their SPEC §8 columns by (point, axis).
    pub fn new(
        t: f64,
        step: usize,
        domain: Domain,
        (q, dq): (VectorQ, VectorQ),
        ctrl: &ControlOutput,
    ) -> Self {
        let mut lambda = [0.0; 8];
        for (i, row) in domain.contacts().rows.iter().enumerate() {
            let a = (row.axis == Axis::Z) as usize;
            lambda[2 * row.point as usize + a] = ctrl.dynamics.lambda.as_slice()[i];
        }
        let n = ctrl.outputs.n;
        TraceRow {
            t,
            step,
            domain,
            q,
            dq,
            ddq: ctrl.dynamics.ddq,
            u: ctrl.u.as_slice().try_into().expect("6 torques"),
            lambda,
            y: ctrl.outputs.y.as_slice()[..n].to_vec(),
            dy: ctrl.outputs.dy.as_slice()[..n].to_vec(),
        }
    }
}

/// What happened in one step.
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    pub step: usize,
    pub t_start: f64,
    /// Actual ends of FA, UA, OA (s).
    pub switch_times: Vec<f64>,
    /// Desired ends: the domain's actual start plus its nominal duration (s).
    pub desired_switch_times: Vec<f64>,
    /// Peak ∞-norm of the tracking error y in each domain walked (FA, UA, OA).
    pub peak_error: Vec<f64>,
    /// Peak |x_b − x_d| and |x_b − x̄_d| over the step (m).
    pub peak_position_error: f64,
    pub peak_modified_position_error: f64,
    pub violations: Vec<Violation>,
}

impl StepRecord {
    /// The record of step `step` starting at `t_start` (s), before any domain is walked.
    pub fn open(step: usize, t_start: f64) -> Self {
        StepRecord {
            step,
            t_start,
            switch_times: Vec::new(),
            desired_switch_times: Vec::new(),
            peak_error: Vec::new(),
            peak_position_error: 0.0,
            peak_modified_position_error: 0.0,
            violations: Vec::new(),
        }
    }
}

/// The whole run.
#[derive(Clone, Debug)]
pub struct SimResult {
    pub steps: Vec<StepRecord>,
    pub trace: Vec<TraceRow>,
    pub termination: Termination,
    /// Steps asked for ([`crate::hybrid::SimOptions::steps`]).
    pub steps_requested: usize,
    /// Final |x_b − x_d| and |x_b − x̄_d| (m).
    pub final_position_error: f64,
    pub final_modified_position_error: f64,
}

impl SimResult {
    pub fn steps_completed(&self) -> usize {
        match self.termination {
            Termination::Completed => self.steps.len(),
            _ => self.steps.len().saturating_sub(1),
        }
    }
    pub fn violations(&self) -> impl Iterator<Item = &Violation> {
        self.steps.iter().flat_map(|s| s.violations.iter())
    }
}

impl std::fmt::Display for Violation {
    /// One sentence: where, when, what, the value and its limit, with units; for example
    /// "step 3, t = 1.0570 s: friction margin -0.0080 N outside the cone in OA".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (v, lim, d) = (self.value, self.limit, &self.detail);
        write!(f, "step {}, t = {:.4} s: ", self.step, self.t)?;
        match self.kind {
            ViolationKind::NegativeNormalForce => write!(f, "{d} {v:.4} N below 0")?,
            ViolationKind::FrictionCone => write!(f, "friction margin {v:.4} N outside the cone")?,
            ViolationKind::FootBelowGround => write!(f, "{d} {v:.3e} m below the ground")?,
            ViolationKind::TorqueLimit => {
                write!(f, "torque {d} = {v:.3} N·m beyond its limit ±{lim} N·m")?
            }
            ViolationKind::JointLimit => {
                write!(f, "joint {d} = {v:.4} rad beyond its limit {lim:.4} rad")?
            }
            ViolationKind::PhaseOutOfRange => write!(
                f,
                "phase s = {v:.4} beyond {lim} by more than the phase margin"
            )?,
            ViolationKind::InadmissibleImpact => write!(f, "inadmissible impact: {d}")?,
        }
        write!(f, " in {}", self.domain)
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Completed => write!(f, "completed"),
            Termination::Fell { step, t, reason } => {
                write!(f, "fell in step {step} at t = {t:.4} s: {reason}")
            }
            Termination::GuardNotReached { step, domain, t } => {
                write!(
                    f,
                    "guard of {domain} not reached in step {step} by t = {t:.4} s"
                )
            }
            Termination::ModelFailure {
                step,
                domain,
                t,
                message,
            } => write!(
                f,
                "model failure in step {step}, {domain} at t = {t:.4} s: {message}"
            ),
        }
    }
}
