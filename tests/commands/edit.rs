//! `springride edit` (damage editing): the edited file, analysed again by `analyze` (not by the
//! edit's own report), keeps at least the asked share of the variant's drive damage in less
//! time; `--keep-damage 1` gives the input's samples and damage exactly; the joins are tapered
//! to zero; bad flags are named.

use std::path::Path;

use assert_cmd::prelude::*;

use crate::common::{output_ok, springride, synth};
use springride::event::SourceEvent;
use springride::sources::replay::{open_file, ReplayOptions};

/// The 20 N/mm spring's whole-drive damage by `analyze --out` (summary.json).
fn drive_damage(dir: &Path, input: &Path) -> f64 {
    let out = dir.join(format!(
        "an-{}",
        input.file_stem().unwrap().to_string_lossy()
    ));
    springride()
        .arg("analyze")
        .arg(input)
        .args(["--stiffness-n-per-mm", "14,20,26", "--out"])
        .arg(&out)
        .assert()
        .success();
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    s["drive"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["stiffness_n_per_mm"] == 20.0)
        .unwrap()["damage"]
        .as_f64()
        .unwrap()
}

fn edit(input: &Path, out: &Path, keep: &str) -> serde_json::Value {
    let o = output_ok(
        springride()
            .arg("edit")
            .arg(input)
            .args(["--keep-damage", keep, "--variant", "20"])
            .args(["--stiffness-n-per-mm", "14,20,26", "--out"])
            .arg(out),
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn samples(path: &Path) -> (Vec<f64>, Vec<(f64, String)>) {
    let (mut a, mut m) = (Vec::new(), Vec::new());
    open_file(path, &ReplayOptions::default())
        .unwrap()
        .for_each_event(|ev| match ev {
            SourceEvent::Sample(s) => a.push(s.az_mps2),
            SourceEvent::Marker(k) => m.push((k.time_s, k.label.clone())),
            _ => {}
        })
        .unwrap();
    (a, m)
}

#[test]
fn an_edited_drive_keeps_the_asked_damage_in_less_time() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "rural", 120, 4);
    let d_in = drive_damage(dir.path(), &input);
    for keep in [0.5, 0.9] {
        let out = dir.path().join(format!("rig-{keep}.mcap"));
        let r = edit(&input, &out, &keep.to_string());
        let d_out = drive_damage(dir.path(), &out);
        // The report's damages are analyze's, re-analysed from the files.
        assert!((r["input_damage"].as_f64().unwrap() - d_in).abs() <= 1e-12 * d_in);
        assert!((r["output_damage"].as_f64().unwrap() - d_out).abs() <= 1e-12 * d_out);
        assert!(d_out >= keep * d_in, "keep {keep}: {d_out:e} of {d_in:e}");
        let (a_in, _) = samples(&input);
        let (a_out, markers) = samples(&out);
        assert_eq!(r["output_samples"].as_u64().unwrap() as usize, a_out.len());
        assert!(a_out.len() < a_in.len(), "keep {keep}: nothing removed");
        let c = r["time_compression"].as_f64().unwrap();
        assert!((c - a_out.len() as f64 / a_in.len() as f64).abs() < 1e-12);
        // One marker per kept run; every run after a cut starts at zero (the taper).
        assert!(!markers.is_empty());
        for (t, label) in &markers {
            assert!(label.starts_with("kept "), "{label}");
            let i = (t * 1000.0).round() as usize;
            if !label.starts_with("kept 0.000-") {
                assert_eq!(a_out[i], 0.0, "run {label} at output sample {i}");
            }
        }
    }
}

#[test]
fn keeping_all_the_damage_gives_the_input_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "residential", 30, 5);
    let out = dir.path().join("all.mcap");
    let r = edit(&input, &out, "1");
    assert_eq!(r["windows_kept"], r["windows"]);
    assert_eq!(r["time_compression"], 1.0);
    let (a_in, _) = samples(&input);
    let (a_out, _) = samples(&out);
    assert_eq!(a_in, a_out, "the samples bit for bit");
    assert_eq!(
        drive_damage(dir.path(), &input),
        drive_damage(dir.path(), &out)
    );
    assert_eq!(r["damage_kept"], 1.0);
}

#[test]
fn bad_edit_flags_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "residential", 5, 5);
    let out = dir.path().join("x.mcap");
    for (args, want) in [
        (
            vec!["--keep-damage", "0", "--variant", "20"],
            "--keep-damage 0",
        ),
        (
            vec!["--keep-damage", "1.5", "--variant", "20"],
            "--keep-damage 1.5",
        ),
        (
            vec!["--keep-damage", "0.9", "--variant", "21"],
            "--variant 21",
        ),
        (
            vec!["--keep-damage", "0.9", "--variant", "20", "--taper-s=-1"],
            "--taper-s -1",
        ),
    ] {
        let o = springride()
            .arg("edit")
            .arg(&input)
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{args:?}: {e}");
    }
}
