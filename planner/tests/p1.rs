//! Benchmark P1 end to end: from the automatic seed the SQP converges to SPEC §7's tolerances,
//! and the simulator, code the solver never ran, walks that gait on its planned orbit.

use gaitlab_planner::seed::{simulated_seed, SeedShape};
use gaitlab_planner::solver::nlp::Nlp;
use gaitlab_planner::solver::sqp::{solve, SqpStatus, StepSpace};
use gaitlab_planner::transcription::problem::GaitProblem;
use gaitlab_planner::transcription::solution::to_gait;
use gaitlab_sim::analysis::verify::{verify, VerifyTolerances};
use gaitlab_sim::control::controller::{control_with, Gains, TorqueSolver};
use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions, Termination};
use gaitlab_sim::Domain;
use gaitlab_sim::RobotModel;

#[test]
fn p1_converges_from_its_seed_to_a_gait_that_the_simulator_walks_as_planned() {
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let x0 = simulated_seed(&p, &SeedShape::for_problem(&p)).expect("the seed walks");
    // `gaitlab plan`'s settings (reduced space). Measured: converged in 20 iterations.
    let r = solve(&p, &x0, &GaitProblem::sqp_settings(StepSpace::Reduced, 40));
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
    assert!(r.optimality <= 1e-4, "optimality {}", r.optimality);
    // Re-evaluated here rather than taken from the solver's report.
    let mut g = vec![0.0; p.n_eq() + p.n_ineq()];
    p.constraints(&r.x, &mut g);
    let eq = g[..p.n_eq()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let ineq = g[p.n_eq()..].iter().fold(0.0f64, |m, v| m.max(-v));
    assert!(
        eq <= 1e-6 && ineq <= 1e-6,
        "violation {eq:e} / {ineq:e} ({:?})",
        r.status
    );
    // The toe strike is transversal and leaves ẋ_b unchanged: k(q⁻) = 0 to the invariance rows'
    // tolerance over the landing speed (|k| ≤ 2e-6 / 0.05 m/s), where the seed's is −0.008.
    let strike = p.toe_strike(&r.x).expect("a regular impact");
    assert!(strike.landing_speed >= 0.05 - 1e-6, "{strike:?}");
    assert!(strike.k.abs() <= 4e-5, "{strike:?}");
    let seeded = p.toe_strike(&x0).expect("a regular impact");
    assert!(seeded.k.abs() > 1e-3, "{seeded:?}");
    // Walk three steps with the default controller: every switch comes at its planned time, the
    // outputs stay on their virtual constraints, no check fails.
    let gait = to_gait(&p, &r.x);
    controller_reproduces_the_planned_oa_torques(&p, &r.x, &gait);
    // Regression against the shipped P1 (SPEC §7): the same local optimum, to the solver's
    // accuracy rather than to the bit, so that sums may be reordered and kernels swapped. The
    // objective is flat at a minimum (first order in x is zero), so 1e-6 relative separates
    // another optimum from this one while allowing for a different last iterate.
    let shipped =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../gaits/p1-planar7-v0.20.json");
    let shipped = gaitlab_sim::files::gait::Gait::from_file(&shipped).expect("the shipped P1");
    let shipped_objective = shipped.planner.as_ref().expect("P1's record").objective;
    assert!(
        (r.objective - shipped_objective).abs() <= 1e-6 * shipped_objective.abs(),
        "objective {} against the shipped {shipped_objective}",
        r.objective
    );
    // SPEC §8: the gait verifies (periodic, invariant, admissible), as the shipped one does.
    let report = verify(&gait, &SimOptions::default(), &VerifyTolerances::default());
    assert!(report.holds(), "{:?}", report.record().failed);
    let opts = SimOptions {
        steps: 3,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
    assert_eq!(run.termination, Termination::Completed);
    for s in &run.steps {
        assert!(s.violations.is_empty(), "{:?}", s.violations);
        for (t, tau) in s.switch_times.iter().zip(&s.desired_switch_times) {
            assert!((t - tau).abs() < 1e-5, "switch at {t} s, planned {tau} s");
        }
        assert!(s.peak_error.iter().all(|&e| e < 1e-5), "{:?}", s.peak_error);
    }
}

/// SPEC §5 at the planner's own points: the default controller evaluated at each OA collocation
/// state (q_k, q̇_k) at its time t_k, on the orbit (y = ẏ = 0 there, x̄_d = x_d), returns the
/// planned u_k. The residual is A⁺ times the point's constraint residuals (≤ 1e-6), so 1e-4 N·m
/// allows ‖A⁺‖ up to 100; the minimum-norm rule differs from u_k by 10–30 N·m.
fn controller_reproduces_the_planned_oa_torques(
    p: &GaitProblem,
    x: &[f64],
    gait: &gaitlab_sim::files::gait::Gait,
) {
    let l = &p.layout;
    let oa = l.domain(Domain::OA);
    let t0 = x[l.domain(Domain::FA).duration] + x[l.domain(Domain::UA).duration];
    let outputs = &gait.outputs.get(Domain::OA).outputs;
    let mut worst = 0.0f64;
    let mut worst_min_norm = 0.0f64;
    for k in 0..oa.points.len() {
        let q = gaitlab_sim::VectorQ::from_fn(|i, _| x[oa.q(k, i)]);
        let dq = gaitlab_sim::VectorQ::from_fn(|i, _| x[oa.dq(k, i)]);
        let t = t0 + x[oa.duration] * k as f64 / (2.0 * oa.intervals as f64);
        let xd = gait.desired_position(t);
        for (solver, worst) in [
            (TorqueSolver::Planned, &mut worst),
            (TorqueSolver::MinimumNorm, &mut worst_min_norm),
        ] {
            let c = control_with(
                &gait.robot,
                Domain::OA,
                outputs,
                Gains::default(),
                solver,
                &q,
                &dq,
                &xd,
            )
            .expect("the controller is defined on the plan");
            for i in 0..6 {
                *worst = worst.max((c.u[i] - x[oa.u(k, i)]).abs());
            }
        }
    }
    assert!(
        worst_min_norm > 1.0,
        "minimum norm differs by {worst_min_norm:e} N·m only"
    );
    assert!(
        worst <= 1e-4,
        "the planned rule differs from the plan by {worst:e} N·m"
    );
    eprintln!("OA torques at the collocation points: planned rule {worst:e}, minimum norm {worst_min_norm:e} N·m");
}
