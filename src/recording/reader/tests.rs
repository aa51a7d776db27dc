//! The event reader against the `mcap` crate's reader and prost (the oracle), on recorder
//! files, every chunk layout, cuts, flipped bytes and streams.

use std::collections::BTreeMap;
use std::collections::HashMap;
use std::io::BufWriter;

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};

use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use mcap::records::op;
use prost::Message as _;

use super::*;
use crate::event::{Diagnostic, DiagnosticKind, Marker, Sample};
use crate::recording::events::{decode_event, Decoded, Kind, PendingStatus};
use crate::recording::framing::truncation_error;
use crate::recording::input::open_messages;
use crate::recording::sample_decoder::decode_sample_prost_in;
use crate::recording::schema::{
    diagnostic_to_pb, schema_bytes, AccelSamplePb, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_RESULTS,
};
use crate::recording::writer::{ChunkCompression, Recorder, RecorderConfig};

/// The reader before the fast path: `mcap::io::MessageReader` and prost. The oracle.
fn reference_events(path: &Path) -> Vec<Result<RecordedEvent, RecordError>> {
    let mut kinds: HashMap<u16, Kind> = HashMap::new();
    let mut pending = PendingStatus::default();
    let mut out = Vec::new();
    for item in open_messages(path).expect("open") {
        match item {
            Ok(msg) => {
                let kind = *kinds
                    .entry(msg.channel.id)
                    .or_insert_with(|| Kind::of_topic(&msg.channel.topic));
                let ev = match kind {
                    Kind::Accel => {
                        decode_sample_prost_in(&msg.data, msg.log_time, msg.publish_time)
                            .map(|s| RecordedEvent::Source(SourceEvent::Sample(s)))
                    }
                    k => match decode_event(
                        k,
                        msg.log_time,
                        msg.publish_time,
                        &msg.data,
                        &mut pending,
                    ) {
                        Decoded::Event(ev) => Some(ev),
                        Decoded::Held | Decoded::None => None,
                    },
                };
                out.extend(ev.map(Ok));
            }
            Err(e) => {
                out.push(Err(truncation_error(path, e.to_string())));
                break;
            }
        }
    }
    out
}

/// Events, with errors reduced to where they say the file stops being readable.
fn comparable(
    items: Vec<Result<RecordedEvent, RecordError>>,
) -> Vec<Result<RecordedEvent, String>> {
    items
        .into_iter()
        .map(|i| {
            i.map_err(|e| match e {
                RecordError::Truncated {
                    valid_end,
                    file_len,
                    ..
                } => format!("truncated at {valid_end} of {file_len}"),
                e => e.to_string(),
            })
        })
        .collect()
}

/// The fast reader's items, checked to be the same through `for_each_event` as through
/// the iterator.
/// Strict, as the reference stops at the first damage; a file cut exactly between two
/// records is an error for the fast reader only (the reference ends there quietly), so
/// that error is left out of the comparison.
fn fast_events(path: &Path) -> Vec<Result<RecordedEvent, String>> {
    let mut items = comparable(read_events(path).expect("open").strict(true).collect());
    let at_boundary = |items: &[Result<RecordedEvent, String>]| {
        items.last().is_some_and(|l| {
            l.as_ref().is_err_and(|e| {
                let len = std::fs::metadata(path).unwrap().len();
                e == &format!("truncated at {len} of {len}")
            })
        })
    };
    if at_boundary(&items) {
        items.pop();
    }
    let mut each = Vec::new();
    let end = read_events(path)
        .expect("open")
        .strict(true)
        .for_each_event(|ev| each.push(Ok(ev.clone())));
    each.extend(end.err().map(Err));
    let mut each = comparable(each);
    if at_boundary(&each) {
        each.pop();
    }
    assert_eq!(each, items, "{}: for_each_event", path.display());
    // The same events in runs of samples.
    let mut runs = Vec::new();
    let end = read_events(path)
        .expect("open")
        .strict(true)
        .for_each_run(|item| match item {
            ReadItem::Samples(run) => {
                assert!(!run.is_empty() && run.len() <= SAMPLE_RUN);
                runs.extend(
                    run.iter()
                        .map(|s| Ok(RecordedEvent::Source(SourceEvent::Sample(*s)))),
                );
            }
            ReadItem::Event(ev) => runs.push(Ok(ev.clone())),
        });
    runs.extend(end.err().map(Err));
    let mut runs = comparable(runs);
    if at_boundary(&runs) {
        runs.pop();
    }
    assert_eq!(runs, items, "{}: for_each_run", path.display());
    // A file never closed (a live trailer, or no footer after the data end) ends with the
    // reader's `not_closed` diagnostic: about the file, not a message in it.
    if let Some(Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d)))) = items.last() {
        if d.kind == DiagnosticKind::NotClosed {
            items.pop();
        }
    }
    items
}

