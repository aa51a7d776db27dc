//! Setup helpers shared by the test harnesses (`mod common;` at the root of tests/models.rs,
//! tests/formats.rs and tests/commands.rs; their areas `use crate::common::…`): the CLI binary,
//! repository paths, running a command that must succeed, JSON Lines output, evaluating synthetic
//! roads in process, recorder settings and samples for the recording tests, the Python `mcap`
//! reader, and a CAN config reading a DBC signal. Each harness uses a different subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use springride::codec::signal::ByteOrder;
use springride::config::{AnalysisConfig, SyntheticConfig};
use springride::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
use springride::event::SourceEvent;
use springride::recording::RecorderConfig;
use springride::road::RoadPreset;
use springride::sources::can::{CanConfig, InlineSignal, SignalRef};
use springride::sources::synthetic::SyntheticSamples;
use springride::Sample;

/// The sample rate of the synthetic roads, Hz.
pub const FS: f64 = 1000.0;

/// The `springride` binary Cargo built for these tests.
pub fn springride() -> Command {
    Command::new(env!("CARGO_BIN_EXE_springride"))
}

/// A path in the repository (`fixtures/…`, `config/…`, `tests/…`).
/// `springride synth --road ROAD --seconds S --seed N DIR/ROAD.mcap` (the default layout).
pub fn synth(dir: &Path, road: &str, seconds: u32, seed: u32) -> PathBuf {
    let out = dir.join(format!("{road}.mcap"));
    let status = springride()
        .args(["synth", "--road", road, "--seconds", &seconds.to_string()])
        .args(["--seed", &seed.to_string()])
        .arg(&out)
        .status()
        .expect("springride synth runs");
    assert!(status.success(), "springride synth failed");
    out
}

pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// Lossy UTF-8 text of a command's output stream.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Run `cmd`, asserting that it succeeds (else the assertion shows its stderr).
pub fn output_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    out
}

/// One JSON value per non-empty line of `stdout` (`--format json`).
pub fn jsonl(stdout: &[u8]) -> Vec<serde_json::Value> {
    std::str::from_utf8(stdout)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `seconds` of the synthetic `preset` road at [`FS`], generated in process.
pub fn road(preset: RoadPreset, seconds: f64, seed: u64) -> Vec<Sample> {
    let mut g = SyntheticSamples::new(&SyntheticConfig {
        road: preset,
        seed,
        sample_rate_hz: FS,
        speed: 0.0,
    })
    .unwrap();
    (0..(seconds * FS) as usize)
        .map(|_| g.next_sample())
        .collect()
}

/// Evaluate labelled inputs in order with one [`Evaluator`], as `analyze` does: every segment
/// report, then the drive summary.
pub fn evaluate(
    cfg: &AnalysisConfig,
    inputs: &[(&str, &[Sample])],
) -> (Vec<SegmentReport>, DriveSummary) {
    let mut e = Evaluator::new(cfg, FS, None, None).unwrap();
    let mut out = Vec::new();
    for (label, samples) in inputs {
        out.extend(e.begin_input(label));
        for s in samples.iter() {
            out.extend(e.push_event(&SourceEvent::Sample(*s)));
        }
    }
    let (last, summary) = e.finish();
    out.extend(last);
    (out, summary)
}

/// 2026-12-13T00:00:00Z in ns: the host time of the recording tests' first sample.
pub const T0_NS: i64 = 1_797_120_000 * 1_000_000_000;

/// Sample `seq` of a 1 kHz recording starting at [`T0_NS`] (monotonic clock at 5 s), vertical
/// acceleration `az_mps2` only.
pub fn sample_1khz(seq: u64, az_mps2: f64) -> Sample {
    Sample {
        seq,
        daq_time_us: Some(seq * 1000),
        host_time_ns: T0_NS + seq as i64 * 1_000_000,
        mono_time_ns: 5_000_000_000 + seq * 1_000_000,
        az_mps2,
        ax_mps2: None,
        ay_mps2: None,
    }
}

/// Recorder settings writing `vehicle`'s files into `dir` with the free-space guard off
/// (`min_free_bytes` and `resume_margin_bytes` 0, so a full test disk never pauses it); every
/// other field at its production default.
pub fn recorder_config(dir: &Path, vehicle: &str) -> RecorderConfig {
    RecorderConfig {
        output_dir: dir.to_path_buf(),
        vehicle: vehicle.into(),
        min_free_bytes: 0,
        resume_margin_bytes: 0,
        ..RecorderConfig::default()
    }
}

/// Make sure the official Python reader is importable (`import mcap, mcap_protobuf`), with the
/// way to get it: `bash .ci/test setup` makes the tests' venv and puts it first on `PATH`.
/// Nothing is installed from here (a test must not change the machine's Python).
pub fn ensure_python_mcap() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let ok = Command::new("python3")
            .args(["-c", "import mcap, mcap_protobuf"])
            .status()
            .is_ok_and(|s| s.success());
        assert!(
            ok,
            "python3 cannot import mcap and mcap_protobuf: run `bash .ci/test setup` and put \
             target/pyenv/tests/bin first on PATH (or run the tests with `bash .ci/test tests`)"
        );
    });
}

/// A CAN config (interface `vcan0`) reading `signal` of `message` in the DBC file `dbc`: classic
/// frames, no counter, no J1939 matching, the unit from the DBC; callers set what they test.
pub fn dbc_can_config(dbc: PathBuf, message: &str, signal: &str) -> CanConfig {
    // `inline` gives every other field its default; its signal is replaced by the DBC's.
    let placeholder = InlineSignal {
        id: 0,
        extended: false,
        start_bit: 0,
        length: 1,
        byte_order: ByteOrder::LittleEndian,
        signed: false,
        scale: 1.0,
        offset: 0.0,
    };
    CanConfig {
        signal: SignalRef::Dbc(signal.to_owned()),
        dbc_file: Some(dbc),
        message: Some(message.to_owned()),
        ..CanConfig::inline("vcan0", placeholder)
    }
}
