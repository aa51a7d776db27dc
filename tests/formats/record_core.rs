//! Recorder/reader: round trip, rotation, disk floor, queue drops, inspect, truncation offsets.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rand::{Rng, SeedableRng};
use springride::event::{Diagnostic, DiagnosticKind, Marker, SourceEvent};
use springride::recording::{
    inspect_file, read_events, recover_file, scan_records, RecordError, RecordedEvent, Recorder,
    RecorderConfig, RecorderTask, TaskOptions,
};
use springride::Sample;

use crate::common::{recorder_config, sample_1khz, T0_NS};

fn cfg(dir: &Path) -> RecorderConfig {
    recorder_config(dir, "testcar")
}

fn meta() -> BTreeMap<String, String> {
    BTreeMap::from([
        (
            "sensor_position".to_string(),
            "front-left lower arm".to_string(),
        ),
        (
            "config_toml".to_string(),
            "[recorder]\nvehicle = \"testcar\"\n".to_string(),
        ),
    ])
}

/// The test pattern az = seq · 0.001 − 2.5 m/s² (exact in f64).
fn sample(seq: u64) -> Sample {
    sample_1khz(seq, seq as f64 * 0.001 - 2.5)
}

fn samples_of(path: &Path) -> Vec<Sample> {
    read_events(path)
        .expect("open")
        .map(|e| e.expect("event"))
        .filter_map(|e| match e {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s),
            _ => None,
        })
        .collect()
}

fn all_events(path: &Path) -> Vec<RecordedEvent> {
    read_events(path)
        .expect("open")
        .collect::<Result<Vec<_>, _>>()
        .expect("complete file reads without error")
}

fn summary_counts(path: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .expect("summary readable")
        .expect("summary present");
    let stats = summary.stats.expect("statistics");
    summary
        .channels
        .iter()
        .map(|(id, ch)| {
            (
                ch.topic.clone(),
                *stats.channel_message_counts.get(id).unwrap_or(&0),
            )
        })
        .collect()
}