fn assert_same_as_reference(path: &Path) -> usize {
    let fast = fast_events(path);
    let mut slow = comparable(reference_events(path));
    // A cut that leaves only a record's opcode and length (no byte of its body): the fast
    // reader reports the truncation, the `mcap` crate's reader stops there without an
    // error. Every event is the same; the fast reader is the stricter.
    if fast.len() == slow.len() + 1 && slow.last().is_none_or(|e| e.is_ok()) {
        if let Some(Err(e)) = fast.last() {
            let at: u64 = e
                .strip_prefix("truncated at ")
                .and_then(|r| r.split(' ').next())
                .and_then(|n| n.parse().ok())
                .expect("a truncation error");
            let len = std::fs::metadata(path).unwrap().len();
            assert!(
                len - at <= 9,
                "{}: events differ beyond a bare record header (cut at {len}, valid to {at})",
                path.display()
            );
            slow.push(fast.last().unwrap().clone());
        }
    }
    assert_eq!(fast.len(), slow.len(), "{}", path.display());
    for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
        assert_eq!(a, b, "{} item {i}", path.display());
    }
    fast.len()
}

fn sample(i: u64) -> Sample {
    Sample {
        seq: i,
        daq_time_us: (i % 5 != 0).then_some(i * 1000),
        host_time_ns: 1_797_120_000_000_000_000 + i as i64 * 1_000_000 - 5_000,
        mono_time_ns: 5_000_000_000 + i * 1_000_000,
        az_mps2: if i == 3 { -0.0 } else { i as f64 * 0.001 - 2.5 },
        ax_mps2: (i % 3 == 0).then_some(0.25 * i as f64),
        ay_mps2: (i % 4 == 0).then_some(-1e-300),
    }
}

/// A recorder file with samples, markers, diagnostics and results, small chunks.
fn recorder_file(dir: &Path, compression: ChunkCompression) -> PathBuf {
    let cfg = RecorderConfig {
        compression,
        output_dir: dir.to_path_buf(),
        vehicle: "eq".into(),
        min_free_bytes: 0,
        resume_margin_bytes: 0,
        chunk_size_bytes: 4096,
        ..RecorderConfig::default()
    };
    let mut rec = Recorder::create(&cfg, &BTreeMap::new()).unwrap();
    for i in 0..3000 {
        rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
        if i % 500 == 7 {
            let m = Marker {
                time_s: i as f64 * 1e-3,
                label: format!("segment {i}"),
            };
            rec.write_event(&SourceEvent::Marker(m)).unwrap();
        }
        if i % 700 == 11 {
            let d = Diagnostic {
                mono_time_ns: i,
                kind: DiagnosticKind::Gap {
                    after_seq: i,
                    missing: 3,
                },
                detail: "gap".into(),
            };
            rec.write_event(&SourceEvent::Diagnostic(d)).unwrap();
            rec.write_result(i as i64, &format!("{{\"segment\":{i}}}"))
                .unwrap();
        }
    }
    let files = rec.finish().unwrap();
    assert_eq!(files.len(), 1);
    files[0].clone()
}

