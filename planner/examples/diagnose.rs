//! Development run: plans a robot file (`GAITLAB_ROBOT`, else planar7) at 0.2 m/s from the
//! automatic seed as `gaitlab plan` does, printing the seed's shape, its variables outside their
//! bounds by kind, the SQP log, the worst rows and each domain's last state.
//! `cargo run --release -p gaitlab-planner --example diagnose -- [SPEED]`
use gaitlab_planner::seed::{seed, simulated_seed, SeedShape};
use gaitlab_planner::solver::sqp::{solve, StepSpace};
use gaitlab_planner::transcription::layout::point;
use gaitlab_planner::transcription::problem::{GaitProblem, ScaledDefaults};
use gaitlab_sim::{Domain, RobotModel};

fn main() {
    let model = match std::env::var("GAITLAB_ROBOT") {
        Ok(path) => RobotModel::from_file(std::path::Path::new(&path)).expect("a robot file"),
        Err(_) => RobotModel::planar7(),
    };
    let speed = std::env::args()
        .nth(1)
        .map_or(0.2, |s| s.parse().expect("SPEED"));
    let x0 = ScaledDefaults::for_robot(&model).x0;
    let p = GaitProblem::new(model, speed, x0, 10, 5);
    let shape = SeedShape::for_problem(&p);
    println!("seed shape: {shape:?}");
    // KINEMATIC=1 starts from the kinematic seed, as `plan` does when the simulated one fails.
    let simulated = if std::env::var("KINEMATIC").is_ok() {
        None
    } else {
        match simulated_seed(&p, &shape) {
            Ok(x) => Some(x),
            Err(e) => {
                println!("simulated seed failed: {e}");
                None
            }
        }
    };
    let x = simulated.unwrap_or_else(|| seed(&p, &shape));
    for row in p.worst_rows(&x, 5) {
        println!("seed violates: {row}");
    }
    {
        use gaitlab_planner::solver::nlp::Nlp;
        let mut g = vec![0.0; p.n_eq() + p.n_ineq()];
        p.constraints(&x, &mut g);
        let bad: Vec<_> = (0..g.len())
            .filter(|&i| !g[i].is_finite())
            .map(|i| p.row_label(i))
            .collect();
        println!(
            "seed: {} non-finite rows {:?}, non-finite x: {}",
            bad.len(),
            &bad[..bad.len().min(5)],
            x.iter().filter(|v| !v.is_finite()).count()
        );
        let (lo, hi) = p.bounds();
        let out = (0..x.len())
            .filter(|&j| x[j] < lo[j] - 1e-9 || x[j] > hi[j] + 1e-9)
            .count();
        println!("seed: {out} variables outside their bounds");
        let mut kinds = std::collections::BTreeMap::new();
        for j in (0..x.len()).filter(|&j| x[j] < lo[j] - 1e-9 || x[j] > hi[j] + 1e-9) {
            let d = p
                .layout
                .domains
                .iter()
                .rev()
                .find(|d| d.points[0] <= j)
                .unwrap();
            let k = (j - d.points[0]) % d.point_width();
            let e = kinds
                .entry((format!("{:?}", d.domain), k))
                .or_insert((0, 0.0f64));
            e.0 += 1;
            e.1 = e.1.max((lo[j] - x[j]).max(x[j] - hi[j]));
        }
        for (k, v) in kinds {
            println!("  {k:?}: {} points, worst by {:.4}", v.0, v.1);
        }
        for d in &p.layout.domains {
            println!(
                "  {:?} starts at {} (point width {})",
                d.domain,
                d.points[0],
                d.point_width()
            );
        }
    }
    for d in Domain::ALL {
        let dl = p.layout.domain(d);
        for pt in [0, dl.last() / 2, dl.last()] {
            let q = &x[dl.part(pt, point::Q)];
            let u = &x[dl.u(pt, 0)..dl.u(pt, 0) + 6];
            println!("seed {d:?} point {pt}: q = {q:.3?}, u = {u:.0?}");
        }
    }
    let r = solve(&p, &x, &GaitProblem::sqp_settings(StepSpace::Reduced, 200));
    for l in &r.log {
        println!(
            "{:3} f {:10.4} viol {:9.2e} opt {:9.2e} step {:8.2e}",
            l.iteration, l.objective, l.violation, l.optimality, l.step
        );
    }
    println!("{:?}: f = {}", r.status, r.objective);
    for row in p.worst_rows(&r.x, 5) {
        println!("violated: {row}");
    }
    let l = &p.layout;
    for d in Domain::ALL {
        let dl = l.domain(d);
        let q = &r.x[dl.part(dl.last(), point::Q)];
        let dq = &r.x[dl.part(dl.last(), point::DQ)];
        println!(
            "{d:?}: T = {:.4}, last q = {q:.3?}, dq = {dq:.3?}",
            r.x[dl.duration]
        );
    }
}
