//! `analyze --spectra` end to end: `spectra.parquet`'s rows add up to the JSON's cycles and
//! samples, `summary.json` carries the compact spectra and `del_n`, the default (off) writes
//! none of it, and bad settings are errors naming their flag or key.

use std::collections::BTreeMap;
use std::path::Path;

use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::common::{jsonl, output_ok, springride, synth, text};

fn batches(path: &Path) -> Vec<RecordBatch> {
    let f = std::fs::File::open(path).unwrap();
    ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn col<'a, T: 'static>(b: &'a RecordBatch, name: &str) -> &'a T {
    b.column_by_name(name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .as_any()
        .downcast_ref::<T>()
        .unwrap()
}

/// (segment, stiffness bits, kind) → (Σ count, Σ time_s, rows).
type Sums = BTreeMap<(i64, u64, String), (f64, f64, usize)>;

fn sums(batches: &[RecordBatch]) -> Sums {
    let mut out = Sums::new();
    for b in batches {
        let seg = col::<Int64Array>(b, "segment");
        let k = col::<Float64Array>(b, "stiffness_n_per_mm");
        let kind = col::<StringArray>(b, "kind");
        let count = col::<Float64Array>(b, "count");
        let time = col::<Float64Array>(b, "time_s");
        for i in 0..b.num_rows() {
            let e = out
                .entry((
                    seg.value(i),
                    k.value(i).to_bits(),
                    kind.value(i).to_string(),
                ))
                .or_default();
            if !count.is_null(i) {
                e.0 += count.value(i);
            }
            if !time.is_null(i) {
                e.1 += time.value(i);
            }
            e.2 += 1;
        }
    }
    out
}

#[test]
fn spectra_parquet_adds_up_to_the_results() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 40, 3);
    let out = dir.path().join("out");
    let o = output_ok(
        springride()
            .args([
                "analyze",
                "--segment",
                "20",
                "--stiffness-n-per-mm",
                "16,24",
            ])
            .args(["--format", "json", "--spectra", "--out"])
            .arg(&out)
            .arg(&res),
    );
    let segs = jsonl(&o.stdout);
    assert_eq!(segs.len(), 2);
    let rows = sums(&batches(&out.join("spectra.parquet")));
    let kinds = ["from_to", "range_mean", "level_crossing", "time_at_level"];
    for s in &segs {
        let seg = s["segment"].as_i64().unwrap();
        let samples = s["samples"].as_f64().unwrap();
        for v in s["variants"].as_array().unwrap() {
            let k = v["stiffness_n_per_mm"].as_f64().unwrap().to_bits();
            let at = |kind: &str| rows[&(seg, k, kind.to_string())];
            // Every counted cycle in both matrices; every sample in the time-at-level.
            let cycles = v["cycles"].as_f64().unwrap();
            assert_eq!(at("from_to").0, cycles, "segment {seg}");
            assert_eq!(at("range_mean").0, cycles, "segment {seg}");
            assert!((at("time_at_level").1 - samples / 1000.0).abs() < 1e-9);
            assert!(at("level_crossing").0 > 0.0);
            assert!(v["del_n"].as_f64().unwrap() > 0.0);
        }
    }
    // The drive (segment −1): the drive chain's cycles, the segments' samples and crossings.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for d in summary["drive"].as_array().unwrap() {
        let k = d["stiffness_n_per_mm"].as_f64().unwrap().to_bits();
        let at = |kind: &str| rows[&(-1, k, kind.to_string())];
        assert_eq!(at("from_to").0, d["cycles"].as_f64().unwrap());
        let crossings: f64 = segs
            .iter()
            .map(|s| rows[&(s["segment"].as_i64().unwrap(), k, "level_crossing".into())].0)
            .sum();
        assert_eq!(at("level_crossing").0, crossings);
        assert!((at("time_at_level").1 - 40.0).abs() < 1e-9);
        assert!(d["del_n"].as_f64().unwrap() > 0.0);
    }
    for kind in kinds {
        assert!(rows.keys().any(|(_, _, k)| k == kind), "{kind}");
    }
    // The compact form: one entry per variant with its matrices and curves, and the input's
    // time-at-level over the evaluated samples.
    let sp = &summary["spectra"];
    assert_eq!(sp["variants"].as_array().unwrap().len(), 2);
    assert_eq!(sp["bin_width_n"], 100.0);
    let accel_s: f64 = sp["accel_time_at_level_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[1].as_f64().unwrap())
        .sum();
    assert!((accel_s - 40.0).abs() < 1e-9, "{accel_s}");
    for v in sp["variants"].as_array().unwrap() {
        for key in ["from_to", "range_mean", "level_crossing", "time_at_level_s"] {
            assert!(!v[key].as_array().unwrap().is_empty(), "{key}");
        }
    }
    // Per label.
    for l in summary["labels"].as_array().unwrap() {
        for v in l["variants"].as_array().unwrap() {
            assert!(v["del_n"].as_f64().unwrap() > 0.0);
        }
    }
}

#[test]
fn the_spectra_are_off_by_default() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 20, 3);
    let out = dir.path().join("out");
    let o = output_ok(
        springride()
            .args(["analyze", "--format", "json", "--out"])
            .arg(&out)
            .arg(&res),
    );
    assert!(!text(&o.stdout).contains("del_n"));
    assert!(!out.join("spectra.parquet").exists());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(!summary.contains("del_n") && !summary.contains("\"spectra\""));
}

#[test]
fn bad_spectra_settings_name_their_flag_or_key() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 20, 3);
    let fails = |args: &[&str], cfg: Option<&str>, want: &str| {
        let mut cmd = springride();
        cmd.args(["analyze", "--spectra"]).args(args).arg(&res);
        if let Some(c) = cfg {
            let p = dir.path().join("spectra.toml");
            std::fs::write(&p, c).unwrap();
            cmd.arg("--config").arg(p);
        }
        let o = cmd.output().unwrap();
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
    };
    fails(&["--del-cycles=0"], None, "--del-cycles");
    fails(&["--del-slope=-3"], None, "--del-slope");
    // Fixed bins that cannot hold the spring force (≈ 3.4 kN static on the default car).
    let narrow = "[analysis.spectra]\nforce_min_n = 0.0\nforce_max_n = 1000.0\nbins = 10\n";
    fails(
        &[],
        Some(narrow),
        "analysis.spectra.force_min_n/force_max_n",
    );
    let partial = "[analysis.spectra]\nforce_min_n = 0.0\n";
    fails(&[], Some(partial), "analysis.spectra.bins");
}