/// A file written with the crate directly: one compression, chunked or not, an unknown
/// topic and an undecodable sample.
fn crate_file(path: &Path, compression: Option<Compression>, chunks: bool) {
    let f = File::create(path).unwrap();
    let mut w = WriteOptions::new()
        .compression(compression)
        .use_chunks(chunks)
        .chunk_size(Some(3000))
        .create(BufWriter::new(f))
        .unwrap();
    let pb = schema_bytes();
    let none = BTreeMap::new();
    let s = w
        .add_schema("springride.AccelSample", "protobuf", &pb)
        .unwrap();
    let d = w
        .add_schema("springride.Diagnostic", "protobuf", &pb)
        .unwrap();
    let accel = w.add_channel(s, TOPIC_ACCEL, "protobuf", &none).unwrap();
    let other = w.add_channel(0, "/other", "raw", &none).unwrap();
    let diag = w
        .add_channel(d, TOPIC_DIAGNOSTICS, "protobuf", &none)
        .unwrap();
    let res = w.add_channel(0, TOPIC_RESULTS, "json", &none).unwrap();
    let put = |w: &mut mcap::Writer<BufWriter<File>>, ch: u16, seq: u32, data: &[u8]| {
        let h = MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: seq as u64 * 7,
            publish_time: 0,
        };
        w.write_to_known_channel(&h, data).unwrap();
    };
    for i in 0..1000u32 {
        let smp = sample(i as u64);
        let pb = AccelSamplePb::from(&smp);
        put(&mut w, accel, i, &pb.encode_to_vec());
        if i % 100 == 0 {
            put(&mut w, other, i, b"opaque");
            put(&mut w, accel, i, &[0xff, 0xff]); // not a sample: skipped
            put(&mut w, res, i, b"{\"ok\":true}");
            let dg = Diagnostic {
                mono_time_ns: i as u64,
                kind: DiagnosticKind::CanError {
                    class: "bus-off".into(),
                },
                detail: String::new(),
            };
            put(&mut w, diag, i, &diagnostic_to_pb(&dg).encode_to_vec());
            // Unknown diagnostic kind: skipped.
            let mut bad = diagnostic_to_pb(&dg);
            bad.kind = "nope".into();
            put(&mut w, diag, i, &bad.encode_to_vec());
        }
    }
    w.finish().unwrap();
}

/// Cut the file at many places. Both readers report the same offset; the fast reader
/// yields exactly the messages of complete chunks (the reference may also yield leading
/// records of a cut chunk when they can be decoded, e.g. of an uncompressed chunk).
/// The items of `bytes` (named `name`) through the stream readers: a plain `Read` that
/// returns at most 7 bytes per call (as a network body may), and a `Read + Seek` that
/// starts after a prefix it must not count.
fn stream_items(
    bytes: &[u8],
    name: &Path,
    strict: bool,
) -> [Vec<Result<RecordedEvent, String>>; 2] {
    struct Dribble(std::io::Cursor<Vec<u8>>);
    impl Read for Dribble {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let n = buf.len().min(7);
            self.0.read(&mut buf[..n])
        }
    }
    let plain = read_events_from(Dribble(std::io::Cursor::new(bytes.to_vec())), name);
    let mut prefixed = b"junk".to_vec();
    prefixed.extend_from_slice(bytes);
    let mut cursor = std::io::Cursor::new(prefixed);
    cursor.set_position(4);
    let seek = read_events_from_seekable(cursor, name);
    [plain, seek].map(|r| match r {
        Ok(r) => comparable(r.strict(strict).collect()),
        Err(e) => comparable(vec![Err(e)]),
    })
}

/// Items with what only a length-knowing reader can say (a truncation's file length)
/// left out.
fn without_len(items: &[Result<RecordedEvent, String>]) -> Vec<Result<RecordedEvent, String>> {
    items
        .iter()
        .map(|i| match i {
            Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d))) => {
                let mut d = d.clone();
                if let DiagnosticKind::Truncated { file_len, .. } = &mut d.kind {
                    *file_len = 0;
                    d.detail = d.detail.split(" of ").next().unwrap_or("").to_string();
                }
                Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d)))
            }
            Ok(e) => Ok(e.clone()),
            Err(m) => Err(m.split(" of ").next().unwrap_or("").to_string()),
        })
        .collect()
}