#[test]
fn round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(&cfg(dir.path()), &meta()).unwrap();
    let specials = [
        -0.0,
        0.0,
        f64::MIN_POSITIVE,
        5e-324,
        1e300,
        -9.80665,
        f64::INFINITY,
        std::f64::consts::PI,
    ];
    let mut events = Vec::new();
    for (i, az) in specials.iter().enumerate() {
        events.push(SourceEvent::Sample(Sample {
            seq: i as u64,
            daq_time_us: if i % 2 == 0 {
                Some(i as u64 * 1000)
            } else {
                None
            },
            host_time_ns: if i == 3 { -7 } else { T0_NS + i as i64 },
            mono_time_ns: u64::MAX - i as u64,
            az_mps2: *az,
            ax_mps2: if i % 3 == 0 { Some(-*az) } else { None },
            ay_mps2: if i % 3 == 1 {
                Some(0.1 + i as f64)
            } else {
                None
            },
        }));
    }
    let kinds = [
        DiagnosticKind::Gap {
            after_seq: 41,
            missing: 3,
        },
        DiagnosticKind::CrcError,
        DiagnosticKind::FramingError,
        DiagnosticKind::Connected,
        DiagnosticKind::Disconnected,
        DiagnosticKind::Reconnected { downtime_ms: 1234 },
        DiagnosticKind::CanError {
            class: "bus-off".into(),
        },
        DiagnosticKind::QueueDrop { count: 17 },
        DiagnosticKind::DiskFloor { free_bytes: 99 },
        DiagnosticKind::Other,
    ];
    for (i, k) in kinds.into_iter().enumerate() {
        events.push(SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns: 100 + i as u64,
            kind: k,
            detail: format!("detail {i} /dev/ttyUSB0 byte 12"),
        }));
    }
    events.push(SourceEvent::Marker(Marker {
        time_s: 12.345,
        label: "résidentiel".into(),
    }));
    events.push(SourceEvent::Marker(Marker {
        time_s: -0.0,
        label: String::new(),
    }));
    for ev in &events {
        rec.write_event(ev).unwrap();
    }
    let json = r#"{"segment":"residential","a_w":0.41,"life_km":[1.5e5,2e5]}"#;
    rec.write_result(T0_NS + 99, json).unwrap();
    let files = rec.finish().unwrap();
    assert_eq!(files.len(), 1);

    let back = all_events(&files[0]);
    assert_eq!(back.len(), events.len() + 1);
    for (b, e) in back.iter().zip(&events) {
        match (b, e) {
            (RecordedEvent::Source(SourceEvent::Sample(x)), SourceEvent::Sample(y)) => {
                assert_eq!(
                    x.az_mps2.to_bits(),
                    y.az_mps2.to_bits(),
                    "az bits, seq {}",
                    y.seq
                );
                assert_eq!(x.ax_mps2.map(f64::to_bits), y.ax_mps2.map(f64::to_bits));
                assert_eq!(x, y);
            }
            (RecordedEvent::Source(SourceEvent::Marker(x)), SourceEvent::Marker(y)) => {
                assert_eq!(x.time_s.to_bits(), y.time_s.to_bits());
                assert_eq!(x, y);
            }
            (RecordedEvent::Source(x), y) => assert_eq!(x, y),
            (other, _) => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(
        back.last().unwrap(),
        &RecordedEvent::Result {
            time_ns: T0_NS + 99,
            json: json.to_string()
        }
    );
    // NaN survives bit-exactly too (compared by bits, since NaN != NaN).
    let dir2 = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(&cfg(dir2.path()), &meta()).unwrap();
    let nan = f64::from_bits(0x7ff8_0000_dead_beef);
    let mut s = sample(0);
    s.az_mps2 = nan;
    rec.write_event(&SourceEvent::Sample(s)).unwrap();
    let f = rec.finish().unwrap();
    assert_eq!(samples_of(&f[0])[0].az_mps2.to_bits(), nan.to_bits());

    // Summary: four channels with the right counts; metadata carried.
    let counts = summary_counts(&files[0]);
    assert_eq!(counts["/accel/raw"], 8);
    assert_eq!(counts["/diagnostics"], 10);
    assert_eq!(counts["/markers"], 2);
    assert_eq!(counts["/results"], 1);
    let rep = inspect_file(&files[0]).unwrap();
    assert!(rep.complete);
    assert_eq!(rep.metadata["sensor_position"], "front-left lower arm");
    assert_eq!(rep.metadata["vehicle"], "testcar");
    assert!(rep.metadata["software_version"].starts_with("springride "));
}

#[test]
fn config_validation_names_the_field() {
    let ok = RecorderConfig::default();
    assert!(ok.validate().is_ok());
    let cases: Vec<(RecorderConfig, &str)> = vec![
        (
            RecorderConfig {
                vehicle: "a/b".into(),
                ..ok.clone()
            },
            "recorder.vehicle",
        ),
        (
            RecorderConfig {
                flush_interval_s: 0.0,
                ..ok.clone()
            },
            "recorder.flush_interval_s",
        ),
        (
            RecorderConfig {
                sync_interval_s: f64::NAN,
                ..ok.clone()
            },
            "recorder.sync_interval_s",
        ),
        (
            RecorderConfig {
                max_file_bytes: 10,
                ..ok.clone()
            },
            "recorder.max_file_bytes",
        ),
        (
            RecorderConfig {
                max_file_duration_s: -1.0,
                ..ok.clone()
            },
            "recorder.max_file_duration_s",
        ),
        (
            RecorderConfig {
                chunk_size_bytes: 1,
                ..ok.clone()
            },
            "recorder.chunk_size_bytes",
        ),
        (
            RecorderConfig {
                queue_capacity: 0,
                ..ok.clone()
            },
            "recorder.queue_capacity",
        ),
    ];
    for (c, field) in cases {
        assert_eq!(c.validate().unwrap_err().field, field);
    }
    let parsed: RecorderConfig =
        toml::from_str("vehicle = \"golf\"\nflush_interval_s = 0.5").unwrap();
    assert_eq!(parsed.vehicle, "golf");
    assert_eq!(parsed.flush_interval_s, 0.5);
    assert_eq!(parsed.max_file_bytes, ok.max_file_bytes);
    assert!(toml::from_str::<RecorderConfig>("bogus = 1").is_err());
}

fn check_continuity(files: &[PathBuf]) -> Vec<usize> {
    let mut next = 0u64;
    let mut per_file = Vec::new();
    for f in files {
        let s = samples_of(f);
        for x in &s {
            assert_eq!(
                x.seq,
                next,
                "seq continuity across files at {}",
                f.display()
            );
            next += 1;
        }
        per_file.push(s.len());
        // Every file is complete and carries the metadata.
        assert!(
            scan_records(f).unwrap().complete,
            "{} complete",
            f.display()
        );
        assert_eq!(
            inspect_file(f).unwrap().metadata["sensor_position"],
            "front-left lower arm"
        );
    }
    per_file
}

#[test]
fn rotation_by_duration_names_and_splits_files() {
    let dir = tempfile::tempdir().unwrap();
    let c = RecorderConfig {
        max_file_duration_s: 1.0,
        ..cfg(dir.path())
    };
    let mut rec = Recorder::create(&c, &meta()).unwrap();
    for i in 0..3500 {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
    }
    let files = rec.finish().unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    // First file: named from the wall clock at create; the others from the sample time.
    let first = &names[0];
    assert!(
        first.starts_with("testcar_") && first.ends_with("Z_000.mcap"),
        "{first}"
    );
    assert_eq!(first.len(), "testcar_20261213T000000Z_000.mcap".len());
    assert_eq!(names[1], "testcar_20261213T000001Z_001.mcap");
    assert_eq!(names[2], "testcar_20261213T000002Z_002.mcap");
    assert_eq!(names[3], "testcar_20261213T000003Z_003.mcap");
    assert_eq!(check_continuity(&files), vec![1000, 1000, 1000, 500]);
}

#[test]
fn rotation_by_size_keeps_every_sample() {
    let dir = tempfile::tempdir().unwrap();
    let c = RecorderConfig {
        max_file_bytes: 16 * 1024,
        chunk_size_bytes: 4096,
        flush_interval_s: 60.0,
        ..cfg(dir.path())
    };
    let mut rec = Recorder::create(&c, &meta()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for i in 0..20_000 {
        let mut s = sample(i);
        s.az_mps2 = rng.random_range(-30.0..30.0); // incompressible-ish payload
        rec.write_event(&SourceEvent::Sample(s)).unwrap();
    }
    let files = rec.finish().unwrap();
    assert!(files.len() >= 5, "{} files", files.len());
    let per_file = check_continuity(&files);
    assert_eq!(per_file.iter().sum::<usize>(), 20_000);
    // Every file starts with the schemas (the two JSON Schemas are most of them): the
    // overshoot is bounded beyond those.
    let schemas = (springride::recording::schema::RESULT_JSON_SCHEMA.len()
        + springride::recording::schema::METRICS_JSON_SCHEMA.len()) as u64;
    for f in &files[..files.len() - 1] {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len >= 16 * 1024, "{} rotated early at {len} B", f.display());
        assert!(
            len < 4 * 16 * 1024 + schemas,
            "{} overshoots: {len} B ({schemas} B of JSON Schemas)",
            f.display()
        );
    }
}

#[test]
fn disk_floor_stops_reports_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let free = Arc::new(AtomicU64::new(10_000_000));
    let f2 = free.clone();
    let c = RecorderConfig {
        flush_interval_s: 0.001,
        min_free_bytes: 1_000_000,
        resume_margin_bytes: 500_000,
        ..cfg(dir.path())
    };
    let mut rec = Recorder::create_with_probe(
        &c,
        &meta(),
        Arc::new(move |_p: &Path| Ok(f2.load(Ordering::SeqCst))),
    )
    .unwrap();
    let pause = || std::thread::sleep(Duration::from_millis(5));
    let mut seq = 0;
    let mut write = |rec: &mut Recorder, n: u64| {
        for _ in 0..n {
            rec.write_event(&SourceEvent::Sample(sample(seq))).unwrap();
            seq += 1;
        }
    };
    write(&mut rec, 100);
    free.store(200_000, Ordering::SeqCst);
    pause();
    write(&mut rec, 50);
    assert!(rec.stats().disk_floor_active);
    assert_eq!(rec.stats().samples_not_written, 50);
    // Above the floor but below floor + margin: still paused.
    free.store(1_200_000, Ordering::SeqCst);
    pause();
    write(&mut rec, 10);
    assert!(rec.stats().disk_floor_active);
    rec.write_result(T0_NS, "{}").unwrap(); // accepted without error while paused
    free.store(1_600_000, Ordering::SeqCst);
    pause();
    write(&mut rec, 100);
    let st = rec.stats();
    assert!(!st.disk_floor_active);
    assert_eq!(st.samples_not_written, 60);
    assert_eq!(st.samples_written, 200);
    assert_eq!(st.events_not_written, 1);
    let files = rec.finish().unwrap();
    assert_eq!(files.len(), 1);
    let ev = all_events(&files[0]);
    let seqs: Vec<u64> = ev
        .iter()
        .filter_map(|e| match e {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
            _ => None,
        })
        .collect();
    let expect: Vec<u64> = (0..100).chain(160..260).collect();
    assert_eq!(seqs, expect);
    let diags: Vec<&Diagnostic> = ev
        .iter()
        .filter_map(|e| match e {
            RecordedEvent::Source(SourceEvent::Diagnostic(d)) => Some(d),
            _ => None,
        })
        .collect();
    assert_eq!(diags.len(), 2, "{diags:?}");
    assert_eq!(
        diags[0].kind,
        DiagnosticKind::DiskFloor {
            free_bytes: 200_000
        }
    );
    assert_eq!(diags[1].kind, DiagnosticKind::Other);
    assert!(
        diags[1].detail.contains("60 samples not written"),
        "{}",
        diags[1].detail
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_counts_drops_and_records_them() {
    let dir = tempfile::tempdir().unwrap();
    let c = RecorderConfig {
        queue_capacity: 8,
        flush_interval_s: 0.05,
        ..cfg(dir.path())
    };
    let opts = TaskOptions {
        write_delay: Duration::from_millis(2),
        ..TaskOptions::default()
    };
    let (handle, join) = RecorderTask::spawn_with(c, meta(), opts).unwrap();
    let h2 = handle.clone();
    const N: u64 = 400;
    for i in 0..N {
        h2.send_event(SourceEvent::Sample(sample(i)));
    }
    handle.send_result(T0_NS, r#"{"ok":true}"#.into());
    let drops = handle.drops();
    // 400 sends in microseconds vs 2 ms per write and 8 slots: most must drop.
    assert!(drops >= N / 2, "drops {drops}");
    let files = join.finish().await.unwrap();
    let ev = all_events(&files[0]);
    let written = ev
        .iter()
        .filter(|e| matches!(e, RecordedEvent::Source(SourceEvent::Sample(_))))
        .count() as u64;
    let results = ev
        .iter()
        .filter(|e| matches!(e, RecordedEvent::Result { .. }))
        .count() as u64;
    let recorded_drops: u64 = ev
        .iter()
        .filter_map(|e| match e {
            RecordedEvent::Source(SourceEvent::Diagnostic(Diagnostic {
                kind: DiagnosticKind::QueueDrop { count },
                ..
            })) => Some(*count),
            _ => None,
        })
        .sum();
    assert_eq!(
        written + results + drops,
        N + 1,
        "every event written or counted"
    );
    assert_eq!(
        recorded_drops, drops,
        "drops recorded as QueueDrop diagnostics"
    );
    // Written samples keep their order (a subsequence of what was sent).
    let seqs: Vec<u64> = ev
        .iter()
        .filter_map(|e| match e {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
            _ => None,
        })
        .collect();
    assert!(seqs.windows(2).all(|w| w[0] < w[1]));
    handle.send_event(SourceEvent::Sample(sample(N)));
    assert_eq!(handle.drops(), drops + 1, "sends after finish are counted");
}

#[test]
fn inspect_reports_rate_gaps_and_truncation_offset() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(
        &RecorderConfig {
            chunk_size_bytes: 2048,
            ..cfg(dir.path())
        },
        &meta(),
    )
    .unwrap();
    for i in (0..2000).filter(|i| !(500..510).contains(i)) {
        if i == 510 {
            rec.write_event(&SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: 1,
                kind: DiagnosticKind::Gap {
                    after_seq: 499,
                    missing: 10,
                },
                detail: "test".into(),
            }))
            .unwrap();
        }
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
    }
    let files = rec.finish().unwrap();
    let r = inspect_file(&files[0]).unwrap();
    assert!(r.complete);
    assert_eq!(r.valid_end, r.file_len);
    assert_eq!(r.sample_count, 1990);
    assert_eq!((r.seq_gaps, r.seq_missing), (1, 10));
    assert_eq!((r.gap_diagnostics, r.gap_diagnostic_missing), (1, 10));
    assert_eq!(r.sample_rate_hz, Some(1000.0));
    assert_eq!(r.start_log_time_ns, Some(T0_NS as u64));
    assert_eq!(r.end_log_time_ns, Some(T0_NS as u64 + 1999 * 1_000_000));
    let accel = r.channels.iter().find(|c| c.topic == "/accel/raw").unwrap();
    assert_eq!(
        (
            accel.schema.as_str(),
            accel.message_encoding.as_str(),
            accel.message_count
        ),
        ("springride.AccelSample", "protobuf", 1990)
    );

    // Truncate mid-file: the reader ends with an error naming the offset of the last
    // complete record; cutting the file exactly there reads the same samples.
    let full = std::fs::read(&files[0]).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() / 2]).unwrap();
    let items: Vec<_> = read_events(&cut).unwrap().strict(true).collect();
    let last = items.last().unwrap();
    let valid_end = match last {
        Err(RecordError::Truncated {
            valid_end,
            file_len,
            ..
        }) => {
            assert_eq!(*file_len, full.len() as u64 / 2);
            *valid_end
        }
        other => panic!("expected truncation error, got {other:?}"),
    };
    assert!(valid_end > 8 && valid_end < full.len() as u64 / 2);
    let n_cut = items.iter().filter(|i| i.is_ok()).count();
    assert!(n_cut > 100, "{n_cut} events readable");
    let exact = dir.path().join("exact.mcap");
    std::fs::write(&exact, &full[..valid_end as usize]).unwrap();
    let n_exact = read_events(&exact)
        .unwrap()
        .strict(true)
        .filter(|i| i.is_ok())
        .count();
    assert_eq!(n_exact, n_cut);
    let ri = inspect_file(&cut).unwrap();
    assert!(!ri.complete);
    assert_eq!(ri.valid_end, valid_end);
    // Recover: a complete file with the same events.
    let out = dir.path().join("recovered.mcap");
    let rep = recover_file(&cut, &out, false).unwrap();
    assert_eq!(rep.input_valid_end, valid_end);
    assert!(scan_records(&out).unwrap().complete);
    // Every message saved: the events, and the Foxglove twins of diagnostics and markers
    // (`/log`, `/events`), which are messages but not events.
    let counts = summary_counts(&out);
    let twins: u64 = ["/log", "/events", "/live/metrics"]
        .iter()
        .map(|t| counts.get(*t).copied().unwrap_or(0))
        .sum();
    assert!(twins > 0, "{counts:?}");
    assert_eq!(rep.messages_saved, counts.values().sum::<u64>());
    assert_eq!((rep.messages_saved - twins) as usize, n_cut);
    let orig: Vec<_> = read_events(&cut)
        .unwrap()
        .strict(true)
        .filter_map(Result::ok)
        .collect();
    assert_eq!(all_events(&out), orig);
    assert_eq!(inspect_file(&out).unwrap().metadata, r.metadata);
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.mcap");
    std::fs::write(&p, b"not an mcap file at all").unwrap();
    assert!(matches!(read_events(&p), Err(RecordError::NotMcap { .. })));
    assert!(matches!(inspect_file(&p), Err(RecordError::NotMcap { .. })));
    // Valid magic, then zeros: an error with offset 8, no panic.
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0u8; 100]);
    std::fs::write(&p, &bytes).unwrap();
    let s = scan_records(&p).unwrap();
    assert_eq!((s.valid_end, s.complete), (8, false));
    let items: Vec<_> = read_events(&p).unwrap().strict(true).collect();
    assert!(
        items.iter().all(|i| i.is_err()) && items.len() == 1,
        "{items:?}"
    );
    // Not strict: nothing readable, and the reader says where it stopped.
    let mut r = read_events(&p).unwrap();
    assert_eq!(
        r.by_ref().filter(|i| i.is_ok()).count(),
        1,
        "one diagnostic event"
    );
    assert!(
        matches!(
            r.damage(),
            [springride::recording::ReadDamage::Truncated { valid_end: 8, .. }]
        ),
        "{:?}",
        r.damage()
    );
}

