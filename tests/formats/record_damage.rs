//! Damaged and crashed recordings, checked with real readers: the official Python `mcap`
//! reader (default `make_reader`, `NonSeekingReader`) and `@mcap/core` (`McapIndexedReader`,
//! `McapStreamReader`, the TypeScript library Foxglove uses), next to springride's own reader,
//! `inspect`, `recover` and `analyze`.
//!
//! - the file is valid for every reader after every flush;
//! - `kill -9` of the daemon at several moments: the default readers and `analyze` read it;
//! - files cut at every chunk boundary and at random offsets;
//! - a flipped byte in each chunk in turn;
//! - a disk that fills (an injected write error; a small tmpfs where mounting works).

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use serde_json::Value;
use springride::clock::SystemClock;
use springride::event::SourceEvent;
use springride::recording::{
    inspect_file, read_events, FileSink, ReadDamage, RecordedEvent, Recorder, RecorderConfig,
    SinkWrapper,
};
use springride::Sample;

use crate::common::{
    ensure_python_mcap, output_ok, recorder_config, repo, sample_1khz, springride, T0_NS,
};

fn sample(seq: u64) -> Sample {
    sample_1khz(seq, (seq as f64 * 0.37).sin() * 3.0)
}

fn cfg(dir: &Path, chunk_size_bytes: u64) -> RecorderConfig {
    RecorderConfig {
        chunk_size_bytes,
        flush_interval_s: 60.0,
        ..recorder_config(dir, "dmg")
    }
}

/// The Python readers on `files` (see tests/python/read_mcap.py), one JSON object per file.
fn python_read(files: &[PathBuf]) -> Vec<Value> {
    ensure_python_mcap();
    let out = Command::new("python3")
        .arg(repo("tests/python/read_mcap.py"))
        .args(files)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "read_mcap.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    lines(&out.stdout, files.len())
}

/// `@mcap/core` on `files` in `mode` `indexed` or `stream` (see tests/node/check_mcap.mjs).
fn node_read(mode: &str, files: &[PathBuf]) -> Vec<Value> {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if !repo("tests/node/node_modules/@mcap/core").exists() {
            let ok = Command::new("npm")
                .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
                .current_dir(repo("tests/node"))
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "npm ci in tests/node failed (Node 20 + npm needed)");
        }
    });
    let out = Command::new("node")
        .arg(repo("tests/node/check_mcap.mjs"))
        .arg(mode)
        .args(files)
        .output()
        .expect("node");
    assert!(
        out.status.success(),
        "check_mcap.mjs: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    lines(&out.stdout, files.len())
}

fn lines(stdout: &[u8], n: usize) -> Vec<Value> {
    let v: Vec<Value> = String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(v.len(), n);
    v
}

/// Samples and damage as springride's reader (not strict) sees them.
fn read_ours(path: &Path) -> (Vec<u64>, Vec<ReadDamage>) {
    let mut r = read_events(path).unwrap();
    let mut seqs = Vec::new();
    for e in r.by_ref() {
        if let RecordedEvent::Source(SourceEvent::Sample(s)) = e.unwrap() {
            seqs.push(s.seq);
        }
    }
    (seqs, r.damage().to_vec())
}

/// Accel messages the `mcap` crate's linear reader (a reference independent of ours) gets
/// from `bytes` before it stops.
fn crate_count(bytes: &[u8]) -> usize {
    let opts = mcap::sans_io::LinearReaderOptions::default().with_skip_end_magic(true);
    mcap::io::MessageReader::new_with_options(io::Cursor::new(bytes), opts)
        .take_while(Result::is_ok)
        .filter(|m| m.as_ref().unwrap().channel.topic == "/accel/raw")
        .count()
}

/// Top-level chunk records `(offset, length with header, offset of the next record after
/// its message indexes)`, up to the data end.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize, usize)> {
    let mut out: Vec<(usize, usize, usize)> = Vec::new();
    let mut p = 8;
    while p + 9 <= bytes.len() {
        let op = bytes[p];
        let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
        if op == 0x0F {
            break;
        }
        if op == 0x06 {
            out.push((p, 9 + len, p + 9 + len));
        } else if op == 0x07 {
            if let Some(last) = out.last_mut() {
                last.2 = p + 9 + len;
            }
        }
        p += 9 + len;
    }
    out
}

