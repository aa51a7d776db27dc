//! ISO 2631-1:1997 weighting filters, ride measures and band method against independent
//! references: the standard's Table 3 (typed out below), closed forms for sines, brute-force
//! sums over the filtered signal.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use springride::iso2631::{
    band_weight, BandEvaluator, Comfort, RideEvaluator, RunningIntegration, Weighting,
    WeightingFilter,
};
use std::f64::consts::{PI, SQRT_2};

/// Nominal one-third-octave centres 0.1 … 80 Hz.
const NOMINAL: [f64; 30] = [
    0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0,
    5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0,
];
/// ISO 2631-1:1997 Table 3, Wk × 1000, 0.1 … 80 Hz.
const WK: [f64; 30] = [
    31.2, 48.6, 79.0, 121.0, 182.0, 263.0, 352.0, 418.0, 459.0, 477.0, 482.0, 484.0, 494.0, 531.0,
    631.0, 804.0, 967.0, 1039.0, 1054.0, 1036.0, 988.0, 902.0, 768.0, 636.0, 513.0, 405.0, 314.0,
    246.0, 186.0, 132.0,
];
/// Table 3, Wd × 1000, 0.1 … 80 Hz.
const WD: [f64; 30] = [
    62.4, 97.3, 158.0, 243.0, 365.0, 530.0, 713.0, 853.0, 944.0, 992.0, 1011.0, 1008.0, 968.0,
    890.0, 776.0, 642.0, 512.0, 409.0, 323.0, 253.0, 202.0, 161.0, 125.0, 100.0, 80.0, 63.2, 49.4,
    38.8, 29.5, 21.1,
];
/// Table 3, Wf × 1000, 0.02 … 4 Hz.
const WF_NOMINAL: [f64; 24] = [
    0.02, 0.025, 0.0315, 0.04, 0.05, 0.063, 0.08, 0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5,
    0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0,
];
const WF: [f64; 24] = [
    24.2, 37.7, 59.7, 97.1, 157.0, 267.0, 461.0, 695.0, 895.0, 1006.0, 992.0, 854.0, 619.0, 384.0,
    224.0, 116.0, 53.0, 23.5, 9.98, 3.77, 1.55, 0.64, 0.25, 0.097,
];

fn table(w: Weighting) -> Vec<(f64, f64)> {
    match w {
        Weighting::Wk => NOMINAL
            .iter()
            .copied()
            .zip(WK.iter().map(|v| v / 1e3))
            .collect(),
        Weighting::Wd => NOMINAL
            .iter()
            .copied()
            .zip(WD.iter().map(|v| v / 1e3))
            .collect(),
        Weighting::Wf => WF_NOMINAL
            .iter()
            .copied()
            .zip(WF.iter().map(|v| v / 1e3))
            .collect(),
        _ => unreachable!(),
    }
}

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

#[test]
fn analog_annex_a_formula_reproduces_table_3() {
    // The tables are the Annex A formulas at the nominal centres, rounded to 3 digits (≤ 0.5 %).
    for w in [Weighting::Wk, Weighting::Wd, Weighting::Wf] {
        for (f, t) in table(w) {
            let a = w.analog_magnitude(f);
            let rel = (a / t - 1.0).abs();
            let tol = if t < 0.001 { 0.03 } else { 0.0051 };
            assert!(rel < tol, "{w:?} {f} Hz: analog {a} vs table {t} ({rel})");
        }
    }
}

#[test]
fn band_weight_returns_table_3() {
    for w in [Weighting::Wk, Weighting::Wd, Weighting::Wf] {
        for (f, t) in table(w) {
            assert_eq!(band_weight(w, f), Some(t), "{w:?} {f}");
            // Exact base-10 centres resolve to the same row.
            let exact = 10f64.powf((10.0 * f.log10()).round() / 10.0);
            assert_eq!(band_weight(w, exact), Some(t), "{w:?} exact {exact}");
        }
    }
    assert_eq!(band_weight(Weighting::Wk, 0.05), None);
    assert_eq!(band_weight(Weighting::Wk, 0.7), None); // between bands
    assert_eq!(band_weight(Weighting::Wf, 5.0), None);
    assert_eq!(band_weight(Weighting::Wk, f64::NAN), None);
}