/// Data time on every channel: markers and diagnostics that arrive before the first sample are
/// written, in order and before it, at the first sample's log time (never the wall clock, which
/// would put them days away from a replayed drive); diagnostics also go to `/log` as
/// `foxglove.Log`, markers to `/events` as `foxglove.Event`; `/results` declares its complete
/// JSON Schema.
#[test]
fn early_events_carry_the_first_samples_data_time_and_foxglove_channels_are_written() {
    use foxglove::messages::{log::Level, Event, Log};
    use prost::Message as _;
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(&cfg(dir.path()), &meta()).unwrap();
    let connected = Diagnostic {
        mono_time_ns: 1,
        kind: DiagnosticKind::Connected,
        detail: "replaying 1 file(s)".into(),
    };
    let gap = Diagnostic {
        mono_time_ns: 2,
        kind: DiagnosticKind::Gap {
            after_seq: 4,
            missing: 2,
        },
        detail: "seq jump".into(),
    };
    let marker = Marker {
        time_s: 0.0,
        label: "residential".into(),
    };
    rec.write_event(&SourceEvent::Diagnostic(connected.clone()))
        .unwrap();
    rec.write_event(&SourceEvent::Marker(marker.clone()))
        .unwrap();
    for seq in 0..5 {
        rec.write_event(&SourceEvent::Sample(sample(seq))).unwrap();
    }
    rec.write_event(&SourceEvent::Diagnostic(gap.clone()))
        .unwrap();
    let files = rec.finish().unwrap();

    // Event order through springride's reader is unchanged: diagnostic, marker, samples, gap.
    let back = all_events(&files[0]);
    assert_eq!(back.len(), 8);
    assert_eq!(
        back[0],
        RecordedEvent::Source(SourceEvent::Diagnostic(connected))
    );
    assert_eq!(back[1], RecordedEvent::Source(SourceEvent::Marker(marker)));

    let bytes = std::fs::read(&files[0]).unwrap();
    let mut seen = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        seen.push((m.channel.topic.clone(), m.log_time, m.data.to_vec()));
    }
    let t0 = sample(0).host_time_ns as u64;
    let t4 = sample(4).host_time_ns as u64;
    let topics: Vec<&str> = seen.iter().map(|(t, _, _)| t.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/diagnostics",
            "/log",
            "/markers",
            "/events",
            "/accel/raw",
            "/accel/raw",
            "/accel/raw",
            "/accel/raw",
            "/accel/raw",
            "/diagnostics",
            "/log"
        ]
    );
    let times: Vec<u64> = seen.iter().map(|(_, t, _)| *t).collect();
    assert!(times[..5].iter().all(|&t| t == t0), "{times:?}");
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    assert_eq!(times[10], t4);

    let log = Log::decode(seen[10].2.as_slice()).unwrap();
    assert_eq!(log.level, Level::Warning as i32);
    assert_eq!(log.message, "gap: seq jump (2 samples missing after seq 4)");
    let ts = log.timestamp.unwrap();
    assert_eq!(
        ts.sec() as u64 * 1_000_000_000 + ts.nsec() as u64,
        t4,
        "Log timestamp is the data time"
    );
    let first = Log::decode(seen[1].2.as_slice()).unwrap();
    assert_eq!(first.level, Level::Info as i32);
    assert_eq!(first.message, "connected: replaying 1 file(s)");
    let ev = Event::decode(seen[3].2.as_slice()).unwrap();
    assert_eq!(ev.start_time, ev.end_time);
    assert!(ev
        .metadata
        .iter()
        .any(|kv| kv.key == "label" && kv.value == "residential"));

    // Schemas: foxglove.Log / foxglove.Event by name, /results with a complete JSON Schema.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let schema_of = |topic: &str| {
        summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .and_then(|c| c.schema.clone())
            .unwrap()
    };
    assert_eq!(schema_of("/log").name, "foxglove.Log");
    assert_eq!(schema_of("/events").name, "foxglove.Event");
    let results: serde_json::Value = serde_json::from_slice(&schema_of("/results").data).unwrap();
    let props = results["properties"].as_object().unwrap();
    assert!(props.contains_key("variants") && props.contains_key("segment"));
    assert_eq!(results["additionalProperties"], false);
    let variant = &props["variants"]["items"]["properties"];
    assert!(variant["aw_mps2"]["description"]
        .as_str()
        .unwrap()
        .contains("m/s²"));
}

