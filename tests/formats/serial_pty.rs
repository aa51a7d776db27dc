//! Serial source end to end through a pseudo-terminal: the test holds the pty master (the DAQ
//! end) and the source opens the slave through a symlink, like a udev `/dev/serial/by-id` link.
//! Binary and ASCII streams with injected garbage, corrupted frames and a missing sample; then an
//! unplug (master closed) and replug (new pty, symlink re-pointed).

use std::ffi::CStr;
use std::fs::File;
use std::io::Write;
use std::os::fd::FromRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

use springride::codec::serial::{
    encode_ascii_marker, encode_ascii_sample, encode_marker, encode_sample, AxisValues,
};
use springride::event::{Diagnostic, DiagnosticKind, SourceEvent};
use springride::sources::serial::{run, SerialConfig, SerialMode};
use springride::sources::{SourceContext, Tagged};
use tokio::sync::mpsc;

/// A pty master (the simulated DAQ) and the path of its slave.
pub(crate) struct Pty {
    pub(crate) master: File,
    pub(crate) slave: PathBuf,
}

pub(crate) fn open_pty() -> Pty {
    // SAFETY: plain libc calls on a descriptor we own; ptsname_r writes into our buffer.
    unsafe {
        let fd = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
        assert!(fd >= 0, "posix_openpt failed");
        assert_eq!(libc::grantpt(fd), 0, "grantpt");
        assert_eq!(libc::unlockpt(fd), 0, "unlockpt");
        let mut buf = [0 as libc::c_char; 128];
        assert_eq!(
            libc::ptsname_r(fd, buf.as_mut_ptr(), buf.len()),
            0,
            "ptsname_r"
        );
        let slave = PathBuf::from(CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned());
        Pty {
            master: File::from_raw_fd(fd),
            slave,
        }
    }
}

/// Points `link` at `target` atomically (rename over the old link), like udev does.
pub(crate) fn point_link(link: &Path, target: &Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).expect("symlink");
    std::fs::rename(&tmp, link).expect("rename symlink");
}

/// Writes `bytes` from a blocking thread in small pieces (a serial line delivers in pieces too).
pub(crate) async fn write_all(master: &File, bytes: Vec<u8>) {
    let mut m = master.try_clone().expect("dup master");
    tokio::task::spawn_blocking(move || {
        for c in bytes.chunks(61) {
            m.write_all(c).expect("write to pty master");
        }
        m.flush().expect("flush");
    })
    .await
    .expect("writer thread");
}

fn test_config(device: &Path, mode: SerialMode) -> SerialConfig {
    let mut cfg = SerialConfig::new(device);
    cfg.mode = mode;
    cfg.reconnect_backoff_min_ms = 20;
    cfg.reconnect_backoff_max_ms = 200;
    cfg.error_report_interval_ms = 50;
    cfg
}

/// Receives events until `pred` holds for one of them (returned events include it).
pub(crate) async fn recv_until(
    rx: &mut mpsc::Receiver<Tagged>,
    out: &mut Vec<SourceEvent>,
    pred: impl Fn(&SourceEvent) -> bool,
) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    loop {
        match tokio::time::timeout_at(deadline, rx.recv()).await {
            Ok(Some(Tagged { event: e, .. })) => {
                let done = pred(&e);
                out.push(e);
                if done {
                    return;
                }
            }
            Ok(None) => panic!("source ended early; events so far: {out:?}"),
            Err(_) => panic!("timed out; events so far: {out:?}"),
        }
    }
}

/// Receives until the source has been quiet for 300 ms (six error-report intervals), so every
/// aggregated error report of the stream is in `out`.
pub(crate) async fn drain_until_quiet(rx: &mut mpsc::Receiver<Tagged>, out: &mut Vec<SourceEvent>) {
    while let Ok(Some(e)) = tokio::time::timeout(Duration::from_millis(300), rx.recv()).await {
        out.push(e.event);
    }
}

/// A serial source reading `mode` from a fresh pty through the link `name` in a temporary
/// directory, spawned and past its `Connected` diagnostic (the events so far in `ev`).
struct Started {
    dir: tempfile::TempDir,
    link: PathBuf,
    pty: Pty,
    rx: mpsc::Receiver<Tagged>,
    ev: Vec<SourceEvent>,
    src: tokio::task::JoinHandle<Result<(), springride::sources::serial::SerialError>>,
}

