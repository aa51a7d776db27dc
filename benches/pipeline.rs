//! The per-sample evaluation chain and the whole per-segment sweep, in ns per input sample.
//!
//! * `chain/1_variant`: quarter car → Wk ride evaluator (weighted RMS, running RMS/MTVV, VDV)
//!   + spring-fatigue rainflow, plus the input statistics — the "whole per-sample chain".
//! * `sweep/*`: the same chain for all variants at once in SIMD lanes ([`Sweep`]); `full_*`
//!   adds the band method and the whole-drive chain.
//! * `evaluator/10_variants`: the full [`Evaluator`] (also the band method, Welch PSD, envelope,
//!   and the continuous whole-drive chain) over the paper's 10-stiffness sweep.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::config::{AnalysisConfig, SyntheticConfig};
use springride::evaluate::evaluator::Evaluator;
use springride::fatigue::SpringFatigue;
use springride::iso2631::{RideEvaluator, Weighting};
use springride::quarter_car::QuarterCar;
use springride::rainflow::ResidueMode;
use springride::road::RoadPreset;
use springride::sources::synthetic::SyntheticSamples;
use springride::stats::SignalStats;
use springride::sweep::Sweep;
use springride::Sample;

const FS: f64 = 1000.0;
const N: usize = 60_000;

fn signal() -> Vec<Sample> {
    let mut g = SyntheticSamples::new(&SyntheticConfig {
        road: RoadPreset::Residential,
        seed: 1,
        sample_rate_hz: FS,
        speed: 0.0,
    })
    .unwrap();
    (0..N).map(|_| g.next_sample()).collect()
}

fn bench(c: &mut Criterion) {
    let samples = signal();
    let accel: Vec<f64> = samples.iter().map(|s| s.az_mps2).collect();
    let cfg = AnalysisConfig::default();
    let mut g = c.benchmark_group("chain");
    g.throughput(Throughput::Elements(N as u64));
    for variants in [1usize, 10] {
        g.bench_function(format!("{variants}_variant"), |b| {
            b.iter(|| {
                let mut stats = SignalStats::new();
                let mut chains: Vec<(QuarterCar, RideEvaluator, SpringFatigue)> = cfg
                    .stiffness_n_per_mm
                    .iter()
                    .take(variants)
                    .map(|&k| {
                        (
                            QuarterCar::new(&cfg.quarter_car(k, cfg.damping_ns_per_m[0]), FS)
                                .unwrap(),
                            RideEvaluator::new(Weighting::Wk, FS).unwrap(),
                            SpringFatigue::new(&cfg.fatigue()).unwrap(),
                        )
                    })
                    .collect();
                for &a in &accel {
                    stats.push(a);
                    for (car, ride, fat) in &mut chains {
                        let out = car.push(a);
                        ride.push(out.sprung_accel_mps2);
                        fat.push(out.spring_force_n);
                    }
                }
                black_box((stats.rms(), chains.len()))
            })
        });
    }
    g.finish();

    // The same chain vectorised across variants (crate::sweep), then with the band method and
    // the whole-drive chain that the evaluator also runs.
    let mut g = c.benchmark_group("sweep");
    g.throughput(Throughput::Elements(N as u64));
    for (name, variants, band, drive) in [
        ("chain_1_variant", 1usize, false, false),
        ("chain_10_variants", 10, false, false),
        ("full_10_variants", 10, true, true),
    ] {
        let cars: Vec<_> = cfg
            .stiffness_n_per_mm
            .iter()
            .take(variants)
            .map(|&k| cfg.quarter_car(k, cfg.damping_ns_per_m[0]))
            .collect();
        let sweep = Sweep::new(&cars, &cfg.fatigue(), Weighting::Wk, FS)
            .unwrap()
            .with_parts(band, drive);
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut stats = SignalStats::new();
                let mut s = sweep.clone();
                for &a in &accel {
                    stats.push(a);
                    s.push(a, true);
                }
                black_box((stats.rms(), s.segment(ResidueMode::Half)))
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("evaluator");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(10);
    g.bench_function("10_variants", |b| {
        b.iter(|| {
            let mut e = Evaluator::new(&cfg, FS, None, None).unwrap();
            e.begin_input("bench");
            for s in &samples {
                black_box(e.push_sample(s));
            }
            black_box(e.finish())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
