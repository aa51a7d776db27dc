//! Setup helpers shared by the test binaries (`mod common;` in each): the CLI binary, repository
//! paths, running a command that must succeed, JSON Lines output, and evaluating synthetic
//! roads in process. Each binary uses a different subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use springride::config::{AnalysisConfig, SyntheticConfig};
use springride::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
use springride::event::SourceEvent;
use springride::road::RoadPreset;
use springride::sources::synthetic::SyntheticSamples;
use springride::Sample;

/// The sample rate of the synthetic roads, Hz.
pub const FS: f64 = 1000.0;

/// The `springride` binary Cargo built for these tests.
pub fn springride() -> Command {
    Command::new(env!("CARGO_BIN_EXE_springride"))
}

/// A path in the repository (`fixtures/…`, `config/…`, `tests/…`).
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
