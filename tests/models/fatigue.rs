//! Coil-spring fatigue chain: Wahl stress, chain damage vs. per-cycle closed lives,
//! calibration against the paper's Table 2 range, streaming behaviour.

use springride::fatigue::{
    wahl_factor, FatigueError, FatigueParams, RangeHistogram, SpringFatigue, StressMap,
};
use springride::rainflow::ResidueMode;
use springride::strain_life::{LifeModel, LocalModel, Material, StrainLife};

const PRELOAD_N: f64 = 350.0 * 9.81; // 3433.5 N

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// 1 Hz sinusoid at 1 kHz for `secs` s: peaks land exactly on samples (sin(π/2) = 1).
fn sinusoid(mean: f64, amp: f64, secs: usize) -> Vec<f64> {
    (0..secs * 1000)
        .map(|i| mean + amp * (2.0 * std::f64::consts::PI * i as f64 / 1000.0).sin())
        .collect()
}

fn run(p: &FatigueParams, xs: &[f64], mode: ResidueMode) -> springride::fatigue::FatigueSummary {
    let mut f = SpringFatigue::new(p).unwrap();
    for &x in xs {
        f.push(x);
    }
    f.finish(mode)
}

#[test]
fn wahl_stress_matches_hand_calculation() {
    // C = 96/12 = 8: K_w = 31/28 + 0.615/8 = 1.184018; τ(1 kN) = K_w·8·1000·96/(π·12³).
    assert!(rel(wahl_factor(8.0), 31.0 / 28.0 + 0.076875) < 1e-15);
    let map = StressMap::Wahl {
        wire_diameter_mm: 12.0,
        coil_diameter_mm: 96.0,
    };
    let tau = 1.184_017_857_142_857 * 768_000.0 / (std::f64::consts::PI * 1728.0);
    assert!((tau - 167.504).abs() < 1e-3, "τ = {tau}");
    assert!(rel(map.stress_mpa(1000.0), 3f64.sqrt() * tau) < 1e-12);
    assert!(rel(map.stress_mpa(-500.0), -0.5 * 3f64.sqrt() * tau) < 1e-12);
    let lin = StressMap::Linear {
        stress_per_newton_mpa: 0.25,
    };
    assert_eq!(lin.stress_mpa(4000.0), 1000.0);
}

#[test]
fn default_preload_stress_is_plausible() {
    // Default d = 12, D = 100: τ at preload ≈ 595 MPa, σ_eq ≈ 1031 MPa.
    let map = FatigueParams::default().stress_map;
    let s = map.stress_mpa(PRELOAD_N);
    assert!((s - 1031.0).abs() < 2.0, "σ_eq(preload) = {s}");
}

#[test]
fn invalid_parameters_name_the_field() {
    let bad = |map: StressMap| map.validate().unwrap_err();
    let e = bad(StressMap::Wahl {
        wire_diameter_mm: 0.0,
        coil_diameter_mm: 100.0,
    });
    assert!(matches!(
        e,
        FatigueError::InvalidStressMap {
            field: "wire_diameter_mm",
            ..
        }
    ));
    let e = bad(StressMap::Wahl {
        wire_diameter_mm: 12.0,
        coil_diameter_mm: 10.0,
    });
    assert!(e.to_string().contains("coil_diameter_mm"));
    let e = bad(StressMap::Linear {
        stress_per_newton_mpa: f64::NAN,
    });
    assert!(e.to_string().contains("stress_per_newton_mpa"));
    let p = FatigueParams {
        hysteresis_n: -1.0,
        ..FatigueParams::default()
    };
    assert!(matches!(
        SpringFatigue::new(&p),
        Err(FatigueError::InvalidHysteresis(_))
    ));
    let mut p = FatigueParams::default();
    p.material.youngs_modulus_mpa = -1.0;
    assert!(SpringFatigue::new(&p)
        .unwrap_err()
        .to_string()
        .contains("youngs_modulus_mpa"));
}

#[test]
fn sinusoid_damage_is_count_over_closed_form_life() {
    // 60 identical cycles: repeat-mode damage = 60 / N_f(k(P+A), k(P−A)).
    for (life, local) in [
        (LifeModel::Swt, LocalModel::Neuber),
        (LifeModel::Morrow, LocalModel::Neuber),
        (LifeModel::CoffinManson, LocalModel::Elastic),
        (LifeModel::Basquin, LocalModel::Neuber),
    ] {
        let p = FatigueParams {
            life_model: life,
            local_model: local,
            ..FatigueParams::default()
        };
        let amp = 1500.0;
        let xs = sinusoid(PRELOAD_N, amp, 60);
        let s = run(&p, &xs, ResidueMode::Repeat);
        let k = p.stress_map.stress_per_newton_mpa();
        let sl = StrainLife::new(&Material::sae5160(), life, local).unwrap();
        let n = sl.cycles_to_failure(k * (PRELOAD_N + amp), k * (PRELOAD_N - amp));
        assert_eq!(s.cycles, 60.0, "{life:?}");
        assert!(
            rel(s.damage, 60.0 / n) < 1e-9,
            "{life:?}: {} vs {}",
            s.damage,
            60.0 / n
        );
        assert!(rel(s.blocks_to_failure, n / 60.0) < 1e-9);
        // Histogram: all 60 cycles in the bin of range 2·A·k ≈ 900.5 MPa.
        let bin = (2.0 * amp * k / RangeHistogram::BIN_WIDTH_MPA) as usize;
        assert_eq!(s.range_histogram.counts[bin], 60.0);
        assert_eq!(s.range_histogram.total(), 60.0);
    }
}

