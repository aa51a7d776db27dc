//! SocketCAN tests against a real kernel vcan interface, through springride's own source
//! (`springride::sources::can::run`). They need `vcan0` (or `$SPRINGRIDE_VCAN`) and root for
//! `ip link set down/up`: run them with `tests/vcan-vm/run` (a throw-away QEMU VM with Debian's
//! kernel) or `tests/vcan-vm/run --host vcan0` on a host with vcan loaded.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use socketcan::{
    CanDataFrame, CanErrorFrame, CanFdFrame, CanFdSocket, CanFrame, CanSocket, EmbeddedFrame,
    ExtendedId, Socket, StandardId,
};
use springride::codec::signal::ByteOrder;
use springride::event::{DiagnosticKind, Sample, SourceEvent};
use springride::sources::can::{
    run, CanConfig, CounterRef, InlineCounter, InlineSignal, SignalRef,
};
use springride::sources::{SourceContext, Tagged};
use tokio::sync::mpsc;

const G: f64 = 9.80665;

fn iface() -> String {
    std::env::var("SPRINGRIDE_VCAN").unwrap_or_else(|_| "vcan0".into())
}

fn fixtures() -> PathBuf {
    std::env::var_os("SPRINGRIDE_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/can"))
}

fn dbc_cfg(message: &str, signal: &str, counter: Option<&str>, fd: bool) -> CanConfig {
    let mut cfg = CanConfig::inline(&iface(), inline(0x123, false));
    cfg.signal = SignalRef::Dbc(signal.into());
    cfg.counter = counter.map(|c| CounterRef::Dbc(c.into()));
    cfg.dbc_file = Some(fixtures().join("accel.dbc"));
    cfg.message = Some(message.into());
    cfg.fd = fd;
    cfg
}

fn inline(id: u32, extended: bool) -> InlineSignal {
    InlineSignal {
        id,
        extended,
        start_bit: 0,
        length: 16,
        byte_order: ByteOrder::LittleEndian,
        signed: true,
        scale: 0.001,
        offset: 0.0,
    }
}

/// The source running on its own runtime thread; events arrive on `rx`.
struct Running {
    rx: mpsc::Receiver<Tagged>,
    rt: tokio::runtime::Runtime,
    task: tokio::task::JoinHandle<Result<(), springride::sources::can::CanError>>,
}

impl Running {
    fn start(cfg: CanConfig) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let (tx, mut rx) = mpsc::channel(65_536);
        let task = rt.spawn(run(cfg, SourceContext::system(tx)));
        let first = rt
            .block_on(async { tokio::time::timeout(Duration::from_secs(10), rx.recv()).await })
            .expect("source did not start within 10 s")
            .expect("source ended before Connected")
            .event;
        assert!(
            matches!(&first, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::Connected),
            "first event must be Connected, got {first:?}"
        );
        Running { rx, rt, task }
    }

    /// Collect events until `done` says so or `timeout` passes.
    fn collect_until(
        &mut self,
        timeout: Duration,
        mut done: impl FnMut(&[SourceEvent]) -> bool,
    ) -> Vec<SourceEvent> {
        let deadline = Instant::now() + timeout;
        let mut events = Vec::new();
        while !done(&events) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match self
                .rt
                .block_on(async { tokio::time::timeout(left, self.rx.recv()).await })
            {
                Ok(Some(ev)) => events.push(ev.event),
                _ => break,
            }
        }
        events
    }

    /// Close the channel: the source must return Ok.
    fn stop(self) {
        let Running { rx, rt, task } = self;
        drop(rx);
        let r = rt
            .block_on(async { tokio::time::timeout(Duration::from_secs(5), task).await })
            .expect("source did not stop within 5 s after the channel closed")
            .expect("source task panicked");
        assert!(r.is_ok(), "source returned {r:?}");
    }
}

fn samples(events: &[SourceEvent]) -> Vec<Sample> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn n_samples(events: &[SourceEvent]) -> usize {
    events
        .iter()
        .filter(|e| matches!(e, SourceEvent::Sample(_)))
        .count()
}

fn sender() -> CanSocket {
    CanSocket::open(&iface()).expect("open sender socket")
}

