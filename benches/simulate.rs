//! Simulation speed: 40 steps of the shipped P1 gait on its orbit (gains 900/60, at which that
//! orbit is stable; README, "Measured on P1"). Report: simulated s per wall s.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::sim::controller::Gains;
use gaitlab::sim::gait::{Gait, PerDomain};
use gaitlab::sim::simulate::{simulate, InitialCondition, SimOptions, Termination};

fn bench_simulate(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/p1-planar7-v0.20.json");
    let gait = Gait::from_file(&path).expect("the shipped P1 gait");
    let init = InitialCondition::from_gait(&gait, 0.0);
    let gains = Gains {
        kp: 900.0,
        kd: 60.0,
    };
    let opts = SimOptions {
        steps: 40,
        gains: PerDomain {
            fa: gains,
            ua: gains,
            oa: gains,
        },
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
