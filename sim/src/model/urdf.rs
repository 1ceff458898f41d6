//! URDF export of a robot model, for Pinocchio, MuJoCo and RViz.
//!
//! Chain: `world` →(prismatic x)→ `base_x` →(prismatic z)→ `base_z` →(revolute +y at the hip)→
//! `torso`; each leg `{st,sw}_thigh` → `_shank` → `_foot` by revolute joints about +y, and fixed
//! frames `{st,sw}_heel`, `{st,sw}_toe` at the contact points. The joint order of a depth-first
//! walk (x, z, pitch, st hip, st knee, st ankle, sw hip, sw knee, sw ankle) is gaitlab's `q`, and
//! URDF's rotation about +y is SPEC §1's sign convention. The planar model has only the pitch
//! inertia; the URDF gives each link the isotropic inertia I·𝟙 about its COM, which is
//! physical (triangle inequality) and leaves planar motion unchanged. `base_x` and `base_z` are
//! tiny (1e-6 kg) so that loaders requiring mass on every moving link accept the file; their
//! effect on M is below 1e-6 relative.

use std::fmt::Write;

use crate::model::robot::RobotModel;

/// Mass given to the two massless slider links (kg).
pub const SLIDER_LINK_MASS: f64 = 1e-6;

/// The URDF text of a robot model.
pub fn to_urdf(model: &RobotModel) -> String {
    let mut s = String::new();
    let name = xml_escape(&model.name);
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<!-- Exported by gaitlab from robot file {ROBOT}: planar in x-z, angles about +y. -->",
        ROBOT = crate::model::robot::ROBOT_SCHEMA
    );
    let _ = writeln!(s, "<robot name=\"{name}\">");
    let _ = writeln!(s, "  <link name=\"world\"/>");
    let tiny = SLIDER_LINK_MASS;
    link(&mut s, "base_x", tiny, [0.0, 0.0], tiny);
    link(&mut s, "base_z", tiny, [0.0, 0.0], tiny);
    joint_prismatic(&mut s, "base_x_joint", "world", "base_x", "1 0 0");
    joint_prismatic(&mut s, "base_z_joint", "base_x", "base_z", "0 0 1");
    link(
        &mut s,
        "torso",
        model.torso.mass,
        model.torso.com,
        model.torso.inertia,
    );
    revolute(
        &mut s,
        "base_pitch_joint",
        "base_z",
        "torso",
        [0.0, 0.0],
        [-std::f64::consts::PI, std::f64::consts::PI],
        0.0,
    );
    for leg in ["st", "sw"] {
        leg_chain(&mut s, model, leg);
    }
    let _ = writeln!(s, "</robot>");
    s
}

/// One leg (`st` or `sw`): thigh, shank and foot links, hip, knee and ankle joints with their
/// limits (rad) and torque limits (N·m), and the fixed heel and toe frames.
fn leg_chain(s: &mut String, model: &RobotModel, leg: &str) {
    let limits = model.joint_limits.as_array();
    let torques = model.torque_limits.as_array();
    let thigh = format!("{leg}_thigh");
    let shank = format!("{leg}_shank");
    let foot = format!("{leg}_foot");
    for (name, l) in [(&thigh, &model.thigh), (&shank, &model.shank)] {
        link(s, name, l.mass, l.com, l.inertia);
    }
    let f = &model.foot;
    link(s, &foot, f.mass, f.com, f.inertia);
    let joints = [
        ("hip", "torso", thigh.as_str(), [0.0, 0.0]),
        (
            "knee",
            thigh.as_str(),
            shank.as_str(),
            [0.0, -model.thigh.length],
        ),
        (
            "ankle",
            shank.as_str(),
            foot.as_str(),
            [0.0, -model.shank.length],
        ),
    ];
    for (k, (joint, parent, child, origin)) in joints.into_iter().enumerate() {
        let name = format!("{leg}_{joint}");
        revolute(s, &name, parent, child, origin, limits[k], torques[k]);
    }
    for (point, at) in [("heel", model.foot.heel), ("toe", model.foot.toe)] {
        let frame = format!("{leg}_{point}");
        let _ = writeln!(s, "  <link name=\"{frame}\"/>");
        let _ = writeln!(
            s,
            "  <joint name=\"{frame}_fixed\" type=\"fixed\">\n    <parent link=\"{foot}\"/>\n    <child link=\"{frame}\"/>\n    <origin xyz=\"{} 0 {}\" rpy=\"0 0 0\"/>\n  </joint>",
            at[0], at[1]
        );
    }
}

fn link(s: &mut String, name: &str, mass: f64, com: [f64; 2], inertia: f64) {
    let _ = writeln!(
        s,
        "  <link name=\"{name}\">\n    <inertial>\n      <origin xyz=\"{} 0 {}\" rpy=\"0 0 0\"/>\n      <mass value=\"{mass}\"/>\n      <inertia ixx=\"{inertia}\" ixy=\"0\" ixz=\"0\" iyy=\"{inertia}\" iyz=\"0\" izz=\"{inertia}\"/>\n    </inertial>\n  </link>",
        com[0], com[1]
    );
}

fn joint_prismatic(s: &mut String, name: &str, parent: &str, child: &str, axis: &str) {
    let _ = writeln!(
        s,
        "  <joint name=\"{name}\" type=\"prismatic\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n    <axis xyz=\"{axis}\"/>\n    <limit lower=\"-1000\" upper=\"1000\" effort=\"0\" velocity=\"100\"/>\n  </joint>"
    );
}

fn revolute(
    s: &mut String,
    name: &str,
    parent: &str,
    child: &str,
    at: [f64; 2],
    limits: [f64; 2],
    effort: f64,
) {
    let _ = writeln!(
        s,
        "  <joint name=\"{name}\" type=\"revolute\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"{} 0 {}\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 1 0\"/>\n    <limit lower=\"{}\" upper=\"{}\" effort=\"{effort}\" velocity=\"100\"/>\n  </joint>",
        at[0], at[1], limits[0], limits[1]
    );
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