async fn start(name: &str, mode: SerialMode) -> Started {
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join(name);
    let pty = open_pty();
    point_link(&link, &pty.slave);
    let (tx, mut rx) = mpsc::channel(1024);
    let src = tokio::spawn(run(test_config(&link, mode), SourceContext::system(tx)));
    let mut ev = Vec::new();
    recv_until(&mut rx, &mut ev, |e| {
        is_kind(e, |k| *k == DiagnosticKind::Connected)
    })
    .await;
    Started {
        dir,
        link,
        pty,
        rx,
        ev,
        src,
    }
}

fn is_kind(e: &SourceEvent, f: impl Fn(&DiagnosticKind) -> bool) -> bool {
    matches!(e, SourceEvent::Diagnostic(Diagnostic { kind, .. }) if f(kind))
}

fn sample_seqs(events: &[SourceEvent]) -> Vec<u64> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some(s.seq),
            _ => None,
        })
        .collect()
}

fn gaps(events: &[SourceEvent]) -> Vec<(u64, u64)> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(Diagnostic {
                kind: DiagnosticKind::Gap { after_seq, missing },
                ..
            }) => Some((*after_seq, *missing)),
            _ => None,
        })
        .collect()
}

/// Sum of `count=` over aggregated diagnostics of one kind.
pub(crate) fn aggregated_count(events: &[SourceEvent], want: &DiagnosticKind) -> u64 {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) if &d.kind == want => d
                .detail
                .strip_prefix("count=")
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.parse::<u64>().ok()),
            _ => None,
        })
        .sum()
}

fn az_of(seq: u64) -> i16 {
    (seq as i16).wrapping_mul(37)
}

