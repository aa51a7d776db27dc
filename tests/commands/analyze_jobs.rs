//! `analyze --jobs N`: several inputs evaluated in parallel give the output of `--jobs 1` byte
//! for byte (stdout in every format and every `--out` file), including the state that crosses
//! inputs: segment numbers, label sums, the whole-drive damage with its residue carried from
//! file to file, and input damage (a truncated file, bad CSV rows) seen outside a segment,
//! which flags the next segment — in the next file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_springride"))
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// A 1 kHz CSV of `seconds` with a deterministic road-like signal and `bad` malformed rows
/// spread over it.
fn write_csv(path: &Path, seconds: usize, bad: &[usize]) {
    let mut s = String::from("time_s,accel_mps2\n");
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for i in 0..seconds * 1000 {
        if bad.contains(&i) {
            s.push_str("not-a-number,1.0\n");
            continue;
        }
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let noise = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        let t = i as f64 / 1000.0;
        let a = 9.81 + 2.0 * (2.0 * std::f64::consts::PI * 1.3 * t).sin() + 3.0 * noise;
        s.push_str(&format!("{t:.3},{a:.5}\n"));
    }
    std::fs::write(path, s).unwrap();
}

/// Runs `analyze` with `args` and `--jobs jobs`, its `--out` into `out`; returns stdout.
fn analyze(args: &[&str], jobs: u32, out: Option<&Path>) -> Vec<u8> {
    let mut c = bin();
    c.arg("analyze")
        .args(args)
        .arg("--jobs")
        .arg(jobs.to_string());
    if let Some(out) = out {
        c.arg("--out").arg(out);
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "analyze {args:?} --jobs {jobs} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// `--jobs 1` against `--jobs 2` and `--jobs 4`, JSON / CSV / table on stdout and the `--out`
/// files, for `inputs` with `extra` options.
fn assert_jobs_independent(inputs: &[PathBuf], extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let mut base: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
    base.extend(extra.iter().map(|s| s.to_string()));
    for format in ["json", "csv", "table"] {
        let mut args: Vec<&str> = base.iter().map(String::as_str).collect();
        args.extend(["--format", format]);
        let one_dir = tmp.path().join(format!("{format}-1"));
        let one = analyze(&args, 1, Some(&one_dir));
        assert!(!one.is_empty());
        for jobs in [2, 4] {
            let dir = tmp.path().join(format!("{format}-{jobs}"));
            let many = analyze(&args, jobs, Some(&dir));
            assert!(
                one == many,
                "{format} stdout differs between --jobs 1 and --jobs {jobs} for {base:?}"
            );
            assert_eq!(
                files_of(&one_dir),
                files_of(&dir),
                "--out files, --jobs {jobs}"
            );
        }
    }
}

#[test]
fn fixtures_repeated_give_the_same_bytes_with_any_jobs() {
    let (res, rur) = (fixture("residential.mcap"), fixture("rural.mcap"));
    let inputs = [res.clone(), rur.clone(), res.clone(), rur.clone(), res];
    // Several segments per file (numbering, label sums) and the whole drive across files.
    assert_jobs_independent(&inputs, &["--segment", "10", "--life-target-blocks", "1e4"]);
    let out = analyze(
        &[
            inputs[0].to_str().unwrap(),
            inputs[1].to_str().unwrap(),
            inputs[2].to_str().unwrap(),
            "--segment",
            "10",
            "--format",
            "json",
        ],
        3,
        None,
    );
    // Segments numbered 0.. across the inputs, in input order.
    let segs: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(segs.len() > 3);
    for (i, s) in segs.iter().enumerate() {
        assert_eq!(s["segment"], i as u64);
    }
    let labels: Vec<&str> = segs.iter().map(|s| s["label"].as_str().unwrap()).collect();
    let first_rural = labels.iter().position(|l| *l == "rural").unwrap();
    let last_res = labels.iter().rposition(|l| *l == "residential").unwrap();
    assert!(labels[..first_rural].iter().all(|l| *l == "residential"));
    assert!(last_res > first_rural, "third input after the second");
}

#[test]
fn csv_inputs_and_whole_segments_give_the_same_bytes_with_any_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a.csv");
    let b = tmp.path().join("b.csv");
    write_csv(&a, 45, &[10, 20_000]);
    write_csv(&b, 30, &[]);
    let inputs = [a.clone(), b.clone(), a, b];
    assert_jobs_independent(&inputs, &["--segment", "whole"]);
    assert_jobs_independent(&inputs, &["--segment", "20"]);
}

#[test]
fn inputs_longer_than_a_drive_handover_give_the_same_bytes_with_any_jobs() {
    // More than 65,536 events each: the merge runs their drive-chain samples in pieces, some
    // while the input is still being evaluated, some held until the inputs before are merged.
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a.csv");
    let b = tmp.path().join("b.csv");
    write_csv(&a, 140, &[70_000]);
    write_csv(&b, 70, &[]);
    let inputs = [a.clone(), b.clone(), a, b];
    assert_jobs_independent(&inputs, &["--segment", "30", "--life-target-blocks", "1e4"]);
}

#[test]
fn input_damage_outside_segments_flags_the_next_files_segment_with_any_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    // A segments file that ends before the inputs do: a bad row late in a CSV and the
    // truncation of a cut MCAP arrive outside any segment and flag the next input's first one.
    let segs = tmp.path().join("segments.csv");
    std::fs::write(&segs, "start_s,end_s,label\n1,12,early\n").unwrap();
    let late_bad = tmp.path().join("late_bad.csv");
    write_csv(&late_bad, 20, &[15_000, 16_000]);
    let clean = tmp.path().join("clean.csv");
    write_csv(&clean, 15, &[]);
    let res = std::fs::read(fixture("residential.mcap")).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &res[..res.len() * 2 / 3]).unwrap();
    let inputs = [
        late_bad.clone(),
        clean.clone(),
        late_bad.clone(),
        clean.clone(),
    ];
    let segs_arg = segs.display().to_string();
    assert_jobs_independent(&inputs, &["--segments", &segs_arg]);
    // The bad rows of the first input flag the second input's segment (sequential rule).
    let out = analyze(
        &[
            inputs[0].to_str().unwrap(),
            inputs[1].to_str().unwrap(),
            "--segments",
            &segs_arg,
            "--format",
            "json",
        ],
        2,
        None,
    );
    let segs_json: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(segs_json.len(), 2);
    assert!(segs_json[0].get("bad_rows").is_none());
    assert_eq!(segs_json[1]["bad_rows"], 2);
    assert!(segs_json[1]["quality"]
        .as_array()
        .unwrap()
        .contains(&serde_json::json!("bad_rows")));
    // A recording cut inside its first chunk (no sample readable): its truncation arrives
    // with no segment open and flags the next input's first segment.
    let mcaps = [
        fixture("rural.mcap"),
        cut.clone(),
        fixture("rural.mcap"),
        cut,
        fixture("residential.mcap"),
    ];
    let rate = ["--sample-rate-hz", "1000"];
    assert_jobs_independent(&mcaps, &[&["--segment", "whole"][..], &rate].concat());
    assert_jobs_independent(&mcaps, &[&["--segments", &segs_arg][..], &rate].concat());
    let mut args: Vec<&str> = mcaps.iter().map(|p| p.to_str().unwrap()).collect();
    args.extend([
        "--segment",
        "whole",
        "--format",
        "json",
        "--sample-rate-hz",
        "1000",
    ]);
    let out = analyze(&args, 4, None);
    let segs_json: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let flagged: Vec<bool> = segs_json
        .iter()
        .map(|s| {
            s["quality"]
                .as_array()
                .unwrap()
                .contains(&serde_json::json!("truncated"))
        })
        .collect();
    assert_eq!(
        flagged,
        [false, true, true],
        "the inputs after each cut one are flagged"
    );
}

