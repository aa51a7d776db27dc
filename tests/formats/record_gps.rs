//! `/gps` of the bundled fixtures through an independent reader: the Python `mcap` reader with
//! mcap-protobuf-support decodes `foxglove.LocationFix` from the descriptor in the file
//! (tests/python/check_gps.py); `@mcap/core` does the same in tests/foxglove/check_gps.mjs.

use std::process::Command;

use crate::common::{ensure_python_mcap, repo};

#[test]
fn python_reads_the_fixtures_gps_as_foxglove_location_fix() {
    ensure_python_mcap();
    for (road, kmh) in [("residential", "30"), ("rural", "70")] {
        let out = Command::new("python3")
            .arg(repo("tests/python/check_gps.py"))
            .arg(repo(&format!("fixtures/{road}.mcap")))
            .arg(repo("fixtures/route/track.geojson"))
            .args([road, kmh, "600"])
            .output()
            .expect("python3");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() != Some(3),
            "Python modules missing: run `bash .ci/test setup`\n{stderr}"
        );
        assert!(out.status.success(), "check_gps.py on {road}: {stderr}");
    }
}

/// The bundled fixtures' track (what `synth` wrote): the haversine sum of the 10 Hz fixes is
/// the preset's speed × the time between the first and the last fix (within 0.1 %: chords
/// cut the 12-vertex corners by less), every fix lies on the built-in centre line (within
/// 1 mm), and every `/speed` is the preset's speed.
#[test]
fn fixture_tracks_are_consistent_with_the_speed() {
    use springride::event::SourceEvent;
    use springride::geo::EARTH_RADIUS_M;
    use springride::recording::{read_events, RecordedEvent};
    use springride::sources::track::{haversine_m, Track};
    for (road, kmh) in [("residential", 30.0f64), ("rural", 70.0)] {
        let v = kmh / 3.6;
        let track = Track::builtin(road).unwrap();
        let (mut fixes, mut speeds) = (Vec::new(), Vec::new());
        for ev in read_events(&repo(&format!("fixtures/{road}.mcap"))).unwrap() {
            match ev.unwrap() {
                RecordedEvent::Source(SourceEvent::Fix(f)) => fixes.push(*f),
                RecordedEvent::Source(SourceEvent::Speed(s)) => speeds.push(s),
                _ => {}
            }
        }
        assert_eq!((fixes.len(), speeds.len()), (600, 600), "{road}");
        assert!(speeds.iter().all(|s| s.speed_mps == v), "{road}");
        let sum: f64 = fixes
            .windows(2)
            .map(|w| haversine_m(w[0].lat_deg, w[0].lon_deg, w[1].lat_deg, w[1].lon_deg))
            .sum();
        let dt_s = (fixes[599].host_time_ns - fixes[0].host_time_ns) as f64 * 1e-9;
        let expect = v * dt_s;
        assert!(
            (sum - expect).abs() < 1e-3 * expect,
            "{road}: {sum} m vs {expect} m"
        );
        // Distance from the centre line, in local east/north metres around each segment.
        let off_m = |p: (f64, f64)| {
            track
                .vertices()
                .windows(2)
                .map(|w| {
                    let (a, b) = (w[0], w[1]);
                    let k = a.0.to_radians().cos() * EARTH_RADIUS_M;
                    let en = |q: (f64, f64)| {
                        (
                            (q.1 - a.1).to_radians() * k,
                            (q.0 - a.0).to_radians() * EARTH_RADIUS_M,
                        )
                    };
                    let ((bx, by), (px, py)) = (en(b), en(p));
                    let t = ((px * bx + py * by) / (bx * bx + by * by)).clamp(0.0, 1.0);
                    ((px - t * bx).powi(2) + (py - t * by).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        };
        for f in &fixes {
            let d = off_m((f.lat_deg, f.lon_deg));
            assert!(
                d < 1e-3,
                "{road}: fix at {} is {d} m off the line",
                f.host_time_ns
            );
            assert_eq!(f.speed_mps, Some(v));
        }
    }
}
