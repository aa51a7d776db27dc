//! springride's CAN decoding against cantools (Python, pinned in tests/python/requirements.txt).
//!
//! tests/python/cantools_crosscheck.py encodes frames with known random values for every
//! message of tests/can/crosscheck.dbc and tests/can/cp1252.dbc (every multiplexer value in
//! turn, including values that select other signals or none; values outside [min|max]; FD
//! 64-byte frames; extended IDs; frames of the same ID number as a standard frame; the J1939
//! PGN with other priorities and source addresses) into one candump log, decodes that log
//! with cantools and writes what cantools read. Here the same log is replayed through
//! springride's CAN decoding — the `CanDecoder` the SocketCAN source uses, through the
//! candump reader, and once through `springride run` to an MCAP file — and every signal's
//! samples must equal cantools' values: the same count, bit-identical for integer signals,
//! within float rounding for float signals, the same number of out-of-range values.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;
use springride::codec::dbc::DbcFile;
use springride::event::{DiagnosticKind, SourceEvent};
use springride::recording::{read_events, RecordedEvent};
use springride::sources::can::{CanConfig, CounterRef, DbcEncoding, SignalRef};
use springride::sources::candump::CandumpReader;

use crate::common::dbc_can_config;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn dbc_path(name: &str) -> PathBuf {
    root().join("tests/can").join(name)
}

/// Run the cantools script once per test binary; returns (log path, expected.json).
fn reference() -> &'static (PathBuf, Value) {
    static REF: OnceLock<(PathBuf, Value)> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cantools_crosscheck");
        let out = Command::new("python3")
            .arg(root().join("tests/python/cantools_crosscheck.py"))
            .arg(&dir)
            .output()
            .expect("run python3");
        assert!(
            out.status.success(),
            "cantools reference failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let expected: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap())
                .unwrap();
        assert_eq!(expected["cantools_version"], "45.1.0");
        (dir.join("crosscheck.log"), expected)
    })
}

fn config(case: &Value, j1939: bool) -> CanConfig {
    let mut cfg = dbc_can_config(
        dbc_path(case["dbc"].as_str().unwrap()),
        case["message"].as_str().unwrap(),
        case["signal"].as_str().unwrap(),
    );
    cfg.fd = case["fd"].as_bool().unwrap();
    cfg.mps2_per_unit = Some(1.0); // compare in the DBC's own unit
    cfg.j1939_pgn = j1939;
    cfg
}

struct Replayed {
    values: Vec<f64>,
    seqs: Vec<u64>,
    out_of_range_diags: u64,
    gaps: u64,
    stats: springride::sources::can::CanStats,
}

fn replay(log: &Path, cfg: &CanConfig) -> Replayed {
    let mut reader = CandumpReader::open(log, cfg).unwrap();
    let mut r = Replayed {
        values: Vec::new(),
        seqs: Vec::new(),
        out_of_range_diags: 0,
        gaps: 0,
        stats: Default::default(),
    };
    for ev in reader.by_ref() {
        match ev.expect("the log parses") {
            SourceEvent::Sample(s) => {
                r.values.push(s.az_mps2);
                r.seqs.push(s.seq);
            }
            SourceEvent::Diagnostic(d) => match d.kind {
                DiagnosticKind::OutOfRange => r.out_of_range_diags += 1,
                DiagnosticKind::Gap { .. } => r.gaps += 1,
                other => panic!("unexpected diagnostic {other:?}: {}", d.detail),
            },
            SourceEvent::Marker(_) => {}
            other => panic!("a candump log has no position or speed: {other:?}"),
        }
    }
    r.stats = reader.stats().clone();
    r
}

