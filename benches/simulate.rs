//! Simulation speed: one step of the planner's automatic seed gait (P1's speed and x_0),
//! the only gait that walks until a planned P1 gait exists. Report: simulated s per wall s.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::planner::problem::GaitProblem;
use gaitlab::planner::seed::{seed, SeedShape};
use gaitlab::planner::solution::to_gait;
use gaitlab::sim::simulate::{simulate, InitialCondition, SimOptions, Termination};
use gaitlab::sim::RobotModel;

fn bench_simulate(c: &mut Criterion) {
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let gait = to_gait(&p, &seed(&p, &SeedShape::for_speed(0.2, -0.14)));
    let init = InitialCondition::from_gait(&gait, 0.0);
    let opts = SimOptions {
        steps: 1,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &init, &opts);
    assert_eq!(run.termination, Termination::Completed);
    let simulated = run.trace.last().unwrap().t;
    eprintln!(
        "one step = {simulated:.4} s simulated, {} trace rows",
        run.trace.len()
    );
    c.bench_function("simulate one step of the seed gait", |b| {
        b.iter(|| simulate(black_box(&gait), &init, &opts))
    });
}

criterion_group!(benches, bench_simulate);
criterion_main!(benches);
