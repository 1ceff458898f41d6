//! Robot description: the `gaitlab.robot/1` file, its validation, and the built-in `planar7`
//! (SPEC §2).
//!
//! Link frames (SPEC §1): every link frame has x forward and z up when its absolute pitch is 0.
//! The torso frame sits at the hip point, the thigh frame at the hip, the shank frame at the knee
//! and the foot frame at the ankle; thigh and shank hang along their frame's −z axis, so the knee
//! is at (0, −thigh.length) in the thigh frame and the ankle at (0, −shank.length) in the shank
//! frame. Points (COM, heel, toe) are `[x, z]` in their link frame.
//!
//! Physical ranges checked by [`RobotModel::validate`] (generous for any real walking robot, from
//! a toy to a large humanoid, and narrow enough that the dynamics, the planner's SVDs and the
//! torque QP stay well scaled in f64):
//!
//! | quantity | range |
//! |---|---|
//! | link lengths | [1e-3, 1e2] m |
//! | masses | [1e-3, 1e4] kg |
//! | pitch inertias | [1e-8, 1e4] kg·m² |
//! | point coordinates (COM, heel, toe) | [-1e2, 1e2] m |
//! | gravity | (0, 100] m/s² |
//! | friction coefficient μ | (0, 10] |
//! | joint position limits | [-2π, 2π] rad |
//! | torque limits | [1e-3, 1e5] N·m |

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};

/// Schema tag of a robot file.
pub const ROBOT_SCHEMA: &str = "gaitlab.robot/1";

/// A rigid link of the planar chain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Mass (kg), > 0.
    pub mass: f64,
    /// Length (m), > 0: torso hip → shoulder, thigh hip → knee, shank knee → ankle.
    pub length: f64,
    /// Centre of mass `[x, z]` in the link frame (m).
    pub com: [f64; 2],
    /// Pitch inertia about the centre of mass (kg·m²), > 0.
    pub inertia: f64,
}

/// The foot: a rigid link at the ankle with a flat sole through its heel and toe points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Foot {
    /// Mass (kg), > 0.
    pub mass: f64,
    /// Centre of mass `[x, z]` in the foot frame (m).
    pub com: [f64; 2],
    /// Pitch inertia about the centre of mass (kg·m²), > 0.
    pub inertia: f64,
    /// Heel contact point `[x, z]` in the foot frame (m); z = −ankle height.
    pub heel: [f64; 2],
    /// Toe contact point `[x, z]` in the foot frame (m); same z as the heel (flat sole).
    pub toe: [f64; 2],
}

impl Foot {
    /// Height of the ankle above a flat sole (m).
    pub fn ankle_height(&self) -> f64 {
        -self.heel[1]
    }

    /// Length ℓ_f of the sole from heel to toe (m), > 0.
    pub fn length(&self) -> f64 {
        self.toe[0] - self.heel[0]
    }
}

/// One value per joint of a leg.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerJoint<T> {
    pub hip: T,
    pub knee: T,
    pub ankle: T,
}

impl<T: Copy> PerJoint<T> {
    /// Values in leg order hip, knee, ankle.
    pub fn as_array(&self) -> [T; 3] {
        [self.hip, self.knee, self.ankle]
    }
}

/// The immutable robot model: the robot file's content, validated. Build it with
/// [`RobotModel::planar7`] or [`RobotModel::from_json`]; it is never mutated afterwards.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotModel {
    /// Always [`ROBOT_SCHEMA`].
    pub schema: String,
    /// Name of the robot, e.g. `planar7`.
    pub name: String,
    /// Gravitational acceleration (m/s²), > 0, acting along −z.
    pub gravity: f64,
    /// Coulomb friction coefficient μ of every foot contact, > 0.
    pub friction_coefficient: f64,
    pub torso: Link,
    /// Both thighs.
    pub thigh: Link,
    /// Both shanks.
    pub shank: Link,
    /// Both feet.
    pub foot: Foot,
    /// Joint position limits `[lower, upper]` (rad), lower < upper.
    pub joint_limits: PerJoint<[f64; 2]>,
    /// Joint torque limits (N·m), > 0: |u| ≤ limit.
    pub torque_limits: PerJoint<f64>,
}

impl Default for RobotModel {
    fn default() -> Self {
        Self::planar7()
    }
}