/// Counts, per channel and in total, and the log-time range straight from the `mcap` crate's
/// reader (every message of the file, decoded by nothing of springride's).
fn brute_force_counts(path: &Path) -> (BTreeMap<String, u64>, u64, u64, u64, u64) {
    let bytes = std::fs::read(path).unwrap();
    let (mut per_topic, mut total, mut samples) = (BTreeMap::new(), 0u64, 0u64);
    let (mut lo, mut hi) = (u64::MAX, 0u64);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *per_topic.entry(m.channel.topic.clone()).or_insert(0u64) += 1;
        total += 1;
        samples += u64::from(m.channel.topic == "/accel/raw");
        lo = lo.min(m.log_time);
        hi = hi.max(m.log_time);
    }
    (per_topic, total, samples, lo, hi)
}

/// `inspect`'s counts (one pass through the event reader's tap) equal the `mcap` crate's, on
/// both sample layouts (full and the daemon's lean one) and on a recording with diagnostics,
/// markers and the Foxglove channels.
#[test]
fn inspect_counts_equal_the_mcap_crates_reader() {
    let dir = tempfile::tempdir().unwrap();
    let files = inspect_test_files(dir.path());
    for f in &files {
        let r = inspect_file(f).unwrap();
        let (per_topic, total, samples, lo, hi) = brute_force_counts(f);
        let ours: BTreeMap<String, u64> = r
            .channels
            .iter()
            .map(|c| (c.topic.clone(), c.message_count))
            .collect();
        assert_eq!(ours, per_topic, "{}", f.display());
        assert_eq!(
            (r.messages, r.sample_count),
            (total, samples),
            "{}",
            f.display()
        );
        assert_eq!(
            (r.start_log_time_ns, r.end_log_time_ns),
            (Some(lo), Some(hi)),
            "{}",
            f.display()
        );
        assert_eq!(r.status, "complete");
    }
    let last = inspect_file(files.last().unwrap()).unwrap();
    assert_eq!((last.seq_gaps, last.seq_missing), (1, 5));
    assert_eq!(last.diagnostics.get("gap"), Some(&1));
}

