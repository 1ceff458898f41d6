//! The gait file `gaitlab.gait/1` (SPEC §8): a periodic multi-domain gait, self-contained.

use serde::{Deserialize, Serialize};

use crate::control::outputs::{
    output_names, tracks_global_position, DesiredPosition, DomainOutputs,
};
use crate::error::{Result, SimError};
use crate::model::robot::RobotModel;
use crate::topology::VectorQ;
use crate::topology::{Domain, PerDomain};

/// Schema tag of a gait file.
pub const GAIT_SCHEMA: &str = "gaitlab.gait/1";

/// Desired outputs of one domain as stored: the names of the Bézier rows beside the coefficients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredOutputs {
    /// Names of the phase-based outputs, one per row of `alpha` (see [`output_names`]).
    pub names: Vec<String>,
    #[serde(flatten)]
    pub outputs: DomainOutputs,
}

/// The state at the start of a step (start of FA), SPEC §1 order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredState {
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
}

/// How the planner ended on a gait (SPEC §8, "the planner's convergence record"). No wall-clock
/// time: the same problem gives the same bytes (`gaitlab plan` prints the time instead).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerRecord {
    /// `converged`, `iteration_limit`, `locally_infeasible`, `numerical_failure` or `stalled`.
    pub status: String,
    pub iterations: usize,
    /// Cost ∫‖u‖²dt / L (N²·m·s), constraint violation (∞-norm, SI units) and relative
    /// first-order optimality at the written iterate.
    pub objective: f64,
    pub violation: f64,
    pub optimality: f64,
    /// Hermite–Simpson intervals per domain and Bézier order of the transcription.
    pub intervals: usize,
    pub bezier_order: usize,
    /// The fractions of the friction coefficient and of the torque limits the plan kept free
    /// (`gaitlab plan --friction-margin / --torque-margin`); absent when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub friction_margin: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub torque_margin: f64,
    /// How far (rad) every joint stayed inside its limits (`--joint-margin`); absent when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub joint_margin: f64,
    /// How far (rad) both knees stayed above their lower limit (`--knee-margin`); absent when 0
    /// (as in files written before the option).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub knee_margin: f64,
    /// The proximal term the SQP was given (`gaitlab plan --proximal`); absent for the default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub proximal: Option<f64>,
    /// The least downward speed (m/s) of the landing point at each planned touch-down
    /// (`gaitlab plan --touchdown-speed`, SPEC §3); absent in files planned before it was a
    /// constraint, which `verify` checks against [`TOUCHDOWN_SPEED`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub touchdown_speed: Option<f64>,
    /// The swing toe's least height at the end of FA (m, `gaitlab plan --toe-clearance`); absent
    /// in files planned before it was recorded, which used planar7's 0.03 m scaled by the
    /// robot's standing hip height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub toe_clearance: Option<f64>,
    /// The speeds (m/s) of the plans this one was continued through from the automatic seed,
    /// the seed's first (`gaitlab plan` without `--init` away from `--seed-speed`); absent when
    /// planned directly from a seed or a given gait.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub continuation: Vec<f64>,
}

/// The default least landing speed v_td of a planned touch-down (m/s, SPEC §3): the heel at
/// UA → OA and the toe at OA → FA move down at least this fast. A touch-down at zero speed is
/// grazing (its crossing time moves with the square root of a perturbation); 0.05 m/s is a
/// fifth of P1's walking speed and keeps the impulses small (docs/decisions/035).
pub const TOUCHDOWN_SPEED: f64 = 0.05;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A periodic gait: everything needed to walk it, verify it and re-plan from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gait {
    /// Always [`GAIT_SCHEMA`].
    pub schema: String,
    /// The robot the gait was planned for.
    pub robot: RobotModel,
    /// Desired speed v (m/s) and offset x_0 (m): x_d(t) = v t + x_0.
    pub speed: f64,
    pub x0: f64,
    /// Step length L (m): the stance toe advances by L each step.
    pub step_length: f64,
    /// Nominal durations Δτ of FA, UA, OA (s).
    pub durations: PerDomain<f64>,
    /// Desired outputs (θ range and Bézier coefficients) per domain.
    pub outputs: PerDomain<StoredOutputs>,
    /// Nominal state at the start of the step (FA start, t = 0, stance toe at x = 0).
    pub initial_state: StoredState,
    /// The planner's record; absent for gaits made otherwise (e.g. the planner's seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerRecord>,
    /// SPEC §8's verification result, from when the file was written (`gaitlab plan` and
    /// `library build`); absent for gaits made otherwise. `gaitlab verify` checks anew.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verification: Option<VerificationRecord>,
}

