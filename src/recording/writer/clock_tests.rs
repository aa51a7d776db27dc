//! The recorder's timers driven by a [`ManualClock`]: every flush, sync, free-space check,
//! back-off and early-event release happens exactly when the clock says, and not before.

use std::collections::BTreeMap;
use std::io;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use super::*;
use crate::clock::ManualClock;
use crate::recording::task::{RecorderTask, TaskOptions};

const T0_NS: i64 = 1_797_120_000 * 1_000_000_000;
const S: u64 = 1_000_000_000;

fn sample(seq: u64) -> Sample {
    Sample {
        seq,
        daq_time_us: Some(seq * 1000),
        host_time_ns: T0_NS + seq as i64 * 1_000_000,
        mono_time_ns: 5 * S + seq * 1_000_000,
        az_mps2: seq as f64 * 0.01,
        ax_mps2: None,
        ay_mps2: None,
    }
}

fn config(dir: &Path) -> RecorderConfig {
    RecorderConfig {
        output_dir: dir.to_path_buf(),
        vehicle: "clk".into(),
        flush_interval_s: 1.0,
        sync_interval_s: 5.0,
        min_free_bytes: 0,
        resume_margin_bytes: 0,
        ..RecorderConfig::default()
    }
}

/// A file sink that fails every write while `fail` is set (a full disk, on demand).
struct Switch {
    file: File,
    fail: Arc<AtomicBool>,
}

impl FileSink for Switch {
    fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        if self.fail.load(Ordering::SeqCst) {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        FileSink::write_all_at(&mut self.file, offset, bytes)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        FileSink::set_len(&mut self.file, len)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        FileSink::sync_data(&mut self.file)
    }
}

/// A recorder on `clock` whose free-space probe counts its calls and whose files fail while
/// the returned switch is set.
fn recorder(
    dir: &Path,
    cfg: &RecorderConfig,
    clock: &ManualClock,
) -> (Recorder, Arc<AtomicU64>, Arc<AtomicBool>) {
    let probes = Arc::new(AtomicU64::new(0));
    let fail = Arc::new(AtomicBool::new(false));
    let (p, f) = (probes.clone(), fail.clone());
    let probe: FreeSpaceProbe = Arc::new(move |_: &Path| {
        p.fetch_add(1, Ordering::SeqCst);
        Ok(u64::MAX)
    });
    let wrap: SinkWrapper = Arc::new(move |file| {
        Box::new(Switch {
            file,
            fail: f.clone(),
        }) as Box<dyn FileSink>
    });
    let _ = dir;
    let rec = Recorder::create_with_io(cfg, &BTreeMap::new(), probe, clock.shared(), wrap).unwrap();
    (rec, probes, fail)
}

#[test]
fn flush_and_sync_happen_exactly_when_their_intervals_elapse() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(7 * S, T0_NS);
    let cfg = config(dir.path());
    let (mut rec, probes, _) = recorder(dir.path(), &cfg, &clock);
    let probes_at_start = probes.load(Ordering::SeqCst);
    for second in 1..=10u64 {
        rec.write_event(&SourceEvent::Sample(sample(second)))
            .unwrap();
        clock.advance_ns(S - 1);
        rec.tick().unwrap();
        assert_eq!(
            rec.stats().flushes,
            second - 1,
            "1 ns before second {second}"
        );
        assert_eq!(
            probes.load(Ordering::SeqCst) - probes_at_start,
            second - 1,
            "free space is checked once per flush interval"
        );
        clock.advance_ns(1);
        rec.tick().unwrap();
        assert_eq!(rec.stats().flushes, second, "at second {second}");
        assert_eq!(probes.load(Ordering::SeqCst) - probes_at_start, second);
        // fdatasync every 5 s of flushes: at the 5th and the 10th.
        assert_eq!(rec.stats().syncs, second / 5, "syncs at second {second}");
        // A tick later at the same time does nothing more.
        rec.tick().unwrap();
        assert_eq!(rec.stats().flushes, second);
    }
    // Nothing written since the last flush: a due tick does not flush an empty chunk.
    clock.advance_ns(3 * S);
    rec.tick().unwrap();
    assert_eq!(rec.stats().flushes, 10);
    let path = rec.stats().current_file.unwrap();
    // What the flushes wrote is readable while the file is still open.
    let n = crate::recording::read_events(&path)
        .unwrap()
        .filter(|e| {
            matches!(
                e,
                Ok(crate::recording::RecordedEvent::Source(
                    SourceEvent::Sample(_)
                ))
            )
        })
        .count();
    assert_eq!(n, 10);
    rec.finish().unwrap();
}

