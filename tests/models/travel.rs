//! Suspension travel through the shell: the JSON fields `static_sag_mm`, `deflection_min_mm`,
//! `deflection_max_mm`, `deflection_rms_mm` and `bump_stop_contacts` against closed forms (static
//! sag `m·g/k`; the harmonic steady state of the base-excited quarter car; the overshoot peaks
//! of its step response) and against a brute force over the scalar quarter car's deflections;
//! and the travel limit of `--travel-limit-mm` / `analysis.travel_limit_mm` reaching the count.

use std::path::Path;

use springride::config::{AnalysisConfig, SegmentMode};
use springride::evaluate::report::segment_json;
use springride::event::SourceEvent;
use springride::quarter_car::{QuarterCar, QuarterCarParams};
use springride::recording::{read_events, RecordedEvent};
use springride::Sample;

use crate::common::{evaluate, jsonl, output_ok, repo, springride, FS};

const G: f64 = 9.80665;

/// Evaluates `x` (m/s² at [`FS`]) as one whole segment; returns each variant's JSON object
/// (as written by `--format json`).
fn variants_json(cfg: &AnalysisConfig, x: &[f64]) -> Vec<serde_json::Value> {
    let samples: Vec<Sample> = (0..)
        .zip(x)
        .map(|(i, &a)| Sample::vertical(i, Some(i * 1000), a))
        .collect();
    let (segs, _) = evaluate(cfg, &[("road", &samples)]);
    assert_eq!(segs.len(), 1);
    let v: serde_json::Value = serde_json::from_str(&segment_json(&segs[0])).unwrap();
    v["variants"].as_array().unwrap().clone()
}

/// Equal up to serde_json's parsing: without its `float_roundtrip` feature it may read a
/// shortest-round-trip decimal one ulp off, so "the same number" through JSON is ≤ 1 ulp.
fn same(got: f64, want: f64) -> bool {
    got == want || (got - want).abs() <= f64::EPSILON * want.abs()
}

fn num(v: &serde_json::Value, field: &str) -> f64 {
    v[field]
        .as_f64()
        .unwrap_or_else(|| panic!("{field} missing or not a number: {v}"))
}

fn whole(stiffness: &[f64], damping: &[f64]) -> AnalysisConfig {
    AnalysisConfig {
        segment: SegmentMode::Whole,
        stiffness_n_per_mm: stiffness.to_vec(),
        damping_ns_per_m: damping.to_vec(),
        ..AnalysisConfig::default()
    }
}

/// Brute force over the scalar quarter car: every deflection kept (mm, compression
/// positive); contacts = samples beyond `limit − sag` whose predecessor (or the segment start,
/// at rest) was not.
struct Reference {
    min_mm: f64,
    max_mm: f64,
    rms_mm: f64,
    contacts: u64,
}