impl RobotModel {
    /// The default robot of SPEC §2: Winter's segment fractions applied to 32 kg and 1.633 m.
    pub fn planar7() -> Self {
        RobotModel {
            schema: ROBOT_SCHEMA.to_string(),
            name: "planar7".to_string(),
            gravity: 9.81,
            friction_coefficient: 0.6,
            torso: Link {
                mass: 21.70,
                length: 0.470,
                com: [0.0, 0.294],
                inertia: 1.18,
            },
            thigh: Link {
                mass: 3.20,
                length: 0.400,
                com: [0.0, -0.173],
                inertia: 0.053,
            },
            shank: Link {
                mass: 1.49,
                length: 0.402,
                com: [0.0, -0.174],
                inertia: 0.022,
            },
            foot: Foot {
                mass: 0.46,
                com: [0.093, -0.032],
                inertia: 0.0041,
                heel: [-0.062, -0.064],
                toe: [0.186, -0.064],
            },
            joint_limits: PerJoint {
                hip: [-1.6, 1.6],
                knee: [0.0, 1.5],
                ankle: [-0.8, 0.8],
            },
            torque_limits: PerJoint {
                hip: 150.0,
                knee: 150.0,
                ankle: 100.0,
            },
        }
    }

    /// Parses and validates a robot file. Errors name the offending field.
    pub fn from_json(text: &str) -> Result<Self> {
        let model: RobotModel =
            crate::files::schema::parse_versioned(text, ROBOT_SCHEMA, "robot file")?;
        model.validate()?;
        Ok(model)
    }

    /// Reads and validates a robot file from disk.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        Self::from_json(&crate::files::schema::read_text(path)?)
    }

    /// The robot file text (pretty JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a robot model always serializes")
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.torso.mass + 2.0 * (self.thigh.mass + self.shank.mass + self.foot.mass)
    }

    /// Hip height when standing straight with flat soles (m).
    pub fn standing_hip_height(&self) -> f64 {
        self.thigh.length + self.shank.length + self.foot.ankle_height()
    }

    /// The robot's size relative to planar7: its standing hip height over planar7's (exactly 1
    /// for planar7). Defaults given in metres for planar7 scale with it (the fall height, x_0, the
    /// planner's clearances and step bounds, the seed's posture).
    pub fn length_scale(&self) -> f64 {
        self.standing_hip_height() / RobotModel::planar7().standing_hip_height()
    }

    /// The robot's time scale relative to planar7: √(ℓ/g) over planar7's (exactly 1 for
    /// planar7), by which pendulum-like durations (the planner's duration bounds, the seed's
    /// phases) scale.
    pub fn time_scale(&self) -> f64 {
        let planar7 = RobotModel::planar7();
        (self.length_scale() * planar7.gravity / self.gravity).sqrt()
    }

    /// The fastest landing speed a plan may ask for (m/s): that of a fall from the standing
    /// hip height, √(2 g h). A foot point reaching it at touch-down would mean the hip dropping
    /// its whole height in free fall, which no walk of the robot does.
    pub fn max_touchdown_speed(&self) -> f64 {
        (2.0 * self.gravity * self.standing_hip_height()).sqrt()
    }

    /// Checks every physical requirement; the error names the field, the value and what was expected.
    pub fn validate(&self) -> Result<()> {
        if self.schema != ROBOT_SCHEMA {
            return Err(invalid("schema", &self.schema, ROBOT_SCHEMA));
        }
        in_range("gravity", self.gravity, GRAVITY)?;
        in_range("friction_coefficient", self.friction_coefficient, FRICTION)?;
        for (name, link) in [
            ("torso", &self.torso),
            ("thigh", &self.thigh),
            ("shank", &self.shank),
        ] {
            in_range(&format!("{name}.mass"), link.mass, MASS)?;
            in_range(&format!("{name}.length"), link.length, LENGTH)?;
            in_range(&format!("{name}.inertia"), link.inertia, INERTIA)?;
            finite_point(&format!("{name}.com"), link.com)?;
        }
        let foot = &self.foot;
        in_range("foot.mass", foot.mass, MASS)?;
        in_range("foot.inertia", foot.inertia, INERTIA)?;
        finite_point("foot.com", foot.com)?;
        finite_point("foot.heel", foot.heel)?;
        finite_point("foot.toe", foot.toe)?;
        if foot.heel[0] >= foot.toe[0] {
            return Err(invalid(
                "foot.heel[0]",
                foot.heel[0],
                &format!("heel behind toe: less than foot.toe[0] = {}", foot.toe[0]),
            ));
        }
        if foot.heel[1] >= 0.0 {
            return Err(invalid(
                "foot.heel[1]",
                foot.heel[1],
                "a sole below the ankle: < 0",
            ));
        }
        if foot.toe[1] != foot.heel[1] {
            return Err(invalid(
                "foot.toe[1]",
                foot.toe[1],
                &format!("a flat sole: equal to foot.heel[1] = {}", foot.heel[1]),
            ));
        }
        for (name, [lo, hi]) in [
            ("hip", self.joint_limits.hip),
            ("knee", self.joint_limits.knee),
            ("ankle", self.joint_limits.ankle),
        ] {
            in_range(&format!("joint_limits.{name}[0]"), lo, JOINT)?;
            in_range(&format!("joint_limits.{name}[1]"), hi, JOINT)?;
            if lo >= hi {
                return Err(invalid(
                    &format!("joint_limits.{name}"),
                    format!("[{lo}, {hi}]"),
                    "[lower, upper] with lower < upper",
                ));
            }
        }
        in_range("torque_limits.hip", self.torque_limits.hip, TORQUE)?;
        in_range("torque_limits.knee", self.torque_limits.knee, TORQUE)?;
        in_range("torque_limits.ankle", self.torque_limits.ankle, TORQUE)?;
        Ok(())
    }

    /// The smallest upper − lower joint limit (rad).
    pub fn narrowest_joint_range(&self) -> f64 {
        self.joint_limits_q()
            .iter()
            .map(|l| l[1] - l[0])
            .fold(f64::INFINITY, f64::min)
    }

    /// Joint position limits in `q` order of the six joints (st hip … sw ankle).
    pub fn joint_limits_q(&self) -> [[f64; 2]; 6] {
        let j = self.joint_limits.as_array();
        [j[0], j[1], j[2], j[0], j[1], j[2]]
    }

    /// Torque limits in `u` order (st hip … sw ankle).
    pub fn torque_limits_u(&self) -> [f64; 6] {
        let t = self.torque_limits.as_array();
        [t[0], t[1], t[2], t[0], t[1], t[2]]
    }
}