/// A finished recording of `n` samples in chunks of about `chunk` bytes (uncompressed).
fn recording(dir: &Path, n: u64, chunk: u64) -> PathBuf {
    let mut rec = Recorder::create(&cfg(dir, chunk), &BTreeMap::new()).unwrap();
    for i in 0..n {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
    }
    let files = rec.finish().unwrap();
    files[0].clone()
}

fn assert_reader(v: &Value, key: &str, n: usize) {
    let r = &v[key];
    assert_eq!(r["ok"], true, "{key}: {v}");
    assert_eq!(r["accel"], n as u64, "{key}: {v}");
    if n > 0 {
        assert_eq!(r["first_seq"], 0, "{key}: {v}");
        assert_eq!(r["consecutive"], true, "{key}: {v}");
    }
}

fn assert_node(v: &Value, n: usize) {
    assert_eq!(v["ok"], true, "{v}");
    assert_eq!(v["accel"], n as u64, "{v}");
    assert_eq!(v["accel_seq_consecutive"], true, "{v}");
}

/// After every flush, a snapshot of the file being written opens in every reader with default
/// options and yields exactly the samples flushed so far; `inspect` says "not closed".
#[test]
fn file_is_valid_for_every_reader_after_every_flush() {
    let dir = tempfile::tempdir().unwrap();
    let rec_dir = dir.path().join("rec");
    let mut rec = Recorder::create(&cfg(&rec_dir, 16 * 1024), &BTreeMap::new()).unwrap();
    let mut snaps = Vec::new();
    let mut flushes = rec.stats().flushes;
    for i in 0..4000u64 {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
        if rec.stats().flushes != flushes && snaps.len() < 6 && i % 3 == 0 {
            flushes = rec.stats().flushes;
            let p = dir.path().join(format!("snap{}.mcap", snaps.len()));
            std::fs::copy(rec.files()[0].clone(), &p).unwrap();
            snaps.push(p);
        }
    }
    let files = rec.finish().unwrap();
    assert!(snaps.len() >= 3, "{} snapshots", snaps.len());
    let mut expected = Vec::new();
    for s in &snaps {
        let (seqs, damage) = read_ours(s);
        assert!(damage.is_empty(), "{}: {damage:?}", s.display());
        assert!(!seqs.is_empty());
        assert_eq!(seqs.len(), crate_count(&std::fs::read(s).unwrap()));
        let r = inspect_file(s).unwrap();
        assert_eq!(r.status, "not_closed", "{r:?}");
        expected.push(seqs.len());
    }
    let mut all = snaps.clone();
    all.push(files[0].clone());
    expected.push(4000);
    let py = python_read(&all);
    let idx = node_read("indexed", &all);
    let st = node_read("stream", &all);
    for (i, n) in expected.iter().enumerate() {
        assert_reader(&py[i], "default", *n);
        assert_reader(&py[i], "nonseeking", *n);
        assert_node(&idx[i], *n);
        assert_node(&st[i], *n);
    }
    assert_eq!(inspect_file(&files[0]).unwrap().status, "complete");
}

/// `kill -9` of `springride run` (synthetic source, real time) at several moments: one file,
/// read by the default Python reader and both `@mcap/core` readers, and by `analyze` without
/// `recover`, all with the same sample count; at most a flush interval (1 s) lost.
#[test]
fn kill_minus_nine_of_the_daemon_at_several_moments() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for (k, wait_ms) in [1700u64, 2900, 4400].into_iter().enumerate() {
        let out = dir.path().join(format!("run{k}"));
        let mut child = springride()
            .args(["run", "--config"])
            .arg(repo("config/synthetic.toml"))
            .arg("--output-dir")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(wait_ms));
        child.kill().unwrap(); // SIGKILL
        assert!(!child.wait().unwrap().success());
        let mcaps: Vec<PathBuf> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        assert_eq!(mcaps.len(), 1, "{mcaps:?}");
        files.push((mcaps[0].clone(), wait_ms));
    }
    let paths: Vec<PathBuf> = files.iter().map(|f| f.0.clone()).collect();
    let py = python_read(&paths);
    let idx = node_read("indexed", &paths);
    let st = node_read("stream", &paths);
    for (i, (file, wait_ms)) in files.iter().enumerate() {
        let (seqs, damage) = read_ours(file);
        assert!(damage.is_empty(), "{damage:?}");
        let n = seqs.len();
        // Start-up takes a few hundred ms; the last second may be unflushed.
        let at_least = (*wait_ms as usize).saturating_sub(1000 + 700);
        assert!(
            n >= at_least,
            "{}: {n} samples after {wait_ms} ms",
            file.display()
        );
        assert_reader(&py[i], "default", n);
        assert_reader(&py[i], "nonseeking", n);
        assert_node(&idx[i], n);
        assert_node(&st[i], n);
        let out = output_ok(
            springride()
                .args(["analyze", "--format", "json", "--segment", "whole"])
                .arg(file),
        );
        let seg: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(seg["samples"], n as u64, "{seg}");
        assert_eq!(inspect_file(file).unwrap().status, "not_closed");
    }
}

