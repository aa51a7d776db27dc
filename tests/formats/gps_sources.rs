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

/// A point `east_m`, `north_m` from route.nmea's start, as `[lon, lat]`, on make_route.py's
/// local flat earth (R = 6371 km).
fn route_point(east_m: f64, north_m: f64) -> serde_json::Value {
    const R_M: f64 = 6_371_000.0;
    const LAT0: f64 = 48.137154;
    const LON0: f64 = 11.576124;
    serde_json::json!([
        LON0 + (east_m / (R_M * LAT0.to_radians().cos())).to_degrees(),
        LAT0 + (north_m / R_M).to_degrees(),
    ])
}

/// The whole chain live: route.nmea replayed by gpsfake into a real gpsd, `springride run` (the
/// synthetic accelerometer at real time, `[gps] kind = "gpsd"`, `segment = "route"`) connected
/// to it; then the results file has the two legs as sections in order, and the recording's `/gps`
/// read back with `@mcap/core` (tests/foxglove/dump_gps.mjs) as `foxglove.LocationFix` is the
/// log's positions in order.
///
/// The log: 30 s east then 30 s north at 10 m/s, one epoch (3 sentences) per second of log
/// time; gpsfake sends a sentence per 0.1 s, so an epoch lasts 0.3 s on the host clock the
/// fixes are stamped with (18 s for the log). The route: "east_leg" from 20 m before the start
/// to 260 m east, "north_leg" from 40 m to 320 m north of the corner (300 m east), both 15 m
/// half-widths: the corner's fixes (270–300 m east, 10–30 m north) are in neither.
#[test]
fn gpsd_from_gpsfake_into_the_daemon_gives_the_route_sections_in_order() {
    if gpsfake().is_none() {
        return;
    }
    let log = crate::common::repo("fixtures/gps/route.nmea");
    let text = std::fs::read_to_string(&log).unwrap();
    let epochs: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with("$GPRMC"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (dm(f[3], 2), dm(f[5], 3))
        })
        .collect();
    assert_eq!(epochs.len(), 61);
    let dir = tempfile::tempdir().unwrap();
    let road = |name: &str, a: serde_json::Value, b: serde_json::Value| {
        serde_json::json!({
            "type": "Feature",
            "properties": {"name": name, "width_m": 15.0},
            "geometry": {"type": "LineString", "coordinates": [a, b]},
        })
    };
    let route = serde_json::json!({
        "type": "FeatureCollection",
        "features": [
            road("east_leg", route_point(-20.0, 0.0), route_point(260.0, 0.0)),
            road("north_leg", route_point(300.0, 40.0), route_point(300.0, 320.0)),
        ],
    });
    let route_file = dir.path().join("legs.geojson");
    std::fs::write(&route_file, route.to_string()).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let out_dir = dir.path().join("rec");
    let config = dir.path().join("gps.toml");
    std::fs::write(
        &config,
        format!(
            r#"[vehicle]
name = "e2e"

[source]
kind = "synthetic"

[source.synthetic]
road = "residential"
seed = 1
sample_rate_hz = 1000.0
speed = 1.0

[gps]
kind = "gpsd"
address = "127.0.0.1:{port}"
reconnect_backoff_min_ms = 20
reconnect_backoff_max_ms = 100

[recorder]
output_dir = {out:?}

[analysis]
segment = "route"
route_file = {route:?}
min_segment_s = 1.0
"#,
            out = out_dir.display().to_string(),
            route = route_file.display().to_string(),
        ),
    )
    .unwrap();
    // gpsfake starts its own gpsd on `port` and feeds it the log once, a sentence per 0.1 s.
    let mut gpsfake = Command::new("gpsfake")
        .args(["-q", "-1", "-c", "0.1", "-P", &port.to_string()])
        .arg(&log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gpsfake");
    // 183 sentences × 0.1 s plus gpsd's start: the log is over well within 30 s.
    let run = crate::common::springride()
        .args(["run", "--config"])
        .arg(&config)
        .args(["--duration", "30"])
        .output()
        .expect("springride run");
    // SAFETY: a signal to the child we started, by its id (gpsfake stops its gpsd on SIGTERM).
    unsafe {
        libc::kill(gpsfake.id() as i32, libc::SIGTERM);
    }
    // gpsfake may ignore SIGTERM here (seen once: a 20-minute hang): 5 s, then SIGKILL.
    let t0 = std::time::Instant::now();
    while gpsfake.try_wait().ok().flatten().is_none() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = gpsfake.kill();
    let _ = gpsfake.wait();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "springride run: {stderr}");

    // (1) The results: one segment per leg, in the route's order.
    let files: Vec<PathBuf> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let results = files
        .iter()
        .find(|p| p.to_string_lossy().ends_with("_results.jsonl"))
        .unwrap_or_else(|| panic!("no results file in {files:?}"));
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(results)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let sections: Vec<&str> = rows.iter().filter_map(|r| r["section"].as_str()).collect();
    assert_eq!(sections, ["east_leg", "north_leg"], "{rows:#?}\n{stderr}");
    // Each leg is its fixes' haversine sum (10 m per epoch): east_leg from the first fix gpsd
    // reports (t = 0 s, or a few epochs later: gpsd may miss the first sentences while it
    // recognises the device) to the first outside (270 m); north_leg from the first inside
    // (40 m) to the first outside (end of the log, 300 m, or the run's end). So 230–270 m east,
    // 250–270 m north. On the host clock an epoch is 0.3 s, so the mean speed is 10 m/s × 10/3
    // (±20 %: the segment boundaries are at the next accelerometer sample, and gpsd's epochs are
    // sent at the pace of their three sentences, not evenly).
    for (row, (lo_m, hi_m)) in rows.iter().zip([(225.0, 275.0), (245.0, 275.0)]) {
        let d = row["distance_m"]
            .as_f64()
            .unwrap_or_else(|| panic!("{row}"));
        assert!((lo_m..=hi_m).contains(&d), "{}: {d} m", row["section"]);
        if row["section"] != "east_leg" {
            // The log ends inside north_leg: its segment runs on to the outage limit or the
            // run's end, so its mean speed is lower (20 m/s seen).
            continue;
        }
        // gpsfake paces by sleeping, so a loaded machine only stretches the epochs: the speed
        // on the host clock is at most a little above 10 m/s × 10/3, and well above the log's
        // own 10 m/s unless the machine stalls for seconds.
        let v_mps = row["mean_speed_kmh"].as_f64().unwrap() / 3.6;
        let want_mps = 10.0 / 0.3;
        assert!(
            (0.3 * want_mps..1.25 * want_mps).contains(&v_mps),
            "{}: {v_mps} m/s on the host clock, expected about {want_mps}",
            row["section"]
        );
    }

    // (2) /gps read back with @mcap/core: foxglove.LocationFix, the log's positions in order.
    let mcaps: Vec<&PathBuf> = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert!(!mcaps.is_empty(), "no recording in {files:?}");
    let fox = crate::common::repo("tests/foxglove");
    assert!(
        fox.join("node_modules/@mcap/core").exists(),
        "@mcap/core missing: run `npm ci` in tests/foxglove (as .ci/test setup does)"
    );
    let mut mcaps = mcaps;
    mcaps.sort();
    let out = Command::new("node")
        .arg(fox.join("dump_gps.mjs"))
        .args(&mcaps)
        .output()
        .expect("node");
    assert!(
        out.status.success(),
        "dump_gps.mjs: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut next = 0;
    let mut n = 0;
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let (lat, lon) = (
            v["latitude"].as_f64().unwrap(),
            v["longitude"].as_f64().unwrap(),
        );
        let i = (next.max(1) - 1..epochs.len())
            .find(|&i| (epochs[i].0 - lat).abs() < 1e-6 && (epochs[i].1 - lon).abs() < 1e-6)
            .unwrap_or_else(|| panic!("/gps fix {v} not on route.nmea after epoch {next}"));
        next = i + 1;
        n += 1;
    }
    assert!(n >= 30, "only {n} fixes on /gps");
}