/// `gaitlab verify`'s verdict with its default options and tolerances (SPEC §3–6's conditions,
/// `crate::analysis::verify`): whether every condition holds, and the names of those that fail.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerificationRecord {
    pub verified: bool,
    pub failed: Vec<String>,
}

impl Gait {
    /// Parses and validates a gait file; errors name the field.
    pub fn from_json(text: &str) -> Result<Gait> {
        let gait: Gait = crate::files::schema::parse_versioned(text, GAIT_SCHEMA, "gait file")?;
        gait.validate()?;
        Ok(gait)
    }

    /// Reads and validates a gait file from disk.
    pub fn from_file(path: &std::path::Path) -> Result<Gait> {
        Gait::from_json(&crate::files::schema::read_text(path)?)
    }

    /// The gait file text (pretty JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a validated gait serializes")
    }

    /// Checks every field: robot, finite positive scalars, output names and shapes, state lengths.
    pub fn validate(&self) -> Result<()> {
        self.robot.validate().map_err(|e| prefix("robot", e))?;
        self.validate_scalars()?;
        self.validate_outputs()?;
        if let Some(v) = &self.verification {
            v.validate()?;
        }
        if let Some(r) = &self.planner {
            r.validate(0.5 * self.robot.narrowest_joint_range())?;
        }
        self.validate_initial_state()
    }

    /// Speed, step length and durations finite and > 0; x₀ finite.
    fn validate_scalars(&self) -> Result<()> {
        for (name, v) in [
            ("speed", self.speed),
            ("step_length", self.step_length),
            ("durations.fa", self.durations.fa),
            ("durations.ua", self.durations.ua),
            ("durations.oa", self.durations.oa),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v.to_string(), "a finite number > 0"));
            }
        }
        if !self.x0.is_finite() {
            return Err(bad("x0", self.x0.to_string(), "a finite number"));
        }
        Ok(())
    }

    /// Each domain's output names as [`output_names`] lists them, and its coefficients' shapes.
    fn validate_outputs(&self) -> Result<()> {
        for d in Domain::ALL {
            let key = format!("outputs.{}", d.name().to_lowercase());
            let stored = self.outputs.get(d);
            let skip = tracks_global_position(d) as usize;
            let expected: Vec<&str> = output_names(d)[skip..].to_vec();
            if stored.names != expected {
                return Err(bad(
                    &format!("{key}.names"),
                    stored.names.join(", "),
                    &expected.join(", "),
                ));
            }
            stored.outputs.validate(d, &key)?;
        }
        Ok(())
    }

    /// The initial state: 9 finite values each of q and q̇.
    fn validate_initial_state(&self) -> Result<()> {
        for (name, v) in [
            ("initial_state.q", &self.initial_state.q),
            ("initial_state.dq", &self.initial_state.dq),
        ] {
            if v.len() != 9 {
                return Err(bad(name, format!("{} values", v.len()), "9 values"));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(
                    &format!("{name}[{i}]"),
                    v[i].to_string(),
                    "a finite number",
                ));
            }
        }
        Ok(())
    }

    /// Step period T = Δτ_F + Δτ_U + Δτ_O (s).
    pub fn period(&self) -> f64 {
        self.durations.fa + self.durations.ua + self.durations.oa
    }

    /// Nominal initial state (q, q̇).
    pub fn initial(&self) -> (VectorQ, VectorQ) {
        (
            VectorQ::from_column_slice(&self.initial_state.q),
            VectorQ::from_column_slice(&self.initial_state.dq),
        )
    }

    /// x_d(t) = v t + x_0 with its derivatives.
    pub fn desired_position(&self, t: f64) -> DesiredPosition {
        DesiredPosition::walking(self.speed, self.x0, t)
    }
}

