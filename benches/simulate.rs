//! Simulation speed: 40 steps of the shipped P1 gait on its orbit, the paper's controller
//! (gains 225/15, minimum-norm torques). Report: simulated s per wall s.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::sim::files::gait::Gait;
use gaitlab::sim::hybrid::{simulate, InitialCondition, SimOptions, Termination};

fn bench_simulate(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/p1-planar7-v0.20.json");
    let gait = Gait::from_file(&path).expect("the shipped P1 gait");
    let init = InitialCondition::from_gait(&gait, 0.0);
    let opts = SimOptions {
        steps: 40,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &init, &opts);
    assert_eq!(run.termination, Termination::Completed);
    let simulated = run.trace.last().unwrap().t;
    eprintln!(
        "40 steps = {simulated:.4} s simulated, {} trace rows",
        run.trace.len()
    );
    let mut group = c.benchmark_group("simulate");
    group.sample_size(10);
    group.bench_function("40 steps of the P1 gait", |b| {
        b.iter(|| simulate(black_box(&gait), &init, &opts))
    });
    group.finish();
}

criterion_group!(benches, bench_simulate);
criterion_main!(benches);
