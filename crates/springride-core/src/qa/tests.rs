use super::*;
use crate::road::{RoadParams, RoadPreset, SyntheticRoad};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FS: f64 = 1000.0;

fn road(preset: RoadPreset, seed: u64, n: usize) -> Vec<f64> {
    let mut r = SyntheticRoad::new(&RoadParams::preset(preset), FS, seed).unwrap();
    (0..n).map(|_| r.next_accel_mps2()).collect()
}

fn detect(cfg: &QaConfig, x: &[f64]) -> QaChecks {
    let mut d = QaDetector::new(cfg, 500.0);
    for (i, &v) in x.iter().enumerate() {
        d.push(v, i as f64 / FS);
    }
    d.finish()
}

fn at(i: usize) -> f64 {
    i as f64 / FS
}

/// The exact median by sorting (the reference of the streaming scale).
fn median_sorted(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// `1.4826 · median |d|` by sorting.
fn mad_sorted(v: &[f64]) -> f64 {
    let dev: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    MAD_TO_SIGMA * median_sorted(&dev)
}

#[test]
fn the_robust_scale_is_the_sorted_mad() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for n in [1usize, 2, 3, 16, 17, 1000, 1024] {
        for _ in 0..20 {
            let v: Vec<f64> = (0..n)
                .map(|_| rng.random_range(-5.0..5.0) * rng.random_range(0.0f64..3.0).exp())
                .collect();
            let mut abs: Vec<f64> = v.iter().map(|x| x.abs()).collect();
            assert_eq!(robust_scale(&mut abs), mad_sorted(&v), "n {n}");
        }
    }
}

/// The block scale with the last block's median as a guess (near, far, zero, none) is the
/// sorted MAD, for odd and even blocks.
#[test]
fn the_block_scale_with_a_guess_is_the_sorted_mad() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut scratch = Vec::new();
    for n in [16usize, 17, 1023, 1024] {
        for _ in 0..20 {
            let v: Vec<f64> = (0..n)
                .map(|_| rng.random_range(-5.0..5.0) * rng.random_range(0.0f64..3.0).exp())
                .collect();
            let want = mad_sorted(&v);
            let m = median_sorted(&v.iter().map(|x| x.abs()).collect::<Vec<_>>());
            for g in [
                None,
                Some(m),
                Some(1.05 * m),
                Some(0.9 * m),
                Some(3.0 * m),
                Some(0.0),
            ] {
                let bits: Vec<u64> = v.iter().map(|x| x.abs().to_bits()).collect();
                let mut guess = g.map(f64::to_bits);
                let got = robust_scale_bits(&bits, &mut guess, &mut scratch);
                assert_eq!(got, want, "n {n} guess {g:?}");
                assert_eq!(guess, Some(m.to_bits()));
            }
        }
    }
}

/// The histogram select's two middle values are the sorted ones, for any centre (at the
/// median, far below or above it, zero, the largest float) and values spread over many
/// binades (beyond the histogram's span both sides), with ties (quantised differences, a
/// constant block, zeros) and for the shortest lengths.
#[test]
fn the_histogram_select_finds_the_sorted_middle_values() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scratch = Vec::new();
    let spread = |rng: &mut ChaCha8Rng| {
        rng.random_range(0.0..1.0) * rng.random_range(-300.0f64..300.0).exp2()
    };
    for n in [1usize, 2, 3, 4, 5, 16, 17, 1023, 1024] {
        for case in 0..6 {
            let v: Vec<f64> = (0..n)
                .map(|_| match case {
                    0 => rng.random_range(0.0..5.0) * rng.random_range(0.0f64..3.0).exp(),
                    1 => spread(&mut rng),
                    // Multiples of an LSB: many ties, zeros among them.
                    2 => 0.0048 * rng.random_range(0..12) as f64,
                    3 => 0.25,
                    4 => 0.0,
                    _ => {
                        if rng.random_range(0..2) == 0 {
                            1e-200
                        } else {
                            1e200
                        }
                    }
                })
                .collect();
            let bits: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
            let mut sorted = bits.clone();
            sorted.sort_unstable();
            let mid = n / 2;
            let want = (mid.checked_sub(1).map(|i| sorted[i]), sorted[mid]);
            for centre in [
                sorted[mid],
                sorted[0],
                sorted[n - 1],
                0,
                1,
                1e-3f64.to_bits(),
                1e3f64.to_bits(),
                f64::MAX.to_bits(),
            ] {
                let got = middle_pair(&bits, mid, centre, &mut scratch);
                assert_eq!(got, want, "n {n} case {case} centre {centre:#x}");
            }
        }
    }
}

