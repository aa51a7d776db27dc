//! Triggers and snapshot files through the daemon's step (`DaemonCore` on a manual clock
//! with an inline recorder: no thread, no sleep): an injected bump fires a trigger once (a
//! second bump inside its holdoff does not; a third after it does); each snapshot file holds
//! exactly the messages of the continuous recording in `[start − pre_s, end + post_s]`, bit
//! for bit (raw MCAP messages, and the samples through springride's reader), and the Python
//! `mcap` reader agrees (tests/python/check_snapshot.py; `@mcap/core` in
//! tests/foxglove/check_snapshot.mjs, run by tests/foxglove/run). Snapshot mode: a requested
//! snapshot writes the last N s exactly; the ring's memory stays bounded over an hour at
//! 1 kHz (run with `--nocapture` for its size).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use springride::app::daemon::{startup, DaemonCore, ACCEL_SOURCE};
use springride::clock::{Clock, ManualClock};
use springride::config::Config;
use springride::event::{Diagnostic, DiagnosticKind, Marker, Sample, SourceEvent, Speed};
use springride::recording::{read_events, RecordedEvent, Recorder, RecorderMode};
use springride::sources::Tagged;

use crate::common::{ensure_python_mcap, repo};

const T0_NS: i64 = 1_767_225_600_000_000_000;

/// A quiet road (0.5 m/s² at 1.5 Hz) with bumps of 40 m/s² over the given ms ranges.
fn az_at(ms: u64, bumps: &[(u64, u64)]) -> f64 {
    if bumps.iter().any(|&(a, b)| (a..b).contains(&ms)) {
        40.0
    } else {
        0.5 * (2.0 * std::f64::consts::PI * 1.5 * ms as f64 * 1e-3).sin()
    }
}

fn sample(ms: u64, clock: &ManualClock, bumps: &[(u64, u64)]) -> Tagged {
    Tagged {
        source: ACCEL_SOURCE,
        event: SourceEvent::Sample(Sample {
            seq: ms,
            daq_time_us: Some(ms * 1000),
            host_time_ns: clock.wall_ns(),
            mono_time_ns: clock.mono_ns(),
            az_mps2: az_at(ms, bumps),
            ax_mps2: None,
            ay_mps2: None,
        }),
    }
}

fn config(dir: &Path, extra: &str) -> Config {
    let mut cfg = Config::from_toml(
        &format!(
            "[vehicle]\nname = \"trig\"\n[recorder]\nvehicle = \"trig\"\n\
             [analysis]\nsegment_s = 10.0\nstiffness_n_per_mm = [20.0]\n\
             [[trigger]]\nname = \"bump\"\nsignal = \"abs_accel_mps2\"\nabove = 30.0\n\
             pre_s = 2.0\npost_s = 3.0\nholdoff_s = 10.0\n\
             [[trigger]]\nname = \"hard\"\nsignal = \"abs_accel_mps2\"\nabove = 35.0\n\
             pre_s = 1.0\npost_s = 0.5\nholdoff_s = 0.0\nalarm = true\n{extra}"
        ),
        Path::new("trig.toml"),
    )
    .unwrap();
    cfg.recorder.output_dir = dir.to_path_buf();
    cfg.validate().unwrap();
    cfg
}

fn core(cfg: &Config, clock: &ManualClock) -> DaemonCore<Recorder> {
    let (eval, _) = startup(cfg, false).unwrap();
    let recorder = Recorder::create_with(
        &cfg.recorder,
        &BTreeMap::new(),
        Arc::new(|_: &Path| Ok(u64::MAX)),
        clock.shared(),
    )
    .unwrap();
    DaemonCore::new(cfg, eval, clock.shared(), recorder, None, false)
}

/// Every message of `paths` as (topic, log time, publish time, bytes), in file order.
fn raw_messages(paths: &[PathBuf]) -> Vec<(String, u64, u64, Vec<u8>)> {
    let mut out = Vec::new();
    for p in paths {
        let bytes = std::fs::read(p).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            out.push((
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            ));
        }
    }
    out
}

fn samples(paths: &[PathBuf]) -> Vec<Sample> {
    let mut out = Vec::new();
    for p in paths {
        for ev in read_events(p).unwrap() {
            if let RecordedEvent::Source(SourceEvent::Sample(s)) = ev.unwrap() {
                out.push(s);
            }
        }
    }
    out
}

/// Bit for bit: every field, the floats by their bits.
fn same_samples(a: &[Sample], b: &[Sample]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            (
                x.seq,
                x.daq_time_us,
                x.host_time_ns,
                x.mono_time_ns,
                x.az_mps2.to_bits(),
            ) == (
                y.seq,
                y.daq_time_us,
                y.host_time_ns,
                y.mono_time_ns,
                y.az_mps2.to_bits(),
            )
        })
}