fn expected_values(case: &Value) -> Vec<f64> {
    case["bits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| f64::from_bits(b.as_u64().unwrap()))
        .collect()
}

fn assert_matches(key: &str, case: &Value, got: &Replayed) {
    let want = expected_values(case);
    assert_eq!(got.values.len(), want.len(), "{key}: sample count");
    let is_float = case["is_float"].as_bool().unwrap();
    for (i, (g, w)) in got.values.iter().zip(&want).enumerate() {
        if is_float {
            // Same IEEE value, same scale/offset arithmetic: allow a few ulps of rounding.
            assert!(
                (g - w).abs() <= 4.0 * f64::EPSILON * w.abs().max(f64::MIN_POSITIVE),
                "{key}[{i}]: {g} vs cantools {w}"
            );
        } else {
            assert_eq!(g.to_bits(), w.to_bits(), "{key}[{i}]: {g} vs cantools {w}");
        }
    }
    let oor = case["out_of_range"].as_u64().unwrap();
    assert_eq!(got.stats.out_of_range, oor, "{key}: out-of-range count");
    assert_eq!(
        got.out_of_range_diags, oor,
        "{key}: out-of-range diagnostics"
    );
    // Frames of the message that select other signals: skipped, neither samples nor gaps.
    let frames = case["message_frames"].as_u64().unwrap();
    assert_eq!(
        got.stats.other_mux,
        frames - want.len() as u64,
        "{key}: other-multiplexer frames"
    );
    assert_eq!(got.stats.malformed, 0, "{key}");
    assert_eq!(got.gaps, 0, "{key}: a multiplexed-out frame is not a gap");
    assert_eq!(
        got.seqs,
        (0..want.len() as u64).collect::<Vec<_>>(),
        "{key}: source-counted seq"
    );
}

#[test]
fn every_signal_decodes_as_cantools_decodes_it() {
    let (log, expected) = reference();
    let cases = expected["cases"].as_object().unwrap();
    let mut checked = 0;
    let mut multiplexed = 0;
    for (key, case) in cases {
        if case["values"].as_array().unwrap().is_empty() {
            continue; // SegmentMarker.Label: no frames
        }
        let j1939 = key.starts_with("j1939:");
        let got = replay(log, &config(case, j1939));
        assert_matches(key, case, &got);
        checked += 1;
        multiplexed += usize::from(got.stats.other_mux > 0);
    }
    // Every construct was exercised.
    assert!(checked >= 30, "{checked} cases");
    assert!(multiplexed >= 10, "{multiplexed} multiplexed cases");
    for key in [
        "MuxExt.Sig12",
        "MuxExt.Sig11",
        "Float32.F32BE",
        "Float64BE.F64BE",
        "FdAccel.FdF64BE",
        "FdAccel.AccelFDBE",
        "Querlenker.AccelZ",
    ] {
        assert!(
            !cases[key]["values"].as_array().unwrap().is_empty(),
            "{key}"
        );
    }
    let oor: u64 = cases
        .values()
        .map(|c| c["out_of_range"].as_u64().unwrap())
        .sum();
    assert!(oor >= 20, "out-of-range values exercised: {oor}");
}

#[test]
fn j1939_pgn_matching_takes_other_priorities_and_source_addresses() {
    let (log, expected) = reference();
    let exact = &expected["cases"]["ExtAccel.AccelZ"];
    let pgn = &expected["cases"]["j1939:ExtAccel.AccelZ"];
    let n_exact = exact["values"].as_array().unwrap().len();
    let n_pgn = pgn["values"].as_array().unwrap().len();
    assert!(n_pgn > n_exact, "{n_pgn} vs {n_exact}");
    assert_eq!(replay(log, &config(exact, false)).values.len(), n_exact);
    assert_eq!(replay(log, &config(pgn, true)).values.len(), n_pgn);
    // A standard-ID signal cannot be matched by PGN.
    let e = config(&expected["cases"]["Plain.AccelLE"], true)
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "source.can.j1939_pgn");
    // Two messages of one PGN from two source addresses: PGN matching would mix them.
    let dir = tempfile::tempdir().unwrap();
    let two = dir.path().join("two.dbc");
    std::fs::write(
        &two,
        "BO_ 2566853172 FromSa34: 8 A\n SG_ Z : 0|16@1- (1,0) [0|0] \"g\" A\n\
         BO_ 2566853374 FromSaFe: 8 A\n SG_ Z : 0|16@1- (1,0) [0|0] \"g\" A\n",
    )
    .unwrap();
    let mut cfg = config(exact, true);
    cfg.dbc_file = Some(two);
    cfg.message = Some("FromSa34".into());
    cfg.signal = SignalRef::Dbc("Z".into());
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "source.can.j1939_pgn");
    assert!(e.to_string().contains("`FromSaFe`"), "{e}");
    cfg.j1939_pgn = false;
    cfg.validate().unwrap();
}