#[test]
fn half_mode_counts_residue_as_half_cycles() {
    let p = FatigueParams::default();
    let xs = sinusoid(PRELOAD_N, 1000.0, 10);
    let mut f = SpringFatigue::new(&p).unwrap();
    for &x in &xs {
        f.push(x);
    }
    // Closed during push: 9 full cycles (min→max); residue start, max, min, end.
    assert_eq!(f.cycles(), 9.0);
    let closed = f.damage();
    let half = f.summary(ResidueMode::Half);
    assert_eq!(half.cycles, 9.0 + 1.5);
    let repeat = f.summary(ResidueMode::Repeat);
    assert_eq!(repeat.cycles, 10.0);
    assert!(half.damage > closed && repeat.damage > half.damage);
    // summary() is a snapshot: the counter goes on unchanged.
    assert_eq!(f.damage(), closed);
    assert_eq!(f.finish(ResidueMode::Repeat), repeat);
}

/// Low-pass Gaussian noise (2nd-order, ~2 Hz) around the preload, scaled to `std_n`,
/// deterministic (xorshift + Box–Muller written here).
fn road_force(secs: usize, std_n: f64, seed: u64) -> Vec<f64> {
    let mut state = seed;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let n = secs * 1000;
    let alpha = 1.0 - (-2.0 * std::f64::consts::PI * 2.0 / 1000.0).exp();
    let (mut y1, mut y2) = (0.0, 0.0);
    let mut raw = Vec::with_capacity(n);
    for _ in 0..n {
        let g = (-2.0 * uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * uniform()).cos();
        y1 += alpha * (g - y1);
        y2 += alpha * (y1 - y2);
        raw.push(y2);
    }
    let mean = raw.iter().sum::<f64>() / n as f64;
    let sd = (raw.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    raw.iter()
        .map(|v| PRELOAD_N + (v - mean) / sd * std_n)
        .collect()
}

#[test]
fn default_calibration_gives_table2_range() {
    // Paper Table 2: 4.9·10² … 8.3·10⁸ blocks for 60–120 s road blocks.
    let p = FatigueParams::default();
    let mut lives = Vec::new();
    for (std_n, secs) in [(300.0, 120), (500.0, 90), (700.0, 60)] {
        let s = run(&p, &road_force(secs, std_n, 7), ResidueMode::Repeat);
        assert!(s.cycles > 50.0);
        assert!(
            (1.0e2..=1.0e9).contains(&s.blocks_to_failure),
            "std {std_n} N: {:e} blocks",
            s.blocks_to_failure
        );
        eprintln!(
            "std {std_n} N, {secs} s: {} cycles, {:e} blocks",
            s.cycles, s.blocks_to_failure
        );
        lives.push(s.blocks_to_failure);
    }
    // Rougher road → shorter life, by orders of magnitude (SWT exponent 2b = −0.16).
    assert!(lives[0] > 10.0 * lives[1] && lives[1] > lives[2]);
}

#[test]
fn hysteresis_gate_in_newtons() {
    // Preload with ±5 N, 50 Hz ripple: inside the 20 N default gate → nothing counted.
    let xs = sinusoid(PRELOAD_N, 5.0, 2)
        .iter()
        .enumerate()
        .map(|(i, _)| {
            PRELOAD_N + 5.0 * (2.0 * std::f64::consts::PI * 50.0 * i as f64 / 1000.0).sin()
        })
        .collect::<Vec<_>>();
    let gated = run(&FatigueParams::default(), &xs, ResidueMode::Half);
    assert_eq!(gated.cycles, 0.0);
    assert_eq!(gated.damage, 0.0);
    assert_eq!(gated.blocks_to_failure, f64::INFINITY);
    let p0 = FatigueParams {
        hysteresis_n: 0.0,
        ..FatigueParams::default()
    };
    let ungated = run(&p0, &xs, ResidueMode::Half);
    assert!(ungated.cycles > 90.0);
    assert!(ungated.damage > 0.0);
}

#[test]
fn non_finite_forces_are_skipped() {
    let mut xs = sinusoid(PRELOAD_N, 1000.0, 5);
    let clean = run(&FatigueParams::default(), &xs, ResidueMode::Repeat);
    xs.insert(1234, f64::NAN);
    xs.insert(3000, f64::NEG_INFINITY);
    let mut f = SpringFatigue::new(&FatigueParams::default()).unwrap();
    for &x in &xs {
        f.push(x);
    }
    assert_eq!(f.rainflow().rejected_samples(), 2);
    assert_eq!(f.finish(ResidueMode::Repeat), clean);
}

#[test]
fn params_serde_roundtrip() {
    let p = FatigueParams::default();
    let json = serde_json::to_string(&p).unwrap();
    assert!(json.contains("\"kind\":\"wahl\""), "{json}");
    assert!(json.contains("\"life_model\":\"swt\""), "{json}");
    let back: FatigueParams = serde_json::from_str(&json).unwrap();
    assert_eq!(back, p);
    let t = toml::to_string(&FatigueParams {
        stress_map: StressMap::Linear {
            stress_per_newton_mpa: 0.3,
        },
        life_model: LifeModel::CoffinManson,
        ..p
    })
    .unwrap();
    assert!(t.contains("coffin-manson"), "{t}");
    let back: FatigueParams = toml::from_str(&t).unwrap();
    assert_eq!(
        back.stress_map,
        StressMap::Linear {
            stress_per_newton_mpa: 0.3
        }
    );
}
