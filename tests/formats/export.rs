//! `springride export`: the MDF4 file read back by Python's `asammdf` (samples and timestamps
//! equal the MCAP's bit for bit, channel names and units as documented, per-segment results
//! equal `analyze`'s), and the CSV export analysed gives the MCAP's results exactly.

use std::path::Path;
use std::process::Command;

use assert_cmd::prelude::*;

use crate::common::{output_ok, springride, synth};

fn analyze_json(inputs: &[&Path], extra: &[&str]) -> Vec<serde_json::Value> {
    let out = output_ok(
        springride()
            .arg("analyze")
            .args(inputs)
            .args(["--format", "json"])
            .args(extra),
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn f64_of(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn mdf4_export_reads_back_in_asammdf_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 25, 1);
    let rur = synth(dir.path(), "rural", 15, 2);
    let mf4 = dir.path().join("drive.mf4");
    let flags = ["--segment", "10", "--stiffness-n-per-mm", "14,20,32"];
    springride()
        .args(["export"])
        .arg(&res)
        .arg(&rur)
        .args(["--to", "mdf4"])
        .args(flags)
        .arg(&mf4)
        .assert()
        .success();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mdf4.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&mf4)
        .arg(&res)
        .arg(&rur)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e})"));
    assert!(
        out.status.success(),
        "check_mdf4.py failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // The same results as `analyze` with the same flags, exactly.
    let segs = analyze_json(&[&res, &rur], &flags);
    let want: Vec<(&serde_json::Value, &serde_json::Value)> = segs
        .iter()
        .flat_map(|s| {
            s["variants"]
                .as_array()
                .unwrap()
                .iter()
                .map(move |v| (s, v))
        })
        .collect();
    // 25 s → 3 segments (10, 10, 5 s), 15 s → 2 (10, 5 s); 5 s is the minimum, so all count.
    assert_eq!(want.len(), 5 * 3, "analyze gave {} rows", want.len());
    assert_eq!(rows.len(), want.len());
    // 14 N/mm sags 245 mm, beyond the default 200 mm travel limit: contacts to compare.
    assert!(rows
        .iter()
        .any(|r| r["bump_stop_contacts"].as_u64() > Some(0)));
    let bits = |r: &serde_json::Value, k: &str| f64::from_bits(r[k].as_u64().unwrap());
    for (row, (seg, v)) in rows.iter().zip(&want) {
        assert_eq!(row["segment"], seg["segment"]);
        for key in [
            "stiffness_n_per_mm",
            "damping_ns_per_m",
            "natural_frequency_hz",
            "damping_ratio",
            "aw_mps2",
            "vdv_mps175",
            "mtvv_mps2",
            "cycles",
            "damage",
            "blocks_to_failure",
            "static_sag_mm",
            "deflection_min_mm",
            "deflection_max_mm",
            "deflection_rms_mm",
        ] {
            // serde_json parses the analyze output to the nearest f64 within an ulp.
            let (got, exp) = (bits(row, key), f64_of(v, key));
            assert!(
                (got - exp).abs() <= 1e-15 * exp.abs(),
                "segment {} {key}: MDF {got:e} vs analyze {exp:e}",
                seg["segment"]
            );
        }
        assert_eq!(row["bump_stop_contacts"], v["bump_stop_contacts"]);
        // Where the car was: the JSON's value, or NaN (MDF4 has no null) where it has none.
        assert_eq!(row["lap"].as_u64(), Some(seg["lap"].as_u64().unwrap_or(0)));
        for (key, from) in [
            ("distance_m", seg),
            ("mean_speed_kmh", seg),
            ("damage_per_km", v),
            ("km_to_failure", v),
        ] {
            let got = bits(row, key);
            match from[key].as_f64() {
                Some(exp) => assert!(
                    (got - exp).abs() <= 1e-15 * exp.abs(),
                    "segment {} {key}: MDF {got:e} vs analyze {exp:e}",
                    seg["segment"]
                ),
                // null: no distance (NaN), or no damage (km_to_failure ∞).
                None => assert!(!got.is_finite(), "{key}: null in the JSON, {got} in MDF4"),
            }
        }
        let dur = bits(row, "end_time") - bits(row, "time");
        let want_dur = f64_of(seg, "end_s") - f64_of(seg, "start_s");
        assert!((dur - want_dur).abs() < 1e-9, "{dur} vs {want_dur}");
    }
}