/// `inspect`'s sample statistics (the tap's batched pass) equal the plain event reader's
/// samples counted the straightforward way, and the file without its summary section (cut
/// where the summary starts, as a recorder that never closed leaves no summary) gives the
/// same report apart from the status: nothing `inspect` prints comes from the summary.
#[test]
fn inspect_equals_a_plain_scan_and_needs_no_summary() {
    let dir = tempfile::tempdir().unwrap();
    for f in inspect_test_files(dir.path()) {
        let r = inspect_file(&f).unwrap();
        // The reference: every sample of the event reader; the lower median of the µs
        // intervals > 0 (DAQ time, else monotonic time) by sorting.
        let (mut n, mut gaps, mut missing) = (0u64, 0u64, 0u64);
        let (mut last_seq, mut last_t): (Option<u64>, Option<i128>) = (None, None);
        let mut dts = Vec::new();
        for ev in read_events(&f).unwrap() {
            let RecordedEvent::Source(SourceEvent::Sample(s)) = ev.unwrap() else {
                continue;
            };
            n += 1;
            if let Some(l) = last_seq.filter(|l| s.seq > l + 1) {
                gaps += 1;
                missing += s.seq - l - 1;
            }
            last_seq = Some(s.seq);
            let t = match s.daq_time_us {
                Some(us) => us as i128 * 1000,
                None => s.mono_time_ns as i128,
            };
            if let Some(p) = last_t {
                let dt_us = ((t - p) as f64 / 1000.0).round() as i64;
                if dt_us > 0 {
                    dts.push(dt_us);
                }
            }
            last_t = Some(t);
        }
        dts.sort_unstable();
        let median = (!dts.is_empty()).then(|| dts[(dts.len() - 1) / 2] as f64 * 1e-6);
        assert_eq!(
            (r.sample_count, r.seq_gaps, r.seq_missing, r.median_dt_s),
            (n, gaps, missing, median),
            "{}",
            f.display()
        );

        let summary_start = scan_records(&f).unwrap().footer.unwrap().summary_start;
        let cut = dir.path().join("no_summary.mcap");
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&cut, &bytes[..summary_start as usize]).unwrap();
        let c = inspect_file(&cut).unwrap();
        assert_eq!(
            (c.status.as_str(), c.valid_end, c.damage.len()),
            ("truncated", summary_start, 0)
        );
        let same = |x: &springride::recording::FileReport| springride::recording::FileReport {
            path: PathBuf::new(),
            file_len: 0,
            complete: false,
            closed: false,
            status: String::new(),
            valid_end: 0,
            ..x.clone()
        };
        assert_eq!(same(&c), same(&r), "{}", f.display());
    }
}

/// Two `synth` files (full and the daemon's lean samples) and a recording with markers, a
/// gap and its diagnostic, in `dir`.
fn inspect_test_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for layout in ["full", "live"] {
        let p = dir.join(format!("{layout}.mcap"));
        let out = crate::common::springride()
            .args(["synth", "--seconds", "7", "--seed", "4", "--layout", layout])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        files.push(p);
    }
    let mut rec = Recorder::create(
        &RecorderConfig {
            chunk_size_bytes: 4096,
            ..cfg(dir)
        },
        &meta(),
    )
    .unwrap();
    for i in (0..3000).filter(|i| !(700..705).contains(i)) {
        if i % 1000 == 0 {
            rec.write_event(&SourceEvent::Marker(Marker {
                time_s: i as f64 * 1e-3,
                label: format!("m{i}"),
            }))
            .unwrap();
        }
        if i == 705 {
            rec.write_event(&SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: 1,
                kind: DiagnosticKind::Gap {
                    after_seq: 699,
                    missing: 5,
                },
                detail: "test".into(),
            }))
            .unwrap();
        }
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
    }
    files.extend(rec.finish().unwrap());
    files
}
