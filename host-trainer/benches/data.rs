//! How long the built-in synthetic handovers take to generate (the default 200 trials in 10
//! folds): `cargo bench -p intentmotion-trainer --bench data`. The demo, the tests and every
//! `--synthetic` run start with it.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use intentmotion_trainer::data::{SyntheticConfig, generate};

fn bench(c: &mut Criterion) {
    let cfg = SyntheticConfig::default();
    let frames = generate(cfg).frames();
    c.bench_function(&format!("synthetic: generate {} trials ({frames} frames)", cfg.trials), |b| {
        b.iter(|| generate(black_box(cfg)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