#[test]
fn csv_export_analyses_to_the_same_results_as_the_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = synth(dir.path(), "rural", 20, 3);
    let csv_dir = dir.path().join("csv");
    std::fs::create_dir(&csv_dir).unwrap();
    // Same stem, so the segment labels agree.
    let csv = csv_dir.join("rural.csv");
    springride()
        .arg("export")
        .arg(&mcap)
        .args(["--to", "csv"])
        .arg(&csv)
        .assert()
        .success();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("time_s,accel_mps2\n"));
    assert_eq!(text.lines().count(), 1 + 20_000);
    let flags = ["--segment", "10", "--sample-rate-hz", "1000"];
    let a = analyze_json(&[&mcap], &flags);
    let b = analyze_json(&[&csv], &flags);
    assert_eq!(a.len(), 2);
    // The CSV has the acceleration only (the export says so): the recording's GPS track and
    // speed, and what comes of them (distance, per-km damage), are the MCAP's alone.
    let without_position = |mut segs: Vec<serde_json::Value>| {
        for s in &mut segs {
            let o = s.as_object_mut().unwrap();
            for k in ["distance_m", "mean_speed_kmh", "gps_fix_fraction"] {
                o.insert(k.into(), serde_json::Value::Null);
            }
            for v in o["variants"].as_array_mut().unwrap() {
                let v = v.as_object_mut().unwrap();
                for k in ["damage_per_km", "km_to_failure"] {
                    v.insert(k.into(), serde_json::Value::Null);
                }
            }
        }
        segs
    };
    assert!(a[0]["distance_m"].as_f64().unwrap() > 0.0);
    assert!(b[0]["distance_m"].is_null());
    assert_eq!(
        without_position(a),
        b,
        "analyze of the CSV export differs from the MCAP's"
    );
}

#[test]
fn export_refuses_a_mismatched_extension() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = synth(dir.path(), "rural", 6, 3);
    let out = springride()
        .arg("export")
        .arg(&mcap)
        .args(["--to", "mdf4"])
        .arg(dir.path().join("x.csv"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".mf4"));
}