#[test]
fn a_bump_fires_once_per_holdoff_and_its_snapshot_is_the_recordings_window_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "");
    let clock = ManualClock::new(1_000_000_000, T0_NS);
    let mut core = core(&cfg, &clock);
    // Bump 1 at 5.000–5.099 s: `bump` fires at 5.000, ends 5.099, post-time to 8.099, holdoff
    // to 18.099; bump 2 at 12 s is inside it; bump 3 at 25 s fires again.
    let bumps = [(5_000, 5_100), (12_000, 12_050), (25_000, 25_100)];
    let mut alarm_seen = Vec::new();
    for ms in 0..32_000u64 {
        if ms % 100 == 0 {
            core.handle(Tagged {
                source: springride::sources::SourceId(1),
                event: SourceEvent::Speed(Speed {
                    host_time_ns: clock.wall_ns(),
                    speed_mps: 10.0,
                }),
            });
        }
        if ms == 6_000 {
            core.handle(Tagged {
                source: ACCEL_SOURCE,
                event: SourceEvent::Marker(Marker {
                    time_s: 6.0,
                    label: "pave".into(),
                }),
            });
            core.handle(Tagged {
                source: ACCEL_SOURCE,
                event: SourceEvent::Diagnostic(Diagnostic {
                    mono_time_ns: clock.mono_ns(),
                    kind: DiagnosticKind::Other,
                    detail: "a diagnostic inside the window".into(),
                }),
            });
        }
        core.handle(sample(ms, &clock, &bumps));
        if ms == 5_050 || ms == 5_700 {
            alarm_seen.push(core.active_alarms());
        }
        clock.advance_ns(1_000_000);
    }
    // `hard` (alarm, post 0.5 s, no holdoff) is in force during the bump, cleared after.
    assert_eq!(alarm_seen[0].len(), 1, "{alarm_seen:?}");
    assert_eq!(alarm_seen[0][0].trigger, "hard");
    assert_eq!(alarm_seen[0][0].since_ns, T0_NS + 5_000_000_000);
    assert_eq!(alarm_seen[0][0].value, 40.0);
    assert!(alarm_seen[1].is_empty(), "{alarm_seen:?}");
    // bump: bumps 1 and 3; hard: all three.
    assert_eq!(core.trigger_firings(), 5);
    let (_, _, recorder) = core.stop();
    let (files, stats, err) = recorder.finish_with_stats();
    assert!(err.is_none(), "{err:?}");
    let names: Vec<String> = stats
        .snapshot_files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "trig_20260101T000004Z_hard.mcap",
            "trig_20260101T000003Z_bump.mcap",
            "trig_20260101T000011Z_hard.mcap",
            "trig_20260101T000024Z_hard.mcap",
            "trig_20260101T000023Z_bump.mcap",
        ],
        "finalised in the order their windows end"
    );
    assert!(stats.snapshot_files[0].starts_with(dir.path().join("snapshots")));
    let all = raw_messages(&files);
    let in_window = |lo: i64, hi: i64| -> Vec<_> {
        all.iter()
            .filter(|m| (T0_NS + lo..=T0_NS + hi).contains(&(m.1 as i64)))
            .cloned()
            .collect()
    };
    // bump 1: [5.000 − 2, 5.099 + 3] s; bump 3: [25.000 − 2, 25.099 + 3] s.
    for (file, lo_ms, hi_ms) in [(1, 3_000, 8_099), (4, 23_000, 28_099)] {
        let snap = &stats.snapshot_files[file];
        let got = raw_messages(std::slice::from_ref(snap));
        let want = in_window(lo_ms * 1_000_000, hi_ms * 1_000_000);
        if got != want {
            let i = got
                .iter()
                .zip(&want)
                .position(|(a, b)| a != b)
                .unwrap_or(got.len().min(want.len()));
            let show = |v: &[(String, u64, u64, Vec<u8>)]| -> Vec<(String, u64)> {
                v.iter()
                    .skip(i.saturating_sub(2))
                    .take(5)
                    .map(|m| (m.0.clone(), m.1))
                    .collect()
            };
            panic!(
                "{}: {} messages, {} in the window; first difference at {i}: {:?} vs {:?}",
                snap.display(),
                got.len(),
                want.len(),
                show(&got),
                show(&want)
            );
        }
        let s = samples(std::slice::from_ref(snap));
        assert_eq!(
            s.len() as i64,
            hi_ms - lo_ms + 1,
            "every sample of the window"
        );
        assert_eq!(s[0].host_time_ns, T0_NS + lo_ms * 1_000_000);
        let cont: Vec<Sample> = samples(&files)
            .into_iter()
            .filter(|x| {
                (T0_NS + lo_ms * 1_000_000..=T0_NS + hi_ms * 1_000_000).contains(&x.host_time_ns)
            })
            .collect();
        assert!(same_samples(&s, &cont), "{}", snap.display());
        for topic in ["/speed", "/events"] {
            assert!(
                got.iter().any(|m| m.0 == topic),
                "{topic} in {}",
                snap.display()
            );
        }
    }
    let first = raw_messages(std::slice::from_ref(&stats.snapshot_files[1]));
    for topic in ["/markers", "/diagnostics", "/log", "/live/metrics"] {
        assert!(
            first.iter().any(|m| m.0 == topic),
            "{topic} in the first snapshot"
        );
    }
    // `inspect` counts the firings' events (one per firing) in the continuous recording.
    let events: u64 = files
        .iter()
        .map(|f| {
            springride::recording::inspect_file(f)
                .unwrap()
                .channels
                .iter()
                .find(|c| c.topic == "/events")
                .map_or(0, |c| c.message_count)
        })
        .sum();
    assert_eq!(events, 5 + 1, "five firings and the marker");

    ensure_python_mcap();
    for (file, trigger) in [(1, "bump"), (4, "bump"), (0, "hard")] {
        let out = Command::new("python3")
            .arg(repo("tests/python/check_snapshot.py"))
            .arg(&stats.snapshot_files[file])
            .arg(trigger)
            .args(&files)
            .output()
            .expect("python3");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() != Some(3),
            "Python modules missing: run `bash .ci/test setup`\n{stderr}"
        );
        assert!(out.status.success(), "check_snapshot.py: {stderr}");
    }
}