#[test]
fn cp1252_file_reads_as_cantools_reads_it() {
    let (_, expected) = reference();
    let path = dbc_path("cp1252.dbc");
    // The default encoding is cantools' default.
    assert_eq!(DbcEncoding::default(), DbcEncoding::Cp1252);
    let f = DbcFile::open(&path, DbcEncoding::default()).unwrap();
    let units = expected["cp1252"]["units"].as_object().unwrap();
    assert_eq!(units["AccelZ"], "m/s²");
    for (signal, unit) in units {
        let def = f.signal_def("Querlenker", signal).unwrap();
        assert_eq!(def.unit, unit.as_str().unwrap(), "{signal}");
    }
    // The unit "m/s²" (byte 0xB2) gives the m/s² conversion without mps2_per_unit.
    let mut cfg = config(&expected["cases"]["Querlenker.AccelZ"], false);
    cfg.mps2_per_unit = None;
    cfg.validate().unwrap();
    // As UTF-8 the file is refused, naming the first non-UTF-8 byte.
    let bytes = std::fs::read(&path).unwrap();
    let first = bytes.iter().position(|&b| b >= 0x80).unwrap();
    let e = DbcFile::open(&path, DbcEncoding::Utf8).err().unwrap();
    assert!(
        e.to_string().contains(&format!("byte offset {first}")),
        "{e}"
    );
    cfg.dbc_encoding = DbcEncoding::Utf8;
    assert_eq!(cfg.validate().unwrap_err().field, "source.can.dbc_encoding");
    // The TOML key.
    let t: CanConfig = toml::from_str(
        "dbc_file = \"x.dbc\"\nmessage = \"M\"\nsignal = \"S\"\ndbc_encoding = \"utf-8\"",
    )
    .unwrap();
    assert_eq!(t.dbc_encoding, DbcEncoding::Utf8);
}

#[test]
fn id_above_0x7ff_without_extended_flag_is_refused_like_cantools() {
    let (_, expected) = reference();
    let cantools_error = expected["bad_std_id_error"].as_str().unwrap();
    assert!(cantools_error.contains("NoFlag29Bit"), "{cantools_error}");
    let case = serde_json::json!({
        "signal": "AccelZ", "dbc": "bad_std_id.dbc", "message": "NoFlag29Bit", "fd": false
    });
    let e = config(&case, false).validate().unwrap_err();
    assert_eq!(e.field, "source.can.message");
    let s = e.to_string();
    assert!(
        s.contains("`NoFlag29Bit`") && s.contains("0x18EFF231"),
        "{s}"
    );
    assert!(s.contains("2565861937"), "suggests the flagged ID: {s}");
}

#[test]
fn validate_refuses_a_plain_counter_with_a_multiplexed_signal() {
    let (_, expected) = reference();
    let mut cfg = config(&expected["cases"]["MuxSimple.AccelB"], false);
    cfg.counter = Some(CounterRef::Dbc("Counter".into()));
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "source.can.counter");
    assert!(e.to_string().contains("Mux in [(1, 1)]"), "{e}");
    // The FD message is FD by VFrameFormat and by size.
    let mut fd = config(&expected["cases"]["FdAccel.AccelFD"], false);
    fd.fd = false;
    assert_eq!(fd.validate().unwrap_err().field, "source.can.fd");
}

