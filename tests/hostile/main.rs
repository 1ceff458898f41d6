//! Hostile and careless input, over every subcommand: truncated, duplicate-key, wrong-type,
//! non-finite and extreme files; FIFOs and devices; escaping paths; an output that is an input;
//! SIGKILL at every rename of every multi-file writer; huge requested work.
//!
//! Every case asserts the exact exit code (0 ok, 1 a failed check, 2 bad input), that nothing
//! panicked, that the run ended within 10 s (it is killed and the test fails otherwise), and
//! that nothing was written outside the case's folder. Run with `cargo test --test hostile`.
#![cfg(unix)]

#[path = "../common/mod.rs"]
mod common;
mod plot;
mod sets;

use std::os::unix::fs::PermissionsExt;

use common::p1;
use common::sandbox::Sandbox;
use serde_json::Value;

fn robot_json() -> Value {
    serde_json::from_str(&gaitlab::sim::RobotModel::planar7().to_json()).unwrap()
}

fn gait_text() -> String {
    std::fs::read_to_string(p1()).unwrap()
}

/// Corrupt variants of a JSON file: (label, text).
fn corruptions(text: &str, key: &str) -> Vec<(&'static str, String)> {
    let v: Value = serde_json::from_str(text).unwrap();
    let first = format!("\"{key}\": {},", v[key]);
    assert!(text.contains(&first), "{key} in the file");
    vec![
        ("truncated", text[..text.len() / 2].to_string()),
        ("empty", String::new()),
        (
            "duplicate key",
            text.replacen(&first, &format!("{first} {first}"), 1),
        ),
        (
            "wrong type",
            text.replacen(&first, &format!("\"{key}\": \"fast\","), 1),
        ),
        (
            "non-finite",
            text.replacen(&first, &format!("\"{key}\": 1e999,"), 1),
        ),
        ("top-level array", format!("[{text}]")),
    ]
}

#[test]
fn corrupt_robot_files_exit_2_for_every_command() {
    let sb = Sandbox::new();
    let g = p1();
    let text = serde_json::to_string_pretty(&robot_json()).unwrap();
    let mut cases = corruptions(&text, "gravity");
    for (link, key, x) in [("torso", "length", 1e-300), ("thigh", "length", 1e308)] {
        let mut v = robot_json();
        v[link][key] = x.into();
        cases.push(("extreme length", v.to_string()));
    }
    let mut v = robot_json();
    v["torque_limits"]["hip"] = 1e-300.into();
    cases.push(("extreme torque limit", v.to_string()));
    v = robot_json();
    v["gravity"] = 1e308.into();
    cases.push(("extreme gravity", v.to_string()));
    for (label, text) in &cases {
        let r = sb.write("robot.json", text);
        for cmd in [
            vec!["--robot", &r, "robot", "show"],
            vec!["--robot", &r, "robot", "eval"],
            vec!["--robot", &r, "plan", "--intervals", "4", "--out", "x.json"],
            vec![
                "--robot",
                &r,
                "simulate",
                &g,
                "--steps",
                "1",
                "--no-stability",
            ],
            vec![
                "--robot",
                &r,
                "library",
                "build",
                "--speeds",
                "0.2:0.2:0.1",
                "--out",
                "lib",
            ],
        ] {
            let (_, err) = sb.run(&cmd, 2);
            assert!(err.contains("robot.json"), "{label}: {err}");
        }
    }
    let (_, err) = sb.run(
        &[
            "--robot",
            &sb.write("robot.json", &cases[2].1),
            "robot",
            "show",
        ],
        2,
    );
    assert!(err.contains("duplicate key `gravity`"), "{err}");
    assert_eq!(err.matches("robot.json").count(), 1, "the path once: {err}");
}

