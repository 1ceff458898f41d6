//! `gaitlab batch` end to end on the shipped P1 gait: rows per (gait, scenario), the same bytes
//! whatever the thread count, shards that merge into the unsharded run, and a member file that
//! cannot be read or bad options as exit 2.

use std::path::Path;

use gaitlab::batch::{plant, Scenario};
use gaitlab::sim::files::gait::Gait;

mod common;
use common::{gaitlab, p1};

/// A batch of P1 and its copy `twin.json` × 2 initial errors × 2 ground offsets, 2 steps.
fn batch(dir: &Path, prefix: &str, extra: &[&str]) -> (String, String) {
    let twin = dir.join("twin.json");
    std::fs::copy(p1(), &twin).unwrap();
    let out = dir.join(prefix);
    let mut args = vec![
        "batch".to_string(),
        p1(),
        twin.display().to_string(),
        "--steps".into(),
        "2".into(),
        "--initial-error".into(),
        "0,0.01".into(),
        "--ground-offset".into(),
        "0,-0.001".into(),
        "--no-rho".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    let o = gaitlab(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let read = |ext: &str| std::fs::read_to_string(format!("{}.{ext}", out.display())).unwrap();
    (read("csv"), read("jsonl"))
}

#[test]
fn rows_are_the_same_bytes_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (csv1, jsonl1) = batch(dir.path(), "one", &["--threads", "1"]);
    let (csv2, jsonl2) = batch(dir.path(), "two", &["--threads", "2"]);
    assert_eq!(csv1, csv2);
    assert_eq!(jsonl1, jsonl2);
    let rows: Vec<serde_json::Value> = jsonl1
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 8, "2 gaits × 4 scenarios");
    assert_eq!(csv1.lines().count(), 9, "a header and 8 rows");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["task"], i);
        let walked = r["steps_walked"].as_u64().unwrap();
        if i < 4 {
            // Scenarios (initial error, ground offset): (0, 0), (0, −1 mm), (1 cm, 0),
            // (1 cm, −1 mm). On its orbit P1 walks both steps with no violation. Every other
            // scenario walks both steps too, but its first heel strike lands a few 1e-5 N·s
            // outside the impulse's friction cone (measured 2026-12-19): the planned heel impulse
            // is small (a 0.05 m/s touch-down), and so is its friction margin.
            let on_orbit = i == 0;
            let status = if on_orbit { "ok" } else { "violations" };
            assert_eq!(walked, 2, "{r}");
            assert_eq!(r["status"], status, "{r}");
            assert!(r["final_position_error"].as_f64().unwrap().is_finite());
        } else {
            // The twin walks as P1 does: the same row but for its name and task.
            let mut same = rows[i - 4].clone();
            same["task"] = i.into();
            same["gait"] = r["gait"].clone();
            assert_eq!(*r, same);
        }
    }
    // A 1 cm initial error shows in the largest position error (at the start itself when the
    // walk does not overshoot it; x_b − x_d rounds to 1 cm − 5e-17).
    assert!(rows[2]["max_position_error"].as_f64().unwrap() >= 0.01 - 1e-15);
    assert!(rows[0]["max_position_error"].as_f64().unwrap() < 1e-3);
}

#[test]
fn merged_shards_equal_the_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, jsonl) = batch(dir.path(), "all", &[]);
    let mut shards = Vec::new();
    for k in 1..=3 {
        batch(
            dir.path(),
            &format!("s{k}"),
            &["--shard", &format!("{k}/3")],
        );
        shards.push(dir.path().join(format!("s{k}.jsonl")).display().to_string());
    }
    let merged = dir.path().join("merged");
    let m = merged.display().to_string();
    let o = gaitlab(&[
        "batch", "merge", &shards[2], &shards[0], &shards[1], "--out", &m,
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(std::fs::read_to_string(format!("{m}.csv")).unwrap(), csv);
    assert_eq!(
        std::fs::read_to_string(format!("{m}.jsonl")).unwrap(),
        jsonl
    );
    // Without shard 2 the merge names a missing task.
    let o = gaitlab(&["batch", "merge", &shards[0], &shards[2], "--out", &m]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("task 1 is missing"));
}

/// A member file that cannot be read is bad input named on the command line or in the index:
/// the batch is refused before any walk (exit 2, the file named) rather than reported as rows of
/// a batch that "ran", so a script cannot take a typo in a path for a result.
#[test]
fn a_member_that_cannot_be_read_is_exit_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.json");
    std::fs::write(&corrupt, "{ \"schema\": \"gaitlab.gait/1\", ").unwrap();
    let missing = dir.path().join("missing.json");
    let out = dir.path().join("b");
    for bad in [&corrupt, &missing] {
        let o = gaitlab(&[
            "batch",
            &p1(),
            &bad.display().to_string(),
            "--steps",
            "1",
            "--no-rho",
            "--out",
            &out.display().to_string(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(&bad.display().to_string()), "{err}");
        assert!(!dir.path().join("b.csv").exists(), "nothing written");
    }
}

#[test]
fn bad_batch_options_are_exit_2() {
    let p = p1();
    for bad in [
        vec!["batch"],
        vec!["batch", &p, "--shard", "0/2"],
        vec!["batch", &p, "--shard", "3/2"],
        vec!["batch", &p, "--mass-scale", "1,-1"],
        vec!["batch", &p, "--initial-error", "0,x"],
        vec!["batch", &p, "--threads", "0"],
        vec!["batch", "--index", "/nonexistent/index.json"],
    ] {
        let o = gaitlab(&bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(!o.stderr.is_empty(), "{bad:?} says why");
    }
}

#[test]
fn the_scenario_plant_scales_masses_and_inertias() {
    let gait = Gait::from_file(Path::new(&p1())).unwrap();
    let s = Scenario {
        initial_error: 0.0,
        push: None,
        mass_scale: 1.1,
        inertia_scale: 0.5,
        ground_offset: 0.0,
    };
    let g = plant(&gait, &s);
    let ratio = g.robot.total_mass() / gait.robot.total_mass();
    assert!((ratio - 1.1).abs() < 1e-12, "{ratio}");
    assert!((g.robot.torso.inertia / gait.robot.torso.inertia - 0.5).abs() < 1e-12);
    assert!((g.robot.foot.inertia / gait.robot.foot.inertia - 0.5).abs() < 1e-12);
}
