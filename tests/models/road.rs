//! Synthetic road: ISO 8608 PSD level of the generated profile (Welch, converted to spatial
//! frequency) against G_d(n) of the class; reproducibility; kurtosis and PSD of the presets.

use springride::road::{
    Iso8608Class, ModulationParams, RoadParams, RoadPreset, RoadProfile, SyntheticRoad,
};
use springride::stats::SignalStats;
use springride::welch::Welch;

fn profile_psd_ratio(params: &RoadParams, fs: f64, seconds: f64, seed: u64) -> Vec<(f64, f64)> {
    let mut prof = RoadProfile::new(params, fs, seed).unwrap();
    let mut w = Welch::new(fs, 1 << 14).unwrap();
    for _ in 0..(seconds * fs) as usize {
        w.push(prof.next_height_m());
    }
    let psd = w.psd();
    let v = params.speed_mps();
    // Log-spaced spatial bands 0.1–5 cycles/m; compare mean measured G_d(n) = v G_t(f) with
    // the ISO value including the generator's documented cut-off n_c: G_d(n0) n0²/(n² + n_c²).
    let nc = params.cutoff_cycles_per_m;
    let mut out = vec![];
    let edges: Vec<f64> = (0..=10)
        .map(|i| 0.1 * 50f64.powf(i as f64 / 10.0))
        .collect();
    for e in edges.windows(2) {
        let (mut meas, mut iso, mut cnt) = (0.0, 0.0, 0);
        for (f, p) in psd.freq_hz.iter().zip(&psd.density) {
            let n = f / v;
            if n >= e[0] && n < e[1] {
                meas += p * v;
                iso += params.iso8608_class.gd_m3(n) * n * n / (n * n + nc * nc);
                cnt += 1;
            }
        }
        assert!(cnt > 0);
        out.push((e[0], meas / iso));
    }
    out
}

#[test]
fn profile_psd_matches_iso8608_class_level() {
    for (class, kmh) in [(Iso8608Class::A, 30.0), (Iso8608Class::C, 70.0)] {
        let params = RoadParams {
            iso8608_class: class,
            speed_kmh: kmh,
            bumps: None,
            modulation: None,
            ..RoadParams::preset(RoadPreset::Rural)
        };
        for (n_lo, ratio) in profile_psd_ratio(&params, 1000.0, 1200.0, 5) {
            // Bands hold ≥ 40 bins × 145 segments: statistical scatter ~2 %; aliasing < 1 %.
            assert!(
                (ratio - 1.0).abs() < 0.08,
                "class {class:?} band from {n_lo}: ratio {ratio}"
            );
        }
    }
}

#[test]
fn modulated_profile_keeps_iso_level_on_average() {
    let params = RoadParams {
        iso8608_class: Iso8608Class::B,
        speed_kmh: 70.0,
        bumps: None,
        modulation: Some(ModulationParams {
            log_std: 0.27,
            correlation_length_m: 20.0,
        }),
        ..RoadParams::preset(RoadPreset::Rural)
    };
    let r = profile_psd_ratio(&params, 1000.0, 1200.0, 9);
    let mean = r.iter().map(|x| x.1).sum::<f64>() / r.len() as f64;
    assert!((mean - 1.0).abs() < 0.1, "{r:?}");
}

#[test]
fn iso_class_table_values() {
    let want = [
        16e-6, 64e-6, 256e-6, 1024e-6, 4096e-6, 16384e-6, 65536e-6, 262144e-6,
    ];
    for (i, c) in "ABCDEFGH".chars().enumerate() {
        let class = Iso8608Class::from_letter(c).unwrap();
        assert!((class.gd_n0_m3() - want[i]).abs() < 1e-15);
        assert!((class.gd_m3(0.2) - want[i] / 4.0).abs() < 1e-15);
    }
    assert_eq!(Iso8608Class::from_letter('x'), None);
}

#[test]
fn same_seed_same_bits_different_seed_differs() {
    for preset in [RoadPreset::Residential, RoadPreset::Rural] {
        let p = RoadParams::preset(preset);
        let a: Vec<u64> = SyntheticRoad::new(&p, 1000.0, 77)
            .unwrap()
            .take(50_000)
            .map(f64::to_bits)
            .collect();
        let b: Vec<u64> = SyntheticRoad::new(&p, 1000.0, 77)
            .unwrap()
            .take(50_000)
            .map(f64::to_bits)
            .collect();
        let c: Vec<u64> = SyntheticRoad::new(&p, 1000.0, 78)
            .unwrap()
            .take(50_000)
            .map(f64::to_bits)
            .collect();
        assert_eq!(a, b);
        let differ = a.iter().zip(&c).filter(|(x, y)| x != y).count();
        assert!(differ > 49_000, "{differ}");
    }
}

fn preset_stats(preset: RoadPreset, seed: u64) -> (f64, f64, Option<f64>) {
    let p = RoadParams::preset(preset);
    let mut road = SyntheticRoad::new(&p, 1000.0, seed).unwrap();
    let mut s = SignalStats::new();
    let mut w = Welch::new(1000.0, 8192).unwrap();
    for _ in 0..120_000 {
        let a = road.next_accel_mps2();
        s.push(a);
        w.push(a);
    }
    assert!((road.time_s() - 120.0).abs() < 1e-9);
    (
        s.kurtosis().unwrap(),
        s.rms().unwrap(),
        w.peak_frequency_hz(0.5),
    )
}

#[test]
fn residential_kurtosis_near_paper() {
    let mut ks = vec![];
    for seed in 1..=4 {
        let preset = RoadPreset::Residential;
        let (k, rms, pk) = preset_stats(preset, seed);
        assert!(rms > 0.05 && rms < 5.0, "rms {rms}");
        eprintln!("{preset:?} seed {seed}: kurtosis {k:.2} rms {rms:.2} m/s² peak {pk:?} Hz");
        ks.push(k);
    }
    let mean = ks.iter().sum::<f64>() / ks.len() as f64;
    assert!((8.5..11.0).contains(&mean), "residential kurtosis {ks:?}");
    assert!(ks.iter().all(|k| (6.0..14.0).contains(k)), "{ks:?}");
}

#[test]
fn rural_kurtosis_near_paper() {
    let mut ks = vec![];
    for seed in 1..=4 {
        let preset = RoadPreset::Rural;
        let (k, rms, pk) = preset_stats(preset, seed);
        assert!(rms > 0.1 && rms < 10.0, "rms {rms}");
        eprintln!("{preset:?} seed {seed}: kurtosis {k:.2} rms {rms:.2} m/s² peak {pk:?} Hz");
        ks.push(k);
    }
    let mean = ks.iter().sum::<f64>() / ks.len() as f64;
    assert!((3.6..4.4).contains(&mean), "rural kurtosis {ks:?}");
    assert!(ks.iter().all(|k| (3.3..4.8).contains(k)), "{ks:?}");
}

#[test]
fn invalid_parameters_name_the_field() {
    let mut p = RoadParams::preset(RoadPreset::Residential);
    p.speed_kmh = -5.0;
    assert!(p
        .validate()
        .unwrap_err()
        .to_string()
        .starts_with("speed_kmh"));
    let mut p = RoadParams::preset(RoadPreset::Residential);
    if let Some(b) = p.bumps.as_mut() {
        b.max_interval_s = 1.0;
    }
    assert!(p.validate().unwrap_err().to_string().starts_with("bumps."));
    let p = RoadParams::preset(RoadPreset::Rural);
    assert!(SyntheticRoad::new(&p, 50.0, 1)
        .unwrap_err()
        .to_string()
        .contains("sample_rate_hz"));
}
