//! The robot zoo (`robots/zoo/`, README "Bring your own robot"): robots of other proportions
//! than planar7, each planned from the built-in seed at 0.2 m/s with the default options. Each
//! must converge, verify with a stable orbit, and walk 40 steps with no violation; the
//! new-robot workflow (a verified library at several speeds) runs on one of them.
//! The zoo's members that do not yet get a gait are listed, with why, in
//! docs/measurements/robot-zoo.md.

mod common;
use common::gaitlab;

fn zoo(name: &str) -> String {
    format!("{}/robots/zoo/{name}.json", env!("CARGO_MANIFEST_DIR"))
}

fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `plan` (with `extra` options) for zoo robot `name` into `gait`; it must converge and verify.
/// Returns what it printed.
fn plan(name: &str, gait: &str, extra: &[&str]) -> String {
    let robot = zoo(name);
    let mut args = vec!["--robot", &robot, "-q", "plan", "--out", gait];
    args.extend(extra);
    let clock = std::time::Instant::now();
    let plan = gaitlab(&args);
    let seconds = clock.elapsed().as_secs_f64();
    let out = text(&plan);
    assert_eq!(plan.status.code(), Some(0), "{name}: {out}");
    assert!(out.contains("converged:"), "{name}: {out}");
    assert!(
        out.contains("verify: every condition holds"),
        "{name}: {out}"
    );
    // The robot's own scale is used and said (planar7's would be 1.000 for both).
    assert!(
        out.contains(&format!("robot `{name}`: length scale")),
        "{out}"
    );
    eprintln!("{name} {extra:?}: planned in {seconds:.2} s (this build)");
    out
}

/// `plan -q` with `extra` options for zoo robot `name` into `gait`, whatever its outcome: the
/// exit code and what it printed.
fn plan_any(name: &str, gait: &std::path::Path, extra: &[&str]) -> (Option<i32>, String) {
    let robot = zoo(name);
    let gait = gait.to_str().unwrap();
    let mut args = vec!["--robot", &robot, "-q", "plan", "--out", gait];
    args.extend(extra);
    let plan = gaitlab(&args);
    (plan.status.code(), text(&plan))
}

/// `library build --speeds speeds` (with `extra` options) for zoo robot `name` into `lib`; it
/// must exit 0. Returns what it printed.
fn library_build(name: &str, speeds: &str, extra: &[&str], lib: &std::path::Path) -> String {
    let robot = zoo(name);
    let lib = lib.to_str().unwrap();
    let mut args = vec![
        "--robot", &robot, "-q", "library", "build", "--speeds", speeds,
    ];
    args.extend(extra);
    args.extend(["--out", lib]);
    let build = gaitlab(&args);
    let out = text(&build);
    assert_eq!(build.status.code(), Some(0), "{name}: {out}");
    out
}

/// `verify --stability` and a 40-step walk of `gait`, each exit 0.
fn verifies_stable_and_walks(name: &str, gait: &str) {
    let verify = gaitlab(&["verify", "--stability", gait]);
    let out = text(&verify);
    assert_eq!(verify.status.code(), Some(0), "{name}: {out}");
    assert!(out.contains("(stable)"), "{name}: {out}");
    let walk = gaitlab(&["simulate", gait, "--steps", "40", "--no-stability"]);
    let out = text(&walk);
    assert_eq!(walk.status.code(), Some(0), "{name}: {out}");
    assert!(out.contains("steps completed: 40 of 40"), "{name}: {out}");
    assert!(out.contains("violations: 0"), "{name}: {out}");
}

/// plan → verify --stability → simulate 40 steps for zoo robot `name`.
fn plans_verifies_and_walks(name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("gait.json");
    let gait = gait.to_str().unwrap();
    plan(name, gait, &[]);
    verifies_stable_and_walks(name, gait);
}

macro_rules! zoo_tests {
    ($($test:ident => $name:literal,)*) => {
        $(
            #[test]
            fn $test() {
                plans_verifies_and_walks($name);
            }
        )*
    };
}