/// Snapshot mode: no continuous file; an hour at 1 kHz through the ring keeps its memory
/// bounded (≤ 2 MB for 60 s, the same from the ring's first full minute to the hour's end);
/// a requested snapshot is exactly the last 10 s.
#[test]
fn snapshot_mode_keeps_a_bounded_ring_and_writes_the_requested_last_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path(), "");
    cfg.triggers.clear();
    cfg.recorder.mode = RecorderMode::Snapshot;
    cfg.recorder.snapshot_buffer_s = 60.0;
    cfg.validate().unwrap();
    let clock = ManualClock::new(1_000_000_000, T0_NS);
    let mut core = core(&cfg, &clock);
    let mut bytes = Vec::new();
    for ms in 0..3_600_000u64 {
        core.handle(sample(ms, &clock, &[]));
        if ms % 60_000 == 59_999 {
            bytes.push(core.recorder().ring_bytes());
        }
        clock.advance_ns(1_000_000);
    }
    println!("snapshot ring, 60 s at 1 kHz: {} B", bytes[1]);
    assert!(bytes.iter().all(|&b| b <= 2_000_000), "{bytes:?}");
    // Once full, it only varies by about a compressed block (blocks compress differently).
    let (lo, hi) = (
        bytes[1..].iter().min().unwrap(),
        bytes[1..].iter().max().unwrap(),
    );
    assert!(hi - lo <= 64 * 1024, "constant once full: {bytes:?}");
    let path = core.snapshot(10.0, 0.0).unwrap();
    let too_far = core.snapshot(61.0, 0.0).unwrap_err();
    assert!(too_far.contains("snapshot_buffer_s"), "{too_far}");
    let (_, _, recorder) = core.stop();
    let (files, stats, err) = recorder.finish_with_stats();
    assert!(err.is_none(), "{err:?}");
    assert!(
        files.is_empty(),
        "no continuous file in snapshot mode: {files:?}"
    );
    assert_eq!(stats.snapshot_files, std::slice::from_ref(&path));
    assert_eq!(
        path.file_name().unwrap().to_string_lossy(),
        "trig_20260101T005949Z_snapshot.mcap"
    );
    let s = samples(&[path]);
    assert_eq!(s.len(), 10_001, "[now − 10 s, now] at 1 kHz");
    assert_eq!(s[0].seq, 3_589_999);
    assert_eq!(s.last().unwrap().seq, 3_599_999);
    assert!(s.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    assert!(s
        .iter()
        .all(|x| x.az_mps2.to_bits() == az_at(x.seq, &[]).to_bits()));
}

/// [`core`] with the free disk space read from `free` (bytes).
fn core_with_free(
    cfg: &Config,
    clock: &ManualClock,
    free: &Arc<std::sync::atomic::AtomicU64>,
) -> DaemonCore<Recorder> {
    let (eval, _) = startup(cfg, false).unwrap();
    let f = free.clone();
    let recorder = Recorder::create_with(
        &cfg.recorder,
        &BTreeMap::new(),
        Arc::new(move |_: &Path| Ok(f.load(std::sync::atomic::Ordering::SeqCst))),
        clock.shared(),
    )
    .unwrap();
    DaemonCore::new(cfg, eval, clock.shared(), recorder, None, false)
}