/// Digital |H| at every nominal centre within ±0.5 dB of Table 3, bands up to `f_max`.
fn check_digital(w: Weighting, fs: f64, f_max: f64) -> f64 {
    let filter = WeightingFilter::new(w, fs).unwrap();
    let mut worst = 0.0f64;
    for (f, t) in table(w) {
        if f > f_max || t < 0.001 {
            continue;
        }
        let err = db(filter.magnitude(f) / t);
        assert!(err.abs() <= 0.5, "{w:?} fs={fs} {f} Hz: {err:+.3} dB");
        worst = worst.max(err.abs());
    }
    worst
}

#[test]
fn digital_weighting_matches_table_3_at_1khz_5khz_10khz() {
    for fs in [1000.0, 5000.0, 10_000.0] {
        for w in [Weighting::Wk, Weighting::Wd, Weighting::Wf] {
            let worst = check_digital(w, fs, 80.0);
            // Well inside ±0.5 dB (measured worst 0.14 dB: Wd at 80 Hz, 1 kHz, bilinear warping).
            assert!(worst < 0.2, "{w:?} fs={fs}: worst {worst} dB");
        }
    }
}

#[test]
fn digital_weighting_matches_table_3_at_200hz_and_100hz() {
    // At low rates the bilinear transform compresses the 1/f asymptote of the transition
    // section: ±0.5 dB holds up to fs/8 (25 Hz at 200 Hz, 12.5 Hz at 100 Hz).
    for w in [Weighting::Wk, Weighting::Wd, Weighting::Wf] {
        check_digital(w, 200.0, 25.0);
        check_digital(w, 100.0, 12.5);
    }
}

#[test]
fn digital_tracks_analog_for_all_weightings() {
    for w in [
        Weighting::Wk,
        Weighting::Wd,
        Weighting::Wf,
        Weighting::Wc,
        Weighting::We,
        Weighting::Wj,
    ] {
        let filter = WeightingFilter::new(w, 1000.0).unwrap();
        for n in -10..=19 {
            let f = 10f64.powf(n as f64 / 10.0);
            if w.analog_magnitude(f) < 1e-3 {
                continue; // e.g. Wf above 2 Hz: −60 dB and below, irrelevant
            }
            let err = db(filter.magnitude(f) / w.analog_magnitude(f));
            assert!(err.abs() < 0.2, "{w:?} {f} Hz: {err} dB");
        }
    }
}

#[test]
fn rejects_bad_sample_rates() {
    for fs in [0.0, 50.0, 20_000.0, f64::NAN, -1000.0] {
        let e = WeightingFilter::new(Weighting::Wk, fs).unwrap_err();
        assert!(e.to_string().contains("sample_rate_hz"), "{e}");
        assert!(RideEvaluator::new(Weighting::Wk, fs).is_err());
        assert!(BandEvaluator::new(Weighting::Wk, fs).is_err());
    }
    assert!(
        RideEvaluator::with_running(Weighting::Wk, 1000.0, RunningIntegration::Linear, 0.0)
            .is_err()
    );
}

fn sine(a: f64, f: f64, fs: f64, i: usize) -> f64 {
    a * (2.0 * PI * f * i as f64 / fs).sin()
}

/// Evaluator fed `settle_s` of the sine, measures reset, then `t_s` more.
fn settled_sine(w: Weighting, a: f64, f: f64, fs: f64, settle_s: f64, t_s: f64) -> RideEvaluator {
    let mut ev = RideEvaluator::new(w, fs).unwrap();
    let n0 = (settle_s * fs) as usize;
    let n1 = (t_s * fs) as usize;
    for i in 0..n0 {
        ev.push(sine(a, f, fs, i));
    }
    ev.reset_measures();
    for i in n0..n0 + n1 {
        ev.push(sine(a, f, fs, i));
    }
    ev
}