#[test]
fn stream_readers_give_the_file_readers_items() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorder_file(dir.path(), ChunkCompression::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let file_md = {
        let mut r = read_events(&path).unwrap();
        r.by_ref().for_each(drop);
        r.metadata().to_vec()
    };
    assert!(
        file_md.iter().any(|m| m.name == "springride"),
        "metadata kept"
    );
    let mut r = read_events_from(std::io::Cursor::new(bytes.clone()), "s.mcap").unwrap();
    r.by_ref().for_each(drop);
    assert_eq!(r.metadata(), &file_md[..]);
    let cut = dir.path().join("cut.mcap");
    // Cut anywhere: the same events, damage and errors (a plain stream cannot know the
    // length it was cut from).
    let cuts = (9..bytes.len())
        .step_by(bytes.len() / 23)
        .chain([bytes.len() - 1, bytes.len()]);
    for n in cuts {
        std::fs::write(&cut, &bytes[..n]).unwrap();
        for strict in [false, true] {
            let want = comparable(read_events(&cut).unwrap().strict(strict).collect());
            let [plain, seek] = stream_items(&bytes[..n], &cut, strict);
            assert_eq!(seek, want, "seekable, cut at {n}, strict {strict}");
            assert_eq!(
                without_len(&plain),
                without_len(&want),
                "plain, cut at {n}, strict {strict}"
            );
        }
    }
    // A flipped byte: the seekable stream reads past it as the file reader does; so does
    // a plain stream unless the reader had to search for the next record (it cannot go
    // back), when it ends there as at a cut, with the same events up to it. (A damaged
    // schema or channel record stops every reader; only a file can name its valid end by
    // walking it again, so there the events before the error are compared.)
    let ok_prefix = |items: &[Result<RecordedEvent, String>]| -> Vec<RecordedEvent> {
        items.iter().map_while(|i| i.clone().ok()).collect()
    };
    for at in (8..bytes.len()).step_by(bytes.len() / 17) {
        let mut bad = bytes.clone();
        bad[at] ^= 0x5a;
        std::fs::write(&cut, &bad).unwrap();
        let mut file = read_events(&cut).unwrap();
        let want = comparable(file.by_ref().collect());
        let [plain, seek] = stream_items(&bad, &cut, false);
        let stopped = want.iter().any(|i| i.is_err());
        if stopped {
            assert_eq!(
                ok_prefix(&seek),
                ok_prefix(&want),
                "seekable, byte {at} flipped"
            );
            assert!(
                seek.last().is_some_and(|l| l.is_err()),
                "seekable, byte {at}"
            );
        } else {
            assert_eq!(seek, want, "seekable, byte {at} flipped");
        }
        let resynced = file.damage().iter().any(|d| {
            matches!(d, ReadDamage::CorruptChunk { reason, .. } if reason.starts_with("unreadable record"))
        });
        if !resynced && !stopped {
            assert_eq!(plain, want, "plain, byte {at} flipped");
            continue;
        }
        let samples = |items: &[Result<RecordedEvent, String>]| -> Vec<RecordedEvent> {
            items
                .iter()
                .filter_map(|i| match i {
                    Ok(e @ RecordedEvent::Source(SourceEvent::Sample(_))) => Some(e.clone()),
                    _ => None,
                })
                .collect()
        };
        let (p, w) = (samples(&plain), samples(&want));
        assert!(
            p.len() <= w.len() && w[..p.len()] == p[..],
            "plain, byte {at} flipped"
        );
    }
    let e = read_events_from(&b"not an mcap file"[..], "x.mcap")
        .err()
        .unwrap();
    assert!(matches!(e, RecordError::NotMcap { .. }), "{e}");
}

fn check_truncations(path: &Path, dir: &Path, step: usize, exact: bool) {
    let full = std::fs::read(path).unwrap();
    let cut = dir.join("cut.mcap");
    let mut cuts: Vec<usize> = (8..full.len()).step_by(step).collect();
    cuts.extend([full.len() - 1, full.len() - 8, full.len() / 2]);
    for n in cuts {
        std::fs::write(&cut, &full[..n]).unwrap();
        if exact {
            assert_same_as_reference(&cut);
            continue;
        }
        let mut fast = fast_events(&cut);
        let mut slow = comparable(reference_events(&cut));
        let err = |v: &mut Vec<Result<RecordedEvent, String>>| {
            v.last()
                .is_some_and(|e| e.is_err())
                .then(|| v.pop())
                .flatten()
        };
        assert_eq!(err(&mut fast), err(&mut slow), "cut at {n}");
        assert!(
            fast.len() <= slow.len() && slow[..fast.len()] == fast[..],
            "cut at {n}"
        );
    }
}