#[test]
fn corrupt_gait_files_exit_2() {
    let sb = Sandbox::new();
    for (label, text) in corruptions(&gait_text(), "speed") {
        let g = sb.write("gait.json", &text);
        for cmd in [
            vec!["simulate", &g, "--steps", "1", "--no-stability"],
            vec!["verify", &g],
            vec!["reproduce", "--gait", &g, "--steps", "1"],
            vec!["plan", "--init", &g, "--intervals", "4", "--out", "x.json"],
            vec![
                "library",
                "build",
                "--init",
                &g,
                "--speeds",
                "0.2:0.2:0.1",
                "--out",
                "lib",
            ],
        ] {
            let (_, err) = sb.run(&cmd, 2);
            assert!(err.contains("gait.json"), "{label} {cmd:?}: {err}");
        }
        // A batch member that cannot be read, named on the command line or in an index.
        let index = library(&sb, serde_json::json!([member("a", "m.json")]));
        std::fs::write(sb.path("lib/m.json"), &text).unwrap();
        for (cmd, file) in [
            (vec!["batch", &g, "--steps", "1", "--no-rho"], "gait.json"),
            (
                vec!["batch", "--index", &index, "--steps", "1", "--no-rho"],
                "lib/m.json",
            ),
        ] {
            let (_, err) = sb.run(&cmd, 2);
            assert!(err.contains(file), "{label} {cmd:?}: {err}");
        }
    }
    let dup = gait_text().replacen("\"speed\":", "\"speed\": 0.3, \"speed\":", 1);
    let (_, err) = sb.run(&["verify", &sb.write("gait.json", &dup)], 2);
    assert!(err.contains("duplicate key `speed`"), "{err}");
}

#[test]
fn special_files_are_refused_without_blocking() {
    let sb = Sandbox::new();
    let g = p1();
    for special in [
        sb.fifo("fifo"),
        "/dev/zero".into(),
        "/dev/urandom".into(),
        "/".into(),
    ] {
        let s = special.as_str();
        for cmd in [
            vec!["--robot", s, "robot", "show"],
            vec!["simulate", s],
            vec!["simulate", &g, "--state-offset", s, "--steps", "1"],
            vec!["verify", s],
            vec!["plot", s, "--out", "figs"],
            vec!["batch", "--index", s],
            vec!["batch", "merge", s, "--out", "m"],
            vec!["plan", "--init", s, "--out", "x.json"],
        ] {
            let (_, err) = sb.run(&cmd, 2);
            assert!(err.contains("not a regular file"), "{cmd:?}: {err}");
        }
        let (_, err) = sb.run(&["batch", s, "--steps", "1", "--no-rho"], 2);
        assert!(err.contains("not a regular file"), "{err}");
    }
    // As outputs: a FIFO and a device are refused, not written into or replaced.
    let fifo = sb.path("fifo").display().to_string();
    for out in [fifo.as_str(), "/dev/null"] {
        sb.run(
            &[
                "simulate",
                &g,
                "--steps",
                "1",
                "--no-stability",
                "--json",
                out,
            ],
            2,
        );
        sb.run(&["robot", "show", "--out", out], 2);
    }
    assert!(sb.path("fifo").exists());
}

#[test]
fn a_set_whose_second_file_fails_leaves_the_first_untouched() {
    // The report's folder does not exist: its write fails after the trace's was prepared (as a
    // full disk would), and the old trace stays, with no temporary file beside it.
    let sb = Sandbox::new();
    sb.write("t.csv", "old trace");
    let g = p1();
    let args = [
        "simulate",
        &g,
        "--steps",
        "1",
        "--no-stability",
        "--trace",
        "t.csv",
        "--json",
        "no/s.json",
    ];
    sb.run(&args, 2);
    assert_eq!(
        std::fs::read_to_string(sb.path("t.csv")).unwrap(),
        "old trace"
    );
    assert_eq!(
        std::fs::read_dir(&sb.work).unwrap().count(),
        1,
        "only t.csv"
    );
}

#[test]
fn outputs_keep_mode_and_links() {
    let sb = Sandbox::new();
    let target = sb.write("target.json", "old");
    std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::os::unix::fs::symlink("target.json", sb.path("link.json")).unwrap();
    sb.run(&["robot", "show", "--out", "link.json"], 0);
    let link = std::fs::symlink_metadata(sb.path("link.json")).unwrap();
    assert!(link.file_type().is_symlink(), "the link stays a link");
    let text = std::fs::read_to_string(&target).unwrap();
    assert!(text.contains("planar7"), "the target is replaced: {text}");
    let mode = std::fs::metadata(&target).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
}