/// Cut at every chunk boundary: stream readers (Python non-seeking, `@mcap/core` stream) and
/// ours keep every sample before the cut; ours reports the truncation; `analyze` evaluates
/// the rest and flags the segment `truncated` with the offset. Random cuts: ours keeps every
/// sample of the complete chunks before the cut, as the crate's linear reader does.
#[test]
fn files_cut_at_every_chunk_boundary_and_at_random_offsets() {
    let dir = tempfile::tempdir().unwrap();
    let path = recording(&dir.path().join("rec"), 6000, 16 * 1024);
    let full = std::fs::read(&path).unwrap();
    let ch = chunks(&full);
    assert!(ch.len() >= 10, "{} chunks", ch.len());
    let mut cuts: Vec<(PathBuf, usize)> = Vec::new();
    for (i, &(_, _, next)) in ch.iter().enumerate() {
        let p = dir.path().join(format!("boundary{i}.mcap"));
        std::fs::write(&p, &full[..next]).unwrap();
        cuts.push((p, next));
    }
    let paths: Vec<PathBuf> = cuts.iter().map(|c| c.0.clone()).collect();
    let py = python_read(&paths);
    let st = node_read("stream", &paths);
    for (i, (p, at)) in cuts.iter().enumerate() {
        let expected = crate_count(&full[..*at]);
        let (seqs, damage) = read_ours(p);
        assert_eq!(seqs.len(), expected, "cut at {at}");
        assert_eq!(seqs, (0..expected as u64).collect::<Vec<_>>());
        assert!(
            matches!(damage.as_slice(), [ReadDamage::Truncated { valid_end, .. }] if *valid_end == *at as u64),
            "cut at {at}: {damage:?}"
        );
        assert_eq!(py[i]["nonseeking"]["accel"], expected as u64, "{}", py[i]);
        assert_eq!(st[i]["accel"], expected as u64, "{}", st[i]);
        if i % 4 == 1 {
            let out = output_ok(
                springride()
                    .args(["analyze", "--format", "json", "--segment", "whole"])
                    .arg(p),
            );
            let seg: Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(seg["samples"], expected as u64);
            assert!(
                seg["quality"]
                    .as_array()
                    .unwrap()
                    .contains(&"truncated".into()),
                "{seg}"
            );
            assert!(seg["damage"][0]
                .as_str()
                .unwrap()
                .contains(&format!("byte {at}")));
            let strict = springride()
                .args([
                    "analyze",
                    "--strict",
                    "--format",
                    "json",
                    "--segment",
                    "whole",
                ])
                .arg(p)
                .output()
                .unwrap();
            assert!(!strict.status.success());
            assert!(String::from_utf8_lossy(&strict.stderr).contains("recover"));
        }
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(13);
    let p = dir.path().join("random.mcap");
    for _ in 0..40 {
        let at = rng.random_range(9..full.len());
        std::fs::write(&p, &full[..at]).unwrap();
        let (seqs, _) = read_ours(&p);
        assert_eq!(seqs.len(), crate_count(&full[..at]), "cut at {at}");
        assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    }
}

/// A flipped byte in each chunk in turn: that chunk's samples are lost and only those; the
/// reader says where and which log-time range; `inspect` says damaged, never complete;
/// `recover` saves every other message, says what it could not save and exits non-zero;
/// `analyze` flags `corrupt_chunk` (and fails with `--strict`).
#[test]
fn flipped_byte_in_each_chunk_in_turn() {
    let dir = tempfile::tempdir().unwrap();
    let path = recording(&dir.path().join("rec"), 3000, 16 * 1024);
    let full = std::fs::read(&path).unwrap();
    let ch = chunks(&full);
    assert!(ch.len() >= 5);
    let mut recovered = Vec::new();
    let mut expected_counts = Vec::new();
    for (i, &(at, len, next)) in ch.iter().enumerate() {
        // Samples in this chunk, by the crate's reader on the boundaries.
        let before = crate_count(&full[..at]);
        let in_chunk = crate_count(&full[..next]) - before;
        let mut bytes = full.clone();
        bytes[at + len - 10] ^= 0x21;
        let p = dir.path().join(format!("flip{i}.mcap"));
        std::fs::write(&p, &bytes).unwrap();
        let (seqs, damage) = read_ours(&p);
        let want: Vec<u64> = (0..before as u64)
            .chain((before + in_chunk) as u64..3000)
            .collect();
        assert_eq!(seqs, want, "chunk {i}");
        match damage.as_slice() {
            [ReadDamage::CorruptChunk {
                offset,
                start_ns,
                end_ns,
                ..
            }] => {
                assert_eq!(*offset, at as u64);
                assert_eq!(*start_ns, (T0_NS + before as i64 * 1_000_000) as u64);
                assert_eq!(
                    *end_ns,
                    (T0_NS + (before + in_chunk - 1) as i64 * 1_000_000) as u64
                );
            }
            d => panic!("chunk {i}: {d:?}"),
        }
        let r = inspect_file(&p).unwrap();
        assert_eq!(r.status, "damaged");
        assert_eq!(r.sample_count as usize, 3000 - in_chunk);
        let text = springride().arg("inspect").arg(&p).output().unwrap();
        let text = String::from_utf8_lossy(&text.stdout).into_owned();
        assert!(!text.contains("status: complete"), "{text}");
        assert!(text.contains(&format!("at byte {at} skipped")), "{text}");

        let out = dir.path().join(format!("fixed{i}.mcap"));
        let rc = springride()
            .arg("recover")
            .arg(&p)
            .arg(&out)
            .output()
            .unwrap();
        assert!(!rc.status.success(), "recover lost a chunk and must say so");
        let stdout = String::from_utf8_lossy(&rc.stdout);
        assert!(stdout.contains("could not save"), "{stdout}");
        assert!(
            stdout.contains(&format!("saved {} messages", 3000 - in_chunk)),
            "{stdout}"
        );
        recovered.push(out);
        expected_counts.push(3000 - in_chunk);

        if i == 0 || i == ch.len() / 2 {
            let a = springride()
                .args(["analyze", "--format", "json", "--segment", "whole"])
                .arg(&p)
                .output()
                .unwrap();
            assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
            let seg: Value = serde_json::from_slice(&a.stdout).unwrap();
            assert_eq!(seg["samples"], (3000 - in_chunk) as u64);
            assert!(
                seg["quality"]
                    .as_array()
                    .unwrap()
                    .contains(&"corrupt_chunk".into()),
                "{seg}"
            );
            let s = springride()
                .args(["analyze", "--strict", "--segment", "whole"])
                .arg(&p)
                .output()
                .unwrap();
            assert!(!s.status.success());
            assert!(String::from_utf8_lossy(&s.stderr).contains("recover"));
        }
    }
    // Recovered files: every reader reads them (the hole is one chunk's samples).
    let py = python_read(&recovered);
    let idx = node_read("indexed", &recovered);
    for (i, n) in expected_counts.iter().enumerate() {
        assert_eq!(py[i]["default"]["ok"], true, "{}", py[i]);
        assert_eq!(py[i]["default"]["accel"], *n as u64, "{}", py[i]);
        assert_eq!(idx[i]["ok"], true, "{}", idx[i]);
        assert_eq!(idx[i]["accel"], *n as u64, "{}", idx[i]);
    }
}

#[test]
fn recover_refuses_to_overwrite_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let path = recording(&dir.path().join("rec"), 500, 16 * 1024);
    let out = dir.path().join("existing.mcap");
    std::fs::write(&out, b"keep me").unwrap();
    let r = springride()
        .arg("recover")
        .arg(&path)
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--force"));
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    let r = springride()
        .args(["recover", "--force"])
        .arg(&path)
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stdout).contains("complete and closed"));
    assert_eq!(read_ours(&out).0.len(), 500);
}