/// Snapshot files keep to the recorder's disk floor, in both modes: a trigger's firing and
/// `ctl snapshot` below `min_free_bytes` write no file (the request is an error), and a
/// snapshot being written when the floor is reached is finalised at once (cut short).
#[test]
fn snapshots_keep_to_the_disk_floor() {
    use std::sync::atomic::{AtomicU64, Ordering};
    for mode in [RecorderMode::Continuous, RecorderMode::Snapshot] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = config(dir.path(), "");
        cfg.recorder.mode = mode;
        cfg.recorder.min_free_bytes = 1_000_000;
        cfg.recorder.resume_margin_bytes = 0;
        cfg.recorder.flush_interval_s = 0.1;
        cfg.validate().unwrap();
        let (plenty, low) = (10_000_000, 10);
        let free = Arc::new(AtomicU64::new(plenty));
        let clock = ManualClock::new(1_000_000_000, T0_NS);
        let mut core = core_with_free(&cfg, &clock, &free);
        let bumps = [(5_000, 5_100), (20_000, 20_100)];
        let (mut refused, mut requested) = (None, None);
        for ms in 0..35_000u64 {
            match ms {
                12_000 | 28_000 => free.store(low, Ordering::SeqCst),
                24_000 => free.store(plenty, Ordering::SeqCst),
                21_000 => refused = Some(core.snapshot(5.0, 0.0)),
                26_000 => requested = Some(core.snapshot(5.0, 5.0).unwrap()),
                _ => {}
            }
            core.handle(sample(ms, &clock, &bumps));
            clock.advance_ns(1_000_000);
        }
        let e = refused.unwrap().unwrap_err();
        assert!(e.contains("recorder.min_free_bytes"), "{mode:?}: {e}");
        // Both triggers fired twice; the second bump's snapshots were refused.
        assert_eq!(core.trigger_firings(), 4, "{mode:?}");
        let (_, _, recorder) = core.stop();
        let (_, stats, _) = recorder.finish_with_stats();
        let names: Vec<String> = stats
            .snapshot_files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "trig_20260101T000004Z_hard.mcap",
                "trig_20260101T000003Z_bump.mcap",
                "trig_20260101T000020Z_snapshot.mcap",
            ],
            "{mode:?}"
        );
        let on_disk = std::fs::read_dir(cfg.recorder.snapshot_dir())
            .unwrap()
            .count();
        assert_eq!(on_disk, 3, "{mode:?}: no file for a refused snapshot");
        // The requested [20.999 s, 30.999 s] (now: the latest sample, 25.999 s) was cut when the
        // floor came at 28 s (checked every 0.1 s).
        let requested = requested.unwrap();
        assert_eq!(stats.snapshot_files[2], requested);
        let s = samples(&[requested]);
        // Continuous: the ring holds what was recorded, and the recording itself paused at the
        // floor (12–24 s); snapshot mode's ring kept on (memory only).
        let first = match mode {
            RecorderMode::Continuous => 24_000,
            RecorderMode::Snapshot => 20_999,
        };
        assert_eq!(s[0].seq, first, "{mode:?}");
        let last = s.last().unwrap().seq;
        assert!(
            (27_900..28_200).contains(&last),
            "{mode:?}: last sample {last}"
        );
    }
}

/// `damage_rate_per_s` through the daemon's step: a bump on a smooth road fires it once and
/// writes its snapshot.
#[test]
fn damage_rate_fires_on_a_bump() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(
        dir.path(),
        "[[trigger]]\nname = \"hammered\"\nsignal = \"damage_rate_per_s\"\nvariant = 20.0\n\
         above = 0.0\npre_s = 1.0\npost_s = 1.0\nholdoff_s = 30.0\nalarm = true\n",
    );
    cfg.triggers.retain(|t| t.name == "hammered");
    let clock = ManualClock::new(1_000_000_000, T0_NS);
    let mut core = core(&cfg, &clock);
    let mut alarms = Vec::new();
    for ms in 0..12_000u64 {
        let mut t = sample(ms, &clock, &[(5_000, 5_100)]);
        if let SourceEvent::Sample(s) = &mut t.event {
            if !(5_000..5_100).contains(&ms) {
                s.az_mps2 = 0.0;
            }
        }
        core.handle(t);
        if ms == 5_500 {
            alarms = core.active_alarms();
        }
        clock.advance_ns(1_000_000);
    }
    assert_eq!(core.trigger_firings(), 1);
    assert_eq!(alarms.len(), 1, "{alarms:?}");
    assert_eq!(alarms[0].signal, "damage_rate_per_s");
    assert!(alarms[0].value > 0.0);
    let (_, _, recorder) = core.stop();
    let (_, stats, _) = recorder.finish_with_stats();
    assert_eq!(stats.snapshot_files.len(), 1);
    assert!(stats.snapshot_files[0]
        .to_string_lossy()
        .ends_with("_hammered.mcap"));
}
