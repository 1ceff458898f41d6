//! `gaitlab library build` on a small family anchored at the shipped P1 gait, and a batch over
//! its index.

use std::path::Path;
use std::process::Output;

mod common;
use common::{gaitlab, heavy_robot, p1};

/// `gaitlab library build` of `speeds` from the shipped P1, without the stability analysis,
/// into `out`.
fn build_from_p1(out: &Path, speeds: &str, max_iterations: &str) -> Output {
    gaitlab(&[
        "library",
        "build",
        "--speeds",
        speeds,
        "--init",
        &p1(),
        "--max-iterations",
        max_iterations,
        "--no-stability",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The index of a build that must have succeeded (exit 0), and the build's table.
fn built_index(o: &Output, out: &Path) -> (serde_json::Value, String) {
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(o.status.code(), Some(0), "{text}");
    let index = std::fs::read_to_string(out.join("index.json")).unwrap();
    (serde_json::from_str(&index).unwrap(), text)
}

#[test]
fn a_small_library_is_planned_by_continuation_indexed_and_batched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lib");
    let o = build_from_p1(&out, "0.20:0.21:0.01", "2");
    let text = String::from_utf8_lossy(&o.stdout);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["schema"], "gaitlab.library/1");
    let members = index["members"].as_array().unwrap();
    assert_eq!(members.len(), 2, "{text}");
    // The anchor is P1 itself and verifies; its neighbour, after 2 SQP iterations from it, is
    // written with its record and does not (yet) verify, so the build exits 1.
    assert_eq!(members[0]["member"], "v0.20");
    assert_eq!(members[0]["verified"], true, "{text}");
    assert_eq!(members[1]["member"], "v0.21");
    assert_eq!(members[1]["verified"], false, "{text}");
    assert!(members[1]["failed_condition"].is_string());
    assert_eq!(o.status.code(), Some(1), "{text}");
    // Its warm-start chain starts at the anchor (then through the midpoint retries' speeds when
    // they did better than the direct step).
    assert_eq!(members[0]["planned_from"], "copy");
    let chain = members[1]["planned_from"].as_str().unwrap();
    assert!(chain.starts_with("v0.20"), "{chain}");
    for m in members {
        let gait =
            gaitlab::sim::files::gait::Gait::from_file(&out.join(m["file"].as_str().unwrap()))
                .expect("each member file reads");
        assert!((gait.speed - m["speed"].as_f64().unwrap()).abs() < 1e-12);
        assert_eq!(gait.planner.unwrap().status, m["status"].as_str().unwrap());
        // The file records the index's verdict, the first failed condition among its list.
        let verification = gait
            .verification
            .expect("each member records its verification");
        assert_eq!(verification.verified, m["verified"].as_bool().unwrap());
        assert_eq!(
            verification.failed.first().map(String::as_str),
            m["failed_condition"].as_str()
        );
    }
    // `library plot` draws the family: a marker per member in the cost, step-length and three
    // duration series (ρ was not computed with --no-stability).
    let o = gaitlab(&["library", "plot", out.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let svg = std::fs::read_to_string(out.join("library.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let circles = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    assert_eq!(circles, 2 * 5);
    for caption in ["Step length", "Domain durations", "Lyapunov ratio"] {
        assert!(svg.contains(caption), "{caption}");
    }
    // The index feeds a batch: one row per member and scenario.
    let results = dir.path().join("results");
    let index_path = out.join("index.json");
    let o = gaitlab(&[
        "batch",
        "--index",
        index_path.to_str().unwrap(),
        "--steps",
        "2",
        "--no-rho",
        "--out",
        results.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = std::fs::read_to_string(dir.path().join("results.jsonl")).unwrap();
    assert_eq!(rows.lines().count(), 2);
    assert!(rows.lines().next().unwrap().contains("\"gait\":\"v0.20\""));
}

#[test]
fn bad_speeds_are_exit_2() {
    for bad in ["0.2", "0.3:0.2:0.05", "0.2:0.3:0", "a:b:c", "0:0.1:0.05"] {
        let o = gaitlab(&["library", "build", "--speeds", bad, "--out", "/tmp/never"]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--speeds"),
            "{bad}"
        );
    }
}

/// Continuation works: from P1, the 0.25 m/s member is feasible and verifies within 20 SQP
/// iterations (measured: 15, violation 2.6e-7, from the shipped P1; 16 and 11 from earlier
/// P1s). (Before the second-order correction covered the inequality rows a
/// full step violates, this warm start stalled at violation 3.3e-6 on a heel-impulse cone row,
/// with steps of 1/128, and failed verification.)
#[test]
fn a_warm_started_neighbour_verifies_within_twenty_iterations() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lib");
    let o = build_from_p1(&out, "0.20:0.25:0.05", "20");
    let (index, text) = built_index(&o, &out);
    let v025 = &index["members"][1];
    assert_eq!(v025["member"], "v0.25");
    assert_eq!(v025["verified"], true, "{text}");
    assert!(v025["violation"].as_f64().unwrap() <= 1e-6);
    // The index records the warm-start chain: the anchor taken as it is, the neighbour from it.
    assert_eq!(index["members"][0]["planned_from"], "copy");
    assert_eq!(v025["planned_from"], "v0.20");
}

/// Without --init the family starts at the member nearest the seed's 0.2 m/s, planned by
/// `gaitlab plan`'s continuation from the seed when it is not at 0.2 m/s itself.
#[test]
fn without_init_the_member_nearest_the_seed_speed_anchors_the_family() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lib");
    let o = gaitlab(&[
        "library",
        "build",
        "--speeds",
        "0.25:0.30:0.05",
        "--no-stability",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (index, text) = built_index(&o, &out);
    assert_eq!(index["members"][0]["planned_from"], "seed v0.20");
    assert_eq!(index["members"][1]["planned_from"], "v0.25");
    for m in 0..2 {
        assert_eq!(index["members"][m]["verified"], true, "{text}");
    }
}

/// An --init gait of another robot at the anchor's speed is a warm start, not the member itself:
/// the member is planned for the given robot.
#[test]
fn an_init_of_another_robot_is_planned_not_copied() {
    let dir = tempfile::tempdir().unwrap();
    let (robot, robot_file) = heavy_robot(dir.path());
    let out = dir.path().join("lib");
    let o = gaitlab(&[
        "--robot",
        robot_file.to_str().unwrap(),
        "library",
        "build",
        "--speeds",
        "0.2:0.2:0.05",
        "--init",
        &p1(),
        "--no-stability",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (index, _) = built_index(&o, &out);
    assert_eq!(index["members"][0]["planned_from"], "init");
    let member = out.join("planar7-heavy-v0.20.json");
    assert_eq!(
        gaitlab::sim::files::gait::Gait::from_file(&member)
            .unwrap()
            .robot,
        robot
    );
}