fn reference(p: &QuarterCarParams, x: &[f64], travel_limit_mm: f64) -> Reference {
    let mut car = QuarterCar::new(p, FS).unwrap();
    let d: Vec<f64> = x.iter().map(|&a| car.push(a).deflection_m).collect();
    let sag_m = p.sprung_mass_kg * G / (p.stiffness_n_per_mm * 1e3);
    let threshold_m = travel_limit_mm * 1e-3 - sag_m;
    let mut contacts = 0;
    let mut before = false;
    for &di in &d {
        let now = di > threshold_m;
        if now && !before {
            contacts += 1;
        }
        before = now;
    }
    Reference {
        min_mm: d.iter().copied().fold(f64::INFINITY, f64::min) * 1e3,
        max_mm: d.iter().copied().fold(f64::NEG_INFINITY, f64::max) * 1e3,
        rms_mm: (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt() * 1e3,
        contacts,
    }
}

fn assert_reference(v: &serde_json::Value, want: &Reference, what: &str) {
    let (lo, hi) = (num(v, "deflection_min_mm"), num(v, "deflection_max_mm"));
    assert!(same(lo, want.min_mm), "{what}: min {lo} vs {}", want.min_mm);
    assert!(same(hi, want.max_mm), "{what}: max {hi} vs {}", want.max_mm);
    let rms = num(v, "deflection_rms_mm");
    assert!(
        (rms - want.rms_mm).abs() <= 1e-12 * want.rms_mm,
        "{what}: r.m.s. {rms} vs {}",
        want.rms_mm
    );
    assert_eq!(
        v["bump_stop_contacts"].as_u64(),
        Some(want.contacts),
        "{what}"
    );
}

/// `ÿ = A·sin ωt` from rest, its amplitude ramped in (raised cosine over `T`) and then held for
/// `H`: in steady state the deflection's amplitude is the relative-displacement transmissibility
/// of the base-excited 1-DOF model, `Z = Y·r²/√((1 − r²)² + (2ζr)²)`, `Y = A/ω²`, `r = ω/ω_n`
/// (Rao, *Mechanical Vibrations*, 5th ed., §3.6.2); extremes `±Z`, mean square
/// `Z²/2·(H + 3T/8)/(H + T)`. The static sag is `m·g/k` exactly.
#[test]
fn json_travel_of_a_harmonic_input_matches_the_closed_form() {
    let (ramp_s, hold_s) = (30.0, 600.0);
    let cfg = whole(&[14.0, 20.0, 32.0], &[1_556.4, 4_000.0]);
    for f_hz in [0.6, 2.5] {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let amp = 2.0;
        let x: Vec<f64> = (0..((ramp_s + hold_s) * FS) as usize)
            .map(|i| {
                let t = i as f64 / FS;
                let e = if t < ramp_s {
                    0.5 * (1.0 - (std::f64::consts::PI * t / ramp_s).cos())
                } else {
                    1.0
                };
                e * amp * (w * t).sin()
            })
            .collect();
        let got = variants_json(&cfg, &x);
        let params = cfg.variants();
        assert_eq!(got.len(), 6);
        for (v, p) in got.iter().zip(&params) {
            let k = p.stiffness_n_per_mm * 1e3;
            assert_eq!(num(v, "stiffness_n_per_mm"), p.stiffness_n_per_mm);
            assert_eq!(num(v, "damping_ns_per_m"), p.damping_ns_per_m);
            // m·g/k, k in N/mm → mm.
            assert!(same(
                num(v, "static_sag_mm"),
                p.sprung_mass_kg * G / p.stiffness_n_per_mm
            ));
            let wn = (k / p.sprung_mass_kg).sqrt();
            let zeta = p.damping_ns_per_m / (2.0 * (k * p.sprung_mass_kg).sqrt());
            let r = w / wn;
            let z_mm = 1e3 * amp / (w * w) * r * r
                / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt();
            let rms_mm =
                z_mm / 2f64.sqrt() * ((hold_s + 0.375 * ramp_s) / (hold_s + ramp_s)).sqrt();
            let what = format!("f {f_hz} Hz, k {k}, zeta {zeta:.3}: {v} vs amplitude {z_mm} mm");
            // Sampling and the first-order hold: ≤ 3e-5 (see tests/models/sweep.rs).
            assert!(
                (num(v, "deflection_max_mm") / z_mm - 1.0).abs() < 2e-4,
                "{what}"
            );
            assert!(
                (-num(v, "deflection_min_mm") / z_mm - 1.0).abs() < 2e-4,
                "{what}"
            );
            let rel = (num(v, "deflection_rms_mm") / rms_mm - 1.0).abs();
            assert!(rel < 2e-3, "{what}: r.m.s. {rms_mm}, off by {rel:e}");
            // In contact at some time exactly when sag + amplitude passes the default 200 mm
            // (no case within 1 mm of it).
            let used_mm = num(v, "static_sag_mm") + z_mm;
            assert!((used_mm - 200.0).abs() > 1.0, "{what}");
            assert_eq!(
                v["bump_stop_contacts"].as_u64().unwrap() > 0,
                used_mm > 200.0,
                "{what}"
            );
        }
    }
}

/// A step `ÿ = a` from rest: the deflection `d(t) = d∞·(1 − e^{−ζω_n t}(cos ω_d t + ζ/√(1−ζ²)
/// sin ω_d t))`, `d∞ = m·a/k`, peaks at `t = (2j+1)π/ω_d` at `d∞(1 + ε_j)`, `ε_j =
/// e^{−(2j+1)πζ/√(1−ζ²)}`, and its troughs between them lie below `d∞`. With the bump stop at
/// `d∞(1 + ε)` (travel limit = sag + that) every peak with `ε_j > ε` is one entry into contact
/// — the count the core makes (an entry per upward crossing, no hysteresis). The largest
/// deflection is `d∞(1 + ε_0)`, the smallest 0 (at rest at the first sample).
#[test]
fn bump_stop_contacts_count_the_overshoot_peaks_of_a_step() {
    let a = 3.0;
    let x = vec![a; 40_000];
    for (k_n_per_mm, zeta) in [(20.0, 0.05), (26.0, 0.08), (14.0, 0.03)] {
        let m: f64 = 350.0;
        let k = k_n_per_mm * 1e3;
        let c = 2.0 * zeta * (k * m).sqrt();
        let wn = (k / m).sqrt();
        let d_inf_mm = m * a / k * 1e3;
        let eps = |j: u64| {
            (-((2 * j + 1) as f64) * std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
        };
        for want_contacts in [1u64, 4, 7] {
            // The stop midway (in log) between the last peak that reaches it and the next one.
            let e = (eps(want_contacts - 1) * eps(want_contacts)).sqrt();
            let sag_mm = m * G / k_n_per_mm;
            let limit_mm = sag_mm + d_inf_mm * (1.0 + e);
            let cfg = AnalysisConfig {
                travel_limit_mm: limit_mm,
                ..whole(&[k_n_per_mm], &[c])
            };
            let got = variants_json(&cfg, &x);
            let v = &got[0];
            let what = format!("k {k_n_per_mm} N/mm, zeta {zeta}, limit {limit_mm:.3} mm");
            assert_eq!(
                v["bump_stop_contacts"].as_u64(),
                Some(want_contacts),
                "{what}"
            );
            let peak = d_inf_mm * (1.0 + eps(0));
            assert!(
                (num(v, "deflection_max_mm") / peak - 1.0).abs() < 1e-4,
                "{what}: {v}"
            );
            assert_eq!(num(v, "deflection_min_mm"), 0.0, "{what}");
            assert!((num(&got[0], "damping_ratio") - zeta).abs() < 1e-12);
            assert!(
                (num(&got[0], "natural_frequency_hz") - wn / std::f64::consts::TAU).abs() < 1e-12
            );
            // And the brute force over the scalar car gives the same numbers.
            assert_reference(v, &reference(&cfg.variants()[0], &x, limit_mm), &what);
        }
    }
}

/// Every sample of a recording, in file order.
fn mcap_samples(path: &Path) -> Vec<f64> {
    read_events(path)
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.az_mps2),
            _ => None,
        })
        .collect()
}

