//! Batch throughput: the shipped P1 gait × 12 small initial errors, 10 steps each, on 1 and 2
//! threads (the output is the same either way). Report: walks per second and the speed-up.

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::batch::{run, BatchOptions, Member, ScenarioGrid};
use gaitlab::sim::hybrid::SimOptions;

fn bench_batch(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gaits/p1-planar7-v0.20.json");
    let members = vec![Member {
        name: "P1".into(),
        path,
    }];
    let grid = ScenarioGrid {
        initial_errors: (0..12).map(|k| k as f64 * 5e-4).collect(),
        pushes: vec![None],
        mass_scales: vec![1.0],
        inertia_scales: vec![1.0],
        ground_offsets: vec![0.0],
    };
    let opts = BatchOptions {
        steps: 10,
        sim: SimOptions::default(),
        ratio: None,
        shard: (1, 1),
    };
    let mut group = c.benchmark_group("batch");
    group.sample_size(10);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool");
        group.bench_function(format!("12 walks of 10 steps, {threads} threads"), |b| {
            b.iter(|| pool.install(|| run(&members, &grid, &opts, &|| {})))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_batch);
criterion_main!(benches);