#[test]
fn fast_reader_matches_message_reader_on_recorder_file() {
    for c in [ChunkCompression::Lz4, ChunkCompression::Zstd] {
        let dir = tempfile::tempdir().unwrap();
        let path = recorder_file(dir.path(), c);
        let bytes = std::fs::read(&path).unwrap();
        let name = format!("{c:?}").to_lowercase();
        assert!(
            bytes.windows(name.len()).any(|w| w == name.as_bytes()),
            "{name} chunks"
        );
        let n = assert_same_as_reference(&path);
        let evs: Vec<_> = read_events(&path).unwrap().map(Result::unwrap).collect();
        assert_eq!(evs.len(), n);
        let count = |f: fn(&RecordedEvent) -> bool| evs.iter().filter(|e| f(e)).count();
        assert_eq!(
            count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Sample(_)))),
            3000
        );
        assert_eq!(
            count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Marker(_)))),
            6
        );
        assert_eq!(
            count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Diagnostic(_)))),
            5
        );
        assert_eq!(count(|e| matches!(e, RecordedEvent::Result { .. })), 5);
        check_truncations(&path, dir.path(), 997, true);
    }
}

#[test]
fn fast_reader_matches_message_reader_on_every_chunk_layout() {
    let dir = tempfile::tempdir().unwrap();
    for (name, comp, chunks) in [
        ("zstd", Some(Compression::Zstd), true),
        ("lz4", Some(Compression::Lz4), true),
        ("none", None, true),
        ("unchunked", None, false),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        crate_file(&path, comp, chunks);
        let mut r = read_events(&path).unwrap();
        let n = r.by_ref().map(Result::unwrap).count();
        assert_eq!(n, 1000 + 10 * 2, "{name}");
        assert_eq!(
            r.skipped(),
            10 * 3,
            "{name}: unknown topic, bad sample, bad diagnostic"
        );
        assert_same_as_reference(&path);
        check_truncations(&path, dir.path(), 1499, name == "zstd");
    }
}

#[test]
fn corrupt_chunk_is_an_error_naming_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorder_file(dir.path(), ChunkCompression::default());
    let mut bytes = std::fs::read(&path).unwrap();
    // Flip a byte in the middle of the first chunk's compressed data.
    let first_chunk = (8..bytes.len())
        .scan(8usize, |pos, _| {
            let p = *pos;
            let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
            *pos = p + 9 + len;
            Some((p, bytes[p]))
        })
        .find(|&(_, op)| op == op::CHUNK)
        .unwrap()
        .0;
    bytes[first_chunk + 200] ^= 0x55;
    std::fs::write(&path, &bytes).unwrap();
    let items: Vec<_> = read_events(&path).unwrap().strict(true).collect();
    assert!(items[..items.len() - 1].iter().all(Result::is_ok));
    match items.last().unwrap() {
        Err(RecordError::Truncated {
            valid_end, reason, ..
        }) => {
            assert_eq!(*valid_end, first_chunk as u64, "{reason}");
            assert!(
                reason.contains(&format!("chunk at byte {first_chunk}")),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
}

/// Not strict: the corrupt chunk is skipped with a `corrupt_chunk` diagnostic naming its
/// offset, and every other sample is read (the file was written with 4 KiB chunks).
#[test]
fn corrupt_chunk_is_skipped_and_reading_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorder_file(dir.path(), ChunkCompression::default());
    let good: Vec<u64> = read_events(&path)
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
            _ => None,
        })
        .collect();
    let mut bytes = std::fs::read(&path).unwrap();
    let mut chunks = Vec::new();
    let mut p = 8;
    while p + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
        if bytes[p] == op::CHUNK {
            chunks.push((p, len));
        }
        if bytes[p] == op::DATA_END {
            break;
        }
        p += 9 + len;
    }
    let (at, len) = chunks[2];
    bytes[at + 9 + len - 20] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();
    let mut r = read_events(&path).unwrap();
    let mut seqs = Vec::new();
    let mut diags = Vec::new();
    for e in r.by_ref() {
        match e.unwrap() {
            RecordedEvent::Source(SourceEvent::Sample(s)) => seqs.push(s.seq),
            RecordedEvent::Source(SourceEvent::Diagnostic(d)) => diags.push(d.kind),
            _ => {}
        }
    }
    let lost: Vec<u64> = good.iter().copied().filter(|s| !seqs.contains(s)).collect();
    assert!(!lost.is_empty() && lost.len() < 200, "{} lost", lost.len());
    // The lost samples are one contiguous run: exactly that chunk's.
    assert_eq!(lost.last().unwrap() - lost[0] + 1, lost.len() as u64);
    assert!(
        diags.iter().any(
            |k| matches!(k, DiagnosticKind::CorruptChunk { offset, .. } if *offset == at as u64)
        ),
        "{diags:?}"
    );
    assert_eq!(r.damage().len(), 1, "{:?}", r.damage());
}

