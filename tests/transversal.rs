//! SPEC §3 in the walk: the simulator switches on the physical guards only, and nothing but the
//! reset map changes the state at a switch. The shipped P1's touch-downs are transversal: the
//! landing point descends at no less than the gait's v_td.

use gaitlab::sim::files::gait::{Gait, TOUCHDOWN_SPEED};
use gaitlab::sim::hybrid::{simulate, InitialCondition, Push, SimOptions, Termination};
use gaitlab::sim::model::kinematics::Kinematics;
use gaitlab::sim::model::reset::relabel;
use gaitlab::sim::topology::{ContactPoint, Domain};

fn p1() -> Gait {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/p1-planar7-v0.20.json");
    Gait::from_file(&path).expect("the shipped P1")
}

/// Every switch of `run`'s trace: (pre-switch domain, |q⁺ − relabel?(q⁻)|∞, landing speed −ż of
/// the point that touches down, if any).
fn switches(
    gait: &Gait,
    trace: &[gaitlab::sim::hybrid::TraceRow],
) -> Vec<(Domain, f64, Option<f64>)> {
    trace
        .windows(2)
        .filter(|w| w[0].domain != w[1].domain)
        .map(|w| {
            let (pre, post) = (&w[0], &w[1]);
            assert_eq!(pre.t, post.t, "a switch's two rows share their time");
            let expected = match pre.domain {
                Domain::OA => relabel(&pre.q),
                _ => pre.q,
            };
            let jump = (post.q - expected).amax();
            let landing = match pre.domain {
                Domain::UA => Some(ContactPoint::SwHeel),
                Domain::OA => Some(ContactPoint::SwToe),
                Domain::FA => None,
            };
            let speed = landing.map(|point| {
                let kin = Kinematics::new(&gait.robot, &pre.q, &pre.dq);
                -(kin.contact(&gait.robot, point).J * pre.dq)[1]
            });
            (pre.domain, jump, speed)
        })
        .collect()
}

fn assert_physical_switches(gait: &Gait, opts: &SimOptions, initial_error: f64) {
    let run = simulate(
        gait,
        &InitialCondition::from_gait(gait, initial_error),
        opts,
    );
    assert_eq!(run.termination, Termination::Completed);
    assert_eq!(run.steps_completed(), opts.steps);
    let all = switches(gait, &run.trace);
    // Three switches per step; the last step's toe strike ends the walk.
    assert!(all.len() >= 3 * opts.steps - 1, "{} switches", all.len());
    for (domain, jump, _) in &all {
        assert!(
            *jump <= 1e-12,
            "the configuration jumps by {jump:e} at the end of {domain}"
        );
    }
    let v_td = gait
        .planner
        .as_ref()
        .and_then(|p| p.touchdown_speed)
        .expect("a planned v_td");
    assert!(
        (v_td - TOUCHDOWN_SPEED).abs() < 1e-12,
        "P1 is planned with the default v_td"
    );
    // From an initial error the first steps land faster or slower than planned; by the tenth
    // the walk is on its orbit and every touch-down is at least v_td less verify's tolerance.
    for (domain, _, speed) in all.iter().skip(30) {
        if let Some(speed) = speed {
            assert!(
                *speed >= v_td - 1e-4,
                "{domain} ends at a landing speed of {speed} m/s"
            );
        }
    }
}

#[test]
fn a_walk_from_5_cm_switches_on_the_guards_with_no_configuration_jump() {
    let opts = SimOptions {
        steps: 40,
        blend_start: true,
        ..SimOptions::default()
    };
    assert_physical_switches(&p1(), &opts, 0.05);
}

#[test]
fn a_pushed_walk_switches_on_the_guards_with_no_configuration_jump() {
    let gait = p1();
    let period = gait.period();
    // Forward and backward hip pushes of 1 N·s in three steps' FA, UA and OA.
    let pushes = [(2.2, 1.0), (5.45, -1.0), (8.8, 1.0)]
        .into_iter()
        .map(|(k, px)| Push {
            time: k * period,
            impulse: [px, 0.0],
        })
        .collect();
    let opts = SimOptions {
        steps: 40,
        pushes,
        ..SimOptions::default()
    };
    assert_physical_switches(&gait, &opts, 0.0);
}

/// The shipped P1's two impacts on its orbit, from the walk's pre-impact states: the heel strike
/// and the toe strike each stop a descending point with a real, admissible impulse (the toe
/// strike used to be impulse-free and grazing).
#[test]
fn the_shipped_p1_lands_heel_and_toe_with_real_impulses() {
    use gaitlab::sim::model::reset::{reset_map, Impact};
    let gait = p1();
    let opts = SimOptions {
        steps: 1,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
    assert_eq!(run.termination, Termination::Completed);
    for (domain, impact) in [
        (Domain::UA, Impact::HeelStrike),
        (Domain::OA, Impact::ToeStrike),
    ] {
        let pre = run
            .trace
            .iter()
            .rev()
            .find(|r| r.domain == domain)
            .expect("the domain's last row");
        let out = reset_map(&gait.robot, impact, &pre.q, &pre.dq).expect("the reset map");
        assert!(out.admissible(), "{impact:?}: {:?}", out.violations);
        let normal: f64 = impact
            .held()
            .rows
            .iter()
            .zip(out.impulse.as_slice())
            .filter(|(row, _)| row.axis == gaitlab::sim::topology::Axis::Z)
            .map(|(_, f)| f)
            .sum();
        eprintln!(
            "{impact:?}: impulses {:?} N·s, normal sum {normal:.4} N·s",
            out.impulse.as_slice()
        );
        assert!(normal > 1e-3, "{impact:?}: normal impulse {normal} N·s");
    }
}