#[test]
fn aw_of_sine_is_weight_times_rms() {
    for (w, fs) in [
        (Weighting::Wk, 1000.0),
        (Weighting::Wd, 5000.0),
        (Weighting::Wf, 200.0),
    ] {
        let freqs: &[f64] = if w == Weighting::Wf {
            &[0.1, 0.16, 0.4]
        } else {
            &[0.5, 2.0, 5.0, 8.0, 16.0, 40.0]
        };
        for &f in freqs {
            let a = 1.7;
            // Whole periods, long settle for the low-frequency band limits.
            let periods = (20.0 * f).ceil().max(4.0);
            let ev = settled_sine(w, a, f, fs, 30.0, periods / f);
            let expect = w.analog_magnitude(f) * a / SQRT_2;
            let s = ev.summary();
            let rel = (s.aw_mps2 / expect - 1.0).abs();
            assert!(
                rel < 0.005,
                "{w:?} {f} Hz fs={fs}: {} vs {expect}",
                s.aw_mps2
            );
        }
    }
}

#[test]
fn vdv_mtvv_crest_of_sine_match_closed_forms() {
    let (a, f, fs, t) = (1.2, 5.0, 1000.0, 30.0);
    let ev = settled_sine(Weighting::Wk, a, f, fs, 20.0, t);
    let s = ev.summary();
    let aw_amp = Weighting::Wk.analog_magnitude(f) * a;
    let vdv = (3.0 / 8.0 * aw_amp.powi(4) * t).powf(0.25);
    assert!(
        (s.vdv_mps175 / vdv - 1.0).abs() < 0.005,
        "{} vs {vdv}",
        s.vdv_mps175
    );
    assert!((s.mtvv_mps2 / (aw_amp / SQRT_2) - 1.0).abs() < 0.005);
    assert!(
        (s.crest_factor / SQRT_2 - 1.0).abs() < 0.005,
        "{}",
        s.crest_factor
    );
    assert!((s.peak_weighted_mps2 / aw_amp - 1.0).abs() < 0.005);
    assert!((s.duration_s - t).abs() < 1e-9);
    // Running r.m.s. of a steady sine (1 s = 5 whole periods) is its r.m.s.
    assert!((ev.running_rms_mps2() / s.aw_mps2 - 1.0).abs() < 0.005);
}

/// Brute force: weighted signal, then ∫y⁴, max over every 1 s window (zero before the start).
fn brute_force(w: Weighting, fs: f64, x: &[f64]) -> (f64, f64, f64, f64) {
    let mut filter = WeightingFilter::new(w, fs).unwrap();
    let y: Vec<f64> = x.iter().map(|&v| filter.push(v)).collect();
    let n = fs.round() as usize;
    let mut mtvv2 = 0.0f64;
    for end in 0..y.len() {
        let start = (end + 1).saturating_sub(n);
        let s: f64 = y[start..=end].iter().map(|v| v * v).sum();
        mtvv2 = mtvv2.max(s / n as f64);
    }
    let aw = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
    let vdv = (y.iter().map(|v| v.powi(4)).sum::<f64>() / fs).powf(0.25);
    let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (aw, vdv, mtvv2.sqrt(), peak)
}