#[test]
fn jobs_zero_is_rejected() {
    let o = bin()
        .args(["analyze", "--jobs", "0"])
        .arg(fixture("rural.mcap"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs"));
}

/// Per (stiffness, damping): every segment's variant object and the summary's drive and label
/// entries of one `analyze --out` run.
fn variants_by_car(
    inputs: &[PathBuf],
    k: &str,
    c: &str,
) -> std::collections::BTreeMap<(String, String), Vec<serde_json::Value>> {
    let tmp = tempfile::tempdir().unwrap();
    let mut args: Vec<String> = inputs.iter().map(|p| p.display().to_string()).collect();
    args.extend(
        [
            "--segment",
            "10",
            "--stiffness-n-per-mm",
            k,
            "--damping-ns-per-m",
            c,
            "--format",
            "csv",
        ]
        .map(String::from),
    );
    analyze(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        1,
        Some(tmp.path()),
    );
    let key = |v: &serde_json::Value| {
        (
            v["stiffness_n_per_mm"].to_string(),
            v["damping_ns_per_m"].to_string(),
        )
    };
    let mut by: std::collections::BTreeMap<_, Vec<serde_json::Value>> = Default::default();
    let results = std::fs::read_to_string(tmp.path().join("results.jsonl")).unwrap();
    for line in results.lines() {
        let seg: serde_json::Value = serde_json::from_str(line).unwrap();
        for v in seg["variants"].as_array().unwrap() {
            by.entry(key(v)).or_default().push(v.clone());
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("summary.json")).unwrap())
            .unwrap();
    let drive = summary["drive"]
        .as_array()
        .expect("summary.json has `drive`");
    for v in drive {
        by.entry(key(v)).or_default().push(v.clone());
    }
    for label in summary["labels"]
        .as_array()
        .expect("summary.json has `labels`")
    {
        for v in label["variants"].as_array().unwrap() {
            by.entry(key(v)).or_default().push(v.clone());
        }
    }
    by
}

#[test]
fn a_200_variant_grid_equals_the_runs_it_contains() {
    let inputs = [fixture("residential.mcap"), fixture("rural.mcap")];
    let grid = variants_by_car(&inputs, "13:32:1", "1000:2800:200");
    assert_eq!(grid.len(), 200, "20 stiffnesses × 10 dampers in one pass");
    let mut checked = 0;
    // Every damper's 20-spring row, a 10-variant run and a single variant.
    let mut runs: Vec<(String, String)> = (0..10)
        .map(|i| ("13:32:1".to_string(), (1000 + 200 * i).to_string()))
        .collect();
    runs.push(("14:32:2".into(), "1800".into()));
    runs.push(("27".into(), "2600".into()));
    for (k, c) in &runs {
        let part = variants_by_car(&inputs, k, c);
        assert!(!part.is_empty());
        for (car, values) in &part {
            let g = grid
                .get(car)
                .unwrap_or_else(|| panic!("{car:?} missing from the grid"));
            assert_eq!(
                g, values,
                "variant {car:?}: grid vs --stiffness {k} --damping {c}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 200 + 10 + 1);
}

#[test]
fn one_input_read_on_its_own_thread_gives_the_same_bytes() {
    // With one input and --jobs > 1 the file is read and decoded on a second thread.
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("one.csv");
    write_csv(&csv, 40, &[5, 12_345, 30_000]);
    let res = std::fs::read(fixture("rural.mcap")).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &res[..res.len() - 1000]).unwrap();
    for input in [fixture("residential.mcap"), csv, cut] {
        assert_jobs_independent(&[input], &["--segment", "10"]);
    }
}

#[test]
fn an_input_with_another_rate_stops_both_ways_with_the_same_output() {
    let tmp = tempfile::tempdir().unwrap();
    let slow = tmp.path().join("slow.csv");
    let mut s = String::from("time_s,accel_mps2\n");
    for i in 0..20_000 {
        s.push_str(&format!(
            "{:.3},{:.3}\n",
            i as f64 / 500.0,
            (i % 37) as f64 * 0.1
        ));
    }
    std::fs::write(&slow, s).unwrap();
    let run = |jobs: &str| {
        bin()
            .arg("analyze")
            .arg(fixture("residential.mcap"))
            .arg(fixture("rural.mcap"))
            .arg(&slow)
            .args(["--segment", "10", "--format", "json", "--jobs", jobs])
            .output()
            .unwrap()
    };
    let (one, two) = (run("1"), run("2"));
    assert!(!one.status.success() && !two.status.success());
    assert_eq!(one.stdout, two.stdout);
    assert!(!one.stdout.is_empty());
    assert!(String::from_utf8_lossy(&two.stderr).contains("differs from the first input"));
}