#[test]
fn an_output_that_is_an_input_is_refused() {
    let sb = Sandbox::new();
    let g = sb.write("g.json", &gait_text());
    std::os::unix::fs::symlink("g.json", sb.path("alias.json")).unwrap();
    std::fs::create_dir(sb.path("sub")).unwrap();
    let sim = ["simulate", "g.json", "--steps", "1", "--no-stability"];
    for (opt, out) in [
        ("--trace", "g.json"),
        ("--json", "alias.json"),
        ("--trace", "sub/../g.json"),
    ] {
        let mut cmd = sim.to_vec();
        cmd.extend([opt, out]);
        let (_, err) = sb.run(&cmd, 2);
        assert!(err.contains("input"), "{err}");
    }
    let mut cmd = sim.to_vec();
    cmd.extend(["--trace", "same.out", "--json", "same.out"]);
    sb.run(&cmd, 2);
    // batch: PREFIX.jsonl is an input gait; batch merge: PREFIX.jsonl is a shard.
    std::fs::copy(&g, sb.path("b.jsonl")).unwrap();
    sb.run(
        &["batch", "b.jsonl", "--steps", "1", "--no-rho", "--out", "b"],
        2,
    );
    sb.run(
        &["batch", "g.json", "--steps", "1", "--no-rho", "--out", "s"],
        0,
    );
    sb.run(&["batch", "merge", "s.jsonl", "--out", "s"], 2);
    sb.run(
        &[
            "library",
            "build",
            "--init",
            "g.json",
            "--speeds",
            "0.2:0.2:0.1",
            "--no-stability",
            "--out",
            "lib",
        ],
        0,
    );
    sb.run(&["library", "plot", "lib", "--out", "lib/index.json"], 2);
    assert_eq!(
        std::fs::read_to_string(&g).unwrap(),
        gait_text(),
        "the input is intact"
    );
}

/// A library folder holding `index` (members listed) and the P1 gait as `m.json`.
fn library(sb: &Sandbox, members: Value) -> String {
    let dir = sb.path("lib");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.json"), gait_text()).unwrap();
    let index =
        serde_json::json!({"schema": "gaitlab.library/1", "robot": "planar7", "members": members});
    std::fs::write(dir.join("index.json"), index.to_string()).unwrap();
    dir.join("index.json").display().to_string()
}

fn member(name: &str, file: &str) -> Value {
    serde_json::json!({"member": name, "file": file, "speed": 0.2, "x0": 0.0, "status": "converged",
        "objective": 1.0, "violation": 0.0, "step_length": 0.15, "period": 0.78, "verified": true,
        "failed_condition": null, "rho": null, "spectral_radius": null})
}

#[test]
fn escaping_and_duplicate_library_members_are_refused() {
    let sb = Sandbox::new();
    let outside = sb.root.join("work/../outside.json");
    let bad = [
        vec![member("a", "../outside.json")],
        vec![member("a", &outside.display().to_string())],
        vec![member("a", "/etc/hostname")],
        vec![member("a", "m.json"), member("a", "m.json")],
        vec![member("a", "m.json"), member("b", "m.json")],
    ];
    for members in bad {
        let index = library(&sb, Value::Array(members.clone()));
        let (_, err) = sb.run(&["batch", "--index", &index, "--steps", "1", "--no-rho"], 2);
        assert!(err.contains("members["), "{members:?}: {err}");
        sb.run(&["library", "plot", "lib"], 2);
    }
    let index = library(&sb, serde_json::json!([member("a", "m.json")]));
    sb.run(&["batch", "--index", &index, "--steps", "1", "--no-rho"], 0);
    // A robot whose name would lead its member files out of --out.
    for name in ["../escape", "a/b", "..", "/abs"] {
        let mut v = robot_json();
        v["name"] = name.into();
        let r = sb.write("robot.json", &v.to_string());
        let g = sb.write("g.json", &gait_text());
        let (_, err) = sb.run(
            &[
                "--robot",
                &r,
                "library",
                "build",
                "--init",
                &g,
                "--speeds",
                "0.2:0.2:0.1",
                "--out",
                "lib2",
            ],
            2,
        );
        assert!(err.contains("field `name`"), "{err}");
    }
}

