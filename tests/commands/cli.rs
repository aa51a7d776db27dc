//! End-to-end through the `springride` binary: synth → analyze reports; run (live) on a replayed
//! file agrees with analyze; the synthetic daemon records; config errors name the field.

use std::path::{Path, PathBuf};

use assert_cmd::prelude::*;
use springride::event::SourceEvent;
use springride::recording::{read_events, RecordedEvent};

use crate::common::{springride, synth};

/// The MCAP files a run wrote into `dir`.
fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect()
}

/// Every sample of a recording, in file order.
fn mcap_samples(path: &Path) -> Vec<springride::Sample> {
    read_events(path)
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s),
            _ => None,
        })
        .collect()
}

fn json_lines(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

#[test]
fn analyze_writes_reports_that_parse() {
    let dir = tempfile::tempdir().unwrap();
    let res = synth(dir.path(), "residential", 30, 1);
    let rur = synth(dir.path(), "rural", 30, 2);
    let out = dir.path().join("report");
    let o = springride()
        .args([
            "analyze",
            "--segment",
            "whole",
            "--stiffness-n-per-mm",
            "14:32:6",
            "--format",
            "json",
            "--html",
            "--life-target-blocks",
            "1e3",
            "--spectra",
            "--out",
        ])
        .arg(&out)
        .arg(&res)
        .arg(&rur)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let segs = json_lines(&String::from_utf8(o.stdout).unwrap());
    assert_eq!(segs.len(), 2);
    for s in &segs {
        for key in ["segment", "label", "start_s", "end_s", "samples", "gaps"] {
            assert!(s.get(key).is_some(), "missing {key}");
        }
        for key in ["rms_mps2", "kurtosis", "crest_factor", "psd_peak_hz"] {
            assert!(s["input"].get(key).is_some(), "missing input.{key}");
        }
        let vs = s["variants"].as_array().unwrap();
        assert_eq!(vs.len(), 4, "14, 20, 26, 32");
        for v in vs {
            for key in [
                "stiffness_n_per_mm",
                "natural_frequency_hz",
                "damping_ratio",
                "aw_mps2",
                "aw_band_mps2",
                "vdv_mps175",
                "mtvv_mps2",
                "crest_factor",
                "comfort",
                "spring_force_min_n",
                "spring_force_max_n",
                "cycles",
                "damage",
                "blocks_to_failure",
                "del_n",
            ] {
                assert!(v.get(key).is_some(), "missing variants[].{key}");
            }
            let k = v["stiffness_n_per_mm"].as_f64().unwrap();
            let fnat = v["natural_frequency_hz"].as_f64().unwrap();
            let expect = (k * 1000.0 / 350.0).sqrt() / (2.0 * std::f64::consts::PI);
            assert!((fnat - expect).abs() < 1e-12);
        }
    }
    assert_eq!(segs[0]["label"], "residential");
    assert_eq!(segs[1]["label"], "rural");
    assert_eq!(segs[0]["samples"], 30_000);

    // JSON Lines file equals stdout.
    let jsonl = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(json_lines(&jsonl), segs);
    // Table 2 CSV: header + one row per variant, every field parses.
    let t2 = std::fs::read_to_string(out.join("table2.csv")).unwrap();
    let mut rdr = csv::Reader::from_reader(t2.as_bytes());
    let head = rdr.headers().unwrap().clone();
    assert_eq!(&head[0], "natural_frequency_hz");
    assert!(head.iter().any(|h| h == "residential_aw_mps2"));
    assert!(head.iter().any(|h| h == "rural_blocks_to_failure"));
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        for f in r.iter() {
            f.parse::<f64>()
                .unwrap_or_else(|_| panic!("not a number: {f}"));
        }
    }
    let seg_csv = std::fs::read_to_string(out.join("segments.csv")).unwrap();
    assert_eq!(
        csv::Reader::from_reader(seg_csv.as_bytes())
            .records()
            .count(),
        8
    );
    // HTML: every inline SVG is well-formed XML, and the plots are there.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let mut n_svg = 0;
    let mut rest = html.as_str();
    while let Some(i) = rest.find("<svg") {
        let j = rest[i..].find("</svg>").expect("closed svg") + i + "</svg>".len();
        roxmltree::Document::parse(&rest[i..j])
            .unwrap_or_else(|e| panic!("SVG {n_svg} invalid: {e}"));
        n_svg += 1;
        rest = &rest[j..];
    }
    // One SVG per figure of the report, each with data.
    assert_eq!(
        n_svg,
        springride::evaluate::report::html::FIGURES.len(),
        "{html}"
    );
    assert!(html.contains("Design decision"));
}