/// A file sink with a size limit, like a disk that fills: a write past the limit writes what
/// fits (a short write) and fails with ENOSPC.
struct QuotaSink {
    file: std::fs::File,
    limit: Arc<AtomicU64>,
    failures: Arc<AtomicU64>,
}

impl FileSink for QuotaSink {
    fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        let limit = self.limit.load(Ordering::SeqCst);
        let end = offset + bytes.len() as u64;
        if end > limit {
            let fits = limit.saturating_sub(offset) as usize;
            self.file
                .write_all_at(offset, &bytes[..fits.min(bytes.len())])?;
            self.failures.fetch_add(1, Ordering::SeqCst);
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        self.file.write_all_at(offset, bytes)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        FileSink::set_len(&mut self.file, len)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        FileSink::sync_data(&mut self.file)
    }
}

/// A disk that fills mid-recording (injected ENOSPC, free-space floor 0): the recorder keeps
/// going, the file stays valid up to its last complete chunk (every reader), no new files are
/// made, the loss is counted (every sample is either written or counted as not written) and
/// written down as a diagnostic; when space is back, recording goes on in the same file.
#[test]
fn full_disk_keeps_the_file_valid_and_counts_the_loss() {
    let dir = tempfile::tempdir().unwrap();
    let rec_dir = dir.path().join("rec");
    let limit = Arc::new(AtomicU64::new(u64::MAX));
    let failures = Arc::new(AtomicU64::new(0));
    let (l2, f2) = (limit.clone(), failures.clone());
    let wrap: SinkWrapper = Arc::new(move |file| {
        Box::new(QuotaSink {
            file,
            limit: l2.clone(),
            failures: f2.clone(),
        }) as Box<dyn FileSink>
    });
    let c = RecorderConfig {
        flush_interval_s: 0.02,
        ..cfg(&rec_dir, 8 * 1024)
    };
    let mut rec = Recorder::create_with_io(
        &c,
        &BTreeMap::new(),
        Arc::new(|_: &Path| Ok(u64::MAX)),
        SystemClock::shared(),
        wrap,
    )
    .unwrap();
    let mut seq = 0u64;
    let mut write = |rec: &mut Recorder, n: u64| {
        for _ in 0..n {
            rec.write_event(&SourceEvent::Sample(sample(seq))).unwrap();
            seq += 1;
        }
    };
    write(&mut rec, 2000);
    let file = rec.files()[0].clone();
    let len = std::fs::metadata(&file).unwrap().len();
    limit.store(len + 3000, Ordering::SeqCst);
    write(&mut rec, 3000);
    assert!(failures.load(Ordering::SeqCst) >= 1);
    let st = rec.stats();
    assert!(st.write_errors >= 1);
    assert!(st.samples_not_written > 0);
    // The file on the "full disk" is valid: every reader reads what is on it.
    let snap = dir.path().join("full.mcap");
    std::fs::copy(&file, &snap).unwrap();
    let (on_disk, damage) = read_ours(&snap);
    assert!(damage.is_empty(), "{damage:?}");
    assert!(on_disk.len() >= 1900, "{}", on_disk.len());
    let py = python_read(std::slice::from_ref(&snap));
    assert_reader(&py[0], "default", on_disk.len());
    let idx = node_read("indexed", std::slice::from_ref(&snap));
    assert_node(&idx[0], on_disk.len());
    // Space is back: the same file goes on.
    limit.store(u64::MAX, Ordering::SeqCst);
    std::thread::sleep(Duration::from_millis(1200));
    write(&mut rec, 2000);
    let (files, st, err) = rec.finish_with_stats();
    assert!(err.is_none(), "{err:?}");
    assert_eq!(
        files.len(),
        1,
        "no new files while the disk was full: {files:?}"
    );
    assert_eq!(
        std::fs::read_dir(&rec_dir).unwrap().count(),
        1,
        "no empty files left behind"
    );
    assert_eq!(st.samples_written + st.samples_not_written, 7000, "{st:?}");
    assert!(st.samples_not_written > 0);
    let (seqs, damage) = read_ours(&files[0]);
    assert!(damage.is_empty());
    assert_eq!(seqs.len() as u64, st.samples_written);
    assert_eq!(*seqs.last().unwrap(), 6999, "recording resumed");
    let diag = read_events(&files[0])
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Diagnostic(d)) => Some(d.detail),
            _ => None,
        })
        .find(|d| d.contains("samples lost"));
    assert!(diag.is_some(), "the loss is written down in the file");
    let py = python_read(std::slice::from_ref(&files[0]));
    assert_eq!(py[0]["default"]["accel"], st.samples_written);
    assert_eq!(inspect_file(&files[0]).unwrap().status, "complete");
}