/// When the seed's plan falls short (high-torso-com's converges to a gait that does not verify),
/// `plan` warm-starts from the built-in P1, says so, and keeps that plan, which verifies with a
/// stable orbit.
fn planned_again_from_p1(name: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("gait.json");
    let gait = gait.to_str().unwrap();
    let robot = zoo(name);
    let o = gaitlab(&["--robot", &robot, "-q", "plan", "--out", gait]);
    let out = text(&o);
    assert!(
        out.contains("planning again from the built-in P1"),
        "{name}: {out}"
    );
    assert_eq!(o.status.code(), Some(0), "{name}: {out}");
    verifies_stable_and_walks(name, gait);
    out
}

/// Foot ×0.6: at its natural period the seed's swing heel would land 2.6 cm ahead of the stance
/// toe, close to the coincident contacts at which OA's rows turn dependent; the seed puts it a
/// quarter of the foot behind instead (docs/decisions/055-coincident-contacts.md), and the
/// robot plans from its own seed, where it had stalled and gone on from P1.
#[test]
fn foot_times_0_6_from_its_own_seed() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("gait.json");
    let gait = gait.to_str().unwrap();
    let out = plan("short-foot", gait, &[]);
    assert!(!out.contains("planning again"), "{out}");
    verifies_stable_and_walks("short-foot", gait);
}

/// long-foot has no gait on P1's branch within planar7's ankle range: for feet longer than
/// about ×1.44 that branch needs the ankles past −0.8 rad of dorsiflexion (measured: −0.99 rad
/// at ×1.6). With the limit at −1.0 rad the same foot plans through the P1 fallback, verifies
/// with a stable orbit and walks (docs/measurements/robot-zoo.md).
#[test]
fn long_foot_with_a_wider_ankle_from_p1() {
    let out = planned_again_from_p1("long-foot-wide-ankle");
    // Its seed's plan sits at violation 0.05, the toe touch-down row's v_td, from iteration 13
    // on: it ends as stalled at iteration 27 instead of running on to 72 (measured 2026-12-25).
    assert!(out.contains("the seed's plan: stalled;"), "{out}");
}

/// Legs ×1.5: the seed's plan fails (its toe strike ends at zero landing speed, the stall of
/// docs/decisions/047-toe-strike-k.md), in every build measured, and `plan` goes on from P1.
/// Where that plan does not verify at 10 intervals, `plan` refines it to 20 (the route has
/// changed with the solver's round-off: refined on 2026-12-25 builds, verified at 10 since the
/// elastic QP's shortcut, decision 056); the file says which, and the gait verifies and walks.
#[test]
fn long_legs_from_p1() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("gait.json");
    let gait = gait.to_str().unwrap();
    let out = plan("long-legs", gait, &[]);
    assert!(out.contains("planning again from the built-in P1"), "{out}");
    let refined = out.contains("planning again at 20");
    let file = gaitlab_sim::files::gait::Gait::from_file(std::path::Path::new(gait)).unwrap();
    assert_eq!(
        file.planner.unwrap().intervals,
        if refined { 20 } else { 10 }
    );
    verifies_stable_and_walks("long-legs", gait);
}

/// `library build` without `--init` plans its anchor as `plan` does, fallback and refinement
/// included: long-legs' v0.20 is the gait `plan` writes, to the bit (decision 050).
#[test]
fn a_library_anchor_is_planned_as_plan_plans_it() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    let planned = dir.path().join("plan.json");
    plan("long-legs", planned.to_str().unwrap(), &[]);
    let out = library_build("long-legs", "0.2:0.2:0.05", &[], &lib);
    assert!(out.contains("planning again from the built-in P1"), "{out}");
    assert!(out.contains("1 verified"), "{out}");
    let read = |p: &std::path::Path| gaitlab_sim::files::gait::Gait::from_file(p).unwrap();
    let (member, planned) = (read(&lib.join("long-legs-v0.20.json")), read(&planned));
    let (m, p) = (member.planner.unwrap(), planned.planner.unwrap());
    assert_eq!(m.intervals, p.intervals);
    assert_eq!(
        m.objective.to_bits(),
        p.objective.to_bits(),
        "{} against {}",
        m.objective,
        p.objective
    );
    assert_eq!(member.initial_state, planned.initial_state);
}

/// A torso COM 0.6 m above the hip: the seed's plan converges, but at 10 intervals per domain
/// its collocation error lets the walked OA torques differ from the plan by 2.0e-3 of the
/// limits; the plan from P1 verifies.
#[test]
fn torso_com_far_above_the_hip_from_p1() {
    planned_again_from_p1("high-torso-com");
}