/// The RPC-III export read by PyPI `rpc3-file`.
fn read_rpc3(path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_rpc3.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e})"));
    assert!(
        out.status.success(),
        "check_rpc3.py failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The quarter car's spring force by a different method than the model's exact discretisation:
/// classical RK4 with 16 substeps per sample of `z'' = −(k z + c z')/m − u(t)` (z the body's
/// displacement relative to the wheel, u the wheel acceleration, linear between samples as the
/// model's first-order hold assumes), force `−k z + m g`.
fn spring_force_rk4(
    a_mps2: &[f64],
    fs: f64,
    k_n_per_m: f64,
    c_ns_per_m: f64,
    m_kg: f64,
) -> Vec<f64> {
    let f = |z: f64, v: f64, u: f64| (v, -(k_n_per_m * z + c_ns_per_m * v) / m_kg - u);
    let (mut z, mut v) = (0.0f64, 0.0f64);
    let sub = 16;
    let h = 1.0 / fs / sub as f64;
    let mut out = Vec::with_capacity(a_mps2.len());
    for (i, &a) in a_mps2.iter().enumerate() {
        if i > 0 {
            let (u0, u1) = (a_mps2[i - 1], a);
            for j in 0..sub {
                let ua = u0 + (u1 - u0) * j as f64 / sub as f64;
                let um = u0 + (u1 - u0) * (j as f64 + 0.5) / sub as f64;
                let ub = u0 + (u1 - u0) * (j as f64 + 1.0) / sub as f64;
                let (k1z, k1v) = f(z, v, ua);
                let (k2z, k2v) = f(z + h / 2.0 * k1z, v + h / 2.0 * k1v, um);
                let (k3z, k3v) = f(z + h / 2.0 * k2z, v + h / 2.0 * k2v, um);
                let (k4z, k4v) = f(z + h * k3z, v + h * k3v, ub);
                z += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            }
        }
        out.push(-k_n_per_m * z + m_kg * 9.80665);
    }
    out
}

#[test]
fn rpc3_export_reads_back_in_rpc3_file_sample_for_sample() {
    use springride::event::SourceEvent;
    use springride::sources::replay::{open_file, ReplayOptions};
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 7, 3);
    let mut accel = Vec::new();
    open_file(&res, &ReplayOptions::default())
        .unwrap()
        .for_each_event(|ev| {
            if let SourceEvent::Sample(s) = ev {
                accel.push(s.az_mps2);
            }
        })
        .unwrap();
    assert_eq!(accel.len(), 7000);
    let force = spring_force_rk4(&accel, 1000.0, 20e3, 1556.4, 350.0);
    let peak = |x: &[f64]| x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for float in [false, true] {
        let rsp = dir.path().join(format!("drive-{float}.rsp"));
        let mut cmd = springride();
        cmd.arg("export")
            .arg(&res)
            .args(["--to", "rpc3", "--variant", "20"]);
        if float {
            cmd.arg("--rpc3-float");
        }
        cmd.arg(&rsp).assert().success();
        let got = read_rpc3(&rsp);
        let p = &got["params"];
        assert_eq!(p["FILE_TYPE"], "TIME_HISTORY");
        assert_eq!(p["CHANNELS"], 2);
        assert_eq!(p["DELTA_T"].as_f64(), Some(0.001));
        assert_eq!(
            p["DATA_TYPE"],
            if float {
                "FLOATING_POINT"
            } else {
                "SHORT_INTEGER"
            }
        );
        let ch = got["channels"].as_array().unwrap();
        assert_eq!(ch[0]["name"], "accel_z");
        assert_eq!(ch[0]["unit"], "m/s^2");
        assert_eq!(ch[1]["name"], "spring_force_k20");
        assert_eq!(ch[1]["unit"], "N");
        let data = |c: usize| -> Vec<f64> {
            ch[c]["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (a, fz) = (data(0), data(1));
        assert_eq!(a.len(), accel.len(), "the reader's sample count");
        assert_eq!(fz.len(), accel.len());
        // Integers: within half a count of the channel's scale (peak / 32752), plus the
        // reader's float32 result; floats: the f32 of the value (serde_json parses the
        // reader's shortest repr to within an ulp of it).
        let tol = |x: &[f64], v: f64| {
            if float {
                v.abs() * 3e-16
            } else {
                peak(x) / 32752.0 / 2.0 + v.abs() * 1.2e-7
            }
        };
        for (i, (g, x)) in a.iter().zip(&accel).enumerate() {
            let want = if float { f64::from(*x as f32) } else { *x };
            assert!((g - want).abs() <= tol(&accel, *x), "accel {i}: {g} vs {x}");
        }
        // The force against the RK4 reference: the discretisations agree to ~1e-6 of the
        // force's swing; the file adds its quantisation.
        let swing = force.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v))
            - force.iter().fold(f64::INFINITY, |m, v| m.min(*v));
        assert!(
            swing > 100.0,
            "a residential road moves the spring: {swing} N"
        );
        for (i, (g, x)) in fz.iter().zip(&force).enumerate() {
            assert!(
                (g - x).abs() <= tol(&force, *x) + 1e-5 * swing + x.abs() * 6e-8,
                "force {i}: {g} vs RK4 {x}"
            );
        }
    }
}

#[test]
fn rpc3_export_names_the_flag_of_a_bad_variant() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 5, 3);
    let out = dir.path().join("x.rsp");
    for (args, want) in [
        (vec!["--variant", "21"], "--variant 21: no such spring rate"),
        (
            vec!["--variant", "20", "--damping-ns-per-m", "1000,2000"],
            "choose one with --damping-ns-per-m",
        ),
    ] {
        let o = springride()
            .arg("export")
            .arg(&res)
            .args(["--to", "rpc3"])
            .args(&args)
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{e}");
    }
    let o = springride()
        .arg("export")
        .arg(&res)
        .args(["--to", "rpc3"])
        .arg(dir.path().join("x.mf4"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains(".rsp"));
}
