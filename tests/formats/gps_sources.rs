//! The GPS source end to end: NMEA through a pseudo-terminal (as a serial receiver) with bad
//! checksums and a no-fix period injected, and gpsd's JSON from a real gpsd fed by `gpsfake`
//! replaying `fixtures/gps/route.nmea`.
//!
//! The gpsfake test needs Debian's `gpsd` and `gpsd-clients` (`.ci/test` installs them). It is
//! skipped with a message when `gpsfake` is missing, except under CI (`CI` set) or with
//! `SPRINGRIDE_REQUIRE_GPSD=1`, where it fails.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use springride::event::{DiagnosticKind, Fix, SourceEvent};
use springride::sources::gps::{run, GpsConfig};
use springride::sources::{SourceContext, Tagged};
use tokio::sync::mpsc;

use crate::serial_pty::{aggregated_count, drain_until_quiet, open_pty, recv_until, write_all};

/// `$<body>*hh\r\n`, the checksum computed here.
fn sentence(body: &str) -> String {
    let x = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{x:02X}\r\n")
}

/// Position of epoch `i` of the pty stream, degrees and its NMEA `ddmm.mmmmmm` fields.
fn epoch_position(i: u32) -> (f64, f64, String, String) {
    let lat_min = 7.0 + f64::from(i) * 0.001;
    let lon_min = 31.0 + f64::from(i) * 0.002;
    (
        48.0 + lat_min / 60.0,
        11.0 + lon_min / 60.0,
        format!("48{lat_min:09.6}"),
        format!("011{lon_min:09.6}"),
    )
}

fn fixes(events: &[SourceEvent]) -> Vec<&Fix> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Fix(f) => Some(&**f),
            _ => None,
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nmea_through_a_pty_gives_the_good_fixes_and_counts_the_bad() {
    let pty = open_pty();
    let mut cfg = GpsConfig::nmea(&pty.slave);
    cfg.reconnect_backoff_min_ms = 20;
    cfg.reconnect_backoff_max_ms = 200;
    cfg.error_report_interval_ms = 50;
    let (tx, mut rx) = mpsc::channel::<Tagged>(1024);
    let src = tokio::spawn(run(cfg, SourceContext::system(tx)));
    let mut events = Vec::new();
    recv_until(
        &mut rx,
        &mut events,
        |e| matches!(e, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::Connected),
    )
    .await;

    // 20 epochs at 1 Hz. Epochs 3, 7, 11: both sentences with a wrong checksum (no fix);
    // epoch 5: only its RMC (a fix from GGA alone, no speed); epoch 9: its GGA without a
    // checksum (a fix from RMC alone); epochs 14–16: no fix (status V, quality 0).
    let mut stream = String::new();
    let mut want = Vec::new();
    let mut bad = 0;
    for i in 0..20u32 {
        let hms = format!("0800{i:02}.00");
        let (lat, lon, la, lo) = epoch_position(i);
        let (rmc, gga) = if (14..=16).contains(&i) {
            (
                sentence(&format!("GNRMC,{hms},V,,,,,,,010126,,,N")),
                sentence(&format!("GNGGA,{hms},,,,,0,00,99.99,,,,,,")),
            )
        } else {
            (
                sentence(&format!("GNRMC,{hms},A,{la},N,{lo},E,20.0,45.0,010126,,,A")),
                sentence(&format!(
                    "GNGGA,{hms},{la},N,{lo},E,1,10,0.8,500.0,M,47.0,M,,"
                )),
            )
        };
        let corrupt = |s: &str| {
            let mut s = s.to_owned();
            let n = s.len();
            let hh = u8::from_str_radix(&s[n - 4..n - 2], 16).unwrap() ^ 0x21;
            s.replace_range(n - 4..n - 2, &format!("{hh:02X}"));
            s
        };
        match i {
            3 | 7 | 11 => {
                stream.push_str(&corrupt(&rmc));
                stream.push_str(&corrupt(&gga));
                bad += 2;
            }
            5 => {
                stream.push_str(&corrupt(&rmc));
                stream.push_str(&gga);
                bad += 1;
                want.push((i, lat, lon, false));
            }
            9 => {
                stream.push_str(&rmc);
                let bare = gga.split('*').next().unwrap().to_owned() + "\r\n";
                stream.push_str(&bare);
                bad += 1;
                want.push((i, lat, lon, true));
            }
            14..=16 => {
                stream.push_str(&rmc);
                stream.push_str(&gga);
            }
            _ => {
                stream.push_str(&rmc);
                stream.push_str(&gga);
                want.push((i, lat, lon, true));
            }
        }
        stream.push_str(&sentence("GNGSA,A,3,01,02,03,04,,,,,,,,,1.5,0.8,1.2"));
    }
    let last = want.last().unwrap().0;
    write_all(&pty.master, stream.into_bytes()).await;
    recv_until(&mut rx, &mut events, |e| {
        matches!(e, SourceEvent::Fix(f) if f.gps_time_ns.is_some_and(|t| (t / 1_000_000_000) % 60 == i64::from(last)))
    })
    .await;
    drain_until_quiet(&mut rx, &mut events).await;
    src.abort();

    let got = fixes(&events);
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (f, (i, lat, lon, has_speed)) in got.iter().zip(&want) {
        assert!((f.lat_deg - lat).abs() < 1e-9, "epoch {i}: {f:?}");
        assert!((f.lon_deg - lon).abs() < 1e-9, "epoch {i}: {f:?}");
        assert_eq!(f.speed_mps.is_some(), *has_speed, "epoch {i}");
        assert!(f.host_time_ns > 0, "stamped from the clock");
    }
    let no_fix = events
        .iter()
        .filter(|e| matches!(e, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::NoFix))
        .count();
    assert_eq!(no_fix, 1, "one NoFix for the no-fix period of three epochs");
    assert_eq!(
        aggregated_count(&events, &DiagnosticKind::CrcError),
        bad,
        "bad checksums counted"
    );
}