fn std_id(id: u16) -> StandardId {
    StandardId::new(id).unwrap()
}

fn assert_close(got: f64, want: f64) {
    assert!((got - want).abs() < 1e-9, "got {got}, want {want}");
}

fn ip_link(state: &str) {
    let st = std::process::Command::new("ip")
        .args(["link", "set", "dev", &iface(), state])
        .status()
        .expect("run `ip`");
    assert!(
        st.success(),
        "ip link set {} {state} failed (root needed)",
        iface()
    );
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn classic_standard_id_little_endian_dbc_signal() {
    let mut src = Running::start(dbc_cfg("AccelFL", "AccelZ", Some("Counter"), false));
    let tx = sender();
    let raws: [i16; 5] = [0, 1234, -1234, i16::MAX, i16::MIN];
    for (i, r) in raws.iter().enumerate() {
        let v = r.to_le_bytes();
        let f = CanDataFrame::new(std_id(0x123), &[v[0], v[1], i as u8, 0, 0, 0, 0, 0]).unwrap();
        tx.write_frame(&CanFrame::Data(f)).unwrap();
        // A frame on another ID in between is ignored.
        let other = CanDataFrame::new(std_id(0x124), &[1, 2, 3]).unwrap();
        tx.write_frame(&CanFrame::Data(other)).unwrap();
    }
    let ev = src.collect_until(Duration::from_secs(5), |e| n_samples(e) >= raws.len());
    let s = samples(&ev);
    assert_eq!(s.len(), raws.len());
    for (i, (smp, r)) in s.iter().zip(raws).enumerate() {
        assert_eq!(smp.seq, i as u64);
        assert_close(smp.az_mps2, f64::from(r) * 0.001 * G);
        assert!(
            smp.host_time_ns > 1_600_000_000_000_000_000,
            "SO_TIMESTAMPNS wall time"
        );
        assert!(smp.mono_time_ns > 0);
    }
    assert!(s.windows(2).all(|w| w[0].mono_time_ns <= w[1].mono_time_ns));
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn classic_big_endian_scaled_offset_dbc_signal() {
    let mut src = Running::start(dbc_cfg("AccelFL", "AccelZ_BE", None, false));
    let tx = sender();
    let raws: [i16; 4] = [-1000, 0, 1, 32000];
    for r in raws {
        let v = r.to_be_bytes();
        let f = CanDataFrame::new(std_id(0x123), &[0, 0, 0, 0, v[0], v[1], 0, 0]).unwrap();
        tx.write_frame(&CanFrame::Data(f)).unwrap();
    }
    let ev = src.collect_until(Duration::from_secs(5), |e| n_samples(e) >= raws.len());
    let s = samples(&ev);
    assert_eq!(s.len(), raws.len());
    for (smp, r) in s.iter().zip(raws) {
        assert_close(smp.az_mps2, f64::from(r) * 0.01 - 0.5);
    }
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn extended_id_motorola_signal_and_marker() {
    let mut cfg = dbc_cfg("AccelExt", "AccelZ", None, false);
    cfg.marker_id = Some(0x400);
    let mut src = Running::start(cfg);
    let tx = sender();
    let ext = ExtendedId::new(0x18FF_1234).unwrap();
    // 7|12@0- : raw in the top 12 bits of bytes 0..2, big endian.
    let raws: [i16; 3] = [-2047, 5, 2047];
    for r in raws {
        let v = ((r as u16) << 4).to_be_bytes();
        let f = CanDataFrame::new(ext, &[v[0], v[1], 0, 0, 0, 0, 0, 0]).unwrap();
        tx.write_frame(&CanFrame::Data(f)).unwrap();
    }
    // Same ID number as a standard frame: not the signal.
    let not_ext = CanDataFrame::new(std_id(0x234), &[0x7F, 0xF0]).unwrap();
    tx.write_frame(&CanFrame::Data(not_ext)).unwrap();
    let m = CanDataFrame::new(std_id(0x400), b"highway\0").unwrap();
    tx.write_frame(&CanFrame::Data(m)).unwrap();
    let ev = src.collect_until(Duration::from_secs(5), |e| {
        e.iter().any(|x| matches!(x, SourceEvent::Marker(_)))
    });
    let s = samples(&ev);
    assert_eq!(s.len(), 3, "{ev:?}");
    for (smp, r) in s.iter().zip(raws) {
        assert_close(smp.az_mps2, f64::from(r) * 0.05);
    }
    let marker = ev.iter().find_map(|e| match e {
        SourceEvent::Marker(m) => Some(m.clone()),
        _ => None,
    });
    let marker = marker.expect("marker");
    assert_eq!(marker.label, "highway");
    assert!(marker.time_s >= s[2].time_s());
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn can_fd_frames_with_64_byte_payload() {
    let mut src = Running::start(dbc_cfg("AccelFD", "AccelZ", Some("Counter"), true));
    let tx = CanFdSocket::open(&iface()).expect("open FD sender");
    let raws = [-8_388_608i32, -123_456, 0, 8_388_607];
    for (i, r) in raws.iter().enumerate() {
        let mut p = [0u8; 64];
        p[50..53].copy_from_slice(&r.to_le_bytes()[..3]);
        p[63] = 10 + i as u8;
        let f = CanFdFrame::new(std_id(0x200), &p).unwrap();
        tx.write_frame(&f).unwrap();
    }
    // A classic frame on the FD signal's ID is too short (8 < 64 bytes): malformed, skipped.
    let short = CanDataFrame::new(std_id(0x200), &[0; 8]).unwrap();
    tx.write_frame(&CanFrame::Data(short)).unwrap();
    let ev = src.collect_until(Duration::from_secs(5), |e| {
        n_samples(e) >= raws.len()
            && e.iter().any(|x| {
                matches!(x, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::FramingError)
            })
    });
    let s = samples(&ev);
    assert_eq!(s.len(), raws.len(), "{ev:?}");
    for (i, (smp, r)) in s.iter().zip(raws).enumerate() {
        assert_eq!(smp.seq, 10 + i as u64);
        assert_close(smp.az_mps2, f64::from(r) * 0.0001);
    }
    assert!(ev.iter().any(
        |x| matches!(x, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::FramingError)
    ));
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn multiplexed_dbc_signal_only_from_its_multiplexer_value() {
    // AccelMux (0x300): Channel M; AccelZ m1 and Counter m1; AccelX m2.
    let mut src = Running::start(dbc_cfg("AccelMux", "AccelZ", Some("Counter"), false));
    let tx = sender();
    let raws: [i16; 4] = [100, -2000, 32767, -32768];
    for (i, r) in raws.iter().enumerate() {
        let v = r.to_le_bytes();
        // Channel 1 carries AccelZ and its counter (40, 41, ...).
        let z = [1, v[0], v[1], 40 + i as u8, 0, 0, 0, 0];
        // Channel 2 carries AccelX at the same bits, channel 3 nothing: neither is a sample,
        // neither is a gap in the counter.
        let x = [2, 0x55, 0x55, 0xEE, 0, 0, 0, 0];
        let none = [3, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF];
        for p in [z, x, none] {
            let f = CanDataFrame::new(std_id(0x300), &p).unwrap();
            tx.write_frame(&CanFrame::Data(f)).unwrap();
        }
    }
    // The extended frame with the same ID number is another message: not a sample.
    let ext = CanDataFrame::new(ExtendedId::new(0x300).unwrap(), &[1, 0x10, 0, 99]).unwrap();
    tx.write_frame(&CanFrame::Data(ext)).unwrap();
    let ev = src.collect_until(Duration::from_secs(5), |e| n_samples(e) >= raws.len());
    // Give stray frames time to arrive (they must not become samples).
    let more = src.collect_until(Duration::from_millis(300), |_| false);
    let s = samples(&ev);
    assert_eq!(s.len(), raws.len(), "{ev:?}");
    assert_eq!(n_samples(&more), 0, "{more:?}");
    for (i, (smp, r)) in s.iter().zip(raws).enumerate() {
        assert_eq!(smp.seq, 40 + i as u64);
        assert_close(smp.az_mps2, f64::from(r) * 0.001 * G);
    }
    assert!(
        !ev.iter().chain(&more).any(|e| matches!(e, SourceEvent::Diagnostic(d) if matches!(d.kind, DiagnosticKind::Gap { .. }))),
        "other multiplexer values are not gaps"
    );
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn float_dbc_signals_both_byte_orders_on_extended_id() {
    // AccelFloat (extended 0x300): AccelZ float32 Motorola at bit 7 (bytes 0..4 big endian),
    // AccelY float32 Intel at bit 32 (bytes 4..8), scale 0.5, offset 0.25, in g.
    let values = [9.81f32, -0.125, 1234.5, -7.0e-3];
    for (signal, decode) in [
        ("AccelZ", f64::from as fn(f32) -> f64),
        ("AccelY", |v: f32| (f64::from(v) * 0.5 + 0.25) * G),
    ] {
        let mut src = Running::start(dbc_cfg("AccelFloat", signal, None, false));
        let tx = sender();
        for v in values {
            let mut p = [0u8; 8];
            p[..4].copy_from_slice(&v.to_be_bytes());
            p[4..].copy_from_slice(&v.to_le_bytes());
            let f = CanDataFrame::new(ExtendedId::new(0x300).unwrap(), &p).unwrap();
            tx.write_frame(&CanFrame::Data(f)).unwrap();
        }
        let ev = src.collect_until(Duration::from_secs(5), |e| n_samples(e) >= values.len());
        let s = samples(&ev);
        assert_eq!(s.len(), values.len(), "{signal}: {ev:?}");
        for (smp, v) in s.iter().zip(values) {
            assert_eq!(smp.az_mps2, decode(v), "{signal}");
        }
        // 1234.5 m/s² is outside AccelZ's [-100|100]; (1234.5·0.5+0.25) g outside AccelY's.
        let oor = ev
            .iter()
            .filter(
                |e| matches!(e, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::OutOfRange),
            )
            .count();
        assert_eq!(oor, 1, "{signal}");
        src.stop();
    }
}

/// Inline signal (16-bit signed, 1 mg) with a 16-bit counter in bytes 2..4: wide enough that
/// a 500 ms outage at 1 kHz does not wrap it.
fn counter_cfg() -> CanConfig {
    let mut cfg = CanConfig::inline(&iface(), inline(0x123, false));
    cfg.mps2_per_unit = Some(G);
    cfg.counter = Some(CounterRef::Inline(InlineCounter {
        start_bit: 16,
        length: 16,
        byte_order: ByteOrder::LittleEndian,
    }));
    cfg
}

fn counter_frame(seq: u32) -> CanFrame {
    let v = (((seq % 2000) as i16) - 1000).to_le_bytes();
    let c = (seq as u16).to_le_bytes();
    CanFrame::Data(CanDataFrame::new(std_id(0x123), &[v[0], v[1], c[0], c[1], 0, 0, 0, 0]).unwrap())
}

/// Send `n` frames at `rate_hz` from a thread; returns the counters whose write failed.
fn paced_sender(n: u32, rate_hz: f64) -> std::thread::JoinHandle<Vec<u32>> {
    std::thread::spawn(move || {
        let tx = sender();
        let start = Instant::now();
        let mut failed = Vec::new();
        for i in 0..n {
            let due = start + Duration::from_secs_f64(f64::from(i) / rate_hz);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if tx.write_frame(&counter_frame(i)).is_err() {
                failed.push(i);
            }
        }
        failed
    })
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn thousand_frames_per_second_none_lost_in_order() {
    let mut src = Running::start(counter_cfg());
    let n = 4000;
    let sending = paced_sender(n, 1000.0);
    let ev = src.collect_until(Duration::from_secs(30), |e| n_samples(e) >= n as usize);
    let failed = sending.join().unwrap();
    assert!(failed.is_empty(), "sender write failures: {}", failed.len());
    let s = samples(&ev);
    assert_eq!(s.len(), n as usize, "frames lost");
    for (i, smp) in s.iter().enumerate() {
        assert_eq!(smp.seq, i as u64, "out of order / lost at {i}");
        let want = f64::from(((i as u32 % 2000) as i16) - 1000) * 0.001 * G;
        assert_close(smp.az_mps2, want);
    }
    assert!(
        !ev.iter().any(|e| matches!(e, SourceEvent::Diagnostic(d) if matches!(d.kind, DiagnosticKind::Gap { .. }))),
        "no gap expected"
    );
    // Receive timestamps span the sending time (4 s at 1 kHz), not the read-out time.
    let span_s = (s[s.len() - 1].mono_time_ns - s[0].mono_time_ns) as f64 * 1e-9;
    assert!((3.5..10.0).contains(&span_s), "span {span_s} s");
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn error_frames_counted_by_class() {
    let mut src = Running::start(CanConfig::inline(&iface(), inline(0x123, false)));
    let tx = sender();
    // CAN_ERR_CRTL (0x4), data[1] = CAN_ERR_CRTL_RX_PASSIVE (0x10); then CAN_ERR_BUSOFF (0x40);
    // then CAN_ERR_PROT (0x8) | CAN_ERR_ACK (0x20).
    for (class_bits, data) in [
        (0x4u32, [0u8, 0x10, 0, 0, 0, 0, 0, 0]),
        (0x40, [0; 8]),
        (0x8 | 0x20, [0, 0, 0x02, 0x08, 0, 0, 0, 0]),
    ] {
        let f = CanErrorFrame::new_error(class_bits, &data).unwrap();
        tx.write_frame(&CanFrame::Error(f))
            .expect("vcan accepts error frames from a raw socket");
    }
    let f = CanDataFrame::new(std_id(0x123), &[0x10, 0]).unwrap();
    tx.write_frame(&CanFrame::Data(f)).unwrap();
    let ev = src.collect_until(Duration::from_secs(5), |e| n_samples(e) >= 1);
    let classes: Vec<String> = ev
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => match &d.kind {
                DiagnosticKind::CanError { class } => Some(class.clone()),
                _ => None,
            },
            _ => None,
        })
        .collect();
    assert_eq!(classes, ["controller", "bus-off", "protocol", "no-ack"]);
    assert_eq!(samples(&ev).len(), 1);
    src.stop();
}

#[test]
#[ignore = "needs a vcan interface: run tests/vcan-vm/run"]
fn interface_down_up_reconnects_and_records_gap() {
    let mut src = Running::start(counter_cfg());
    let n = 3000;
    let sending = paced_sender(n, 1000.0);
    std::thread::sleep(Duration::from_millis(1000));
    ip_link("down");
    std::thread::sleep(Duration::from_millis(500));
    ip_link("up");
    let ev = src.collect_until(
        Duration::from_secs(30),
        |e| matches!(e.last(), Some(SourceEvent::Sample(s)) if s.seq == u64::from(n - 1)),
    );
    let failed = sending.join().unwrap();
    let kinds: Vec<&DiagnosticKind> = ev
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => Some(&d.kind),
            _ => None,
        })
        .collect();
    let disc = kinds
        .iter()
        .position(|k| **k == DiagnosticKind::Disconnected);
    let reco = kinds
        .iter()
        .position(|k| matches!(k, DiagnosticKind::Reconnected { .. }));
    let (Some(disc), Some(reco)) = (disc, reco) else {
        panic!("expected Disconnected then Reconnected, got {kinds:?}");
    };
    assert!(disc < reco);
    let DiagnosticKind::Reconnected { downtime_ms } = kinds[reco] else {
        unreachable!()
    };
    assert!(
        (300..5000).contains(downtime_ms),
        "downtime {downtime_ms} ms for a 500 ms outage"
    );
    assert!(!failed.is_empty(), "writes while down must fail (ENETDOWN)");
    let s = samples(&ev);
    // Counter-based seq: first 0, last n-1, strictly increasing.
    assert_eq!(s[0].seq, 0);
    assert_eq!(s[s.len() - 1].seq, u64::from(n - 1));
    assert!(s.windows(2).all(|w| w[0].seq < w[1].seq));
    let missing: u64 = ev
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => match d.kind {
                DiagnosticKind::Gap { missing, .. } => Some(missing),
                _ => None,
            },
            _ => None,
        })
        .sum();
    assert_eq!(
        missing,
        u64::from(n) - s.len() as u64,
        "gaps must account for every frame not received"
    );
    assert!(missing >= failed.len() as u64);
    src.stop();
}