#[test]
fn backoff_after_a_write_error_ends_when_the_clock_says() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(S, T0_NS);
    let cfg = config(dir.path());
    let (mut rec, _, fail) = recorder(dir.path(), &cfg, &clock);
    rec.write_event(&SourceEvent::Sample(sample(0))).unwrap();
    // The disk fails: the flush at 1 s loses the chunk; the first back-off is one flush
    // interval.
    fail.store(true, Ordering::SeqCst);
    clock.advance_ns(S);
    rec.tick().unwrap();
    let st = rec.stats();
    assert_eq!((st.write_errors, st.flushes), (1, 0), "{st:?}");
    assert_eq!(st.samples_not_written, 1, "the lost chunk's sample");
    clock.advance_ns(S - 1);
    rec.write_event(&SourceEvent::Sample(sample(1))).unwrap();
    assert_eq!(
        rec.stats().samples_not_written,
        2,
        "1 ns before the retry: paused"
    );
    assert_eq!(rec.stats().write_errors, 1);
    // The retry at 1 s fails too: the pause doubles to 2 s.
    clock.advance_ns(1);
    rec.write_event(&SourceEvent::Sample(sample(2))).unwrap();
    let st = rec.stats();
    assert_eq!((st.write_errors, st.samples_not_written), (2, 3), "{st:?}");
    // The disk is back; writing resumes exactly 2 s after the second failure.
    fail.store(false, Ordering::SeqCst);
    clock.advance_ns(2 * S - 1);
    rec.write_event(&SourceEvent::Sample(sample(3))).unwrap();
    let st = rec.stats();
    assert_eq!(
        (st.samples_written, st.samples_not_written),
        (0, 4),
        "{st:?}"
    );
    clock.advance_ns(1);
    rec.write_event(&SourceEvent::Sample(sample(4))).unwrap();
    let st = rec.stats();
    assert_eq!(
        (st.samples_written, st.samples_not_written),
        (1, 4),
        "{st:?}"
    );
    assert_eq!(st.write_errors, 2);
    assert_eq!(rec.files().len(), 1, "no new file while writing fails");
    // Once a flush succeeds with nothing lost, the back-off starts again at one interval.
    clock.advance_ns(S);
    rec.tick().unwrap();
    assert!(rec.stats().flushes >= 1);
    fail.store(true, Ordering::SeqCst);
    rec.write_event(&SourceEvent::Sample(sample(5))).unwrap();
    clock.advance_ns(S);
    rec.tick().unwrap();
    assert_eq!(rec.stats().write_errors, 3);
    fail.store(false, Ordering::SeqCst);
    clock.advance_ns(S - 1);
    rec.write_event(&SourceEvent::Sample(sample(6))).unwrap();
    assert_eq!(rec.stats().samples_written, 1, "sample 5 lost, 6 paused");
    clock.advance_ns(1);
    rec.write_event(&SourceEvent::Sample(sample(7))).unwrap();
    assert_eq!(rec.stats().samples_written, 2);
    rec.finish().unwrap();
}

#[test]
fn events_before_the_first_sample_are_held_exactly_two_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(S, T0_NS);
    let (mut rec, _, _) = recorder(dir.path(), &config(dir.path()), &clock);
    let m = Marker {
        time_s: 0.0,
        label: "early".into(),
    };
    rec.write_event(&SourceEvent::Marker(m)).unwrap();
    clock.advance_ns(EARLY_MAX_AGE.as_nanos() as u64 - 1);
    rec.tick().unwrap();
    assert_eq!(rec.stats().markers_written, 0, "held");
    clock.advance_ns(1);
    rec.tick().unwrap();
    assert_eq!(rec.stats().markers_written, 1, "released at 2 s");
    rec.finish().unwrap();
}

/// A file is named by its first sample's data time, not by its first message: a marker held
/// past the early-event limit is written at the wall clock (here a day after the data), and
/// the first sample still renames the file to the data time.
#[test]
fn a_file_is_named_by_its_first_sample_not_an_early_event() {
    let dir = tempfile::tempdir().unwrap();
    let day_ns = 86_400 * S as i64;
    let clock = ManualClock::new(S, T0_NS + day_ns);
    let (mut rec, _, _) = recorder(dir.path(), &config(dir.path()), &clock);
    let wall_name = file_name("clk", (T0_NS + day_ns) as u64, 0);
    assert_eq!(
        rec.files()[0].file_name().unwrap().to_string_lossy(),
        wall_name
    );
    let m = Marker {
        time_s: 0.0,
        label: "early".into(),
    };
    rec.write_event(&SourceEvent::Marker(m)).unwrap();
    clock.advance_ns(EARLY_MAX_AGE.as_nanos() as u64);
    rec.tick().unwrap();
    assert_eq!(rec.stats().markers_written, 1, "released at the wall clock");
    assert_eq!(
        rec.files()[0].file_name().unwrap().to_string_lossy(),
        wall_name,
        "an event does not name the file"
    );
    rec.write_event(&SourceEvent::Sample(sample(0))).unwrap();
    let files = rec.finish().unwrap();
    assert_eq!(files.len(), 1);
    assert_eq!(
        files[0].file_name().unwrap().to_string_lossy(),
        file_name("clk", T0_NS as u64, 0)
    );
    assert!(files[0].exists() && !dir.path().join(wall_name).exists());
}