/// The daemon on an 8 MiB tmpfs with the free-space floor at 0, when mounting is allowed
/// (root): it keeps running and evaluating until the end, leaves one valid recording (no churn
/// of empty files), whole JSON lines, no half-written summary, and exits non-zero saying
/// samples were not written.
#[test]
fn daemon_on_a_full_tmpfs() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("mnt");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=8m", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("daemon_on_a_full_tmpfs: cannot mount a tmpfs here; the injected-error test covers the recorder");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(mnt.clone());
    let config = dir.path().join("full.toml");
    std::fs::write(
        &config,
        std::fs::read_to_string(repo("config/synthetic.toml"))
            .unwrap()
            .replace("speed = 1.0", "speed = 0.0")
            .replace(
                "output_dir = \"./recordings\"",
                "output_dir = \"./recordings\"\nmin_free_bytes = 0\nflush_interval_s = 0.2",
            )
            .replace("segment_s = 60.0", "segment_s = 5.0"),
    )
    .unwrap();
    let out = springride()
        .args(["run", "--duration", "4", "--config"])
        .arg(&config)
        .arg("--output-dir")
        .arg(&mnt)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "data was lost: exit non-zero\n{stderr}"
    );
    assert!(stderr.contains("not written"), "{stderr}");
    assert!(!stderr.contains("recording finalised"), "{stderr}");
    let names: Vec<PathBuf> = std::fs::read_dir(&mnt)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let mcaps: Vec<&PathBuf> = names
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(mcaps.len(), 1, "{names:?}");
    assert!(
        !names.iter().any(|p| p.to_string_lossy().ends_with(".tmp")),
        "{names:?}"
    );
    let (seqs, damage) = read_ours(mcaps[0]);
    assert!(!seqs.is_empty());
    assert!(damage.is_empty(), "{damage:?}");
    let copy = dir.path().join("copy.mcap");
    std::fs::copy(mcaps[0], &copy).unwrap();
    let py = python_read(std::slice::from_ref(&copy));
    assert_eq!(py[0]["default"]["ok"], true, "{}", py[0]);
    assert_eq!(py[0]["default"]["accel"], seqs.len() as u64);
    for p in &names {
        let name = p.to_string_lossy();
        if name.ends_with(".jsonl") {
            let text = std::fs::read_to_string(p).unwrap();
            assert!(text.is_empty() || text.ends_with('\n'));
            for l in text.lines() {
                serde_json::from_str::<Value>(l).expect("whole JSON lines");
            }
        } else if name.ends_with(".summary.json") {
            serde_json::from_str::<Value>(&std::fs::read_to_string(p).unwrap())
                .expect("a summary is whole or absent");
        }
    }
}