fn invalid(field: &str, value: impl std::fmt::Display, expected: &str) -> SimError {
    SimError::InvalidField {
        field: field.to_string(),
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

/// A closed or half-open interval of accepted values (see the module doc's table).
struct Range {
    lo: f64,
    hi: f64,
    /// Whether `lo` itself is excluded (gravity and μ must be > 0).
    open_lo: bool,
    unit: &'static str,
}

const fn closed(lo: f64, hi: f64, unit: &'static str) -> Range {
    Range {
        lo,
        hi,
        open_lo: false,
        unit,
    }
}

const LENGTH: Range = closed(1e-3, 1e2, "m");
const MASS: Range = closed(1e-3, 1e4, "kg");
const INERTIA: Range = closed(1e-8, 1e4, "kg·m²");
const COORDINATE: Range = closed(-1e2, 1e2, "m");
const JOINT: Range = closed(-std::f64::consts::TAU, std::f64::consts::TAU, "rad");
const TORQUE: Range = closed(1e-3, 1e5, "N·m");
const GRAVITY: Range = Range {
    lo: 0.0,
    hi: 100.0,
    open_lo: true,
    unit: "m/s²",
};
const FRICTION: Range = Range {
    lo: 0.0,
    hi: 10.0,
    open_lo: true,
    unit: "",
};

fn in_range(field: &str, v: f64, r: Range) -> Result<()> {
    let above_lo = if r.open_lo { v > r.lo } else { v >= r.lo };
    if v.is_finite() && above_lo && v <= r.hi {
        return Ok(());
    }
    let unit = if r.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", r.unit)
    };
    let bracket = if r.open_lo { "(" } else { "[" };
    Err(invalid(
        field,
        v,
        &format!("a finite number in {bracket}{:e}, {:e}]{unit}", r.lo, r.hi),
    ))
}

fn finite_point(field: &str, p: [f64; 2]) -> Result<()> {
    in_range(&format!("{field}[0]"), p[0], COORDINATE)?;
    in_range(&format!("{field}[1]"), p[1], COORDINATE)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(edit: impl FnOnce(&mut serde_json::Value)) -> Result<RobotModel> {
        let mut v: serde_json::Value =
            serde_json::from_str(&RobotModel::planar7().to_json()).unwrap();
        edit(&mut v);
        RobotModel::from_json(&v.to_string())
    }

    fn field_of(err: SimError) -> String {
        match err {
            SimError::InvalidField { field, .. } => field,
            SimError::Parse { path, message, .. } => format!("{path}: {message}"),
            other => panic!("unexpected error {other}"),
        }
    }

    #[test]
    fn planar7_has_spec_mass_and_height() {
        let m = RobotModel::planar7();
        assert!((m.total_mass() - 32.0).abs() < 1e-12);
        assert!((m.standing_hip_height() - 0.866).abs() < 1e-12);
        m.validate().unwrap();
    }

    #[test]
    fn robot_file_round_trips() {
        let m = RobotModel::planar7();
        let back = RobotModel::from_json(&m.to_json()).unwrap();
        assert_eq!(m, back);
    }

    #[test]
    fn wrong_schema_is_named() {
        let e = with(|v| v["schema"] = "gaitlab.robot/2".into()).unwrap_err();
        assert_eq!(field_of(e), "schema");
    }

    #[test]
    fn missing_field_is_named() {
        let e = with(|v| {
            v["thigh"].as_object_mut().unwrap().remove("mass");
        })
        .unwrap_err();
        let f = field_of(e);
        assert!(f.starts_with("thigh") && f.contains("mass"), "{f}");
    }

    #[test]
    fn unknown_field_is_named() {
        let e = with(|v| v["shank"]["colour"] = "red".into()).unwrap_err();
        let f = field_of(e);
        assert!(f.contains("colour"), "{f}");
    }

    #[test]
    fn non_positive_mass_inertia_length_are_named() {
        assert_eq!(
            field_of(with(|v| v["torso"]["mass"] = 0.0.into()).unwrap_err()),
            "torso.mass"
        );
        assert_eq!(
            field_of(with(|v| v["foot"]["inertia"] = (-1.0).into()).unwrap_err()),
            "foot.inertia"
        );
        assert_eq!(
            field_of(with(|v| v["shank"]["length"] = 0.0.into()).unwrap_err()),
            "shank.length"
        );
    }

    #[test]
    fn non_finite_values_are_rejected() {
        // JSON has no NaN literal; an overflowing literal is the way a file carries one.
        let text = RobotModel::planar7().to_json().replace("9.81", "1e999");
        assert!(RobotModel::from_json(&text).is_err());
        let mut m = RobotModel::planar7();
        m.thigh.com[1] = f64::NAN;
        assert_eq!(field_of(m.validate().unwrap_err()), "thigh.com[1]");
        m = RobotModel::planar7();
        m.gravity = f64::INFINITY;
        assert_eq!(field_of(m.validate().unwrap_err()), "gravity");
    }

    #[test]
    fn heel_not_behind_toe_is_rejected() {
        let e = with(|v| v["foot"]["heel"] = serde_json::json!([0.2, -0.064])).unwrap_err();
        assert_eq!(field_of(e), "foot.heel[0]");
    }

    #[test]
    fn inverted_limits_are_rejected() {
        let e = with(|v| v["joint_limits"]["knee"] = serde_json::json!([1.5, 0.0])).unwrap_err();
        assert_eq!(field_of(e), "joint_limits.knee");
        let e = with(|v| v["torque_limits"]["ankle"] = 0.0.into()).unwrap_err();
        assert_eq!(field_of(e), "torque_limits.ankle");
    }

    #[test]
    fn finite_but_unphysical_values_are_named() {
        for (edit, field) in [
            (("torso", "length", 1e-300), "torso.length"),
            (("thigh", "length", 1e308), "thigh.length"),
            (("shank", "mass", 1e5), "shank.mass"),
            (("foot", "inertia", 1e-300), "foot.inertia"),
        ] {
            let ((link, key, x), expected) = (edit, field);
            let e = with(|v| v[link][key] = x.into()).unwrap_err();
            assert_eq!(field_of(e), expected);
        }
        let e = with(|v| v["gravity"] = 1e308.into()).unwrap_err();
        assert_eq!(field_of(e), "gravity");
        let e = with(|v| v["friction_coefficient"] = 11.0.into()).unwrap_err();
        assert_eq!(field_of(e), "friction_coefficient");
        let e = with(|v| v["torque_limits"]["hip"] = 1e-300.into()).unwrap_err();
        assert_eq!(field_of(e), "torque_limits.hip");
        let e = with(|v| v["joint_limits"]["hip"] = serde_json::json!([-1e9, 1.0])).unwrap_err();
        assert_eq!(field_of(e), "joint_limits.hip[0]");
        let e = with(|v| v["foot"]["toe"] = serde_json::json!([1e3, -0.064])).unwrap_err();
        assert_eq!(field_of(e), "foot.toe[0]");
    }

    #[test]
    fn duplicate_key_is_refused() {
        let text = RobotModel::planar7().to_json().replacen(
            "\"gravity\": 9.81,",
            "\"gravity\": 9.81, \"gravity\": 1.0,",
            1,
        );
        let e = RobotModel::from_json(&text).unwrap_err();
        assert!(
            matches!(&e, SimError::DuplicateKey { path, .. } if path == "gravity"),
            "{e}"
        );
    }
}