#[test]
fn burst_mtvv_is_the_bursts_one_second_rms() {
    let fs = 1000.0;
    let f = 5.0;
    let a = 2.0;
    for burst_s in [0.5, 2.0] {
        // 3 s quiet, burst, 3 s quiet.
        let x: Vec<f64> = (0..(6.0 + burst_s) as usize * 1000 + 500)
            .map(|i| {
                let t = i as f64 / fs;
                if (3.0..3.0 + burst_s).contains(&t) {
                    sine(a, f, fs, i)
                } else {
                    0.0
                }
            })
            .collect();
        let mut ev = RideEvaluator::new(Weighting::Wk, fs).unwrap();
        x.iter().for_each(|&v| ev.push(v));
        let s = ev.finish();
        let (aw, vdv, mtvv, peak) = brute_force(Weighting::Wk, fs, &x);
        assert!((s.aw_mps2 / aw - 1.0).abs() < 1e-9);
        assert!((s.vdv_mps175 / vdv - 1.0).abs() < 1e-9);
        assert!(
            (s.mtvv_mps2 / mtvv - 1.0).abs() < 1e-9,
            "{} vs {mtvv}",
            s.mtvv_mps2
        );
        assert!((s.peak_weighted_mps2 / peak - 1.0).abs() < 1e-12);
        // Closed form: 1 s window holding min(burst, 1 s) of the weighted sine.
        let expect = Weighting::Wk.analog_magnitude(f) * a / SQRT_2 * burst_s.min(1.0).sqrt();
        assert!(
            // Onset/ring-out transients of the filter: within 5 % of the steady-state figure.
            (s.mtvv_mps2 / expect - 1.0).abs() < 0.05,
            "burst {burst_s}: {} vs {expect}",
            s.mtvv_mps2
        );
        // a_w over the whole record is well below the MTVV.
        assert!(s.aw_mps2 < s.mtvv_mps2);
    }
}

#[test]
fn running_window_does_not_drift_after_loud_then_quiet_signal() {
    let fs = 1000.0;
    // 10 s at 1e4 m/s², then 60 s at 1e-3 m/s² (the filter's ringing has died out by then):
    // a plain running sum would keep an offset of ~1e-6 (m/s²)² from the loud part.
    let x: Vec<f64> = (0..70_000)
        .map(|i| {
            if i < 10_000 {
                sine(1e4, 7.3, fs, i)
            } else {
                sine(1e-3, 7.3, fs, i)
            }
        })
        .collect();
    let mut ev = RideEvaluator::new(Weighting::Wk, fs).unwrap();
    x.iter().for_each(|&v| ev.push(v));
    let mut filter = WeightingFilter::new(Weighting::Wk, fs).unwrap();
    let y: Vec<f64> = x.iter().map(|&v| filter.push(v)).collect();
    let last: f64 = y[y.len() - 1000..].iter().map(|v| v * v).sum::<f64>() / 1000.0;
    let rel = (ev.running_rms_mps2() / last.sqrt() - 1.0).abs();
    assert!(
        rel < 1e-6,
        "running {} vs {}",
        ev.running_rms_mps2(),
        last.sqrt()
    );
}

#[test]
fn exponential_running_rms_converges_to_sine_rms() {
    let (fs, f, a) = (1000.0, 10.0, 1.0);
    let mut ev =
        RideEvaluator::with_running(Weighting::Wk, fs, RunningIntegration::Exponential, 1.0)
            .unwrap();
    (0..20_000).for_each(|i| ev.push(sine(a, f, fs, i)));
    let expect = Weighting::Wk.analog_magnitude(f) * a / SQRT_2;
    assert!((ev.running_rms_mps2() / expect - 1.0).abs() < 0.01);
    // Exponential response to a step in mean square: after τ it reaches 1 − e⁻¹ of it.
    let mut ev =
        RideEvaluator::with_running(Weighting::Wk, fs, RunningIntegration::Exponential, 1.0)
            .unwrap();
    (0..1000).for_each(|i| ev.push(sine(a, f, fs, i)));
    let ratio = ev.running_rms_mps2().powi(2) / expect.powi(2);
    assert!((ratio - (1.0 - (-1.0f64).exp())).abs() < 0.02, "{ratio}");
}

