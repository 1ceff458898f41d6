//! End-to-end tests of `gaitlab simulate` that need no planned gait: a gait file holding the
//! standing pose (constant Bézier outputs) while x_d(t) moves on, which cannot be walked.

use gaitlab::sim::control::outputs::{
    evaluate_outputs, output_names, phase_variable, tracks_global_position, DesiredPosition,
    DomainOutputs,
};
use gaitlab::sim::files::gait::{Gait, StoredOutputs, StoredState, GAIT_SCHEMA};
use gaitlab::sim::model::kinematics::standing_configuration;
use gaitlab::sim::topology::PerDomain;
use gaitlab::sim::{Domain, RobotModel, VectorQ};

mod common;
use common::gaitlab;

/// A gait that holds pose `q` (stance sole flat on the ground, stance toe at x = 0).
fn posed_gait(joints: [f64; 6]) -> Gait {
    let m = RobotModel::planar7();
    let mut q = standing_configuration(&m);
    q.fixed_rows_mut::<6>(3).copy_from_slice(&joints);
    let kin = gaitlab::sim::Kinematics::new(&m, &q, &VectorQ::zeros());
    let toe = kin.contact(&m, gaitlab::sim::ContactPoint::StToe).p;
    q[0] -= toe.x;
    q[1] -= toe.y;
    let theta = phase_variable(&m, &q);
    let stored = |d: Domain| {
        let skip = tracks_global_position(d) as usize;
        let rows = output_names(d).len() - skip;
        let mut o = DomainOutputs {
            theta_plus: theta,
            theta_minus: theta + 0.2,
            alpha: vec![vec![0.0; 6]; rows],
            planned_torques: None,
        };
        let hc = evaluate_outputs(
            &m,
            d,
            &o,
            &q,
            &VectorQ::zeros(),
            &DesiredPosition {
                x: 0.0,
                dx: 0.0,
                ddx: 0.0,
            },
        )
        .y;
        for (i, row) in o.alpha.iter_mut().enumerate() {
            row.iter_mut().for_each(|a| *a = hc[i + skip]);
        }
        StoredOutputs {
            names: output_names(d)[skip..]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            outputs: o,
        }
    };
    let outputs = PerDomain {
        fa: stored(Domain::FA),
        ua: stored(Domain::UA),
        oa: stored(Domain::OA),
    };
    Gait {
        schema: GAIT_SCHEMA.into(),
        robot: m,
        speed: 0.2,
        x0: q[0],
        step_length: 0.3,
        durations: PerDomain {
            fa: 0.4,
            ua: 0.2,
            oa: 0.2,
        },
        outputs,
        initial_state: StoredState {
            q: q.as_slice().to_vec(),
            dq: vec![0.0; 9],
        },
        planner: None,
        verification: None,
    }
}

/// Straight legs: the stance knee is locked, so z_b cannot be controlled (singular).
fn standing_gait() -> Gait {
    posed_gait([0.0; 6])
}

/// Knees bent, stance sole flat, swing foot lifted.
fn crouched_gait() -> Gait {
    posed_gait([-0.2, 0.4, -0.2, -0.4, 0.8, -0.4])
}

#[test]
fn a_singular_decoupling_matrix_is_reported_not_a_nan() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("stand.json");
    std::fs::write(&gait, standing_gait().to_json()).unwrap();
    let o = gaitlab(&["simulate", gait.to_str().unwrap(), "--steps", "1"]);
    let out = String::from_utf8(o.stdout).unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        out.contains("singular decoupling matrix in domain FA: condition number"),
        "{out}"
    );
}

#[test]
fn simulate_reports_a_failed_walk_with_exit_1_and_writes_the_trace() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("crouch.json");
    std::fs::write(&gait, crouched_gait().to_json()).unwrap();
    let trace = dir.path().join("trace.csv");
    let report = dir.path().join("report.json");
    let o = gaitlab(&[
        "simulate",
        gait.to_str().unwrap(),
        "--steps",
        "2",
        "--trace",
        trace.to_str().unwrap(),
        "--json",
        report.to_str().unwrap(),
    ]);
    let out = String::from_utf8(o.stdout).unwrap();
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("termination:") && out.contains("global position error vs x_d"),
        "{out}"
    );
    // The count is of the steps asked for, also when the first step fails.
    assert!(out.contains(" of 2\n"), "{out}");
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 3 + 27 + 6 + 8 + 12);
    assert_eq!(&header[..4], ["t", "step", "domain", "q0"]);
    assert_eq!(header[36], "lam_st_heel_x");
    assert_eq!(*header.last().unwrap(), "dy5");
    let mut rows = 0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len());
        assert!(["FA", "UA", "OA"].contains(&cells[2]));
        for c in cells[3..44].iter() {
            assert!(c.parse::<f64>().unwrap().is_finite());
        }
        rows += 1;
    }
    assert!(rows > 10, "{rows} rows; report: {out}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(json["termination"].is_object() || json["termination"].is_string());
}