/// `message_indexes = false` (16 B per sample smaller): the Python readers and `@mcap/core`'s
/// stream reader read every sample, `@mcap/core`'s indexed reader (Foxglove) cannot — the
/// trade-off the README states, and the reason the default keeps them.
#[test]
fn without_message_indexes_only_the_indexed_typescript_reader_fails() {
    let dir = tempfile::tempdir().unwrap();
    let c = RecorderConfig {
        message_indexes: false,
        ..cfg(&dir.path().join("rec"), 16 * 1024)
    };
    let mut rec = Recorder::create(&c, &BTreeMap::new()).unwrap();
    for i in 0..3000 {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
    }
    let files = rec.finish().unwrap();
    assert_eq!(read_ours(&files[0]).0.len(), 3000);
    let py = python_read(&files);
    assert_reader(&py[0], "default", 3000);
    assert_reader(&py[0], "nonseeking", 3000);
    assert_node(&node_read("stream", &files)[0], 3000);
    let idx = &node_read("indexed", &files)[0];
    assert_eq!(idx["ok"], false, "{idx}");
    assert!(
        idx["error"]
            .as_str()
            .unwrap()
            .contains("without message indexes"),
        "{idx}"
    );
}

/// `analyze` of a recording that was never closed (the file as `kill -9` leaves it: a copy
/// taken after a flush of a recorder still writing) flags its last segment `not_closed`, warns
/// on stderr and says so in the drive summary; a cut one says `truncated` the same way; the
/// closed file says neither.
#[test]
fn analyze_flags_a_crash_file_and_a_cut_file_on_the_last_segment() {
    let dir = tempfile::tempdir().unwrap();
    let rec_dir = dir.path().join("rec");
    let mut rec = Recorder::create(&cfg(&rec_dir, 16 * 1024), &BTreeMap::new()).unwrap();
    let crash = dir.path().join("crash.mcap");
    for i in 0..30_000u64 {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
        if i == 25_000 {
            let flushes = rec.stats().flushes;
            assert!(flushes > 0);
            std::fs::copy(&rec.files()[0], &crash).unwrap();
        }
    }
    let closed = rec.finish().unwrap().remove(0);
    assert_eq!(inspect_file(&crash).unwrap().status, "not_closed");
    let full = std::fs::read(&closed).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 2 / 3]).unwrap();
    for (path, flag) in [
        (&crash, Some("not_closed")),
        (&cut, Some("truncated")),
        (&closed, None),
    ] {
        let o = output_ok(
            springride()
                .args(["analyze", "--format", "json", "--segment", "10"])
                .arg(path),
        );
        let segs = crate::common::jsonl(&o.stdout);
        assert!(segs.len() >= 2, "{}", segs.len());
        for (k, s) in segs.iter().enumerate() {
            let q: Vec<&str> = s["quality"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| q.as_str().unwrap())
                .collect();
            let last = k + 1 == segs.len();
            for f in ["not_closed", "truncated"] {
                assert_eq!(
                    q.contains(&f),
                    last && flag == Some(f),
                    "{} segment {k}: {q:?}",
                    path.display()
                );
            }
        }
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        let table = output_ok(springride().args(["analyze"]).arg(path));
        let summary = String::from_utf8_lossy(&table.stdout).into_owned();
        match flag {
            Some("not_closed") => {
                assert!(err.contains("never closed"), "{err}");
                assert!(summary.contains("not closed"), "{summary}");
            }
            Some(_) => {
                assert!(err.contains("truncated"), "{err}");
                assert!(summary.contains("truncated at byte"), "{summary}");
            }
            None => {
                assert!(
                    !err.contains("never closed") && !err.contains("truncated"),
                    "{err}"
                );
                assert!(!summary.contains("input damage"), "{summary}");
            }
        }
    }
    // summary.json says it too (its input damage names the file and the cause).
    let out = dir.path().join("out");
    output_ok(
        springride()
            .args(["analyze", "--segment", "10", "--out"])
            .arg(&out)
            .arg(&crash),
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let damage = summary["input_damage"].as_array().expect("input_damage");
    assert!(
        damage
            .iter()
            .any(|d| d.as_str().unwrap().contains("not closed")),
        "{summary}"
    );
}

