//! ns/sample of the streaming spring fatigue chain and rainflow counter on a realistic spring
//! force (low-pass Gaussian noise 3434 ± 1500 N peak, 1 kHz), and ns/cycle of the damage solve.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use springride::fatigue::{FatigueParams, SpringFatigue};
use springride::rainflow::{Cycle, Rainflow, ResidueMode};
use springride::strain_life::{LifeModel, LocalModel, Material, StrainLife};
use std::hint::black_box;

const FS_HZ: f64 = 1000.0;
const SECS: usize = 60;

/// 2nd-order low-pass (≈ 2 Hz) Gaussian noise, std 500 N (≈ ±1500 N peaks) on a 3434 N preload.
fn road_force() -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let n = SECS * FS_HZ as usize;
    let alpha = 1.0 - (-2.0 * std::f64::consts::PI * 2.0 / FS_HZ).exp();
    let (mut y1, mut y2) = (0.0f64, 0.0f64);
    let raw: Vec<f64> = (0..n)
        .map(|_| {
            y1 += alpha * (normal.sample(&mut rng) - y1);
            y2 += alpha * (y1 - y2);
            y2
        })
        .collect();
    let sd = (raw.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    raw.iter().map(|v| 3433.5 + v / sd * 500.0).collect()
}

fn bench(c: &mut Criterion) {
    let force = road_force();
    let params = FatigueParams::default();

    let mut g = c.benchmark_group("fatigue");
    g.throughput(Throughput::Elements(force.len() as u64));
    g.bench_function("spring_fatigue_60s_1khz", |b| {
        b.iter(|| {
            let mut f = SpringFatigue::new(&params).unwrap();
            for &x in black_box(&force) {
                f.push(x);
            }
            black_box(f.finish(ResidueMode::Repeat))
        })
    });
    g.bench_function("rainflow_60s_1khz", |b| {
        b.iter(|| {
            let mut rf = Rainflow::new(20.0).unwrap();
            let mut n = 0.0;
            for &x in black_box(&force) {
                rf.push(x, &mut |c| n += c.count);
            }
            rf.finish(ResidueMode::Repeat, &mut |c| n += c.count);
            black_box(n)
        })
    });
    g.finish();

    // Per-cycle damage: the cycles of the same signal, in MPa.
    let k = params.stress_map.stress_per_newton_mpa();
    let mut cycles: Vec<Cycle> = Vec::new();
    let mut rf = Rainflow::new(20.0).unwrap();
    let to_mpa = |c: Cycle| Cycle {
        range: k * c.range,
        mean: k * c.mean,
        count: c.count,
        from: k * c.from,
        to: k * c.to,
    };
    for &x in &force {
        rf.push(x, &mut |c| cycles.push(to_mpa(c)));
    }
    rf.finish(ResidueMode::Repeat, &mut |c| cycles.push(to_mpa(c)));
    eprintln!("{} cycles in the {SECS} s signal", cycles.len());

    let mut g = c.benchmark_group("damage_per_cycle");
    g.throughput(Throughput::Elements(cycles.len() as u64));
    for (name, life, local) in [
        ("swt_neuber", LifeModel::Swt, LocalModel::Neuber),
        ("morrow_neuber", LifeModel::Morrow, LocalModel::Neuber),
        (
            "coffin_manson_neuber",
            LifeModel::CoffinManson,
            LocalModel::Neuber,
        ),
        ("basquin_neuber", LifeModel::Basquin, LocalModel::Neuber),
        ("swt_elastic", LifeModel::Swt, LocalModel::Elastic),
        ("morrow_elastic", LifeModel::Morrow, LocalModel::Elastic),
        (
            "coffin_manson_elastic",
            LifeModel::CoffinManson,
            LocalModel::Elastic,
        ),
        ("basquin_elastic", LifeModel::Basquin, LocalModel::Elastic),
    ] {
        let sl = StrainLife::new(&Material::sae5160(), life, local).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| black_box(&cycles).iter().map(|c| sl.damage(c)).sum::<f64>())
        });
    }
    g.finish();

    // The same solve over a wide spread of cycles: log-uniform amplitude 1 MPa … 3 GPa, mean
    // −1 … 2 GPa (elastic, transition and fully plastic Neuber; lives 1 … 10³⁰ reversals).
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let wide: Vec<Cycle> = (0..4096)
        .map(|_| {
            let amp = 10f64.powf(rng.random_range(0.0..3.5));
            let mean = rng.random_range(-1000.0..2000.0);
            Cycle {
                range: 2.0 * amp,
                mean,
                count: 1.0,
                from: mean + amp,
                to: mean - amp,
            }
        })
        .collect();
    let mut g = c.benchmark_group("damage_per_cycle_wide");
    g.throughput(Throughput::Elements(wide.len() as u64));
    for (name, life) in [
        ("swt_neuber", LifeModel::Swt),
        ("morrow_neuber", LifeModel::Morrow),
    ] {
        let sl = StrainLife::new(&Material::sae5160(), life, LocalModel::Neuber).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| black_box(&wide).iter().map(|c| sl.damage(c)).sum::<f64>())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