fn binary_stream(
    seqs: impl Iterator<Item = u64>,
    garbage: bool,
    corrupt_every: Option<u64>,
) -> Vec<u8> {
    let mut bytes = Vec::new();
    for seq in seqs {
        let mut f = encode_sample(
            seq as u32,
            seq * 1000,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: az_of(seq),
            },
        );
        if garbage && seq % 10 == 3 {
            bytes.extend_from_slice(&[0x00, 0xA5, 0xFF, 0x5A, 0xA5, 0x5A, 0x7F, 0x13]);
        }
        if corrupt_every.is_some_and(|k| seq % k == 5) {
            // A corrupted copy of a frame that does not exist (extra), then the real one.
            let mut bad = encode_sample(
                9_999_999,
                1,
                AxisValues::I16 {
                    ax: None,
                    ay: None,
                    az: 1,
                },
            );
            bad[10] ^= 0x55;
            bytes.extend(bad);
        }
        bytes.append(&mut f);
    }
    bytes
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binary_stream_with_garbage_crc_errors_and_gap() {
    let Started {
        dir: _dir,
        link: _,
        pty,
        mut rx,
        mut ev,
        src,
    } = start("usb-springride_daq-if00", SerialMode::Binary).await;

    // seq 0..200 without 120; garbage every 10 frames; a corrupted extra frame every 25 (8 of them).
    let sent: Vec<u64> = (0..200).filter(|&s| s != 120).collect();
    let mut bytes = binary_stream(sent.iter().copied(), true, Some(25));
    bytes.extend(encode_marker(200_000, "gravel"));
    write_all(&pty.master, bytes).await;
    recv_until(&mut rx, &mut ev, |e| matches!(e, SourceEvent::Marker(_))).await;
    drain_until_quiet(&mut rx, &mut ev).await;
    drop(rx);
    let r = tokio::time::timeout(Duration::from_secs(5), src)
        .await
        .expect("source ends when rx dropped");
    assert!(matches!(r, Ok(Ok(()))));

    assert_eq!(sample_seqs(&ev), sent, "every valid sample, in order");
    for e in &ev {
        if let SourceEvent::Sample(s) = e {
            let expect = f64::from(az_of(s.seq))
                * springride::codec::serial::DEFAULT_INT16_SCALE_MPS2_PER_LSB;
            assert!((s.az_mps2 - expect).abs() < 1e-12);
            assert_eq!(s.daq_time_us, Some(s.seq * 1000));
            assert!(s.host_time_ns > 0 && s.mono_time_ns > 0);
        }
    }
    assert_eq!(gaps(&ev), vec![(119, 1)]);
    let gap_at = ev
        .iter()
        .position(|e| is_kind(e, |k| matches!(k, DiagnosticKind::Gap { .. })))
        .expect("gap");
    assert!(
        matches!(&ev[gap_at + 1], SourceEvent::Sample(s) if s.seq == 121),
        "gap reported before seq 121"
    );
    assert_eq!(aggregated_count(&ev, &DiagnosticKind::CrcError), 8);
    // Garbage before seq 3, 13, ..., 193 (20 runs; seq 123 is sent, 120 is not) = 20 framing errors.
    assert_eq!(aggregated_count(&ev, &DiagnosticKind::FramingError), 20);
    let n_diag = ev
        .iter()
        .filter(|e| {
            is_kind(e, |k| {
                matches!(k, DiagnosticKind::CrcError | DiagnosticKind::FramingError)
            })
        })
        .count();
    assert!(
        n_diag < 28,
        "errors are aggregated, got {n_diag} diagnostics for 28 errors"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ascii_stream_with_garbage_and_time_gap() {
    let Started {
        dir: _dir,
        link: _,
        pty,
        mut rx,
        mut ev,
        src,
    } = start("daq", SerialMode::Ascii).await;

    let mut text = String::from("# springride-daq fw 1.0, 1000 Hz\n");
    let mut expected = Vec::new();
    for i in 0..100u64 {
        if (40..43).contains(&i) {
            continue; // three samples missing: 39 → 43 ms
        }
        let az = i as f64 * 0.125 - 3.0;
        if i % 2 == 0 {
            text.push_str(&encode_ascii_sample(i * 1000, None, None, az));
        } else {
            text.push_str(&encode_ascii_sample(i * 1000, Some(0.5), Some(-0.5), az));
        }
        expected.push((i * 1000, az));
        if i % 20 == 7 {
            text.push_str("\u{1}\u{2}noise,,x\n");
        }
        if i == 50 {
            text.push_str(&encode_ascii_marker(50_500, "residential, 30 km/h"));
        }
    }
    text.push_str(&encode_ascii_marker(200_000, "end"));
    write_all(&pty.master, text.into_bytes()).await;
    recv_until(
        &mut rx,
        &mut ev,
        |e| matches!(e, SourceEvent::Marker(m) if m.label == "end"),
    )
    .await;
    drain_until_quiet(&mut rx, &mut ev).await;
    drop(rx);
    let _ = tokio::time::timeout(Duration::from_secs(5), src)
        .await
        .expect("source ends");

    let got: Vec<(u64, f64)> = ev
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some((s.daq_time_us.unwrap_or(0), s.az_mps2)),
            _ => None,
        })
        .collect();
    assert_eq!(got, expected);
    assert_eq!(
        sample_seqs(&ev),
        (0..97).collect::<Vec<u64>>(),
        "ASCII samples numbered on arrival"
    );
    // 39 ms → 43 ms at 1 kHz: 3 missing after the 40th sample (seq 39).
    assert_eq!(gaps(&ev), vec![(39, 3)]);
    assert!(ev.iter().any(|e| matches!(e, SourceEvent::Marker(m) if m.label == "residential, 30 km/h" && (m.time_s - 0.0505).abs() < 1e-12)));
    assert_eq!(aggregated_count(&ev, &DiagnosticKind::FramingError), 5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unplug_and_replug_reports_disconnect_reconnect_and_gap() {
    let Started {
        dir: _dir,
        link,
        pty: first,
        mut rx,
        mut ev,
        src,
    } = start("usb-springride_daq-if00", SerialMode::Binary).await;

    // Before the unplug: seq 0..50 and half a frame that the unplug cuts off.
    let mut bytes = binary_stream(0..50, false, None);
    bytes.extend_from_slice(
        &encode_sample(
            50,
            50_000,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: 5,
            },
        )[..9],
    );
    write_all(&first.master, bytes).await;
    recv_until(
        &mut rx,
        &mut ev,
        |e| matches!(e, SourceEvent::Sample(s) if s.seq == 49),
    )
    .await;
    // Unplug: the DAQ end goes away, the /dev/pts node with it.
    let Pty {
        master,
        slave: old_slave,
    } = first;
    drop(master);
    recv_until(&mut rx, &mut ev, |e| {
        is_kind(e, |k| *k == DiagnosticKind::Disconnected)
    })
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await; // the source retries meanwhile

    // Replug: a new pty, the by-id link re-pointed; the DAQ kept counting (50..80 lost).
    let second = open_pty();
    point_link(&link, &second.slave);
    recv_until(&mut rx, &mut ev, |e| {
        is_kind(e, |k| matches!(k, DiagnosticKind::Reconnected { .. }))
    })
    .await;
    write_all(&second.master, binary_stream(80..120, false, None)).await;
    recv_until(
        &mut rx,
        &mut ev,
        |e| matches!(e, SourceEvent::Sample(s) if s.seq == 119),
    )
    .await;
    drop(rx);
    let r = tokio::time::timeout(Duration::from_secs(5), src)
        .await
        .expect("source ends");
    assert!(matches!(r, Ok(Ok(()))));

    let expected: Vec<u64> = (0..50).chain(80..120).collect();
    assert_eq!(sample_seqs(&ev), expected);
    assert_eq!(gaps(&ev), vec![(49, 30)], "the unplug's gap is recorded");
    let pos = |f: &dyn Fn(&SourceEvent) -> bool| ev.iter().position(f).expect("event present");
    let disc = pos(&|e| is_kind(e, |k| *k == DiagnosticKind::Disconnected));
    let reco = pos(&|e| is_kind(e, |k| matches!(k, DiagnosticKind::Reconnected { .. })));
    let gap = pos(&|e| is_kind(e, |k| matches!(k, DiagnosticKind::Gap { .. })));
    assert!(
        disc < reco && reco < gap,
        "disconnected, reconnected, then the gap before seq 80"
    );
    match &ev[reco] {
        SourceEvent::Diagnostic(Diagnostic {
            kind: DiagnosticKind::Reconnected { downtime_ms },
            ..
        }) => {
            assert!(
                *downtime_ms >= 300,
                "downtime {downtime_ms} ms covers the 300 ms unplugged"
            );
            assert!(*downtime_ms < 20_000);
        }
        _ => unreachable!(),
    }
    // The half frame cut off by the unplug is counted as skipped bytes (one framing error).
    assert_eq!(aggregated_count(&ev, &DiagnosticKind::FramingError), 1);
    assert_eq!(
        ev.iter()
            .filter(|e| is_kind(e, |k| *k == DiagnosticKind::Connected))
            .count(),
        1
    );
    let _ = old_slave;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ascii_unplug_replug_continues_numbering_and_reports_time_gap() {
    let Started {
        dir: _dir,
        link,
        pty: first,
        mut rx,
        mut ev,
        src,
    } = start("daq", SerialMode::Ascii).await;
    let lines = |r: std::ops::Range<u64>| -> Vec<u8> {
        r.map(|i| encode_ascii_sample(i * 1000, None, None, i as f64))
            .collect::<String>()
            .into_bytes()
    };
    let mut bytes = lines(0..20);
    bytes.extend_from_slice(b"20000,9.8"); // cut off by the unplug
    write_all(&first.master, bytes).await;
    recv_until(
        &mut rx,
        &mut ev,
        |e| matches!(e, SourceEvent::Sample(s) if s.seq == 19),
    )
    .await;
    drop(first);
    recv_until(&mut rx, &mut ev, |e| {
        is_kind(e, |k| *k == DiagnosticKind::Disconnected)
    })
    .await;
    let second = open_pty();
    point_link(&link, &second.slave);
    recv_until(&mut rx, &mut ev, |e| {
        is_kind(e, |k| matches!(k, DiagnosticKind::Reconnected { .. }))
    })
    .await;
    write_all(&second.master, lines(30..40)).await;
    recv_until(
        &mut rx,
        &mut ev,
        |e| matches!(e, SourceEvent::Sample(s) if s.daq_time_us == Some(39_000)),
    )
    .await;
    drop(rx);
    let _ = tokio::time::timeout(Duration::from_secs(5), src)
        .await
        .expect("source ends");

    assert_eq!(
        sample_seqs(&ev),
        (0..30).collect::<Vec<u64>>(),
        "numbering continues after the replug"
    );
    // 19 ms → 30 ms at 1 kHz: 10 samples missing after seq 19.
    assert_eq!(gaps(&ev), vec![(19, 10)]);
    assert_eq!(
        aggregated_count(&ev, &DiagnosticKind::FramingError),
        1,
        "the cut-off line"
    );
}