#[test]
fn rotation_by_duration_happens_at_the_sample_that_reaches_it() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(S, T0_NS);
    let cfg = RecorderConfig {
        max_file_duration_s: 2.0,
        ..config(dir.path())
    };
    let (mut rec, _, _) = recorder(dir.path(), &cfg, &clock);
    // 1 kHz: sample 2000 is the first 2 s after sample 0 (the file's first log time).
    for seq in 0..2000 {
        rec.write_event(&SourceEvent::Sample(sample(seq))).unwrap();
    }
    assert_eq!(rec.files().len(), 1);
    rec.write_event(&SourceEvent::Sample(sample(2000))).unwrap();
    assert_eq!(rec.files().len(), 2, "rotated at 2 s of log time");
    let second = rec.files()[1]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    assert_eq!(second, file_name("clk", (T0_NS + 2_000_000_000) as u64, 1));
    for seq in 2001..4000 {
        rec.write_event(&SourceEvent::Sample(sample(seq))).unwrap();
    }
    assert_eq!(rec.files().len(), 2);
    rec.write_event(&SourceEvent::Sample(sample(4000))).unwrap();
    assert_eq!(rec.files().len(), 3);
    let files = rec.finish().unwrap();
    assert_eq!(files.len(), 3);
}

/// The writer thread with a manual clock: `sync_blocking` waits for the queue and one timer
/// duty, so the flush count follows the clock with no sleeping in the test.
#[test]
fn writer_thread_flushes_when_the_manual_clock_says() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(S, T0_NS);
    let opts = TaskOptions {
        clock: clock.shared(),
        free_space_probe: Arc::new(|_: &Path| Ok(u64::MAX)),
        ..TaskOptions::default()
    };
    let (handle, join) =
        RecorderTask::spawn_with(config(dir.path()), BTreeMap::new(), opts).unwrap();
    for second in 1..=3u64 {
        for i in 0..100 {
            handle.send_event(SourceEvent::Sample(sample(second * 1000 + i)));
        }
        let st = handle.sync_blocking().unwrap();
        assert_eq!((st.samples_written, st.flushes), (second * 100, second - 1));
        clock.advance_ns(S - 1);
        assert_eq!(handle.sync_blocking().unwrap().flushes, second - 1);
        clock.advance_ns(1);
        assert_eq!(handle.sync_blocking().unwrap().flushes, second);
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let files = rt.block_on(async {
        assert_eq!(handle.sync().await.unwrap().flushes, 3);
        join.finish().await
    });
    assert_eq!(files.unwrap().len(), 1);
    assert!(handle.sync_blocking().is_none(), "finished");
}

#[test]
fn the_writer_thread_sleeps_until_the_next_flush_is_due() {
    let dir = tempfile::tempdir().unwrap();
    let clock = ManualClock::new(7 * S, T0_NS);
    let cfg = config(dir.path());
    let (mut rec, _, _) = recorder(dir.path(), &cfg, &clock);
    let ms = std::time::Duration::from_millis;
    assert_eq!(
        rec.next_tick_in(),
        ms(1000),
        "a whole flush interval after the start"
    );
    rec.write_event(&SourceEvent::Sample(sample(1))).unwrap();
    clock.advance_ns(S * 3 / 10);
    assert_eq!(rec.next_tick_in(), ms(700));
    // Due (or overdue): at least 1 ms, never a busy loop.
    clock.advance_ns(S);
    assert_eq!(rec.next_tick_in(), ms(1));
    rec.tick().unwrap();
    assert_eq!(rec.stats().flushes, 1);
    assert_eq!(
        rec.next_tick_in(),
        ms(1000),
        "the next flush, one interval on"
    );
    // Held early events are released at their age limit: the sleep ends then if sooner.
    let dir2 = tempfile::tempdir().unwrap();
    let slow = RecorderConfig {
        flush_interval_s: 5.0,
        ..config(dir2.path())
    };
    let (mut rec2, _, _) = recorder(dir2.path(), &slow, &clock);
    clock.advance_ns(S / 2);
    let d = Diagnostic {
        mono_time_ns: 0,
        kind: DiagnosticKind::Other,
        detail: "early".into(),
    };
    rec2.write_event(&SourceEvent::Diagnostic(d)).unwrap();
    assert_eq!(
        rec2.next_tick_in(),
        ms(2000),
        "the early events' 2 s, not the 4.5 s flush"
    );
    clock.advance_ns(S * 3 / 2);
    assert_eq!(rec2.next_tick_in(), ms(500));
    rec.finish().unwrap();
    rec2.finish().unwrap();
}