/// `springride run` replays the log (source kind `replay`, the candump decoded with the
/// `[source.can]` table) into an MCAP file; the recorded samples and out-of-range diagnostics
/// equal cantools' decode.
#[test]
fn cli_run_records_what_cantools_decodes() {
    let (log, expected) = reference();
    for key in ["MuxExt.Sig12", "Float32.F32BE"] {
        let case = &expected["cases"][key];
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec");
        let cfg_path = dir.path().join("can.toml");
        std::fs::write(
            &cfg_path,
            format!(
                r#"[vehicle]
name = "crosscheck"
[source]
kind = "replay"
[source.replay]
files = [{log:?}]
speed = 0.0
[source.can]
dbc_file = {dbc:?}
message = {message}
signal = {signal}
[recorder]
output_dir = {out:?}
min_free_bytes = 1048576
resume_margin_bytes = 1048576
[analysis]
# A multiplexed signal arrives at a fraction of the log's frame rate; the evaluation
# (not checked here) needs a rate.
sample_rate_hz = 1000.0
"#,
                log = log.display().to_string(),
                dbc = dbc_path(case["dbc"].as_str().unwrap())
                    .display()
                    .to_string(),
                message = case["message"],
                signal = case["signal"],
                out = out.display().to_string(),
            ),
        )
        .unwrap();
        let run = Command::new(env!("CARGO_BIN_EXE_springride"))
            .args([
                "run",
                "--sample-rate-hz",
                "1000",
                "--force-sample-rate",
                "--config",
            ])
            .arg(&cfg_path)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{key}: springride run failed\n{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let mut values = Vec::new();
        let mut oor = 0;
        let mut stack = vec![out.clone()];
        while let Some(p) = stack.pop() {
            for e in std::fs::read_dir(&p).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "mcap") {
                    for ev in read_events(&p).unwrap() {
                        match ev.unwrap() {
                            RecordedEvent::Source(SourceEvent::Sample(s)) => {
                                values.push((s.seq, s.az_mps2))
                            }
                            RecordedEvent::Source(SourceEvent::Diagnostic(d))
                                if d.kind == DiagnosticKind::OutOfRange =>
                            {
                                oor += 1
                            }
                            _ => {}
                        }
                    }
                }
            }
        }
        values.sort_by_key(|v| v.0);
        let want = expected_values(case);
        assert_eq!(values.len(), want.len(), "{key}: recorded samples");
        // Both signals are in g: m/s² = value · 9.80665 (one more rounding).
        for ((_, g), w) in values.iter().zip(&want) {
            let w = w * 9.80665;
            assert!(
                (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                "{key}: {g} vs {w}"
            );
        }
        assert_eq!(
            oor,
            case["out_of_range"].as_u64().unwrap(),
            "{key}: out of range"
        );
    }
}

/// `springride validate` refuses, naming the message and signal (and the config field).
#[test]
fn validate_cli_refuses_naming_message_and_signal() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, dbc, message, signal, extra, want) in [
        (
            "can",
            "bad_std_id.dbc",
            "NoFlag29Bit",
            "AccelZ",
            "",
            ["source.can.message", "`NoFlag29Bit`"],
        ),
        (
            "replay",
            "crosscheck.dbc",
            "MuxSimple",
            "AccelB",
            "counter = \"Counter\"",
            ["source.can.counter", "`Counter`"],
        ),
    ] {
        let cfg = dir.path().join(format!("{kind}.toml"));
        std::fs::write(
            &cfg,
            format!(
                "[source]\nkind = {kind:?}\n[source.replay]\nfiles = [{log:?}]\n\
                 [source.can]\ndbc_file = {:?}\nmessage = {message:?}\nsignal = {signal:?}\n{extra}\n\
                 [analysis]\nsample_rate_hz = 1000.0\n",
                dbc_path(dbc).display().to_string(),
                log = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/can/accel_fl.log"),
            ),
        )
        .unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_springride"))
            .args(["validate", "--config"])
            .arg(&cfg)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{kind}: accepted");
        for w in want {
            assert!(err.contains(w), "{kind}: {err}");
        }
        // Without the refused part, the same file is valid.
        if kind == "replay" {
            let text = std::fs::read_to_string(&cfg)
                .unwrap()
                .replace("counter = \"Counter\"", "");
            std::fs::write(&cfg, text).unwrap();
            let ok = Command::new(env!("CARGO_BIN_EXE_springride"))
                .args(["validate", "--config"])
                .arg(&cfg)
                .output()
                .unwrap();
            assert!(
                ok.status.success(),
                "{}",
                String::from_utf8_lossy(&ok.stderr)
            );
        }
    }
}