zoo_tests! {
    heavy_torso_light_legs => "heavy-torso",
    light_robot_masses_times_0_4 => "light",
    heavy_robot_masses_and_torques_times_2_5 => "heavy",
    short_legs_times_0_5 => "short-legs",
    thigh_over_shank_0_6 => "short-thigh",
    thigh_over_shank_1_7 => "long-thigh",
    torso_com_below_the_hip => "low-torso-com",
    torque_limits_at_40_percent => "weak",
}

/// The README's new-robot workflow: a robot file to a verified library at three speeds,
/// warm-started from the robot's own 0.2 m/s gait.
#[test]
fn a_new_robot_gets_a_verified_library() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("my-v0.20.json");
    let lib = dir.path().join("lib");
    plan("short-legs", gait.to_str().unwrap(), &[]);
    let init = ["--init", gait.to_str().unwrap()];
    let out = library_build("short-legs", "0.15:0.25:0.05", &init, &lib);
    assert!(out.contains("3 members"), "{out}");
    assert!(out.contains("3 verified"), "{out}");
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lib.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["robot"], "short-legs");
    let members = index["members"].as_array().unwrap();
    assert_eq!(members.len(), 3);
    for m in members {
        assert_eq!(m["verified"], true, "{m}");
        // x_0 is planar7's −0.14 m scaled by the robot's standing hip height (0.4652 / 0.8660).
        let x0 = m["x0"].as_f64().unwrap();
        assert!((x0 - (-0.14 * 0.4652 / 0.8660)).abs() < 1e-3, "{x0}");
    }
}

/// The long foot's stall is named: the toe lands at (about) zero speed with k(q⁻) ≠ 0, the
/// grazing branch of k ż⁻ = 0 (docs/decisions/047-toe-strike-k.md). Ten iterations reach it.
#[test]
fn long_foot_stall_names_the_toe_strike() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("long-foot.json");
    let (code, out) = plan_any("long-foot", &gait, &["--max-iterations", "10"]);
    assert_eq!(code, Some(1), "{out}");
    let line = out
        .lines()
        .find(|l| l.starts_with("toe strike: lands at "))
        .unwrap_or_else(|| panic!("no toe-strike report: {out}"));
    let number = |after: &str| -> f64 {
        let rest = &line[line.find(after).unwrap() + after.len()..];
        rest.split_whitespace()
            .next()
            .unwrap()
            .trim_end_matches(',')
            .parse()
            .unwrap()
    };
    let (landing, k) = (number("lands at "), number("k(q⁻) = "));
    // Reported only where the toe lands slower than v_td = 0.05 m/s with |k| v_td > 1e-6.
    assert!(landing < 0.05, "{line}");
    // The grazing branch: the toe lands at zero speed, not merely short of v_td.
    assert!(landing.abs() < 1e-3, "{line}");
    assert!(k.abs() * 0.05 > 1e-6, "{line}");
    assert!(line.contains("--touchdown-speed 0"), "{line}");
}

/// A seed's plan whose last iterate is not a gait (here the weak robot's one full-space step,
/// after which OA's phase no longer increases) is a shortfall like any other: `plan` says why and
/// plans again from P1, and writes that plan, instead of ending with the error and no gait.
#[test]
fn a_seed_plan_that_is_no_gait_goes_on_from_p1() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("weak.json");
    let extra = ["--step-space", "full", "--max-iterations", "1"];
    let (code, out) = plan_any("weak", &gait, &extra);
    let line = out
        .lines()
        .find(|l| l.starts_with("the seed's plan: "))
        .unwrap_or_else(|| panic!("no report of the seed's plan: {out}"));
    assert!(line.contains("last iterate is not a gait"), "{line}");
    assert!(
        line.contains("planning again from the built-in P1"),
        "{line}"
    );
    // One iteration from P1 does not converge: exit 1, and the plan from P1 is written.
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("from P1: iteration_limit; keeping it"),
        "{out}"
    );
    let written = std::fs::read_to_string(&gait).expect("the plan from P1 is written");
    assert!(written.contains("\"iteration_limit\""), "{written}");
}
