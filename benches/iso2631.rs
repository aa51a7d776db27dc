//! ns/sample of the ISO 2631-1 streaming evaluators at 1 kHz.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::iso2631::{BandEvaluator, RideEvaluator, Weighting, WeightingFilter};
use std::hint::black_box;

const N: usize = 10_000;

fn input() -> Vec<f64> {
    (0..N)
        .map(|i| {
            let t = i as f64 / 1000.0;
            (2.0 * std::f64::consts::PI * 1.3 * t).sin()
                + 0.3 * (2.0 * std::f64::consts::PI * 11.0 * t).sin()
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let x = input();
    let mut g = c.benchmark_group("iso2631_1khz");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("weighting_filter_wk_push", |b| {
        let mut f = WeightingFilter::new(Weighting::Wk, 1000.0).unwrap();
        b.iter(|| {
            let mut acc = 0.0;
            for &v in &x {
                acc += f.push(black_box(v));
            }
            black_box(acc)
        })
    });
    g.bench_function("ride_evaluator_wk_push", |b| {
        let mut e = RideEvaluator::new(Weighting::Wk, 1000.0).unwrap();
        b.iter(|| {
            for &v in &x {
                e.push(black_box(v));
            }
            black_box(e.summary().aw_mps2)
        })
    });
    g.bench_function("band_evaluator_wk_push", |b| {
        let mut e = BandEvaluator::new(Weighting::Wk, 1000.0).unwrap();
        b.iter(|| {
            for &v in &x {
                e.push(black_box(v));
            }
            black_box(e.summary().aw_mps2)
        })
    });
    g.finish();
}

criterion_group!(iso2631, benches);
criterion_main!(iso2631);