/// The kinds of planning margin (SPEC §7's limits kept unused), as `gaitlab plan` takes them and
/// a gait's planner record stores them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Margin {
    /// Of the friction coefficient or the torque limits: a fraction in [0, 1).
    Fraction,
    /// Inside the joint limits (rad): in [0, half the narrowest joint range).
    Angle,
}

impl Margin {
    /// `Err(what was expected)` unless `value` is admissible; `half_range` is half the robot's
    /// narrowest joint range (rad).
    pub fn check(self, value: f64, half_range: f64) -> std::result::Result<(), String> {
        match self {
            Margin::Fraction if !(0.0..1.0).contains(&value) => {
                Err("a fraction in [0, 1)".to_string())
            }
            Margin::Angle if value.is_nan() || value < 0.0 || value >= half_range => Err(format!(
                "rad in [0, {half_range}) (half the narrowest joint range)"
            )),
            _ => Ok(()),
        }
    }
}

/// The error of a field `field` holding `value` where `expected` was.
fn bad(field: &str, value: String, expected: &str) -> SimError {
    SimError::InvalidField {
        field: field.into(),
        value,
        expected: expected.into(),
    }
}

impl VerificationRecord {
    /// `verified` agrees with an empty `failed` list.
    fn validate(&self) -> Result<()> {
        if self.verified == self.failed.is_empty() {
            return Ok(());
        }
        Err(bad(
            "verification.verified",
            self.verified.to_string(),
            &format!(
                "{} (verification.failed lists {} conditions)",
                self.failed.is_empty(),
                self.failed.len()
            ),
        ))
    }
}

impl PlannerRecord {
    /// Finite figures, a proximal weight ≥ 0, continuation speeds > 0, margins in their ranges
    /// (`half_range`: half the narrowest joint range, rad).
    fn validate(&self, half_range: f64) -> Result<()> {
        for (name, v) in [
            ("planner.objective", self.objective),
            ("planner.violation", self.violation),
            ("planner.optimality", self.optimality),
        ] {
            if !v.is_finite() {
                return Err(bad(name, v.to_string(), "a finite number"));
            }
        }
        if let Some(p) = self.proximal.filter(|p| !(p.is_finite() && *p >= 0.0)) {
            return Err(bad(
                "planner.proximal",
                p.to_string(),
                "a finite number ≥ 0",
            ));
        }
        if let Some(v) = self
            .continuation
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0))
        {
            return Err(bad(
                "planner.continuation",
                v.to_string(),
                "finite speeds > 0 (m/s)",
            ));
        }
        if let Some(v) = self
            .touchdown_speed
            .filter(|v| !(v.is_finite() && *v >= 0.0))
        {
            return Err(bad(
                "planner.touchdown_speed",
                v.to_string(),
                "a finite speed ≥ 0 (m/s)",
            ));
        }
        if let Some(v) = self.toe_clearance.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(bad(
                "planner.toe_clearance",
                v.to_string(),
                "a finite height ≥ 0 (m)",
            ));
        }
        let margins = [
            (
                "planner.friction_margin",
                self.friction_margin,
                Margin::Fraction,
            ),
            (
                "planner.torque_margin",
                self.torque_margin,
                Margin::Fraction,
            ),
            ("planner.joint_margin", self.joint_margin, Margin::Angle),
            ("planner.knee_margin", self.knee_margin, Margin::Angle),
        ];
        for (name, v, kind) in margins {
            kind.check(v, half_range)
                .map_err(|expected| bad(name, v.to_string(), &expected))?;
        }
        Ok(())
    }
}

fn prefix(p: &str, e: SimError) -> SimError {
    match e {
        SimError::InvalidField {
            field,
            value,
            expected,
        } => SimError::InvalidField {
            field: format!("{p}.{field}"),
            value,
            expected,
        },
        other => other,
    }
}