#[test]
fn simulate_rejects_bad_input_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("g.json");
    let mut v: serde_json::Value = serde_json::from_str(&standing_gait().to_json()).unwrap();
    v["outputs"]["ua"]["alpha"][2] = serde_json::json!([1.0, 2.0]);
    std::fs::write(&gait, v.to_string()).unwrap();
    let o = gaitlab(&["simulate", gait.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8(o.stderr)
        .unwrap()
        .contains("outputs.ua.alpha[2]"));
    v = serde_json::from_str(&standing_gait().to_json()).unwrap();
    v["schema"] = "gaitlab.gait/0".into();
    std::fs::write(&gait, v.to_string()).unwrap();
    assert_eq!(
        gaitlab(&["simulate", gait.to_str().unwrap()]).status.code(),
        Some(2)
    );
    std::fs::write(&gait, standing_gait().to_json()).unwrap();
    for bad in [["--push", "0.1:5"], ["--kp", "-1"], ["--steps", "x"]] {
        let o = gaitlab(&["simulate", gait.to_str().unwrap(), bad[0], bad[1]]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
    }
}

#[test]
fn a_gait_file_round_trips() {
    let mut g = standing_gait();
    assert_eq!(Gait::from_json(&g.to_json()).unwrap(), g);
    g.planner = Some(gaitlab::sim::files::gait::PlannerRecord {
        status: "iteration_limit".into(),
        iterations: 7,
        objective: 1.5e3,
        violation: 2e-3,
        optimality: 0.4,
        intervals: 10,
        bezier_order: 5,
        friction_margin: 0.2,
        torque_margin: 0.0,
        joint_margin: 0.05,
        knee_margin: 0.05,
        touchdown_speed: Some(0.05),
        toe_clearance: Some(0.03),
        proximal: Some(0.1),
        continuation: vec![0.2, 0.25],
    });
    assert_eq!(Gait::from_json(&g.to_json()).unwrap(), g);
    // A zero margin is left out of the file, so gaits planned without margins keep their bytes.
    assert!(g.to_json().contains("friction_margin") && !g.to_json().contains("torque_margin"));
    g.planner.as_mut().unwrap().friction_margin = 1.5;
    let err = g.validate().unwrap_err().to_string();
    assert!(err.contains("planner.friction_margin"), "{err}");
    g.planner.as_mut().unwrap().friction_margin = 0.2;
    g.planner.as_mut().unwrap().joint_margin = 0.8;
    let err = g.validate().unwrap_err().to_string();
    assert!(
        err.contains("planner.joint_margin") && err.contains("0.8"),
        "{err}"
    );
    g.planner.as_mut().unwrap().joint_margin = 0.05;
    g.planner.as_mut().unwrap().knee_margin = -0.01;
    let err = g.validate().unwrap_err().to_string();
    assert!(
        err.contains("planner.knee_margin") && err.contains("-0.01"),
        "{err}"
    );
    g.planner.as_mut().unwrap().knee_margin = 0.05;
    g.planner.as_mut().unwrap().proximal = Some(-1.0);
    let err = g.validate().unwrap_err().to_string();
    assert!(err.contains("planner.proximal"), "{err}");
    g.planner.as_mut().unwrap().proximal = Some(0.1);
    g.planner.as_mut().unwrap().continuation = vec![0.2, f64::NAN];
    let err = g.validate().unwrap_err().to_string();
    assert!(err.contains("planner.continuation"), "{err}");
    g.planner.as_mut().unwrap().continuation = vec![0.2, 0.25];
    g.planner.as_mut().unwrap().violation = f64::INFINITY;
    let err = g.validate().unwrap_err().to_string();
    assert!(err.contains("planner.violation"), "{err}");
    g.planner.as_mut().unwrap().violation = 2e-3;
    g.verification = Some(gaitlab::sim::files::gait::VerificationRecord {
        verified: false,
        failed: vec!["joint limits (rad)".into()],
    });
    assert_eq!(Gait::from_json(&g.to_json()).unwrap(), g);
    // A verdict that contradicts its list of failed conditions is named.
    g.verification.as_mut().unwrap().verified = true;
    let err = g.validate().unwrap_err().to_string();
    assert!(err.contains("verification.verified"), "{err}");
}
