//! `springride export`: the MDF4 file read back by Python's `asammdf` (samples and timestamps
//! equal the MCAP's bit for bit, channel names and units as documented, per-segment results
//! equal `analyze`'s), and the CSV export analysed gives the MCAP's results exactly.

use std::path::{Path, PathBuf};
use std::process::Command;

use assert_cmd::prelude::*;

use crate::common::{output_ok, springride};

fn synth(dir: &Path, road: &str, seconds: u32, seed: u32) -> PathBuf {
    let out = dir.join(format!("{road}.mcap"));
    springride()
        .args(["synth", "--road", road, "--seconds", &seconds.to_string()])
        .args(["--seed", &seed.to_string()])
        .arg(&out)
        .assert()
        .success();
    out
}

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