/// `recover` of a file whose only damage is a cut summary section (every message is before
/// the data end) saves every message, says the summary was regenerated and exits 0; a file cut
/// inside its data still exits non-zero, saying what it could not save.
#[test]
fn recover_of_a_cut_summary_is_no_loss_but_a_cut_data_section_is() {
    let dir = tempfile::tempdir().unwrap();
    let path = recording(&dir.path().join("rec"), 4000, 16 * 1024);
    let full = std::fs::read(&path).unwrap();
    let data_end = springride::recording::scan_records(&path)
        .unwrap()
        .data_end
        .expect("a data end") as usize;
    assert!(full.len() - data_end > 40, "a summary section");
    let cut_summary = dir.path().join("cut_summary.mcap");
    std::fs::write(&cut_summary, &full[..(data_end + full.len()) / 2]).unwrap();
    let out = dir.path().join("recovered.mcap");
    let o = springride()
        .arg("recover")
        .arg(&cut_summary)
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("summary regenerated"), "{stdout}");
    assert!(!stdout.contains("could not save"), "{stdout}");
    let (seqs, damage) = read_ours(&out);
    assert_eq!(seqs, (0..4000).collect::<Vec<u64>>());
    assert!(damage.is_empty());
    assert_eq!(inspect_file(&out).unwrap().status, "complete");

    let cut_data = dir.path().join("cut_data.mcap");
    std::fs::write(&cut_data, &full[..data_end / 2]).unwrap();
    let out2 = dir.path().join("recovered2.mcap");
    let o = springride()
        .arg("recover")
        .arg(&cut_data)
        .arg(&out2)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("could not save") && !stdout.contains("summary regenerated"),
        "{stdout}"
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("could not be saved"));
}