/// Spikes on random data against a brute-force detector written from the definition: sample
/// `i` is judged with the scale of block `max(⌊i/B⌋ − 1, 0)` of the differences.
#[test]
fn spikes_match_a_brute_force_reference_on_random_data() {
    let cfg = QaConfig {
        spike_block_samples: 64,
        spike_k: 4.0,
        spike_min_scale_mps2: 0.0,
        ..QaConfig::default()
    };
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x: Vec<f64> = (0..5000).map(|_| rng.random_range(-1.0..1.0)).collect();
        for _ in 0..40 {
            let i = rng.random_range(1..x.len() - 1);
            x[i] += if rng.random_bool(0.5) { 9.0 } else { -9.0 };
        }
        let b = cfg.spike_block_samples;
        let d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let scales: Vec<f64> = d.chunks_exact(b).map(mad_sorted).collect();
        let mut expected = Vec::new();
        for i in 1..x.len() - 1 {
            let blk = (i / b).saturating_sub(1);
            let Some(&s) = scales.get(blk) else { continue };
            let thr = cfg.spike_k * s;
            let (a, c) = (d[i - 1], d[i]);
            let before = if i >= 2 { d[i - 2] } else { 0.0 };
            if a.abs() > thr
                && c.abs() > thr
                && (a > 0.0) != (c > 0.0)
                && a.abs() > 3.0 * before.abs()
            {
                expected.push(at(i));
            }
        }
        let got = detect(&cfg, &x).spikes;
        assert!(!expected.is_empty());
        assert_eq!(got.check.times_s, expected, "seed {seed}");
        let min = scales.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(got.scale_min_mps2, Some(min));
    }
}

fn quiet(c: &QaChecks) -> bool {
    c.spikes.check.count == 0
        && c.flat.check.count == 0
        && c.clipped.runs.check.count == 0
        && c.offset.check.count == 0
        && c.drift.check.count == 0
        && c.noise.check.count == 0
}

#[test]
fn a_clean_synthetic_road_flags_nothing() {
    let cfg = QaConfig::default();
    for preset in [RoadPreset::Residential, RoadPreset::Rural] {
        for seed in [1, 2, 3, 7, 9] {
            let c = detect(&cfg, &road(preset, seed, 60_000));
            assert!(quiet(&c), "{preset:?} seed {seed}: {c:#?}");
        }
    }
}

