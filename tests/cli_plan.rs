//! End-to-end tests of `gaitlab plan` on a coarse transcription (2 intervals per domain, a few
//! iterations): the written file, its planner record, exit codes, warm starts and bad input.

use std::process::{Command, Output};

use gaitlab::sim::files::gait::Gait;

mod common;
use common::{f1, gaitlab, heavy_robot, p1};

/// `gaitlab plan` of the coarse problem (2 intervals per domain, 2 iterations) with `extra`
/// options and environment variables, writing `out`; it must stop at the iteration limit
/// (exit 1).
fn coarse_run(out: &std::path::Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["plan", "--intervals", "2", "--max-iterations", "2"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .envs(env.iter().copied())
        .output()
        .expect("the gaitlab binary runs");
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// `gaitlab verify` accepts the gait file at `path` (exit 0).
fn assert_verifies(path: &std::path::Path) {
    let o = gaitlab(&["verify", path.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}");
}

/// [`coarse_run`] with `--quiet`; returns the file's bytes.
fn coarse_plan(out: &std::path::Path, extra: &[&str], env: &[(&str, &str)]) -> Vec<u8> {
    coarse_run(out, &[&["--quiet"], extra].concat(), env);
    std::fs::read(out).unwrap()
}

#[test]
fn an_unconverged_plan_writes_its_best_iterate_with_the_record_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("coarse.json");
    let o = coarse_run(&out, &[], &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("iteration_limit"), "{stdout}");
    let gait = Gait::from_file(&out).expect("a valid gait file");
    // SPEC §8's verification result: the 2-iteration iterate is no periodic gait.
    let verification = gait.verification.expect("the verification result");
    assert!(!verification.verified);
    assert!(verification
        .failed
        .iter()
        .any(|c| c.starts_with("periodicity")));
    let record = gait.planner.expect("the planner's record");
    assert_eq!(record.status, "iteration_limit");
    assert_eq!(record.iterations, 2);
    assert_eq!((record.intervals, record.bezier_order), (2, 5));
    assert!(record.violation.is_finite() && record.violation > 1e-6);
    assert_eq!((gait.speed, gait.x0), (0.2, -0.14));
    // Deterministic: the same problem gives the same bytes, also on one thread (the null-space
    // solves split their columns between two threads).
    let first = std::fs::read(&out).unwrap();
    let again = coarse_plan(&dir.path().join("again.json"), &[], &[]);
    assert_eq!(first, again);
    let one = coarse_plan(
        &dir.path().join("one-thread.json"),
        &[],
        &[("RAYON_NUM_THREADS", "1")],
    );
    assert_eq!(first, one);
}

#[test]
fn the_reduced_qp_option_reaches_the_sqp() {
    // The same two coarse iterations with clarabel's interior-point QP instead of the active-set
    // method: the same QP solved to another accuracy, so other bytes, and the same status.
    let dir = tempfile::tempdir().unwrap();
    let active_set = coarse_plan(&dir.path().join("active-set.json"), &[], &[]);
    let interior_point = coarse_plan(
        &dir.path().join("interior-point.json"),
        &["--reduced-qp", "interior-point"],
        &[],
    );
    assert_ne!(active_set, interior_point, "--reduced-qp changed nothing");
    let record = Gait::from_json(&String::from_utf8(interior_point).unwrap())
        .unwrap()
        .planner
        .unwrap();
    assert_eq!(
        (record.status.as_str(), record.iterations),
        ("iteration_limit", 2)
    );
}

#[test]
fn a_warm_start_from_a_walking_gait_is_accepted() {
    use gaitlab::planner::seed::{seed, SeedShape};
    use gaitlab::planner::transcription::problem::GaitProblem;
    let problem = GaitProblem::new(gaitlab::sim::RobotModel::planar7(), 0.2, -0.14, 4, 5);
    let x = seed(&problem, &SeedShape::for_problem(&problem));
    let dir = tempfile::tempdir().unwrap();
    let init = dir.path().join("seed.json");
    let gait = gaitlab::planner::transcription::solution::to_gait(&problem, &x);
    std::fs::write(&init, gait.to_json()).unwrap();
    let out = dir.path().join("warm.json");
    let o = gaitlab(&[
        "plan",
        "--speed",
        "0.22",
        "--intervals",
        "2",
        "--max-iterations",
        "1",
        "--quiet",
        "--init",
        init.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(Gait::from_file(&out).unwrap().speed, 0.22);
}

#[test]
fn bad_input_is_exit_2_naming_the_option_and_leaves_the_output_alone() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("kept.json");
    std::fs::write(&out, "what the user had").unwrap();
    let missing = dir.path().join("missing.json");
    for (args, needle) in [
        (vec!["--intervals", "0"], "--intervals 0"),
        (vec!["--bezier-order", "2"], "--bezier-order 2"),
        (vec!["--speed=-0.1"], "--speed -0.1"),
        (vec!["--x0", "0.1"], "--x0 0.1"),
        (vec!["--friction-margin", "1"], "--friction-margin 1"),
        (vec!["--torque-margin=-0.1"], "--torque-margin -0.1"),
        (vec!["--joint-margin=-0.1"], "--joint-margin -0.1"),
        // planar7's narrowest range is the knee's 1.5 rad: a margin must stay below 0.75.
        (vec!["--joint-margin", "0.75"], "--joint-margin 0.75"),
        (vec!["--knee-margin=-0.01"], "--knee-margin -0.01"),
        (vec!["--knee-margin", "0.75"], "--knee-margin 0.75"),
        (vec!["--nonmonotone", "0"], "--nonmonotone 0"),
        (vec!["--proximal=-1"], "--proximal -1"),
        (vec!["--proximal", "NaN"], "--proximal NaN"),
        (vec!["--seed-speed=-0.2"], "--seed-speed -0.2"),
        (vec!["--seed-speed", "inf"], "--seed-speed inf"),
        (vec!["--continuation-step", "0"], "--continuation-step 0"),
        (
            vec!["--continuation-step", "NaN"],
            "--continuation-step NaN",
        ),
        // 0.3 m/s from the seed's 0.2 in steps of 1e-4 would be 1000 stages; 100 at most.
        (
            vec!["--speed", "0.3", "--continuation-step", "0.0001"],
            "--continuation-step 0.0001",
        ),
        (
            vec!["--seed-speed", "0.25", "--init", missing.to_str().unwrap()],
            "--seed-speed",
        ),
        (vec!["--init", missing.to_str().unwrap()], "missing.json"),
        (vec!["--touchdown-speed=-0.01"], "--touchdown-speed -0.01"),
        (vec!["--touchdown-speed", "NaN"], "--touchdown-speed NaN"),
        (vec!["--touchdown-speed", "inf"], "--touchdown-speed inf"),
        // Faster than a free fall from planar7's standing hip height (√(2 g h) ≈ 4.0 m/s).
        (vec!["--touchdown-speed", "5"], "--touchdown-speed 5"),
        (vec!["--toe-clearance=-0.01"], "--toe-clearance -0.01"),
        (vec!["--toe-clearance", "NaN"], "--toe-clearance NaN"),
        (vec!["--toe-clearance", "2"], "--toe-clearance 2"),
    ] {
        let mut all = vec!["plan"];
        all.extend(args);
        all.extend(["--out", out.to_str().unwrap()]);
        let o = gaitlab(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(needle), "{all:?}: {err}");
    }
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "what the user had");
}

/// Without --init, a speed away from the seed's 0.2 m/s is reached by continuation: the seed
/// planned at 0.2, then warm starts at 0.25 and 0.3. Each stage is what `library build` plans
/// through files, so the result is F1's shipped v0.30 (planned 0.20 → 0.25 → 0.30) or a
/// neighbouring optimum of its flat valley, and it verifies.
#[test]
fn a_speed_away_from_the_seed_is_planned_by_continuation() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("v0.30.json");
    let o = gaitlab(&[
        "plan",
        "--speed",
        "0.3",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}");
    for stage in [
        "stage at 0.2 m/s from the seed",
        "stage at 0.25 m/s warm-started from 0.2 m/s",
        "stage at 0.3 m/s warm-started from 0.25 m/s",
        "3 stages in",
    ] {
        assert!(stdout.contains(stage), "{stdout}");
    }
    let mut gait = Gait::from_file(&out).unwrap();
    let record = gait.planner.as_mut().unwrap();
    assert_eq!(record.status, "converged");
    assert_eq!(std::mem::take(&mut record.continuation), vec![0.2, 0.25]);
    // No costlier than the shipped v0.30 by more than the spread of this flat valley's optima,
    // and a gait that verifies. Each stage starts from a one-step simulation of the last, so
    // round-off (a simulator change, the CPU's kernels, the QP's path to the same solution)
    // moves the warm starts' line searches between nearby optima. Measured for v0.30: 11 305.99
    // (shipped, Intel), 11 304.6 (2026-12-25, Intel), 11 304.57 and 11 306.44 (2026-12-25,
    // AMD EPYC, before and after decision 056): a spread of 1.7e-4 relative. A costlier optimum
    // by more than 1e-3 is a regression; a better one is not.
    let shipped = Gait::from_file(std::path::Path::new(&f1("v0.30"))).unwrap();
    let shipped = shipped.planner.unwrap();
    assert!(
        record.objective <= shipped.objective * (1.0 + 1e-3),
        "objective {} against the shipped {}",
        record.objective,
        shipped.objective
    );
    assert!(record.violation <= 1e-6, "{}", record.violation);
    assert_verifies(&out);
}

/// With a larger proximal term the warm start from F1's v0.20 to 0.25 m/s converges to another
/// gait than the default's (F1's v0.25), which verifies; the term goes into the record. (With the
/// default proximal term of 1e-2 the larger one no longer saves iterations: 18 against 15,
/// measured 2026-12-19.)
#[test]
fn a_proximal_warm_start_converges_and_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("v0.25.json");
    let init = f1("v0.20");
    let o = gaitlab(&[
        "plan",
        "--speed",
        "0.25",
        "--init",
        &init,
        "--proximal",
        "0.1",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}");
    let gait = Gait::from_file(&out).unwrap();
    let record = gait.planner.as_ref().unwrap();
    assert_eq!(record.proximal, Some(0.1));
    assert_eq!(record.status, "converged");
    let default = f1("v0.25");
    assert_ne!(
        gait,
        Gait::from_file(std::path::Path::new(&default)).unwrap()
    );
    assert_verifies(&out);
}

/// A gait of another robot warm-starts the plan: P1 (planar7's) for the heavier robot. Without
/// it, a failed seed says so.
#[test]
fn a_gait_of_another_robot_warm_starts_the_plan() {
    let dir = tempfile::tempdir().unwrap();
    let (robot, robot_file) = heavy_robot(dir.path());
    let out = dir.path().join("heavy-v0.20.json");
    let o = gaitlab(&[
        "--robot",
        robot_file.to_str().unwrap(),
        "plan",
        "--quiet",
        "--init",
        &p1(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}");
    assert!(
        stdout.contains("was planned for another robot (planar7)"),
        "{stdout}"
    );
    let gait = Gait::from_file(&out).unwrap();
    assert_eq!(gait.robot, robot);
    let record = gait.planner.unwrap();
    assert_eq!(record.status, "converged");
    assert!(record.violation <= 1e-6, "{}", record.violation);
    // Without --init, a failed seed of a robot other than planar7 is planned again from the
    // built-in P1; with 2 iterations that fails too, and the seed's plan is kept and said so.
    let o = gaitlab(&[
        "--robot",
        robot_file.to_str().unwrap(),
        "plan",
        "--quiet",
        "--intervals",
        "2",
        "--max-iterations",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("the seed's plan: iteration_limit; planning again from the built-in P1"),
        "{stdout}"
    );
    assert!(stdout.contains("keeping the seed's plan"), "{stdout}");
}

/// Margins go into the planner's record.
#[test]
fn margins_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("margins.json");
    let margins = [
        "--friction-margin",
        "0.2",
        "--torque-margin",
        "0.1",
        "--joint-margin",
        "0.05",
    ];
    coarse_plan(&out, &margins, &[]);
    let record = Gait::from_file(&out).unwrap().planner.unwrap();
    assert_eq!(
        (
            record.friction_margin,
            record.torque_margin,
            record.joint_margin,
            record.knee_margin
        ),
        (
            0.2,
            0.1,
            0.05,
            gaitlab::planner::transcription::problem::KNEE_MARGIN
        )
    );
}

/// The touch-down speed a plan was asked for is recorded in its file (SPEC §3), and a plan that
/// converges to a gait that fails `verify` exits 1 naming the failed condition: with v_td = 0 the
/// optimum of the coarse problem's few iterations is not asked to land transversally.
#[test]
fn the_touchdown_speed_is_recorded_and_plan_exits_as_verify_says() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("coarse.json");
    let o = coarse_run(&out, &["--touchdown-speed", "0.07"], &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let gait = Gait::from_file(&out).unwrap();
    let record = gait.planner.as_ref().unwrap();
    assert_eq!(record.touchdown_speed, Some(0.07));
    // An unconverged plan exits 1 and prints verify's verdict beside the solver's status.
    assert!(stdout.contains("iteration_limit"), "{stdout}");
    assert!(stdout.contains("verify: "), "{stdout}");
    let verified = gait.verification.as_ref().unwrap().verified;
    assert_eq!(
        stdout.contains("verify: every condition holds"),
        verified,
        "{stdout}"
    );
}

/// The size-dependent defaults are printed with the options that override them, and an
/// unconverged plan names the rows it violates most; a given toe clearance is recorded.
#[test]
fn scaled_defaults_are_printed_and_the_worst_rows_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("coarse.json");
    let o = coarse_run(&out, &["--toe-clearance", "0.04"], &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("robot `planar7`: length scale 1.000, time scale 1.000"),
        "{stdout}"
    );
    assert!(stdout.contains("x0 -0.1400 m (--x0)"), "{stdout}");
    assert!(
        stdout.contains("toe clearance 0.0400 m (--toe-clearance)"),
        "{stdout}"
    );
    // Each row is named by its block and where it belongs: a point and output, or a condition.
    assert!(
        stdout.contains("most violated rows (feasibility tolerance 1e-6): "),
        "{stdout}"
    );
    assert!(stdout.contains(" point "), "{stdout}");
    let gait = Gait::from_file(&out).unwrap();
    assert_eq!(gait.planner.as_ref().unwrap().toe_clearance, Some(0.04));
}