/// Is `gpsfake` here? `None`: skip (allowed only outside CI).
fn gpsfake() -> Option<()> {
    let found = Command::new("gpsfake")
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if found {
        return Some(());
    }
    let required = std::env::var_os("CI").is_some()
        || std::env::var("SPRINGRIDE_REQUIRE_GPSD").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "gpsfake is not installed (apt-get install gpsd gpsd-clients), and CI / \
         SPRINGRIDE_REQUIRE_GPSD=1 requires this test"
    );
    eprintln!("SKIPPED gpsd_fake: gpsfake not installed (apt-get install gpsd gpsd-clients)");
    None
}

/// `ddmm.mmmm` → degrees, written here from the NMEA definition.
fn dm(v: &str, deg_digits: usize) -> f64 {
    v[..deg_digits].parse::<f64>().unwrap() + v[deg_digits..].parse::<f64>().unwrap() / 60.0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gpsd_from_gpsfake_gives_the_routes_fixes_in_order() {
    if gpsfake().is_none() {
        return;
    }
    let log = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/gps/route.nmea");
    // The log's epochs: second of the minute → position (from its RMC).
    let text = std::fs::read_to_string(&log).unwrap();
    let route: Vec<(i64, f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with("$GPRMC"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let t = f[1][..2].parse::<i64>().unwrap() * 3600
                + f[1][2..4].parse::<i64>().unwrap() * 60
                + f[1][4..6].parse::<i64>().unwrap();
            (t, dm(f[3], 2), dm(f[5], 3))
        })
        .collect();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // gpsfake starts its own gpsd on `port` and feeds it the log once, a sentence per 50 ms.
    let mut child = Command::new("gpsfake")
        .args(["-q", "-1", "-c", "0.05", "-P", &port.to_string()])
        .arg(&log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gpsfake");
    let mut cfg = GpsConfig::gpsd(format!("127.0.0.1:{port}"));
    cfg.reconnect_backoff_min_ms = 20;
    cfg.reconnect_backoff_max_ms = 50;
    let (tx, mut rx) = mpsc::channel::<Tagged>(1024);
    let src = tokio::spawn(run(cfg, SourceContext::system(tx)));
    let last_t = route.last().unwrap().0;
    let mut events = Vec::new();
    let done = tokio::time::timeout(Duration::from_secs(40), async {
        while let Some(e) = rx.recv().await {
            let end = matches!(&e.event, SourceEvent::Fix(f)
                if f.gps_time_ns.is_some_and(|t| (t / 1_000_000_000) % 86_400 == last_t));
            events.push(e.event);
            if end {
                break;
            }
        }
    })
    .await;
    src.abort();
    // SIGTERM: gpsfake stops its gpsd on the way out.
    // SAFETY: a signal to the child we started, by its id.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let _ = child.wait();
    assert!(
        done.is_ok(),
        "no fix of the log's last epoch in 40 s; events: {events:?}"
    );
    let got = fixes(&events);
    let mut seen = Vec::new();
    for f in &got {
        let Some(t_ns) = f.gps_time_ns else {
            // gpsd may report a first position before it has the date (no `time`): it must
            // still be one of the log's.
            assert!(
                route
                    .iter()
                    .any(|&(_, lat, lon)| (f.lat_deg - lat).abs() < 1e-7
                        && (f.lon_deg - lon).abs() < 1e-7),
                "an untimed fix not on the log's route: {f:?}"
            );
            continue;
        };
        let t = t_ns / 1_000_000_000 % 86_400;
        let &(_, lat, lon) = route
            .iter()
            .find(|r| r.0 == t)
            .unwrap_or_else(|| panic!("a fix at {t} s not in the log: {f:?}"));
        assert!(
            (f.lat_deg - lat).abs() < 1e-7,
            "{t}: {} vs {lat}",
            f.lat_deg
        );
        assert!(
            (f.lon_deg - lon).abs() < 1e-7,
            "{t}: {} vs {lon}",
            f.lon_deg
        );
        assert!(seen.last().is_none_or(|&p| p <= t), "fixes out of order");
        if seen.last() != Some(&t) {
            seen.push(t);
        }
    }
    // gpsd needs a few sentences to recognise the device: the first epochs may be missed.
    assert!(
        seen.len() >= 30,
        "only {} of the log's {} epochs arrived",
        seen.len(),
        route.len()
    );
    assert!(events
        .iter()
        .any(|e| matches!(e, SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::Connected)));
}
