//! ns/sample of the streaming core pieces owned by the quarter-car module:
//! QuarterCar::push (FOH, ZOH), QuarterCar2Dof::push, SignalStats::push, Welch::push,
//! SyntheticRoad (profile + 2-DOF).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::quarter_car::{
    Hold, QuarterCar, QuarterCar2Dof, QuarterCar2DofParams, QuarterCarParams,
};
use springride::road::{RoadParams, RoadPreset, SyntheticRoad};
use springride::stats::SignalStats;
use springride::welch::Welch;

const N: usize = 100_000;

fn input() -> Vec<f64> {
    let mut road = SyntheticRoad::new(&RoadParams::preset(RoadPreset::Rural), 1000.0, 1).unwrap();
    (0..N).map(|_| road.next_accel_mps2()).collect()
}

fn benches(c: &mut Criterion) {
    let x = input();
    let mut g = c.benchmark_group("per_sample");
    g.throughput(Throughput::Elements(N as u64));
    for hold in [Hold::Foh, Hold::Zoh] {
        let p = QuarterCarParams {
            hold,
            ..Default::default()
        };
        g.bench_function(format!("quarter_car_push_{hold:?}"), |b| {
            let mut qc = QuarterCar::new(&p, 1000.0).unwrap();
            b.iter(|| {
                let mut acc = 0.0;
                for &u in &x {
                    let o = qc.push(black_box(u));
                    acc += o.spring_force_n + o.sprung_accel_mps2;
                }
                black_box(acc)
            })
        });
    }
    g.bench_function("quarter_car_2dof_push", |b| {
        let mut car = QuarterCar2Dof::new(&QuarterCar2DofParams::default(), 1000.0).unwrap();
        b.iter(|| {
            let mut acc = 0.0;
            for &u in &x {
                acc += car.push(black_box(u * 1e-3)).unsprung_accel_mps2;
            }
            black_box(acc)
        })
    });
    g.bench_function("signal_stats_push", |b| {
        b.iter(|| {
            let mut s = SignalStats::new();
            for &u in &x {
                s.push(black_box(u));
            }
            black_box(s.kurtosis())
        })
    });
    g.bench_function("welch_push_4096", |b| {
        b.iter(|| {
            let mut w = Welch::new(1000.0, 4096).unwrap();
            for &u in &x {
                w.push(black_box(u));
            }
            black_box(w.segments())
        })
    });
    for preset in [RoadPreset::Residential, RoadPreset::Rural] {
        g.bench_function(format!("synthetic_road_{preset:?}"), |b| {
            let mut road = SyntheticRoad::new(&RoadParams::preset(preset), 1000.0, 3).unwrap();
            b.iter(|| {
                let mut acc = 0.0;
                for _ in 0..N {
                    acc += road.next_accel_mps2();
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

criterion_group!(quarter, benches);
criterion_main!(quarter);