#[test]
fn run_on_a_replayed_file_records_the_same_results_as_analyze() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "residential", 25, 4);
    let rec = dir.path().join("rec");
    let cfg = dir.path().join("replay.toml");
    std::fs::write(
        &cfg,
        format!(
            "[vehicle]\nname = \"replaytest\"\n[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\nspeed = 0.0\n\
             [analysis]\nsegment = \"fixed\"\nsegment_s = 10.0\nmin_segment_s = 1.0\nstiffness_n_per_mm = [16, 24]\n",
            input.display().to_string()
        ),
    )
    .unwrap();
    let o = springride()
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--output-dir")
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let files = mcap_files(&rec);
    assert_eq!(files.len(), 1, "{files:?}");
    let mut live = Vec::new();
    let mut recorded = Vec::new();
    for ev in read_events(&files[0]).unwrap() {
        match ev.unwrap() {
            RecordedEvent::Result { json, .. } => {
                live.push(serde_json::from_str::<serde_json::Value>(&json).unwrap())
            }
            RecordedEvent::Source(SourceEvent::Sample(s)) => recorded.push(s),
            _ => {}
        }
    }
    // Round trip synthetic → MCAP → replay → MCAP: the same samples, bit for bit, with their
    // data time (host_time_ns, the MCAP log_time) kept; only the monotonic time is the replay's.
    let original = mcap_samples(&input);
    assert_eq!(recorded.len(), 25_000, "every replayed sample recorded");
    assert_eq!(original.len(), recorded.len());
    for (a, b) in original.iter().zip(&recorded) {
        assert_eq!(
            (a.seq, a.daq_time_us, a.host_time_ns, a.az_mps2.to_bits()),
            (b.seq, b.daq_time_us, b.host_time_ns, b.az_mps2.to_bits())
        );
    }
    // Results carry data time: each at its segment's last sample (10 s, 20 s, 25 s in).
    let result_times: Vec<i64> = read_events(&files[0])
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Result { time_ns, .. } => Some(time_ns),
            _ => None,
        })
        .collect();
    let start = springride::event::DEFAULT_START_NS;
    assert_eq!(result_times.len(), 3);
    for (t, want_s) in result_times.iter().zip([10.0, 20.0, 24.999]) {
        assert_eq!(
            *t,
            start + (want_s * 1e9_f64).round() as i64,
            "{result_times:?}"
        );
    }
    let o = springride()
        .args(["analyze", "--config"])
        .arg(&cfg)
        .args(["--format", "json"])
        .arg(&input)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut replay = json_lines(&String::from_utf8(o.stdout).unwrap());
    assert_eq!(replay.len(), 3);
    // The live run labels segments with the vehicle name, analyze with the file stem.
    for r in &mut replay {
        r["label"] = serde_json::Value::from("replaytest");
    }
    assert_eq!(live, replay);
}

#[test]
fn default_run_records_the_synthetic_road() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let o = springride()
        .args(["run", "--duration", "2.5", "--segment", "1", "--output-dir"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mcaps = mcap_files(&rec);
    assert_eq!(mcaps.len(), 1);
    let name = mcaps[0].file_name().unwrap().to_string_lossy().to_string();
    assert!(
        name.starts_with("springride_") && name.ends_with("_000.mcap"),
        "{name}"
    );
    let mut n = 0u64;
    let mut results = 0;
    let mut last_seq = None;
    for ev in read_events(&mcaps[0]).unwrap() {
        match ev.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => {
                if let Some(l) = last_seq {
                    assert_eq!(s.seq, l + 1);
                }
                last_seq = Some(s.seq);
                n += 1;
            }
            RecordedEvent::Result { .. } => results += 1,
            _ => {}
        }
    }
    // Real-time pace: ~2500 samples in 2.5 s (loose bounds: start-up and timer jitter).
    assert!((1500..=2700).contains(&n), "{n} samples");
    assert!(
        results >= 2,
        "1 s segments → at least 2 results, got {results}"
    );
}

#[test]
fn validate_names_the_bad_field() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[analysis]\nsprung_mass_kg = -350\n").unwrap();
    let o = springride()
        .args(["validate", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sprung_mass_kg") && err.contains("bad.toml"),
        "{err}"
    );
    for example in [
        "config/synthetic.toml",
        "config/replay.toml",
        "config/serial.toml",
        "config/can.toml",
        "config/gps.toml",
    ] {
        springride()
            .args(["validate", "--config", example])
            .assert()
            .success();
    }
}

