//! Development run of benchmark problem P1 from the automatic seed, printing the SQP log.
//! `cargo run --release -p gaitlab-planner --example p1 -- [ITERATIONS] [PROXIMAL] [qn|plain]
//! [kinematic|simulated|init=GAIT.json] [merit|filter] [OUT.json] [OBJECTIVE_SCALE] [scaled|unscaled] [full|reduced] [TOL_OPTIMALITY]`

use gaitlab_planner::seed::{seed, SeedShape};
use gaitlab_planner::solver::nlp::Nlp;
use gaitlab_planner::solver::sqp::{solve, SqpSettings};
use gaitlab_planner::transcription::problem::GaitProblem;
use gaitlab_sim::RobotModel;

fn main() {
    let arg = |i: usize| std::env::args().nth(i);
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let x = if let Some(path) = arg(4).as_deref().and_then(|a| a.strip_prefix("init=")) {
        let gait =
            gaitlab_sim::files::gait::Gait::from_file(std::path::Path::new(path)).expect("gait");
        gaitlab_planner::seed::from_gait(&p, &gait).expect("warm start")
    } else if arg(4).as_deref() == Some("simulated") {
        gaitlab_planner::seed::simulated_seed(&p, &SeedShape::for_problem(&p))
            .unwrap_or_else(|e| panic!("the seed gait does not walk: {e}"))
    } else {
        seed(&p, &SeedShape::for_problem(&p))
    };
    let mut g = vec![0.0; p.n_eq() + p.n_ineq()];
    p.constraints(&x, &mut g);
    let eq = g[..p.n_eq()].iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let ineq = g[p.n_eq()..].iter().fold(0.0f64, |a, v| a.max(-v));
    println!(
        "P1: {} variables, {} equalities, {} inequalities",
        p.n(),
        p.n_eq(),
        p.n_ineq()
    );
    println!(
        "seed: cost {:.1}, max |g_E| {eq:.3e}, max g_I violation {ineq:.3e}",
        p.objective(&x)
    );
    let worst = |lo: usize, hi: usize, abs: bool| {
        (lo..hi).fold((0, 0.0f64), |a, i| {
            let v = if abs { g[i].abs() } else { -g[i] };
            if v > a.1 {
                (i, v)
            } else {
                a
            }
        })
    };
    println!(
        "worst equality row {:?}, worst inequality row {:?}",
        worst(0, p.n_eq(), true),
        worst(p.n_eq(), g.len(), false)
    );
    let settings = SqpSettings {
        max_iterations: arg(1).map_or(60, |s| s.parse().expect("ITERATIONS")),
        proximal: arg(2).map_or(1e-2, |s| s.parse().expect("PROXIMAL")),
        quasi_newton: arg(3).is_none_or(|s| s != "plain"),
        globalization: if arg(5).as_deref() == Some("filter") {
            gaitlab_planner::solver::sqp::Globalization::Filter
        } else {
            gaitlab_planner::solver::sqp::Globalization::Merit
        },
        objective_scale: arg(7).map_or(1.0, |s| s.parse().expect("SCALE")),
        scale_variables: arg(8).as_deref() == Some("scaled"),
        space: if arg(9).as_deref() == Some("reduced") {
            gaitlab_planner::solver::sqp::StepSpace::Reduced
        } else {
            gaitlab_planner::solver::sqp::StepSpace::Full
        },
        tol_optimality: arg(10).map_or(1e-4, |s| s.parse().expect("TOL")),
        ..SqpSettings::default()
    };
    let t = std::time::Instant::now();
    let r = solve(&p, &x, &settings);
    for l in &r.log {
        println!(
            "{:3} f {:10.4} viol {:9.2e} opt {:9.2e} step {:8.2e} eval {:.3}s qp {:.3}s",
            l.iteration, l.objective, l.violation, l.optimality, l.step, l.eval_time, l.qp_time
        );
    }
    println!(
        "{:?} in {:.2}s, f = {}",
        r.status,
        t.elapsed().as_secs_f64(),
        r.objective
    );
    for row in p.worst_rows(&r.x, 5) {
        println!("violated: {row}");
    }
    if let Some(out) = arg(6) {
        let gait = gaitlab_planner::transcription::solution::to_gait(&p, &r.x);
        std::fs::write(&out, gait.to_json()).expect("writable");
    }
}
