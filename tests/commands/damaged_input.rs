//! Damaged and self-contradicting input through the `springride` binary (issue 13, input side):
//! bad rows are counted, not fatal; implausible samples are skipped; a given sample rate that
//! the time stamps contradict is an error naming both; extrapolated predictions are marked;
//! `validate` checks what `run` checks; `analyze` memory stays bounded with many segments; a
//! closed stdout ends a command quietly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use crate::common::{jsonl, repo, springride, text};

fn run(args: &[&str]) -> Output {
    springride()
        .args(args)
        .env("SPRINGRIDE_LOG", "warn")
        .output()
        .unwrap()
}

/// JSON Lines of `analyze --format json`.
/// A deterministic 1 kHz road-like signal (sum of sines, a few m/s²).
fn accel(i: usize) -> f64 {
    let t = i as f64 * 1e-3;
    3.0 * (2.0 * std::f64::consts::PI * 1.3 * t).sin()
        + 1.5 * (2.0 * std::f64::consts::PI * 11.0 * t + 0.4).sin()
        + 0.4 * (2.0 * std::f64::consts::PI * 47.0 * t).cos()
}

/// `rows` rows of `time_s,accel_mps2`, time = i·`dt_unit` (1e-3 for seconds); `edit(i)` may
/// replace a row's text (`Some("")` drops it).
fn write_csv(
    path: &Path,
    rows: usize,
    dt_unit: f64,
    edit: impl Fn(usize) -> Option<String>,
) -> PathBuf {
    let mut s = String::from("time_s,accel_mps2\n");
    for i in 0..rows {
        match edit(i) {
            Some(line) if line.is_empty() => {}
            Some(line) => {
                s.push_str(&line);
                s.push('\n');
            }
            None => s.push_str(&format!("{},{}\n", i as f64 * dt_unit, accel(i))),
        }
    }
    std::fs::write(path, s).unwrap();
    path.to_path_buf()
}