#[test]
fn every_injected_fault_is_found_at_its_sample() {
    let cfg = QaConfig::default();
    for (k, seed) in [4u64, 5, 6].into_iter().enumerate() {
        let preset = if k % 2 == 0 {
            RoadPreset::Rural
        } else {
            RoadPreset::Residential
        };
        let mut x = road(preset, seed, 60_000);
        // Spikes (one in the first block, judged when it completes), 40 m/s² from both sides.
        let spikes = [300usize, 5_000, 12_345, 40_001];
        for &i in &spikes {
            x[i] = 0.5 * (x[i - 1] + x[i + 1]) + if i % 2 == 0 { 40.0 } else { -40.0 };
        }
        // A stuck sensor: 200 samples at one value.
        let stuck = 20_000..20_200;
        let v = x[stuck.start];
        x[stuck.clone()].fill(v);
        // Clipping at the 156.9 m/s² full scale: 5 samples, then 3.
        let clip_cfg = QaConfig {
            full_scale_mps2: Some(156.9),
            ..cfg.clone()
        };
        x[30_000..30_005].fill(156.9);
        x[33_000..33_003].fill(-156.9);
        let c = detect(&clip_cfg, &x);
        let times = |v: &[usize]| v.iter().map(|&i| at(i)).collect::<Vec<_>>();
        assert_eq!(c.spikes.check.times_s, times(&spikes), "seed {seed}");
        assert_eq!(c.flat.check.times_s, times(&[stuck.start]));
        assert_eq!(c.flat.samples, 200);
        assert_eq!(c.clipped.runs.check.times_s, times(&[30_000, 33_000]));
        assert_eq!(c.clipped.runs.samples, 8);
        assert_eq!(c.offset.check.count, 0);
        assert_eq!(c.drift.check.count, 0);
        assert_eq!(c.flagged_samples(), 4 + 200 + 8);
        // An offset of 1 m/s², then a drift of 1 m/s² per minute, on the clean road.
        let clean = road(preset, seed, 60_000);
        let off: Vec<f64> = clean.iter().map(|v| v + 1.0).collect();
        let c = detect(&cfg, &off);
        assert_eq!(c.offset.check.times_s, [0.0]);
        assert!(
            (c.offset.mean_mps2 - 1.0).abs() < 0.05,
            "{}",
            c.offset.mean_mps2
        );
        assert_eq!(c.drift.check.count, 0);
        let drift: Vec<f64> = clean
            .iter()
            .enumerate()
            .map(|(i, v)| v + (at(i) - 30.0) / 60.0)
            .collect();
        let c = detect(&cfg, &drift);
        assert_eq!(c.drift.check.times_s, [0.0]);
        assert!(
            (c.drift.slope_mps2_per_min - 1.0).abs() < 0.1,
            "{}",
            c.drift.slope_mps2_per_min
        );
        assert_eq!(c.offset.check.count, 0);
        assert_eq!(c.spikes.check.count, 0);
    }
}

#[test]
fn the_noise_floor_flags_a_dead_and_a_noisy_channel() {
    let cfg = QaConfig::default();
    // Quantised to 1 m/s² steps only rarely changing: the quietest block's scale is 0.
    let dead: Vec<f64> = (0..10_000).map(|i| ((i / 37) % 3) as f64).collect();
    let c = detect(&cfg, &dead);
    assert_eq!(c.noise.check.count, 1);
    assert_eq!(c.noise.rms_mps2, Some(0.0));
    // 20 m/s² white noise on the road.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noisy: Vec<f64> = road(RoadPreset::Rural, 1, 10_000)
        .iter()
        .map(|v| v + rng.random_range(-20.0..20.0) * 1.7)
        .collect();
    let c = detect(&cfg, &noisy);
    assert_eq!(c.noise.check.count, 1, "{:?}", c.noise);
    assert!(c.noise.rms_mps2.unwrap() > cfg.noise_max_mps2);
}

#[test]
fn config_errors_name_the_field() {
    let bad = |f: fn(&mut QaConfig)| {
        let mut c = QaConfig::default();
        f(&mut c);
        c.validate().unwrap_err().field
    };
    assert_eq!(bad(|c| c.spike_k = 0.0), "spike_k");
    assert_eq!(bad(|c| c.spike_block_samples = 3), "spike_block_samples");
    assert_eq!(bad(|c| c.flat_min_samples = 1), "flat_min_samples");
    assert_eq!(bad(|c| c.full_scale_mps2 = Some(-1.0)), "full_scale_mps2");
    assert_eq!(bad(|c| c.noise_min_mps2 = 10.0), "noise_min_mps2");
    assert_eq!(bad(|c| c.max_flagged_share = 1.5), "max_flagged_share");
    assert!(QaConfig::default().validate().is_ok());
}