#[test]
fn non_finite_samples_are_counted_and_skipped() {
    let mut ev = RideEvaluator::new(Weighting::Wk, 1000.0).unwrap();
    let mut clean = RideEvaluator::new(Weighting::Wk, 1000.0).unwrap();
    let mut bands = BandEvaluator::new(Weighting::Wk, 1000.0).unwrap();
    for i in 0..3000 {
        let x = sine(1.0, 4.0, 1000.0, i);
        ev.push(x);
        clean.push(x);
        bands.push(x);
        if i % 500 == 0 {
            ev.push(f64::NAN);
            ev.push(f64::INFINITY);
            bands.push(f64::NAN);
        }
    }
    assert_eq!(ev.skipped(), 12);
    assert_eq!(bands.skipped(), 6);
    assert_eq!(ev.summary(), clean.summary());
    assert!(bands.summary().aw_mps2.is_finite());
}

#[test]
fn comfort_mapping_boundaries() {
    use Comfort::*;
    let cases = [
        (0.0, NotUncomfortable),
        (0.3149, NotUncomfortable),
        (0.315, ALittleUncomfortable),
        (0.4999, ALittleUncomfortable),
        (0.5, FairlyUncomfortable),
        (0.63, FairlyUncomfortable),
        (0.7999, FairlyUncomfortable),
        (0.8, Uncomfortable),
        (1.2499, Uncomfortable),
        (1.25, VeryUncomfortable),
        (1.9999, VeryUncomfortable),
        (2.0, ExtremelyUncomfortable),
        (50.0, ExtremelyUncomfortable),
        (f64::NAN, ExtremelyUncomfortable),
    ];
    for (aw, c) in cases {
        assert_eq!(Comfort::from_aw(aw), c, "{aw}");
    }
    assert_eq!(NotUncomfortable.label(), "not uncomfortable");
    assert_eq!(ALittleUncomfortable.label(), "a little uncomfortable");
    assert_eq!(ExtremelyUncomfortable.label(), "extremely uncomfortable");
    assert_eq!(
        serde_json::to_string(&ALittleUncomfortable).unwrap(),
        "\"a_little_uncomfortable\""
    );
    assert_eq!(serde_json::to_string(&Weighting::Wk).unwrap(), "\"wk\"");
    let s = RideEvaluator::new(Weighting::Wk, 1000.0).unwrap().summary();
    assert_eq!(s.comfort, NotUncomfortable);
    assert_eq!(s.crest_factor, 0.0);
}

/// White Gaussian noise, σ = 1 m/s².
fn white(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = Normal::new(0.0, 1.0).unwrap();
    (0..n).map(|_| d.sample(&mut rng)).collect()
}

/// Noise through a resonant low pass `y'' + 2ζω y' + ω² y = ω² u` (1.2 Hz, ζ = 0.3), a stand-in
/// for sprung-mass acceleration, by semi-implicit Euler at 1 kHz.
fn quarter_car_like(n: usize, seed: u64, fs: f64) -> Vec<f64> {
    let (w, z, dt) = (2.0 * PI * 1.2, 0.3, 1.0 / fs);
    let (mut y, mut v) = (0.0, 0.0);
    white(n, seed)
        .into_iter()
        .map(|u| {
            v += dt * (w * w * (u - y) - 2.0 * z * w * v);
            y += dt * v;
            y
        })
        .collect()
}

fn compare_methods(w: Weighting, fs: f64, x: &[f64]) -> f64 {
    let mut ride = RideEvaluator::new(w, fs).unwrap();
    let mut bands = BandEvaluator::new(w, fs).unwrap();
    for &v in x {
        ride.push(v);
        bands.push(v);
    }
    let (t, b) = (ride.finish().aw_mps2, bands.finish().aw_mps2);
    eprintln!(
        "{w:?} fs={fs}: time a_w {t:.5}, band a_w {b:.5}, band/time − 1 = {:+.4}",
        b / t - 1.0
    );
    b / t - 1.0
}

