//! `gaitlab reproduce`: the paper's experiment on the defaults, from a directory that holds no
//! gait file (the shipped P1 gait is built in).

use std::process::Command;

#[test]
fn reproduce_runs_the_papers_experiment_from_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["reproduce", "--samples", "2"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    for section in [
        "== 1. verify",
        "verified: every condition holds",
        "== 2. walk 40 steps from a 0.05 m",
        "steps completed: 40 of 40",
        "== 3. stability",
        "Lyapunov ratio ρ",
        "spectral radius",
        "reproduced: gait verified yes, 40 of 40 steps walked",
    ] {
        assert!(out.contains(section), "missing `{section}`: {out}");
    }
    // The final global-position error is printed and below the 1 mm of convergence.
    let line = out.lines().find(|l| l.starts_with("reproduced:")).unwrap();
    let err: f64 = line
        .split("final global-position error ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse().ok())
        .unwrap();
    assert!(err < 1e-3, "{line}");
}

#[test]
fn reproduce_rejects_bad_input_with_exit_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["reproduce", "--gait", "/nonexistent.json"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["reproduce", "--steps", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
