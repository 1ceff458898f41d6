//! Every gait shipped in `gaits/` is a valid file, feasible by its planner's record, and walks 40
//! steps on its planned orbit in the simulator: switches at the planned moments, outputs on their
//! virtual constraints, no contact, friction, torque or impact violation.

use gaitlab::sim::control::controller::TorqueSolver;
use gaitlab::sim::files::gait::Gait;
use gaitlab::sim::hybrid::{simulate, InitialCondition, SimOptions, Termination};

fn shipped() -> Vec<(String, Gait)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits");
    let mut out: Vec<(String, Gait)> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| {
            let g = Gait::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p.display().to_string(), g)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn the_library_holds_the_p1_gait() {
    let names: Vec<String> = shipped().into_iter().map(|(n, _)| n).collect();
    assert!(
        names.iter().any(|n| n.ends_with("p1-planar7-v0.20.json")),
        "{names:?}"
    );
}

#[test]
fn every_shipped_gait_is_feasible_and_walks_its_orbit() {
    for (name, gait) in shipped() {
        let record = gait.planner.clone().expect("a planner record");
        assert!(record.violation <= 1e-6, "{name}: {record:?}");
        // The default options: the paper's gains (225/15), OA's torques following the plan.
        let opts = SimOptions {
            steps: 40,
            ..SimOptions::default()
        };
        let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
        assert_eq!(run.termination, Termination::Completed, "{name}");
        for s in &run.steps {
            assert!(s.violations.is_empty(), "{name}: {:?}", s.violations);
            for (t, tau) in s.switch_times.iter().zip(&s.desired_switch_times) {
                assert!(
                    (t - tau).abs() < 1e-5,
                    "{name}: switch at {t} s, planned {tau} s"
                );
            }
            assert!(
                s.peak_error.iter().all(|&e| e < 1e-5),
                "{name}: {:?}",
                s.peak_error
            );
        }
    }
}

/// Issue 3's experiment on the shipped P1 gait: from a 0.05 m initial global-position error the
/// robot converges to the desired trajectory and walks 40 steps. With `reproduce`'s defaults
/// (the reference blended from the start over the first FA, as x̄_d does in OA, and OA's
/// torques following the plan) no violation occurs; with the paper's controller to the letter
/// (x̄_d in OA only, minimum-norm torques) it still converges, but the first step's
/// ÿ = −K_p e₀ asks more of the feet and joints than the limits give.
#[test]
fn p1_converges_from_a_5_cm_error_and_with_a_blended_start_violates_nothing() {
    let (_, gait) = shipped()
        .into_iter()
        .find(|(name, _)| name.contains("p1"))
        .expect("P1 ships");
    let init = InitialCondition::from_gait(&gait, 0.05);
    let blended = SimOptions {
        steps: 40,
        blend_start: true,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &init, &blended);
    assert_eq!(run.termination, Termination::Completed);
    assert_eq!(run.steps_completed(), 40);
    let violations: Vec<_> = run.violations().collect();
    assert!(violations.is_empty(), "{violations:?}");
    assert!(
        run.final_position_error < 1e-8,
        "{}",
        run.final_position_error
    );
    let paper = simulate(
        &gait,
        &init,
        &SimOptions {
            steps: 40,
            torque_solver: TorqueSolver::MinimumNorm,
            ..SimOptions::default()
        },
    );
    assert_eq!(paper.steps_completed(), 40);
    assert!(paper.final_position_error < 1e-8);
    assert!(!paper.steps[0].violations.is_empty());
}

/// The shipped family F1 (`gaits/f1`, built by `gaitlab library build`): every member is verified
/// by its index and by `verify` now, has a stable orbit (Poincaré spectral radius < 1), is
/// feasible by its record and walks 40 steps on its orbit with no violation on the defaults.
#[test]
fn the_shipped_family_f1_is_what_its_index_says() {
    use gaitlab::library::LibraryIndex;
    use gaitlab::sim::analysis::verify::{verify, VerifyTolerances};
    let index_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/f1/index.json");
    let index = LibraryIndex::from_file(&index_path).expect("F1 ships with its index");
    let speeds: Vec<f64> = index.members.iter().map(|m| m.speed).collect();
    assert_eq!(
        speeds,
        [0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50],
        "SPEC §7's F1"
    );
    for (member, (name, path)) in index.members.iter().zip(index.member_paths(&index_path)) {
        let gait = Gait::from_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!((gait.speed - member.speed).abs() < 1e-12, "{name}");
        let report = verify(&gait, &SimOptions::default(), &VerifyTolerances::default());
        let failed = report.record().failed;
        assert!(failed.is_empty(), "{name}: {failed:?}");
        assert!(member.verified, "{name}: the index says not verified");
        let walk = gaitlab::sim::analysis::verify::walk_options(&SimOptions::default());
        let radius = gaitlab::sim::analysis::stability::poincare(&gait, &walk, 1e-6)
            .expect("the step-to-step map")
            .spectral_radius;
        assert!(radius < 1.0, "{name}: spectral radius {radius}");
        assert!(member.violation <= 1e-6, "{name}");
        let opts = SimOptions {
            steps: 40,
            ..SimOptions::default()
        };
        let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
        assert_eq!(run.termination, Termination::Completed, "{name}");
        let violations: Vec<_> = run.violations().collect();
        assert!(violations.is_empty(), "{name}: {violations:?}");
    }
}
