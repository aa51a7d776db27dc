//! SignalStats against a two-pass brute-force computation written here, and the known
//! kurtosis of Gaussian (3) and uniform (9/5) distributions; Welch against Parseval, the
//! white-noise level σ²/(fs/2), a sine's bin and power, and a brute-force DFT Welch.

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use springride::stats::SignalStats;
use springride::welch::Welch;

struct Brute {
    mean: f64,
    rms: f64,
    std: f64,
    skew: f64,
    kurt: f64,
    min: f64,
    max: f64,
    peak: f64,
}

fn brute(xs: &[f64]) -> Brute {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let m = |p: i32| xs.iter().map(|x| (x - mean).powi(p)).sum::<f64>() / n;
    let (m2, m3, m4) = (m(2), m(3), m(4));
    Brute {
        mean,
        rms: (xs.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        std: m2.sqrt(),
        skew: m3 / m2.powf(1.5),
        kurt: m4 / (m2 * m2),
        min: xs.iter().cloned().fold(f64::INFINITY, f64::min),
        max: xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        peak: xs.iter().map(|x| x.abs()).fold(0.0, f64::max),
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

fn random_signal(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Skewed, heavy-tailed, non-zero mean: exponential-ish spikes on an offset Gaussian.
    (0..n)
        .map(|_| {
            let g: f64 = rng.sample(StandardNormal);
            let u: f64 = rng.random();
            5.0 + 0.3 * g + if u < 0.01 { 8.0 * u * 100.0 } else { 0.0 }
        })
        .collect()
}

#[test]
fn streaming_stats_match_two_pass_brute_force() {
    for seed in 0..4 {
        let xs = random_signal(seed, 50_000);
        let s = SignalStats::from_slice(&xs);
        let b = brute(&xs);
        assert_eq!(s.count(), 50_000);
        assert!(close(s.mean().unwrap(), b.mean, 1e-9));
        assert!(close(s.rms().unwrap(), b.rms, 1e-9));
        assert!(close(s.std().unwrap(), b.std, 1e-9));
        assert!(close(s.skewness().unwrap(), b.skew, 1e-9));
        assert!(
            close(s.kurtosis().unwrap(), b.kurt, 1e-9),
            "{} {}",
            s.kurtosis().unwrap(),
            b.kurt
        );
        assert_eq!(s.min().unwrap(), b.min);
        assert_eq!(s.max().unwrap(), b.max);
        assert_eq!(s.peak_abs().unwrap(), b.peak);
        assert!(close(s.crest_factor().unwrap(), b.peak / b.rms, 1e-9));
        // Paper Eq. 5 (divide by rms⁴) differs from the standard kurtosis for non-zero mean.
        let eq5 = b.kurt * b.std.powi(4) / b.rms.powi(4);
        assert!((s.kurtosis().unwrap() - eq5).abs() > 0.1);
    }
}

#[test]
fn merge_equals_single_pass() {
    let xs = random_signal(7, 30_001);
    let whole = SignalStats::from_slice(&xs);
    for split in [1, 17, 15_000, 30_000] {
        let mut a = SignalStats::from_slice(&xs[..split]);
        let b = SignalStats::from_slice(&xs[split..]);
        a.merge(&b);
        assert_eq!(a.count(), whole.count());
        for (x, y) in [
            (a.mean(), whole.mean()),
            (a.rms(), whole.rms()),
            (a.std(), whole.std()),
            (a.skewness(), whole.skewness()),
            (a.kurtosis(), whole.kurtosis()),
            (a.crest_factor(), whole.crest_factor()),
        ] {
            assert!(
                close(x.unwrap(), y.unwrap(), 1e-9),
                "split {split}: {x:?} {y:?}"
            );
        }
    }
    let mut empty = SignalStats::new();
    empty.merge(&whole);
    assert_eq!(empty, whole);
}

#[test]
fn kurtosis_of_gaussian_and_uniform() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut g = SignalStats::new();
    let mut u = SignalStats::new();
    for _ in 0..2_000_000 {
        g.push(rng.sample::<f64, _>(StandardNormal) * 2.0 + 1.0);
        u.push(rng.random_range(-3.0..3.0));
    }
    // Standard errors: sqrt(24/n) ≈ 0.0035 (Gaussian), far smaller for uniform.
    assert!(
        (g.kurtosis().unwrap() - 3.0).abs() < 0.02,
        "{:?}",
        g.kurtosis()
    );
    assert!(
        (u.kurtosis().unwrap() - 1.8).abs() < 0.005,
        "{:?}",
        u.kurtosis()
    );
}

#[test]
fn malformed_values_are_counted_and_skipped_and_empty_is_none() {
    let mut s = SignalStats::new();
    assert_eq!(s.mean(), None);
    assert_eq!(s.kurtosis(), None);
    assert!(s.summary().rms.is_nan());
    for x in [1.0, f64::NAN, 2.0, f64::INFINITY, 3.0] {
        s.push(x);
    }
    assert_eq!(s.count(), 3);
    assert_eq!(s.rejected(), 2);
    assert_eq!(s.mean(), Some(2.0));
    let c = SignalStats::from_slice(&[4.0; 10]);
    assert_eq!(c.kurtosis(), None, "zero variance");
    assert_eq!(c.crest_factor(), Some(1.0));
}

#[test]
fn welch_parseval_and_white_noise_level() {
    let fs = 1000.0;
    let sigma = 1.7;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut w = Welch::new(fs, 1024).unwrap();
    let mut s = SignalStats::new();
    for _ in 0..1_000_000 {
        let x = sigma * rng.sample::<f64, _>(StandardNormal);
        w.push(x);
        s.push(x);
    }
    let psd = w.psd();
    assert_eq!(psd.freq_hz.len(), 513);
    assert_eq!(psd.segments, (1_000_000 - 1024) / 512 + 1);
    let total = psd.band_power(0.0, fs / 2.0);
    assert!(
        (total / s.variance().unwrap() - 1.0).abs() < 0.01,
        "{total}"
    );
    // White-noise level σ²/(fs/2), averaged over interior bins.
    let interior = &psd.density[5..508];
    let level = interior.iter().sum::<f64>() / interior.len() as f64;
    assert!(
        (level / (sigma * sigma / (fs / 2.0)) - 1.0).abs() < 0.01,
        "{level}"
    );
}

#[test]
fn welch_sine_peak_bin_and_power() {
    let fs = 2000.0;
    let n = 2048;
    let f0 = 50.0 * fs / n as f64; // on bin 50
    let amp = 3.0;
    let mut w = Welch::new(fs, n).unwrap();
    assert_eq!(w.peak_frequency_hz(0.0), None);
    for i in 0..200_000 {
        w.push(0.5 + amp * (2.0 * PI * f0 * i as f64 / fs).sin());
    }
    let psd = w.psd();
    assert_eq!(w.peak_frequency_hz(1.0), Some(f0));
    assert!((psd.df_hz() - fs / n as f64).abs() < 1e-12);
    let p = psd.band_power(f0 - 3.0 * psd.df_hz(), f0 + 3.0 * psd.df_hz());
    assert!((p / (amp * amp / 2.0) - 1.0).abs() < 1e-6, "{p}");
    // Constant detrend removes the 0.5 offset: the DC bin holds (almost) nothing.
    assert!(psd.density[0] < 1e-12 * psd.density[50]);
    // Off-bin sine: the Hann main lobe keeps the integrated power within 1 %.
    let f1 = 50.37 * fs / n as f64;
    let mut w = Welch::new(fs, n).unwrap();
    for i in 0..200_000 {
        w.push(amp * (2.0 * PI * f1 * i as f64 / fs).sin());
    }
    let psd = w.psd();
    let p = psd.band_power(f1 - 4.0 * psd.df_hz(), f1 + 4.0 * psd.df_hz());
    assert!((p / (amp * amp / 2.0) - 1.0).abs() < 0.01, "{p}");
}

/// Brute-force Welch: O(N²) DFT per segment, scipy's definition.
fn brute_welch(x: &[f64], fs: f64, n: usize) -> Vec<f64> {
    let step = n - n / 2;
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
        .collect();
    let s2: f64 = w.iter().map(|v| v * v).sum();
    let nb = n / 2 + 1;
    let mut acc = vec![0.0; nb];
    let mut segs = 0;
    let mut start = 0;
    while start + n <= x.len() {
        let seg = &x[start..start + n];
        let mean = seg.iter().sum::<f64>() / n as f64;
        for (k, a) in acc.iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            for (j, v) in seg.iter().enumerate() {
                let ph = -2.0 * PI * (k * j) as f64 / n as f64;
                re += (v - mean) * w[j] * ph.cos();
                im += (v - mean) * w[j] * ph.sin();
            }
            *a += re * re + im * im;
        }
        segs += 1;
        start += step;
    }
    acc.iter()
        .enumerate()
        .map(|(k, a)| {
            let c = if k == 0 || (n % 2 == 0 && k == nb - 1) {
                1.0
            } else {
                2.0
            };
            c * a / (fs * s2 * segs as f64)
        })
        .collect()
}

#[test]
fn welch_matches_brute_force_dft_even_and_odd_lengths() {
    let x = random_signal(11, 3000);
    for n in [64, 101] {
        let mut w = Welch::new(500.0, n).unwrap();
        for &v in &x {
            w.push(v);
        }
        let got = w.psd();
        let want = brute_welch(&x, 500.0, n);
        assert_eq!(got.density.len(), want.len());
        for (g, r) in got.density.iter().zip(&want) {
            assert!((g - r).abs() <= 1e-9 * r.abs() + 1e-15, "n={n}: {g} vs {r}");
        }
    }
    assert!(Welch::new(0.0, 64).is_err());
    assert!(Welch::new(100.0, 2).is_err());
}