/// A fix with every field set (awkward f64 values: exact round trip).
fn full_fix(t_ns: i64) -> crate::event::Fix {
    crate::event::Fix {
        host_time_ns: t_ns,
        gps_time_ns: Some(t_ns - 18_000_000_007),
        lat_deg: 52.250_089_932_123_46 + (t_ns % 1000) as f64 * 1e-9,
        lon_deg: -0.1 - 1e-12,
        alt_m: Some(-0.0),
        speed_mps: Some(8.333_333_333_333_334),
        track_deg: Some(359.999_999_9),
        quality: crate::event::FixQuality::RtkFloat,
        satellites: Some(17),
        hdop: Some(0.7),
    }
}

/// Fixes (full and bare) and speeds between samples, in both layouts (full lz4, the daemon's
/// lean zstd) and through the recorder: read back equal, in the order written, by the fast
/// reader and the `mcap` crate + prost reference alike.
#[test]
fn fixes_and_speeds_round_trip_in_order_among_samples() {
    use crate::event::{Fix, Speed};
    use crate::recording::writer::write_events_as;
    let dir = tempfile::tempdir().unwrap();
    let mut events = Vec::new();
    for i in 0..3000u64 {
        let mut s = sample(i);
        s.host_time_ns = 1_767_225_600_000_000_000 + i as i64 * 1_000_000;
        if i % 100 == 0 {
            let f = if i % 200 == 0 {
                full_fix(s.host_time_ns)
            } else {
                Fix::position(s.host_time_ns, 52.0, 10.5)
            };
            events.push(SourceEvent::Fix(Box::new(f)));
            events.push(SourceEvent::Speed(Speed {
                host_time_ns: s.host_time_ns,
                speed_mps: 19.444_444_444_444_443,
            }));
        }
        events.push(SourceEvent::Sample(s));
    }
    for (name, compression, lean) in [
        ("full.mcap", ChunkCompression::Lz4, false),
        ("live.mcap", ChunkCompression::Zstd, true),
    ] {
        let path = dir.path().join(name);
        write_events_as(&path, &BTreeMap::new(), events.clone(), compression, lean).unwrap();
        let mut r = read_events(&path).unwrap();
        let back: Vec<SourceEvent> = r
            .by_ref()
            .map(|e| match e.unwrap() {
                RecordedEvent::Source(ev) => ev,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(format!("{back:?}"), format!("{events:?}"), "{name}");
        assert_eq!(r.skipped(), 0, "{name}");
        let reference: Vec<SourceEvent> = reference_events(&path)
            .into_iter()
            .map(|e| match e.unwrap() {
                RecordedEvent::Source(ev) => ev,
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(reference, events, "{name}: reference reader");
    }
    // Through the recorder (the daemon's path): the fix held before the first sample comes
    // back before it.
    let cfg = RecorderConfig {
        output_dir: dir.path().join("rec"),
        ..RecorderConfig::default()
    };
    let mut rec = Recorder::create(&cfg, &BTreeMap::new()).unwrap();
    for ev in &events {
        rec.write_event(ev).unwrap();
    }
    let stats = rec.stats();
    assert_eq!(stats.events_not_written, 0);
    let files = rec.finish().unwrap();
    let back: Vec<SourceEvent> = read_events(&files[0])
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(ev) => Some(ev),
            _ => None,
        })
        .collect();
    assert_eq!(back, events);
}

/// A `/gps` message that does not decode, a status with an unknown quality and a `/speed`
/// that does not decode are counted as undecodable and skipped; the rest reads on.
#[test]
fn damaged_gps_and_speed_messages_are_counted_not_fatal() {
    use crate::recording::schema::{
        fix_location, fix_status_pb, TOPIC_GPS, TOPIC_GPS_STATUS, TOPIC_SPEED,
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let f = File::create(&path).unwrap();
    let mut w = WriteOptions::new().create(BufWriter::new(f)).unwrap();
    let pb = schema_bytes();
    let none = BTreeMap::new();
    let s = w
        .add_schema("springride.AccelSample", "protobuf", &pb)
        .unwrap();
    let g = w
        .add_schema("springride.GpsStatus", "protobuf", &pb)
        .unwrap();
    let v = w
        .add_schema("springride.VehicleSpeed", "protobuf", &pb)
        .unwrap();
    let accel = w.add_channel(s, TOPIC_ACCEL, "protobuf", &none).unwrap();
    let gps = w.add_channel(0, TOPIC_GPS, "protobuf", &none).unwrap();
    let status = w
        .add_channel(g, TOPIC_GPS_STATUS, "protobuf", &none)
        .unwrap();
    let speed = w.add_channel(v, TOPIC_SPEED, "protobuf", &none).unwrap();
    let put = |w: &mut mcap::Writer<BufWriter<File>>, ch: u16, t: u64, data: &[u8]| {
        let h = MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&h, data).unwrap();
    };
    let good = full_fix(5);
    put(
        &mut w,
        accel,
        1,
        &AccelSamplePb::from(&sample(0)).encode_to_vec(),
    );
    put(&mut w, gps, 2, &[0xff, 0xff, 0xff]); // not a LocationFix
    let mut st = fix_status_pb(&good, 5);
    st.quality = "nope".into();
    put(&mut w, status, 3, &st.encode_to_vec());
    let mut loc = Vec::new();
    foxglove::Encode::encode(&fix_location(&good, 3), &mut loc).unwrap();
    put(&mut w, gps, 3, &loc); // its status has an unknown quality: skipped
    put(&mut w, speed, 4, &[0x09, 0x01]); // a cut double
    put(&mut w, status, 5, &fix_status_pb(&good, 5).encode_to_vec());
    let mut loc = Vec::new();
    foxglove::Encode::encode(&fix_location(&good, 5), &mut loc).unwrap();
    put(&mut w, gps, 5, &loc);
    put(
        &mut w,
        accel,
        6,
        &AccelSamplePb::from(&sample(1)).encode_to_vec(),
    );
    w.finish().unwrap();
    let mut r = read_events(&path).unwrap();
    let back: Vec<_> = r.by_ref().map(|e| e.unwrap()).collect();
    assert_eq!(
        back,
        vec![
            RecordedEvent::Source(SourceEvent::Sample(sample(0))),
            RecordedEvent::Source(SourceEvent::Fix(Box::new(good))),
            RecordedEvent::Source(SourceEvent::Sample(sample(1))),
        ]
    );
    assert_eq!(r.skipped(), 3);
}

/// A fix and a speed that arrive after a later sample (another thread's clock reading) are
/// logged at that sample's time, so the log time never goes back, and read back with their
/// own data time.
#[test]
fn late_fixes_keep_their_data_time_and_the_log_time_never_goes_back() {
    use crate::event::Speed;
    let dir = tempfile::tempdir().unwrap();
    let cfg = RecorderConfig {
        output_dir: dir.path().to_path_buf(),
        ..RecorderConfig::default()
    };
    let mut rec = Recorder::create(&cfg, &BTreeMap::new()).unwrap();
    let mut s = sample(0);
    s.host_time_ns = 2_000_000_000;
    let late = full_fix(1_999_000_000);
    let speed = Speed {
        host_time_ns: 1_999_500_000,
        speed_mps: 3.25,
    };
    let events = vec![
        SourceEvent::Sample(s),
        SourceEvent::Fix(Box::new(late)),
        SourceEvent::Speed(speed),
    ];
    for ev in &events {
        rec.write_event(ev).unwrap();
    }
    let files = rec.finish().unwrap();
    let back: Vec<SourceEvent> = read_events(&files[0])
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            RecordedEvent::Source(ev) => Some(ev),
            _ => None,
        })
        .collect();
    assert_eq!(back, events);
    let mut prev = 0;
    for m in open_messages(&files[0]).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= prev, "{} goes back", m.channel.topic);
        prev = m.log_time;
    }
    assert_eq!(prev, 2_000_000_000);
}
