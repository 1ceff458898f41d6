//! Every gait shipped in `gaits/` is a valid file, feasible by its planner's record, and walks 40
//! steps on its planned orbit in the simulator: switches at the planned moments, outputs on their
//! virtual constraints, no contact, friction, torque or impact violation.

use gaitlab::sim::controller::TorqueSolver;
use gaitlab::sim::gait::Gait;
use gaitlab::sim::simulate::{simulate, InitialCondition, SimOptions, Termination};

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
        // The paper's gains (225/15); OA's torques by the QP, because the minimum-norm ones of
        // this not-yet-optimal gait leave OA's friction cone late in OA (README).
        let opts = SimOptions {
            steps: 40,
            torque_solver: TorqueSolver::Qp,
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