#[test]
fn one_bad_cell_in_10000_rows_is_counted_and_skipped_and_strict_refuses() {
    let dir = tempfile::tempdir().unwrap();
    let bad = write_csv(&dir.path().join("bad.csv"), 10_000, 1e-3, |i| match i {
        1234 => Some("1.234,abc".into()),
        5000 => Some(format!("5.0,{}", f64::NAN)),
        _ => None,
    });
    let out = run(&[
        "analyze",
        bad.to_str().unwrap(),
        "--segment",
        "whole",
        "--format",
        "json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let segs = jsonl(&out.stdout);
    assert_eq!(segs.len(), 1);
    let s = &segs[0];
    assert_eq!(s["samples"], 9_998);
    assert_eq!(s["bad_rows"], 2);
    let q: Vec<&str> = s["quality"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(q.contains(&"bad_rows"), "{q:?}");
    assert!(s["evaluated"].as_bool().unwrap());
    assert!(s["variants"][0]["aw_mps2"].as_f64().unwrap() > 0.0);
    let err = text(&out.stderr);
    // Line numbers count the header: data row i is on line i + 2.
    assert!(
        err.contains("2 bad row(s)")
            && err.contains("line 1236")
            && err.contains("\"abc\"")
            && err.contains("line 5002")
            && err.contains("not finite"),
        "{err}"
    );

    let strict = run(&[
        "analyze",
        bad.to_str().unwrap(),
        "--segment",
        "whole",
        "--strict",
    ]);
    assert!(!strict.status.success());
    let err = text(&strict.stderr);
    assert!(
        err.contains("line 1236") && err.contains("--strict"),
        "{err}"
    );
    // The error names the file once (the typed error reaches the CLI edge, not its text).
    let line = error_line(&err);
    assert_eq!(line.matches("bad.csv").count(), 1, "{line}");
}

/// The `error: ` line the CLI prints last.
fn error_line(stderr: &str) -> &str {
    stderr
        .lines()
        .rfind(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line in {stderr}"))
}

#[test]
fn bundled_candump_fixture_replays_through_the_cli() {
    // The log has a junk line (`12X#0102`, line 12): it used to stop the whole file.
    let log = repo("fixtures/can/accel_fl.log");
    let cfg = repo("config/can.toml");
    let out = run(&[
        "analyze",
        log.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let segs = jsonl(&out.stdout);
    assert_eq!(segs.len(), 1);
    assert_eq!(segs[0]["bad_rows"], 1);
    // 12 frames of ID 0x123, one of them too short for the signal (a malformed frame).
    assert_eq!(segs[0]["samples"], 10);
    assert!(
        text(&out.stderr).contains("line 12"),
        "{}",
        text(&out.stderr)
    );
    let strict = run(&[
        "analyze",
        log.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--strict",
    ]);
    assert!(!strict.status.success());
    let err = text(&strict.stderr);
    let line = error_line(&err);
    assert!(
        line.contains("line 12") && line.contains("--strict"),
        "{line}"
    );
    assert_eq!(line.matches("accel_fl.log").count(), 1, "{line}");
}

/// a_w etc. of the one segment of `analyze --segment whole --format json`.
fn whole(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "analyze",
        path.to_str().unwrap(),
        "--segment",
        "whole",
        "--format",
        "json",
        "--stiffness-n-per-mm",
        "14,24",
    ];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    jsonl(&out.stdout).remove(0)
}

#[test]
fn a_single_huge_sample_is_skipped_not_an_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let n = 8_000;
    let clean = write_csv(&dir.path().join("clean.csv"), n, 1e-3, |i| {
        (i == 4321).then(String::new)
    });
    let reference = whole(&clean, &[]);
    for spike in ["1e160", "1e300", "-1e300", "600"] {
        let spiked = write_csv(&dir.path().join("spiked.csv"), n, 1e-3, |i| {
            (i == 4321).then(|| format!("{},{spike}", i as f64 * 1e-3))
        });
        let s = whole(&spiked, &[]);
        assert_eq!(s["out_of_range_samples"], 1, "{spike}");
        assert!(s["quality"]
            .as_array()
            .unwrap()
            .iter()
            .any(|q| q == "out_of_range_samples"));
        // Skipping the sample is the same as the row not being there: bit for bit.
        for k in 0..2 {
            let aw = s["variants"][k]["aw_mps2"].as_f64().unwrap();
            assert!(aw.is_finite() && aw > 0.1, "{spike}: a_w {aw}");
            assert_eq!(aw, reference["variants"][k]["aw_mps2"].as_f64().unwrap());
            assert_eq!(
                s["variants"][k]["damage"],
                reference["variants"][k]["damage"]
            );
        }
        let rms = s["input"]["rms_mps2"].as_f64().unwrap();
        assert_eq!(rms, reference["input"]["rms_mps2"].as_f64().unwrap());
        assert!(s["input"]["kurtosis"].as_f64().unwrap().is_finite());
    }
    // A wider sensor range keeps the 600 m/s² sample.
    let cfg = dir.path().join("wide.toml");
    std::fs::write(&cfg, "[analysis]\nmax_abs_accel_mps2 = 2000.0\n").unwrap();
    let spiked = write_csv(&dir.path().join("spiked.csv"), n, 1e-3, |i| {
        (i == 4321).then(|| format!("{},600", i as f64 * 1e-3))
    });
    let s = whole(&spiked, &["--config", cfg.to_str().unwrap()]);
    assert!(s.get("out_of_range_samples").is_none());
    assert!(
        s["input"]["rms_mps2"].as_f64().unwrap() > reference["input"]["rms_mps2"].as_f64().unwrap()
    );
}

#[test]
fn a_given_rate_that_contradicts_the_time_stamps_is_an_error_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let f = write_csv(&dir.path().join("khz.csv"), 6_000, 1e-3, |_| None);
    let p = f.to_str().unwrap();
    let out = run(&["analyze", p, "--sample-rate-hz", "500"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("500 Hz") && err.contains("1000 Hz") && err.contains("--force-sample-rate"),
        "{err}"
    );
    // Within 1 %: accepted; forced: accepted with a warning.
    assert!(run(&["analyze", p, "--sample-rate-hz", "1005"])
        .status
        .success());
    let forced = run(&[
        "analyze",
        p,
        "--sample-rate-hz",
        "500",
        "--force-sample-rate",
    ]);
    assert!(forced.status.success(), "{}", text(&forced.stderr));
    assert!(text(&forced.stderr).contains("forced"));

    // Milliseconds in the time column: a hint, not a stiffness-variant error.
    let ms = write_csv(&dir.path().join("ms.csv"), 6_000, 1.0, |_| None);
    let out = run(&["analyze", ms.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("milliseconds") && err.contains("ms.csv") && !err.contains("stiffness"),
        "{err}"
    );
}

#[test]
fn live_sources_use_their_configured_rate() {
    use springride::app::daemon::model_sample_rate_hz;
    let dir = tempfile::tempdir().unwrap();
    let serial = dir.path().join("serial.toml");
    std::fs::write(
        &serial,
        "[source]\nkind = \"serial\"\n[source.serial]\ndevice = \"/dev/ttyACM9\"\nsample_rate_hz = 500.0\n",
    )
    .unwrap();
    let cfg = springride::config::Config::load(&serial).unwrap();
    assert_eq!(model_sample_rate_hz(&cfg, false).unwrap(), 500.0);
    let mut contradicting = cfg.clone();
    contradicting.analysis.sample_rate_hz = Some(1000.0);
    let e = model_sample_rate_hz(&contradicting, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("500") && e.contains("1000"), "{e}");
    assert_eq!(model_sample_rate_hz(&contradicting, true).unwrap(), 1000.0);

    let can_text = std::fs::read_to_string(repo("config/can.toml"))
        .unwrap()
        .replace("sample_rate_hz = 1000.0", "sample_rate_hz = 2000.0");
    assert!(can_text.contains("sample_rate_hz = 2000.0"));
    let can = springride::config::Config::from_toml(&can_text, Path::new("can.toml")).unwrap();
    assert_eq!(model_sample_rate_hz(&can, false).unwrap(), 2000.0);
}

fn train_model(dir: &Path) -> PathBuf {
    let model = dir.join("model.json");
    let out = springride()
        .arg("train")
        .arg(repo("fixtures/paper_table2.csv"))
        .arg("--out")
        .arg(&model)
        .args(["--seed", "3", "--restarts", "2", "--repeats", "1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    model
}

#[test]
fn predictions_outside_the_training_range_are_marked() {
    let dir = tempfile::tempdir().unwrap();
    let model = train_model(dir.path());
    let m = model.to_str().unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    // Table 2 spans f_n 0.92..1.81 Hz (approximately) and lives 4.92e2..8.33e8 blocks.
    let tr = &v["training_range"];
    assert!(
        tr["blocks_to_failure"]["min"].as_f64().unwrap() == 4.92e2,
        "{tr}"
    );
    assert!(
        tr["blocks_to_failure"]["max"].as_f64().unwrap() == 8.33e8,
        "{tr}"
    );
    let predict = |f: &str, n: &str, model: &str| {
        run(&[
            "predict",
            "--model",
            model,
            "--natural-frequency-hz",
            f,
            "--life-blocks",
            n,
            "--json",
        ])
    };
    let out = predict("5", "1e30", m);
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["extrapolated"], true);
    let err = text(&out.stderr);
    assert!(
        err.contains("extrapolation") && err.contains("f_n 5 Hz") && err.contains("life"),
        "{err}"
    );
    let inside = predict("1.2", "1e5", m);
    let j: serde_json::Value = serde_json::from_slice(&inside.stdout).unwrap();
    assert_eq!(j["extrapolated"], false);
    assert!(!text(&inside.stderr).contains("extrapolation"));

    // An older model file without the range loads with a warning and is still checked.
    let mut old = v.clone();
    old.as_object_mut().unwrap().remove("training_range");
    let old_path = dir.path().join("old.json");
    std::fs::write(&old_path, old.to_string()).unwrap();
    let out = predict("5", "1e30", old_path.to_str().unwrap());
    assert!(out.status.success());
    assert!(text(&out.stderr).contains("no training range"));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["extrapolated"], true);

    // analyze --model marks each variant; a very stiff spring (f_n ≈ 3.3 Hz) is outside.
    let out = run(&[
        "analyze",
        repo("fixtures/rural.mcap").to_str().unwrap(),
        "--segment",
        "whole",
        "--format",
        "json",
        "--model",
        m,
        "--stiffness-n-per-mm",
        "20,150",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = jsonl(&out.stdout).remove(0);
    assert_eq!(s["variants"][1]["extrapolated"], true);
    assert!(s["variants"][0]["extrapolated"].is_boolean());
    assert!(text(&out.stderr).contains("extrapolation"));
}

#[test]
fn validate_checks_what_run_checks_at_start_up() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good_csv = write_csv(&d.join("ok.csv"), 2_000, 1e-3, |_| None);
    let validate = |toml: &str| {
        let p = d.join("cfg.toml");
        std::fs::write(&p, toml).unwrap();
        run(&["validate", "--config", p.to_str().unwrap()])
    };
    let replay = |files: &str, analysis: &str| {
        format!("[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{files}]\n[analysis]\n{analysis}")
    };
    let ok = validate(&replay(&format!("{:?}", good_csv), ""));
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    for (what, toml, needle) in [
        (
            "missing replay file",
            replay(&format!("{:?}, \"/nonexistent/x.csv\"", good_csv), ""),
            "/nonexistent/x.csv",
        ),
        (
            "missing model",
            replay(
                &format!("{:?}", good_csv),
                "model = \"/nonexistent/m.json\"\n",
            ),
            "m.json",
        ),
        (
            "missing segments file",
            replay(
                &format!("{:?}", good_csv),
                "segments_file = \"/nonexistent/seg.csv\"\n",
            ),
            "seg.csv",
        ),
        (
            "contradicting rate",
            replay(&format!("{:?}", good_csv), "sample_rate_hz = 500.0\n"),
            "500 Hz",
        ),
    ] {
        let out = validate(&toml);
        assert!(!out.status.success(), "{what}: validate passed");
        let err = text(&out.stderr);
        assert!(err.contains(needle), "{what}: {err}");
    }
    let serial =
        "[source]\nkind = \"serial\"\n[source.serial]\ndevice = \"/dev/ttyNOPE42\"\n".to_string();
    let out = validate(&serial);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("/dev/ttyNOPE42"));
}

/// Exit status and peak RSS (KiB) of `springride ARGS`, as GNU time reports it. Measured
/// through `/usr/bin/time` (installed by .ci/test) rather than this process's `wait4`: a child
/// forked from the big test process starts with the parent's resident pages counted.
fn peak_rss_kib(args: &[&std::ffi::OsStr]) -> (bool, i64) {
    let bin = assert_cmd::cargo::cargo_bin("springride");
    let out = Command::new("/usr/bin/time")
        .arg("-v")
        .arg(bin)
        .args(args)
        .stdout(Stdio::null())
        .output()
        .expect("/usr/bin/time (Debian package `time`)");
    let err = text(&out.stderr);
    let rss = err
        .lines()
        .find_map(|l| l.trim().strip_prefix("Maximum resident set size (kbytes):"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no RSS in {err}"));
    (out.status.success(), rss)
}

#[test]
fn analyze_memory_is_bounded_with_6000_segments() {
    // Every 10 ms segment evaluated (min_segment_s = 0): 6,000 × 10 variant results, which
    // took 210 MB when analyze held them all.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("min0.toml");
    std::fs::write(&cfg, "[analysis]\nmin_segment_s = 0.0\n").unwrap();
    let input = repo("fixtures/residential.mcap");
    for format in ["json", "table"] {
        let args: Vec<&std::ffi::OsStr> = vec![
            "analyze".as_ref(),
            input.as_os_str(),
            "--segment".as_ref(),
            "0.01".as_ref(),
            "--format".as_ref(),
            format.as_ref(),
            "--config".as_ref(),
            cfg.as_os_str(),
            "--out".as_ref(),
            dir.path().as_os_str(),
        ];
        let (ok, rss) = peak_rss_kib(&args);
        assert!(ok);
        assert!(rss < 50 * 1024, "{format}: peak RSS {rss} KiB");
        let jsonl = std::fs::read_to_string(dir.path().join("results.jsonl")).unwrap();
        assert_eq!(jsonl.lines().count(), 6_000);
        let csv = std::fs::read_to_string(dir.path().join("segments.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 6_000 * 10);
    }
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    use std::os::unix::process::ExitStatusExt;
    for args in [
        vec![
            "inspect",
            "fixtures/rural.mcap",
            "fixtures/residential.mcap",
        ],
        vec![
            "analyze",
            "fixtures/rural.mcap",
            "--segment",
            "1",
            "--format",
            "json",
        ],
    ] {
        let mut child = springride()
            .current_dir(repo("."))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = text(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            out.status.success() || out.status.signal() == Some(libc::SIGPIPE),
            "{args:?}: {:?} {err}",
            out.status
        );
    }
}

/// Input damage and bad rows reported while no segment is open and followed by none (here:
/// after the last listed segment of a segments file, at the end of the last input) are not
/// lost: the drive summary, whose whole-drive results cover those samples, lists every input
/// damage of the drive with its input and counts every bad row — the same through the
/// per-input evaluators of `--jobs N` — and the console summary prints them.
#[test]
fn damage_after_the_last_segment_reaches_the_drive_summary() {
    use springride::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
    use springride::evaluate::report::{summary_json, summary_tail};
    use springride::evaluate::segment::SegmentSpec;
    use springride::evaluate::AnalysisConfig;
    use springride::event::{Diagnostic, DiagnosticKind, SourceEvent};
    use springride::Sample;

    let fs = 1000.0;
    let cfg = AnalysisConfig::default();
    let specs = || {
        Some(vec![SegmentSpec {
            start_s: 0.0,
            end_s: 6.0,
            label: "listed".into(),
        }])
    };
    let diag = |kind| {
        SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns: 0,
            kind,
            detail: String::new(),
        })
    };
    // Two inputs: 10 s each, the segment covers 0–6 s of each; the second ends with a bad row
    // and a truncation 4 s after its segment closed. The first has a corrupt chunk inside its
    // segment (that one the segment reports as well).
    let inputs: Vec<(&str, Vec<SourceEvent>)> = (0..2u64)
        .map(|k| {
            let mut ev: Vec<SourceEvent> = (0..10_000u64)
                .map(|i| {
                    let a = (i as f64 * 0.013).sin() * 2.0 + (i as f64 * 0.21).sin();
                    SourceEvent::Sample(Sample::vertical(i, Some(i * 1000), a))
                })
                .collect();
            if k == 0 {
                let chunk = DiagnosticKind::CorruptChunk {
                    offset: 777,
                    start_ns: 1,
                    end_ns: 2,
                };
                ev.insert(3000, diag(chunk));
            } else {
                ev.push(diag(DiagnosticKind::BadRow));
                ev.push(diag(DiagnosticKind::Truncated {
                    valid_end: 1234,
                    file_len: 2000,
                }));
            }
            (if k == 0 { "first" } else { "second" }, ev)
        })
        .collect();

    let mut e = Evaluator::new(&cfg, fs, specs(), None).unwrap();
    let mut segs: Vec<SegmentReport> = Vec::new();
    for (label, events) in &inputs {
        segs.extend(e.begin_input(label));
        for ev in events {
            segs.extend(e.push_event(ev));
        }
    }
    let (last, summary) = e.finish();
    segs.extend(last);
    assert_eq!(segs.len(), 2);
    assert_eq!(
        segs[0].damage,
        ["corrupt chunk at byte 777 skipped: log time 1..=2 ns lost"]
    );
    assert!(segs[1].damage.is_empty() && segs[1].bad_rows == 0);

    let want_damage = [
        "first: corrupt chunk at byte 777 skipped: log time 1..=2 ns lost",
        "second: truncated at byte 1234",
    ];
    let check = |s: &DriveSummary| {
        assert_eq!(s.input_damage, want_damage);
        assert_eq!(s.bad_rows, 1);
        let json: serde_json::Value = serde_json::from_str(&summary_json(s)).unwrap();
        assert_eq!(json["input_damage"][1], want_damage[1]);
        assert_eq!(json["bad_rows"], 1);
        let tail = summary_tail(s);
        assert!(tail.contains("second: truncated at byte 1234"), "{tail}");
        assert!(tail.contains("1 bad row"), "{tail}");
    };
    check(&summary);

    // The per-input path of `--jobs N` gives the same summary.
    let mut run = Evaluator::new(&cfg, fs, specs(), None).unwrap();
    for (label, events) in &inputs {
        let mut one = Evaluator::for_one_input(&cfg, fs, specs(), None).unwrap();
        let mut reports: Vec<SegmentReport> = one.begin_input(label).into_iter().collect();
        for ev in events {
            reports.extend(one.push_event(ev));
        }
        let (last, tail) = one.finish_input();
        reports.extend(last);
        run.absorb_input(&mut reports, Some(tail));
    }
    let (_, parallel) = run.finish();
    check(&parallel);
    assert_eq!(parallel, summary);
}

/// A segment whose every sample is beyond `max_abs_accel_mps2` has nothing to evaluate:
/// `evaluated: false`, no variants, flagged (not a_w 0 and "not uncomfortable").
#[test]
fn a_segment_of_only_out_of_range_samples_is_not_evaluated() {
    let dir = tempfile::tempdir().unwrap();
    let f = write_csv(&dir.path().join("railed.csv"), 8_000, 1e-3, |i| {
        Some(format!("{},600", i as f64 * 1e-3))
    });
    let s = whole(&f, &[]);
    assert_eq!(s["out_of_range_samples"], 8_000);
    assert_eq!(s["evaluated"], false, "{s}");
    assert_eq!(s["variants"].as_array().unwrap().len(), 0, "{s}");
    let quality: Vec<&str> = s["quality"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q.as_str().unwrap())
        .collect();
    assert_eq!(quality, ["out_of_range_samples"]);
    assert_eq!(s["not_evaluated_reason"], "no_usable_samples", "{s}");
    // The console says why, with a warning; nothing is called comfortable anywhere.
    let out = run(&["analyze", f.to_str().unwrap(), "--segment", "whole"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("not evaluated: no usable sample (every one beyond max_abs_accel_mps2"),
        "{stdout}"
    );
    assert!(!stdout.contains("uncomfortable"), "{stdout}");
    assert!(
        text(&out.stderr).contains("segment not evaluated: no usable sample"),
        "{}",
        text(&out.stderr)
    );
    let dir2 = dir.path().join("out");
    let out = run(&[
        "analyze",
        f.to_str().unwrap(),
        "--segment",
        "whole",
        "--out",
        dir2.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["labels"].as_array().map(Vec::len),
        Some(0),
        "{summary}"
    );
    let rows = jsonl(&std::fs::read(dir2.join("results.jsonl")).unwrap());
    assert_eq!(rows[0]["not_evaluated_reason"], "no_usable_samples");
}

/// A segment shorter than `min_segment_s` says so in `not_evaluated_reason`.
#[test]
fn a_too_short_segment_says_why_it_was_not_evaluated() {
    let dir = tempfile::tempdir().unwrap();
    let f = write_csv(&dir.path().join("short.csv"), 500, 1e-3, |_| None);
    let s = whole(&f, &[]);
    assert_eq!(s["evaluated"], false, "{s}");
    assert_eq!(s["not_evaluated_reason"], "too_short", "{s}");
}