#[test]
fn band_method_agrees_with_time_domain_on_white_noise() {
    // Measured: band method +1.5 … +2.0 % high. A 3-pole-pair Butterworth band has a noise
    // bandwidth (π/6)/sin(π/6) = 1.047 × its nominal width, so adjacent bands overlap (+2.3 % in
    // r.m.s. on white noise), partly offset by the > 89 Hz tail that only the time domain sees.
    for (w, fs, tol) in [
        (Weighting::Wk, 1000.0, 0.03),
        (Weighting::Wd, 1000.0, 0.03),
        (Weighting::Wk, 5000.0, 0.03),
    ] {
        let x = white((200.0 * fs) as usize, 7);
        let d = compare_methods(w, fs, &x);
        assert!(d.abs() < tol, "{w:?} fs={fs}: band/time − 1 = {d}");
    }
}

#[test]
fn band_method_agrees_with_time_domain_on_quarter_car_noise() {
    for w in [Weighting::Wk, Weighting::Wd] {
        let x = quarter_car_like(300_000, 11, 1000.0);
        let d = compare_methods(w, 1000.0, &x);
        assert!(d.abs() < 0.02, "{w:?}: band/time − 1 = {d}");
    }
}

#[test]
fn pure_tone_lands_in_its_band() {
    for (fs, n) in [
        (1000.0, 8),
        (1000.0, 17),
        (1000.0, -7),
        (5000.0, 12),
        (200.0, 15),
    ] {
        let f = 10f64.powf(n as f64 / 10.0);
        let a = 1.5;
        let mut ev = BandEvaluator::new(Weighting::Wk, fs).unwrap();
        // ≥ 200 periods: the narrow band's build-up transient (time constant ≈ 1/(π·B)) costs < 1 %.
        let len = ((200.0 / f).max(20.0) * fs) as usize;
        (0..len).for_each(|i| ev.push(sine(a, f, fs, i)));
        let s = ev.finish();
        let hit = s
            .bands
            .iter()
            .max_by(|p, q| p.rms_mps2.total_cmp(&q.rms_mps2))
            .unwrap();
        assert_eq!(hit.band_number, n, "fs={fs} f={f}");
        assert!((hit.centre_hz / f - 1.0).abs() < 1e-12);
        assert!(
            (hit.rms_mps2 / (a / SQRT_2) - 1.0).abs() < 0.02,
            "fs={fs} n={n}: {}",
            hit.rms_mps2
        );
        for b in &s.bands {
            if (b.band_number - n).abs() >= 2 {
                assert!(
                    b.rms_mps2 < 0.02 * a,
                    "fs={fs} n={n}: leak into {}",
                    b.band_number
                );
            }
        }
        // a_w of a tone = W(band)·rms.
        let wt = band_weight(Weighting::Wk, f).unwrap();
        assert!((s.aw_mps2 / (wt * a / SQRT_2) - 1.0).abs() < 0.03);
    }
}

#[test]
fn band_bank_covers_0_1_to_80_hz_and_drops_bands_above_nyquist() {
    let s = BandEvaluator::new(Weighting::Wk, 1000.0).unwrap().summary();
    let nominal: Vec<f64> = s.bands.iter().map(|b| b.nominal_centre_hz).collect();
    assert_eq!(nominal, NOMINAL.to_vec());
    for (b, t) in s.bands.iter().zip(WK) {
        assert_eq!(b.weight, t / 1e3);
    }
    let s = BandEvaluator::new(Weighting::Wk, 100.0).unwrap().summary();
    // 40 Hz band's upper edge 44.9 Hz < 0.45·fs; 50 Hz band's 56 Hz is not.
    assert_eq!(s.bands.last().unwrap().nominal_centre_hz, 40.0);
    // The multirate cost stays bounded (see band_bank_cost_per_sample).
    let c = BandEvaluator::new(Weighting::Wk, 1000.0)
        .unwrap()
        .biquads_per_sample();
    assert!(c < 25.0, "{c}");
}

#[test]
fn band_bank_cost_per_sample() {
    for (fs, max) in [(1000.0, 14.0), (10_000.0, 6.0)] {
        let c = BandEvaluator::new(Weighting::Wk, fs)
            .unwrap()
            .biquads_per_sample();
        println!("fs={fs}: {c:.2} biquads per input sample");
        assert!(c < max, "{c}");
    }
}