/// `analyze --travel-limit-mm` and `[analysis] travel_limit_mm` set the limit the JSON's
/// contacts are counted for (default 200 mm), and the JSON's travel equals the brute force
/// over the scalar car on the fixture's samples.
#[test]
fn the_travel_limit_of_flag_and_config_reaches_the_json() {
    let rural = repo("fixtures/rural.mcap");
    let x = mcap_samples(&rural);
    let ks = ["14", "18", "20", "32"];
    let dir = tempfile::tempdir().unwrap();
    let cfg_file = dir.path().join("limit.toml");
    std::fs::write(&cfg_file, "[analysis]\ntravel_limit_mm = 185.5\n").unwrap();
    let cases: [(Option<&str>, bool, f64); 3] = [
        (None, false, 200.0),
        (Some("190"), false, 190.0),
        (None, true, 185.5),
    ];
    let params = whole(&[14.0, 18.0, 20.0, 32.0], &[1556.4]).variants();
    let mut counts: Vec<Vec<u64>> = Vec::new();
    for (flag, config, limit_mm) in cases {
        let mut cmd = springride();
        cmd.arg("analyze").arg(&rural).args([
            "--segment",
            "whole",
            "--format",
            "json",
            "--stiffness-n-per-mm",
            &ks.join(","),
        ]);
        if let Some(l) = flag {
            cmd.args(["--travel-limit-mm", l]);
        }
        if config {
            cmd.arg("--config").arg(&cfg_file);
        }
        let segs = jsonl(&output_ok(&mut cmd).stdout);
        let variants = segs[0]["variants"].as_array().unwrap();
        assert_eq!(variants.len(), ks.len());
        for (v, p) in variants.iter().zip(&params) {
            let what = format!("limit {limit_mm} mm, {} N/mm", p.stiffness_n_per_mm);
            assert!(same(
                num(v, "static_sag_mm"),
                350.0 * G / p.stiffness_n_per_mm
            ));
            assert_reference(v, &reference(p, &x, limit_mm), &what);
        }
        // 14 N/mm sags 245 mm: on the bump stop from the first sample.
        assert!(variants[0]["bump_stop_contacts"].as_u64().unwrap() >= 1);
        counts.push(
            variants
                .iter()
                .map(|v| v["bump_stop_contacts"].as_u64().unwrap())
                .collect(),
        );
    }
    // The three limits give different counts, so a limit that did not reach the sweep (or the
    // core's own default standing in for it) would fail the brute force above; and 250 mm
    // would count differently from the default.
    assert!(
        counts[0] != counts[1] && counts[1] != counts[2] && counts[0] != counts[2],
        "{counts:?}"
    );
    let at_250: Vec<u64> = params
        .iter()
        .map(|p| reference(p, &x, 250.0).contacts)
        .collect();
    assert_ne!(at_250, counts[0]);
}
