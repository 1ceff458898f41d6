//! End-to-end tests of `gaitlab robot …` and of the CLI's input handling.

use std::path::Path;
use std::process::Output;

use gaitlab::sim::RobotModel;

mod common;
use common::gaitlab;

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

#[test]
fn robot_show_prints_planar7_and_round_trips_through_robot() {
    let o = gaitlab(&["robot", "show"]);
    assert_eq!(o.status.code(), Some(0));
    let m = RobotModel::from_json(&stdout(&o)).unwrap();
    assert_eq!(m, RobotModel::planar7());
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("copy.json");
    assert_eq!(
        gaitlab(&["robot", "show", "--out", file.to_str().unwrap()])
            .status
            .code(),
        Some(0)
    );
    let again = gaitlab(&["--robot", file.to_str().unwrap(), "robot", "show"]);
    assert_eq!(stdout(&again), stdout(&o));
}

#[test]
fn an_edited_robot_file_changes_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("heavy.json");
    let mut m = RobotModel::planar7();
    m.torso.mass = 30.0;
    std::fs::write(&file, m.to_json()).unwrap();
    let o = gaitlab(&["--robot", file.to_str().unwrap(), "robot", "eval"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let total = v["M"][0][0].as_f64().unwrap();
    assert!((total - (32.0 - 21.7 + 30.0)).abs() < 1e-9);
}

#[test]
fn a_bad_robot_file_is_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.json");
    let mut v: serde_json::Value = serde_json::from_str(&RobotModel::planar7().to_json()).unwrap();
    v["shank"]["mass"] = (-1.0).into();
    std::fs::write(&file, v.to_string()).unwrap();
    let o = gaitlab(&["--robot", file.to_str().unwrap(), "robot", "show"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("shank.mass"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty());
    let o = gaitlab(&["--robot", "/nonexistent/robot.json", "robot", "show"]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::write(&file, "{ not json").unwrap();
    let o = gaitlab(&["--robot", file.to_str().unwrap(), "robot", "show"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn robot_eval_prints_the_model_and_domain_dynamics() {
    let q = "0.1,0.85,0.05,-0.3,0.4,-0.1,0.2,0.3,0.1";
    let o = gaitlab(&[
        "robot",
        "eval",
        "--q",
        q,
        "--dq",
        "0.2,0,0,0.5,-0.5,0,1,0,0",
        "--domain",
        "OA",
        "--u",
        "1,2,3,4,5,6",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let m = v["M"].as_array().unwrap();
    assert_eq!(m.len(), 9);
    for (i, row) in m.iter().enumerate() {
        for (j, value) in row.as_array().unwrap().iter().enumerate() {
            assert_eq!(*value, m[j][i]);
        }
    }
    assert_eq!(v["bias"].as_array().unwrap().len(), 9);
    for name in ["st_heel", "st_toe", "sw_heel", "sw_toe"] {
        let c = &v["contacts"][name];
        assert_eq!(c["p"].as_array().unwrap().len(), 2);
        assert_eq!(c["J"].as_array().unwrap().len(), 2);
        assert_eq!(c["J"][0].as_array().unwrap().len(), 9);
        assert_eq!(c["Jdot_qdot"].as_array().unwrap().len(), 2);
    }
    assert_eq!(v["ddq"].as_array().unwrap().len(), 9);
    assert_eq!(v["lambda"].as_array().unwrap().len(), 4);
    assert_eq!(v["lambda_rows"][3], "sw_heel_z");
}

#[test]
fn robot_eval_rejects_bad_vectors_with_exit_2() {
    for args in [
        vec!["robot", "eval", "--q", "1,2,3"],
        vec!["robot", "eval", "--dq", "0,0,0,0,0,0,0,0,nan"],
        vec!["robot", "eval", "--q", "0,0.8,0,0,0,0,0,0,x"],
        vec!["robot", "eval", "--u", "0,0,0,0,0,0"],
        vec!["robot", "eval", "--domain", "XY"],
    ] {
        let o = gaitlab(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!stderr(&o).is_empty());
    }
}

#[test]
fn urdf_export_is_a_consistent_tree() {
    let o = gaitlab(&["robot", "urdf"]);
    assert_eq!(o.status.code(), Some(0));
    let text = stdout(&o);
    let doc = roxmltree::Document::parse(&text).expect("the URDF is well-formed XML");
    let robot = doc.root_element();
    assert_eq!(robot.attribute("name"), Some("planar7"));
    let joints: Vec<_> = robot
        .children()
        .filter(|n| n.has_tag_name("joint"))
        .collect();
    let moving: Vec<&str> = joints
        .iter()
        .filter(|j| j.attribute("type") != Some("fixed"))
        .map(|j| j.attribute("name").unwrap())
        .collect();
    assert_eq!(
        moving,
        [
            "base_x_joint",
            "base_z_joint",
            "base_pitch_joint",
            "st_hip",
            "st_knee",
            "st_ankle",
            "sw_hip",
            "sw_knee",
            "sw_ankle"
        ]
    );
    let mass: f64 = robot
        .descendants()
        .filter(|n| n.has_tag_name("mass"))
        .map(|n| n.attribute("value").unwrap().parse::<f64>().unwrap())
        .sum();
    assert!((mass - 32.0).abs() < 1e-5);
    // Standing (all joints 0): the chain of joint origins puts each toe at the SPEC position.
    let origin = |child: &str| -> (f64, f64, String) {
        let j = joints
            .iter()
            .find(|j| {
                j.children()
                    .any(|c| c.has_tag_name("child") && c.attribute("link") == Some(child))
            })
            .unwrap();
        let xyz: Vec<f64> = j
            .children()
            .find(|c| c.has_tag_name("origin"))
            .unwrap()
            .attribute("xyz")
            .unwrap()
            .split(' ')
            .map(|s| s.parse().unwrap())
            .collect();
        let parent = j.children().find(|c| c.has_tag_name("parent")).unwrap();
        (
            xyz[0],
            xyz[2],
            parent.attribute("link").unwrap().to_string(),
        )
    };
    let mut link = "st_toe".to_string();
    let (mut x, mut z) = (0.0, 0.0);
    while link != "world" {
        let (dx, dz, parent) = origin(&link);
        x += dx;
        z += dz;
        link = parent;
    }
    assert!(
        (x - 0.186).abs() < 1e-12 && (z + 0.866).abs() < 1e-12,
        "toe at ({x}, {z})"
    );
}

#[test]
fn out_writes_atomically_and_a_failed_write_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("robot.urdf");
    std::fs::write(&file, "old").unwrap();
    assert_eq!(
        gaitlab(&["robot", "urdf", "--out", file.to_str().unwrap()])
            .status
            .code(),
        Some(0)
    );
    assert!(std::fs::read_to_string(&file).unwrap().starts_with("<?xml"));
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(leftovers.len(), 1, "no temporary file is left behind");
    let missing = dir.path().join("no/such/dir/robot.urdf");
    let o = gaitlab(&["robot", "urdf", "--out", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!Path::new(&missing).exists());
}

/// `--robot` names the robot of the commands that build a model; beside a gait (which carries
/// its own robot) it is refused, exit 2, unless `simulate --model-mismatch` asks for a walk on
/// another robot, and then the report names both.
#[test]
fn robot_beside_a_gait_is_refused_unless_a_model_mismatch_is_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let mut heavy = RobotModel::planar7();
    heavy.name = "heavy7".into();
    heavy.torso.mass *= 1.1;
    let file = dir.path().join("heavy.json");
    std::fs::write(&file, heavy.to_json()).unwrap();
    let robot = file.to_str().unwrap();
    let p1 = common::p1();
    let trace = dir.path().join("t.csv");
    let index = dir.path().join("index.json");
    for args in [
        vec!["simulate", &p1, "--steps", "1"],
        vec!["verify", &p1],
        vec!["reproduce", "--steps", "1"],
        vec!["batch", &p1, "--steps", "1"],
        vec!["batch", "merge", "x.jsonl", "--out", "m"],
        vec![
            "plot",
            trace.to_str().unwrap(),
            "--gait",
            &p1,
            "--out",
            "figs",
        ],
        vec!["library", "plot", dir.path().to_str().unwrap()],
    ] {
        let mut all = vec!["--robot", robot];
        all.extend(&args);
        let o = gaitlab(&all);
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        let err = stderr(&o);
        assert!(
            err.contains("--robot") && err.contains("heavy.json"),
            "{err}"
        );
        assert!(
            err.contains("walks the robot stored in the gait file"),
            "{err}"
        );
        assert!(stdout(&o).is_empty(), "{all:?} ran: {}", stdout(&o));
    }
    assert!(!index.exists());
    let json = dir.path().join("run.json");
    let o = gaitlab(&[
        "--robot",
        robot,
        "simulate",
        &p1,
        "--model-mismatch",
        "--steps",
        "1",
        "--no-stability",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.code().is_some_and(|c| c < 2), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("planned for robot `planar7` walks on robot `heavy7`"),
        "{}",
        stdout(&o)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["schema"], "gaitlab.simulate/1");
    assert_eq!(v["model_mismatch"]["planned_for"], "planar7");
    assert_eq!(v["model_mismatch"]["walked_on"], "heavy7");
    // --model-mismatch alone has no robot to walk on.
    let o = gaitlab(&["simulate", &p1, "--model-mismatch", "--steps", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--model-mismatch"), "{}", stderr(&o));
}

/// A robot file that cannot be read is exit 2 naming it (once), whatever the command.
#[test]
fn a_missing_robot_file_is_exit_2_for_every_command() {
    let p1 = common::p1();
    for args in [
        vec!["robot", "show"],
        vec!["verify", &p1],
        vec!["simulate", &p1, "--model-mismatch"],
        vec!["reproduce"],
        vec!["batch", &p1],
        vec!["batch", "merge", "x.jsonl", "--out", "m"],
        vec!["plan", "--out", "/nonexistent/out.json"],
        vec![
            "library",
            "build",
            "--speeds",
            "0.2:0.2:0.05",
            "--out",
            "/nonexistent/lib",
        ],
        vec!["library", "plot", "/nonexistent"],
        vec!["plot", "/nonexistent.csv", "--out", "/nonexistent/figs"],
    ] {
        let mut all = vec!["--robot", "/nonexistent/robot.json"];
        all.extend(&args);
        let o = gaitlab(&all);
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        let err = stderr(&o);
        assert_eq!(err.matches("/nonexistent/robot.json").count(), 1, "{err}");
        assert!(err.contains("--robot"), "{err}");
    }
}

/// Parse errors come from clap naming the option; negative and out-of-range whole numbers say
/// so; every one is exit 2.
#[test]
fn out_of_range_numbers_are_usage_errors_naming_the_option() {
    let p1 = common::p1();
    for (args, option) in [
        (vec!["simulate", &p1, "--steps", "-1"], "--steps <N>"),
        (vec!["simulate", &p1, "--steps", "0"], "--steps <N>"),
        (vec!["verify", &p1, "--seed", "-1"], "--seed <N>"),
        (
            vec!["plan", "--intervals", "-1", "--out", "x.json"],
            "--intervals <N>",
        ),
        (vec!["batch", &p1, "--threads", "-1"], "--threads <N>"),
        (vec!["batch", &p1, "--threads", "257"], "--threads <N>"),
        (
            vec!["plot", "t.csv", "--step", "-1", "--out", "f"],
            "--step <K>",
        ),
        (
            vec!["verify", &p1, "--samples", "99999999999"],
            "--samples <N>",
        ),
    ] {
        let o = gaitlab(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert!(
            err.contains(&format!("for '{option}'")) && err.contains("out of range"),
            "{args:?}: {err}"
        );
    }
    for (args, option) in [
        (vec!["batch", &p1, "--shard", "a/b"], "--shard <K/N>"),
        (vec!["simulate", &p1, "--push", "0.1:5"], "--push <T:PX:PZ>"),
        (vec!["robot", "eval", "--q", "0,x"], "--q <Q0,..,Q8>"),
        (
            vec!["batch", &p1, "--mass-scale", "1,-1"],
            "--mass-scale <S1,S2,..>",
        ),
        (
            vec![
                "library",
                "build",
                "--speeds",
                "0.1:0.5:1e-300",
                "--out",
                "l",
            ],
            "--speeds <A:B:STEP>",
        ),
    ] {
        let o = gaitlab(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert!(err.contains(&format!("for '{option}'")), "{args:?}: {err}");
    }
}

/// `robot eval` prints JSON with its schema tag.
#[test]
fn robot_eval_carries_its_schema() {
    let o = gaitlab(&["robot", "eval"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["schema"], "gaitlab.robot-eval/1");
}

/// Diagnostics go to stderr under -v (and RUST_LOG), never to stdout, and not by default.
#[test]
fn verbose_and_rust_log_show_debug_events_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("r.json");
    std::fs::write(&file, RobotModel::planar7().to_json()).unwrap();
    let robot = file.to_str().unwrap();
    let quiet = gaitlab(&["--robot", robot, "robot", "show"]);
    assert!(!stderr(&quiet).contains("DEBUG"), "{}", stderr(&quiet));
    let loud = gaitlab(&["-v", "--robot", robot, "robot", "show"]);
    assert!(stderr(&loud).contains("DEBUG"), "{}", stderr(&loud));
    assert_eq!(stdout(&loud), stdout(&quiet));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["--robot", robot, "robot", "show"])
        .env("RUST_LOG", "gaitlab=debug")
        .output()
        .unwrap();
    assert!(stderr(&o).contains("DEBUG"), "{}", stderr(&o));
    let o = gaitlab(&["-q", "-v", "robot", "show"]);
    assert_eq!(o.status.code(), Some(2), "-q and -v conflict");
}