#[test]
fn state_offset_files_are_checked() {
    let sb = Sandbox::new();
    let g = p1();
    for text in [
        "[1, 2]",
        r#"{"q": [0,0,0,0,0,0,0,0,0], "extra": 1}"#,
        r#"{"q": [0], "q": [0]}"#,
        "{",
    ] {
        let f = sb.write("off.json", text);
        sb.run(
            &[
                "simulate",
                &g,
                "--state-offset",
                &f,
                "--steps",
                "1",
                "--no-stability",
            ],
            2,
        );
    }
}

#[test]
fn robot_eval_never_prints_a_non_finite_number() {
    let sb = Sandbox::new();
    let big = "0,0,1e200,0,0,0,0,0,0";
    for cmd in [
        vec!["robot", "eval", "--dq", big],
        vec!["robot", "eval", "--domain", "FA", "--u", "1e308,0,0,0,0,0"],
        vec!["robot", "eval", "--domain", "FA", "--dq", big],
    ] {
        let (out, err) = sb.run(&cmd, 2);
        assert!(
            out.is_empty() && err.contains("not a finite number"),
            "{out} {err}"
        );
    }
}

#[test]
fn huge_requested_work_is_refused_with_its_count() {
    let sb = Sandbox::new();
    let g = p1();
    let list = |x: &str| vec![x; 3000].join(",");
    let (errs, ones) = (list("0"), list("1"));
    let (_, err) = sb.run(
        &[
            "batch",
            &g,
            "--initial-error",
            &errs,
            "--mass-scale",
            &ones,
            "--inertia-scale",
            &ones,
            "--ground-offset",
            &errs,
        ],
        2,
    );
    assert!(err.contains("81000000000000 walks"), "{err}");
    let (_, err) = sb.run(
        &[
            "library",
            "build",
            "--speeds",
            "0.1:0.5:1e-300",
            "--out",
            "lib",
        ],
        2,
    );
    assert!(err.contains("members"), "{err}");
    sb.run(
        &[
            "verify",
            &g,
            "--stability",
            "--samples",
            "18446744073709551615",
        ],
        2,
    );
    sb.run(&["simulate", &g, "--steps", "1000000"], 2);
    sb.run(&["simulate", &g, "--steps", "1001"], 2);
    sb.run(&["reproduce", "--steps", "1000000"], 2);
    sb.run(&["batch", &g, "--steps", "1000000"], 2);
    sb.run(&["batch", &g, "--threads", "10000", "--steps", "1"], 2);
    // Values that stalled the planner's seed fit (SVD) before its first iteration.
    for args in [
        vec!["--x0", "-1e308"],
        vec!["--x0", "-0.14", "--speed", "1e308", "--seed-speed", "1e308"],
        vec![
            "--x0",
            "-0.14",
            "--speed",
            "1e-300",
            "--continuation-step",
            "0.01",
        ],
    ] {
        let mut cmd = vec!["plan", "--out", "p.json"];
        cmd.extend(args);
        let (_, err) = sb.run(&cmd, 2);
        assert!(err.contains("expected"), "{err}");
    }
}

#[test]
fn the_longest_walks_stay_within_the_memory_bound() {
    // run() asserts the peak RSS of every case against MAX_RSS_KB (sandbox.rs); these are the
    // largest walks allowed, 1000 steps (26 MB; 76 MB with the 42 MB trace and the figures,
    // measured 2026-12-25 with samples at most 30 ms apart). The size check makes sure the
    // case still writes a trace of that order.
    let sb = Sandbox::new();
    let g = p1();
    let sim = ["simulate", &g, "--steps", "1000", "--no-stability"];
    sb.run(
        &[&sim[..], &["--trace", "t.csv", "--json", "s.json"]].concat(),
        0,
    );
    assert!(std::fs::metadata(sb.path("t.csv")).unwrap().len() > 30 << 20);
    sb.run(&["reproduce", "--steps", "1000"], 0);
}
