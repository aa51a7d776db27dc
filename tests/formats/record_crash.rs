//! Crash safety (a child process SIGKILLed while recording), `inspect`/`recover` on the
//! truncated file, and the official Python `mcap` reader on complete and truncated files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use springride::clock::{Clock, SystemClock};
use springride::event::SourceEvent;
use springride::recording::{
    inspect_file, read_events, recover_file, write_samples, RecordedEvent, Recorder, RecorderConfig,
};
use springride::Sample;

use crate::common::{ensure_python_mcap, output_ok, recorder_config, repo, springride};

const CHILD_ENV: &str = "SPRINGRIDE_RECORD_CRASH_CHILD_DIR";

fn meta() -> BTreeMap<String, String> {
    BTreeMap::from([("sensor_position".to_string(), "rear-right".to_string())])
}

/// The test pattern the Python checker recomputes: az = seq * 0.001 - 2.5 (exact in f64).
fn pattern_sample(seq: u64, host_time_ns: i64) -> Sample {
    Sample {
        seq,
        daq_time_us: Some(seq * 1000),
        host_time_ns,
        mono_time_ns: SystemClock.mono_ns(),
        az_mps2: seq as f64 * 0.001 - 2.5,
        ax_mps2: None,
        ay_mps2: Some(0.25),
    }
}

/// The production recorder settings (flush every 1.0 s), without the free-space guard.
fn child_config(dir: &Path) -> RecorderConfig {
    recorder_config(dir, "crashcar")
}

/// `crash_child_writer`'s name as the test harness lists it: this module's path without the
/// crate's name (`record_crash::crash_child_writer` in tests/formats.rs).
fn child_test_name() -> String {
    match module_path!().split_once("::") {
        Some((_crate, module)) => format!("{module}::crash_child_writer"),
        None => "crash_child_writer".into(),
    }
}

/// In the child (env var set): record paced 1 kHz samples until SIGKILL (exits after 20 s if
/// nobody kills it). In a normal run: a short unpaced recording that must finalise cleanly.
#[test]
fn crash_child_writer() {
    if let Ok(dir) = std::env::var(CHILD_ENV) {
        let mut rec = Recorder::create(&child_config(Path::new(&dir)), &meta()).unwrap();
        let start = Instant::now();
        for seq in 0..20_000u64 {
            let due = start + Duration::from_millis(seq);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            rec.write_event(&SourceEvent::Sample(pattern_sample(
                seq,
                SystemClock.wall_ns(),
            )))
            .unwrap();
        }
        std::process::exit(2);
    }
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(&child_config(dir.path()), &meta()).unwrap();
    for seq in 0..100 {
        rec.write_event(&SourceEvent::Sample(pattern_sample(
            seq,
            SystemClock.wall_ns(),
        )))
        .unwrap();
    }
    let files = rec.finish().unwrap();
    assert!(inspect_file(&files[0]).unwrap().complete);
    assert_eq!(inspect_file(&files[0]).unwrap().sample_count, 100);
}

fn python_check(file: &Path, expected: usize, truncated: bool) {
    ensure_python_mcap();
    let script = repo("tests/python/check_mcap.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script).arg(file).arg(expected.to_string());
    if truncated {
        cmd.arg("--truncated");
    }
    let out = cmd.output().unwrap_or_else(|e| {
        panic!("cannot run python3 ({e}): install Python 3, then `bash .ci/test setup` (the venv target/pyenv/tests first on PATH)")
    });
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() != Some(3),
        "Python modules missing: run `bash .ci/test setup` (the venv target/pyenv/tests first on PATH)\n{stderr}"
    );
    assert!(
        out.status.success(),
        "check_mcap.py failed on {}: {}\n{stderr}",
        file.display(),
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn kill_minus_nine_loses_at_most_one_flush_interval() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            &child_test_name(),
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(3500));
    let t_kill_ns = SystemClock.wall_ns();
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "child was killed, not finished: {status:?}"
    );

    let files: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let file = &files[0];
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("crashcar_") && name.ends_with("_000.mcap"),
        "{name}"
    );

    // A killed recording is a valid MCAP file up to its last flush: no error, no damage.
    let mut reader = read_events(file).unwrap();
    let items: Vec<_> = reader.by_ref().collect();
    assert!(items.iter().all(Result::is_ok), "{:?}", items.last());
    assert!(reader.damage().is_empty(), "{:?}", reader.damage());
    let samples: Vec<Sample> = items
        .iter()
        .filter_map(|i| match i {
            Ok(RecordedEvent::Source(SourceEvent::Sample(s))) => Some(*s),
            _ => None,
        })
        .collect();
    for (i, s) in samples.iter().enumerate() {
        assert_eq!(s.seq, i as u64, "no hole before the last flush");
        assert_eq!(s.az_mps2, i as f64 * 0.001 - 2.5);
    }
    let last = samples.last().expect("samples survived the kill");
    let lost_s = (t_kill_ns - last.host_time_ns) as f64 * 1e-9;
    assert!(
        lost_s <= 1.2,
        "lost {lost_s:.3} s of samples (> flush interval 1 s + 0.2 s); {} kept",
        samples.len()
    );
    assert!(samples.len() >= 1500, "{} samples", samples.len());
    let n = samples.len();

    // inspect: valid but never closed; via the CLI too.
    let rep = inspect_file(file).unwrap();
    assert!(rep.complete && !rep.closed, "{rep:?}");
    assert_eq!(rep.status, "not_closed");
    assert_eq!(rep.sample_count as usize, n);
    assert_eq!(rep.valid_end, rep.file_len);
    let out = springride().arg("inspect").arg(file).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("NOT CLOSED"), "{text}");
    assert!(!text.contains("status: complete"), "{text}");
    let out = springride()
        .args(["inspect", "--json"])
        .arg(file)
        .output()
        .unwrap();
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json[0]["closed"], false);
    assert_eq!(json[0]["sample_count"], n as u64);

    // recover: complete file, same samples; mcap::Summary agrees.
    let fixed = dir.path().join("fixed.mcap");
    let out = output_ok(springride().arg("recover").arg(file).arg(&fixed));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("saved {n} messages")), "{text}");
    assert!(text.contains("never closed"), "{text}");
    let bytes = std::fs::read(&fixed).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let total: u64 = summary.stats.unwrap().channel_message_counts.values().sum();
    assert_eq!(total as usize, n);
    assert!(inspect_file(&fixed).unwrap().complete);
    assert_eq!(
        inspect_file(&fixed).unwrap().metadata["sensor_position"],
        "rear-right"
    );

    // The official Python reader: the recovered file and the killed one, both with the
    // default (seeking) reader.
    python_check(&fixed, n, false);
    python_check(file, n, false);

    // The library call on the same input gives the same numbers.
    let again = dir.path().join("again.mcap");
    let r = recover_file(file, &again, false).unwrap();
    assert_eq!(r.messages_saved as usize, n);
    assert!(r.input_was_complete && !r.input_was_closed && !r.lost_anything());
}

#[test]
fn python_reader_decodes_complete_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synth.mcap");
    let n = write_samples(
        &path,
        &meta(),
        (0..5000u64).map(|i| pattern_sample(i, 1_797_120_000_000_000_000 + i as i64 * 1_000_000)),
    )
    .unwrap();
    assert_eq!(n, 5000);
    let rep = inspect_file(&path).unwrap();
    assert!(rep.complete);
    assert_eq!(rep.sample_rate_hz, Some(1000.0));
    python_check(&path, 5000, false);
}