/// `synth` stamps each sample with data time: `--start` (default 2026-01-01T00:00:00Z) plus
/// its sample time, as `host_time_ns` and as the MCAP `log_time` (read with the `mcap` crate).
#[test]
fn synth_files_carry_data_time_from_the_start_option() {
    let dir = tempfile::tempdir().unwrap();
    let default = synth(dir.path(), "rural", 2, 7);
    let custom = dir.path().join("custom.mcap");
    springride()
        .args(["synth", "--road", "rural", "--seconds", "2", "--seed", "7"])
        .args(["--start", "2030-05-01T12:00:00.5+02:00"])
        .arg(&custom)
        .assert()
        .success();
    // 2030-05-01T10:00:00.5Z
    let custom_start: i64 = 1_903_860_000_500_000_000;
    for (path, start) in [
        (&default, springride::event::DEFAULT_START_NS),
        (&custom, custom_start),
    ] {
        let bytes = std::fs::read(path).unwrap();
        let mut n = 0i64;
        let mut others = 0i64;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic != "/accel/raw" {
                // The 10 Hz GPS track and speed, at their own data time from the start.
                assert!(
                    ["/gps", "/gps/status", "/speed"].contains(&m.channel.topic.as_str()),
                    "{}",
                    m.channel.topic
                );
                assert_eq!((m.log_time as i64 - start) % 100_000_000, 0);
                others += 1;
                continue;
            }
            assert_eq!(m.log_time as i64, start + n * 1_000_000, "sample {n}");
            n += 1;
        }
        assert_eq!(n, 2000);
        assert_eq!(others, 3 * 20);
        let s = mcap_samples(path);
        assert!(s
            .iter()
            .all(|s| s.host_time_ns == start + s.seq as i64 * 1_000_000));
    }
    assert_eq!(
        springride::event::DEFAULT_START_NS,
        1_767_225_600_000_000_000,
        "2026-01-01T00:00:00Z"
    );
    let o = springride()
        .args(["synth", "--start", "yesterday", "x.mcap"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--start"));
}

#[test]
fn synth_live_layout_is_the_daemons_with_the_same_samples_and_results() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for layout in ["full", "live"] {
        let sub = dir.path().join(layout);
        std::fs::create_dir(&sub).unwrap();
        springride()
            .current_dir(&sub)
            .args(["synth", "--road", "rural", "--seconds", "20", "--seed", "3"])
            .args(["--layout", layout, "drive.mcap"])
            .assert()
            .success();
        files.push(sub.join("drive.mcap"));
    }
    let (full, live) = (&files[0], &files[1]);
    // The samples as the reader restores them are the same, value for value.
    let samples = mcap_samples(full);
    assert_eq!(samples.len(), 20_000);
    assert_eq!(mcap_samples(live), samples);
    // Live: zstd chunks, MCAP `sequence` 0 (lean payloads); full: lz4 and the sample's seq.
    for (path, compression, lean) in [(full, "lz4", false), (live, "zstd", true)] {
        let bytes = std::fs::read(path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(!summary.chunk_indexes.is_empty());
        assert!(summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == compression));
        let seqs: Vec<u32> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/accel/raw")
            .map(|m| m.sequence)
            .collect();
        assert_eq!(seqs.iter().all(|&s| s == 0), lean, "{compression}");
    }
    let (full_len, live_len) = (
        std::fs::metadata(full).unwrap().len(),
        std::fs::metadata(live).unwrap().len(),
    );
    assert!(
        live_len * 10 < full_len * 7,
        "live {live_len} B, full {full_len} B"
    );
    // `analyze` gives the same report, byte for byte (same relative name, same label).
    let reports: Vec<_> = files
        .iter()
        .map(|f| {
            let o = springride()
                .current_dir(f.parent().unwrap())
                .args([
                    "--log",
                    "error",
                    "analyze",
                    "--format",
                    "json",
                    "drive.mcap",
                ])
                .output()
                .unwrap();
            assert!(o.status.success());
            o.stdout
        })
        .collect();
    assert!(!reports[0].is_empty());
    assert_eq!(reports[0], reports[1]);
}

#[test]
fn bundled_fixtures_are_what_their_documented_commands_make() {
    let dir = tempfile::tempdir().unwrap();
    for (road, seed) in [("residential", 1), ("rural", 2)] {
        let fresh = synth(dir.path(), road, 60, seed);
        let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/{road}.mcap"));
        let (a, b) = (mcap_samples(&fresh), mcap_samples(&bundled));
        assert_eq!(a.len(), 60_000);
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.az_mps2.to_bits() == y.az_mps2.to_bits()
                && x.seq == y.seq
                && x.host_time_ns == y.host_time_ns),
            "fixtures/{road}.mcap differs from `springride synth --road {road} --seconds 60 --seed {seed}`"
        );
        assert_eq!(a.len(), b.len());
        // The GPS track and the speed too (600 of each: 10 Hz).
        let others = |p: &Path| -> Vec<SourceEvent> {
            read_events(p)
                .unwrap()
                .filter_map(|e| match e.unwrap() {
                    RecordedEvent::Source(ev @ (SourceEvent::Fix(_) | SourceEvent::Speed(_))) => {
                        Some(ev)
                    }
                    _ => None,
                })
                .collect()
        };
        let fresh_others = others(&fresh);
        assert_eq!(fresh_others.len(), 1200, "{road}");
        assert_eq!(
            fresh_others,
            others(&bundled),
            "fixtures/{road}.mcap: /gps or /speed"
        );
    }
}