/// Push `x` through a detector and a cleaner; the samples let out and the replaced count.
fn clean(cfg: &QaConfig, x: &[f64]) -> (Vec<f64>, u64, QaChecks) {
    let mut d = QaDetector::new(cfg, 500.0);
    let mut c = QaCleaner::new(cfg.max_interp_samples);
    let mut out = Vec::new();
    let mut times = Vec::new();
    for (i, &v) in x.iter().enumerate() {
        let f = d.push(v, at(i));
        c.push(v, at(i), f, d.pending_from(), |y, t| {
            out.push(y);
            times.push(t);
        });
    }
    c.flush(|y, t| {
        out.push(y);
        times.push(t);
    });
    let expected_t: Vec<f64> = (0..x.len()).map(at).collect();
    assert_eq!(times, expected_t, "every sample once, in order");
    (out, c.replaced(), d.finish())
}

#[test]
fn exclude_interpolates_spikes_and_short_runs_only() {
    let cfg = QaConfig {
        max_interp_samples: 8,
        flat_min_samples: 4,
        ..QaConfig::default()
    };
    let x0 = road(RoadPreset::Rural, 11, 20_000);
    let mut x = x0.clone();
    let spikes = [2_000usize, 7_777, 15_000];
    for &i in &spikes {
        x[i] += 60.0;
    }
    // A flat run of 6 (interpolated) and one of 30 (only flagged).
    let (v1, v2) = (x[9_000], x[12_000]);
    x[9_000..9_006].fill(v1);
    x[12_000..12_030].fill(v2);
    let (y, replaced, checks) = clean(&cfg, &x);
    assert_eq!(checks.spikes.check.count, 3);
    assert_eq!(checks.flat.samples, 36);
    assert_eq!(replaced, 3 + 6);
    let lerp =
        |i: usize, l: usize, r: usize| x[l] + (x[r] - x[l]) * ((i - l) as f64 / (r - l) as f64);
    for (i, (&a, &b)) in y.iter().zip(&x).enumerate() {
        let want = if spikes.contains(&i) {
            lerp(i, i - 1, i + 1)
        } else if (9_000..9_006).contains(&i) {
            lerp(i, 8_999, 9_006)
        } else {
            b
        };
        assert_eq!(a, want, "sample {i}");
    }
    // A spike in the first block is found late: flagged, let out as it is.
    let mut x = x0.clone();
    x[100] += 60.0;
    let (y, replaced, checks) = clean(&cfg, &x);
    assert_eq!(checks.spikes.check.times_s, [at(100)]);
    assert_eq!(replaced, 0);
    assert_eq!(y, x);
}

#[test]
fn push_run_is_push_of_each_sample() {
    // Spikes (one in the first block), a stuck run, clipping and a flat start, cut into runs
    // of random lengths (1 to a few blocks): the same checks, sums and state as one `push`
    // per sample.
    let cfg = QaConfig {
        full_scale_mps2: Some(156.9),
        ..QaConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for seed in [7u64, 8] {
        let mut x = road(RoadPreset::Rural, seed, 40_000);
        for &i in &[300usize, 5_000, 12_345, 30_001] {
            x[i] = 0.5 * (x[i - 1] + x[i + 1]) + 40.0;
        }
        let v = x[20_000];
        x[20_000..20_150].fill(v);
        x[25_000..25_005].fill(156.9);
        x[26_000..26_002].fill(-156.9);
        let first = x[0];
        x[..5].fill(first);
        let t: Vec<f64> = (0..x.len()).map(at).collect();
        let mut one = QaDetector::new(&cfg, 500.0);
        for (&v, &t) in x.iter().zip(&t) {
            one.push(v, t);
        }
        let mut runs = QaDetector::new(&cfg, 500.0);
        let mut i = 0;
        while i < x.len() {
            let n = rng.random_range(1..3_000).min(x.len() - i);
            runs.push_run(&x[i..i + n], &t[i..i + n]);
            i += n;
            assert_eq!(runs.samples(), i as u64);
        }
        assert_eq!(format!("{one:?}"), format!("{runs:?}"), "seed {seed}");
        let (a, b) = (one.finish(), runs.finish());
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        assert!(a.spikes.check.count >= 3 && a.flat.samples >= 150 && a.clipped.runs.samples >= 5);
    }
}
