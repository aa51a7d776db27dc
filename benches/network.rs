//! Network benchmarks: one LM training on the paper's table, the 50-split summary, prediction.

use criterion::{criterion_group, criterion_main, Criterion};
use springride::network::{read_table, repeated_splits, train, TrainConfig};
use std::hint::black_box;
use std::path::Path;

fn benches(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper_table2.csv");
    let obs = read_table(&path).expect("fixture").observations;
    let config = TrainConfig::default();
    c.bench_function("train_paper_table_5_restarts", |b| {
        b.iter(|| train(black_box(&obs), black_box(&config)).expect("train"))
    });
    let one = TrainConfig {
        restarts: 1,
        ..TrainConfig::default()
    };
    c.bench_function("train_paper_table_1_restart", |b| {
        b.iter(|| train(black_box(&obs), black_box(&one)).expect("train"))
    });
    let mut group = c.benchmark_group("slow");
    group.sample_size(10);
    group.bench_function("repeated_splits_50x5", |b| {
        b.iter(|| repeated_splits(black_box(&obs), black_box(&config), 50).expect("repeats"))
    });
    group.finish();
    let model = train(&obs, &config).expect("train").model;
    c.bench_function("predict_aw", |b| {
        b.iter(|| model.predict_aw(black_box(1.2), black_box(1.0e4)))
    });
}

criterion_group!(network, benches);
criterion_main!(network);
