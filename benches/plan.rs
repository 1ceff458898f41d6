//! Planner speed (reduced-space SQP, `gaitlab plan`'s settings): P1 from its automatic seed, and
//! a warm start at 0.25 m/s from F1's v0.20 member, with the default proximal term and with
//! `--proximal 0.1`. All must converge; the seed and the warm start's resampling are outside the
//! timed part. Beside them, one evaluation of P1's rows with their Jacobian and of its Hessian
//! blocks at the seed, the part of an iteration that is the problem's own.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::sim::files::gait::Gait;
use gaitlab::sim::RobotModel;
use gaitlab_planner::seed::{from_gait, simulated_seed, SeedShape};
use gaitlab_planner::solver::sqp::{solve, SqpSettings, SqpStatus, StepSpace};
use gaitlab_planner::transcription::problem::GaitProblem;

fn bench_plan(c: &mut Criterion) {
    let settings = GaitProblem::sqp_settings(StepSpace::Reduced, 200);
    let p1 = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let seed = simulated_seed(&p1, &SeedShape::for_problem(&p1)).expect("the seed walks");
    let neighbour =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/f1/planar7-v0.20.json");
    let neighbour = Gait::from_file(&neighbour).expect("F1's v0.20");
    let p025 = GaitProblem::new(RobotModel::planar7(), 0.25, -0.14, 10, 5);
    let warm = from_gait(&p025, &neighbour).expect("the warm start walks");
    let proximal = SqpSettings {
        proximal: 0.1,
        ..settings.clone()
    };
    for (name, problem, x0, settings) in [
        ("P1 from the seed", &p1, &seed, &settings),
        ("0.25 m/s warm-started", &p025, &warm, &settings),
        (
            "0.25 m/s warm-started, proximal 0.1",
            &p025,
            &warm,
            &proximal,
        ),
    ] {
        let r = solve(problem, x0, settings);
        assert_eq!(r.status, SqpStatus::Converged, "{name}");
        eprintln!(
            "{name}: {} iterations, cost {:.1}",
            r.log.len(),
            r.objective
        );
    }
    let mut group = c.benchmark_group("plan");
    group.sample_size(10);
    group.bench_function("P1 from the seed", |b| {
        b.iter(|| solve(black_box(&p1), &seed, &settings))
    });
    group.bench_function("0.25 m/s warm-started from v0.20", |b| {
        b.iter(|| solve(black_box(&p025), &warm, &settings))
    });
    group.bench_function("0.25 m/s warm-started from v0.20, proximal 0.1", |b| {
        b.iter(|| solve(black_box(&p025), &warm, &proximal))
    });
    group.finish();
    bench_evaluation(c, &p1, &seed);
}

fn bench_evaluation(c: &mut Criterion, p1: &GaitProblem, seed: &[f64]) {
    use gaitlab_planner::solver::nlp::Nlp;
    let mut g = vec![0.0; p1.n_eq() + p1.n_ineq()];
    let mut jacobian = vec![0.0; p1.jacobian_pattern().len()];
    let mut blocks = Vec::new();
    let multipliers = vec![0.0; g.len()];
    let mut group = c.benchmark_group("P1 evaluation");
    group.bench_function("rows and Jacobian", |b| {
        b.iter(|| {
            p1.constraints(black_box(seed), &mut g);
            p1.jacobian_values(black_box(seed), &mut jacobian);
        })
    });
    group.bench_function("Hessian blocks", |b| {
        b.iter(|| {
            blocks.clear();
            p1.hessian(black_box(seed), 1.0, &multipliers, &mut blocks);
        })
    });
    group.finish();
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