#[test]
fn analyze_with_a_trained_model_adds_the_prediction() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    let table = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper_table2.csv");
    springride()
        .arg("train")
        .arg(&table)
        .arg("--out")
        .arg(&model)
        .assert()
        .success();
    let input = synth(dir.path(), "residential", 20, 3);
    let o = springride()
        .args([
            "analyze",
            "--segment",
            "whole",
            "--stiffness-n-per-mm",
            "16,24",
            "--format",
            "json",
            "--model",
        ])
        .arg(&model)
        .arg(&input)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let segs = json_lines(&String::from_utf8(o.stdout).unwrap());
    let m = springride::model_file::load(&model).unwrap();
    for v in segs[0]["variants"].as_array().unwrap() {
        let fnat = v["natural_frequency_hz"].as_f64().unwrap();
        let life = v["blocks_to_failure"].as_f64().unwrap();
        let aw = v["aw_mps2"].as_f64().unwrap();
        let pred = v["predicted_aw_mps2"].as_f64().expect("prediction present");
        assert_eq!(pred, m.predict_aw(fnat, life));
        let diff = v["predicted_minus_measured_mps2"].as_f64().unwrap();
        assert!((diff - (pred - aw)).abs() < 1e-12);
    }
}

/// One clock for every file name: a paced replay (x60) of data that starts at a known time
/// (synth's 2026-01-01T00:00:00Z) with rotation every 10 s of data writes files named by the
/// data time of their first sample (not the wall clock at start for the first and the data
/// time for the others), so the names sort in data order; the results file and its summary
/// take the same clock.
#[test]
fn rotated_replay_names_every_file_by_its_first_samples_data_time() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "rural", 45, 3);
    let rec = dir.path().join("rec");
    let cfg = dir.path().join("replay.toml");
    std::fs::write(
        &cfg,
        format!(
            "[vehicle]\nname = \"soak\"\n[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\nspeed = 60.0\n\
             [recorder]\nmax_file_duration_s = 10.0\n",
            input.display().to_string()
        ),
    )
    .unwrap();
    let o = springride()
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--output-dir")
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut files = mcap_files(&rec);
    files.sort();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "soak_20260101T000000Z_000.mcap",
            "soak_20260101T000010Z_001.mcap",
            "soak_20260101T000020Z_002.mcap",
            "soak_20260101T000030Z_003.mcap",
            "soak_20260101T000040Z_004.mcap",
        ]
    );
    let mut last_seq = None;
    for (i, (f, name)) in files.iter().zip(&names).enumerate() {
        let samples = mcap_samples(f);
        let first = samples.first().expect("a sample");
        assert_eq!(
            *name,
            springride::recording::file_name("soak", first.host_time_ns as u64, i as u32),
            "named by its first sample's data time"
        );
        // sorted by name = data order: the first sample follows the previous file's last
        if let Some(prev) = last_seq {
            assert_eq!(first.seq, prev + 1, "{name}");
        }
        last_seq = samples.last().map(|s| s.seq);
    }
    assert!(rec.join("soak_20260101T000000Z_results.jsonl").exists());
    assert!(rec
        .join("soak_20260101T000000Z_results.summary.json")
        .exists());
}

/// `--qa off` and `[analysis.qa] mode = "off"`: the segments' `qa` says only the mode, and
/// every other field is that of the default (`report`) run.
#[test]
fn qa_off_from_the_flag_and_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let input = synth(dir.path(), "rural", 20, 4);
    let cfg = dir.path().join("qa-off.toml");
    std::fs::write(&cfg, "[analysis.qa]\nmode = \"off\"\n").unwrap();
    let analyze = |args: &[&str]| {
        let o = springride()
            .arg("analyze")
            .args(args)
            .args(["--segment", "10", "--format", "json"])
            .arg(&input)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json_lines(&String::from_utf8(o.stdout).unwrap())
    };
    let report = analyze(&[]);
    assert_eq!(report.len(), 2);
    let config = cfg.to_str().unwrap();
    for off in [analyze(&["--qa", "off"]), analyze(&["--config", config])] {
        assert_eq!(off.len(), report.len());
        for (o, r) in off.iter().zip(&report) {
            assert_eq!(o["qa"], serde_json::json!({"mode": "off"}));
            assert_eq!(r["qa"]["mode"], "report");
            let (mut o, mut r) = (o.clone(), r.clone());
            o.as_object_mut().unwrap().remove("qa");
            r.as_object_mut().unwrap().remove("qa");
            assert_eq!(o, r);
        }
    }
}
