//! Segmentation by route and by distance, on a track whose crossings are known in closed form:
//! a car at constant speed along a straight east–west road through two road sections, out and
//! back. The segments' starts and ends against the crossing times (resolution: one fix
//! interval), their distances against the track, laps, outages bridged and lost, jumps ignored,
//! per-km damage against its definition, and distance segments against their length.

use springride::evaluate::analysis::AnalysisConfig;
use springride::evaluate::evaluator::{Evaluator, SegmentReport};
use springride::evaluate::segment::{RouteOutside, SegmentMode};
use springride::event::{Fix, Sample, SourceEvent, Speed, DEFAULT_START_NS};
use springride::geo::{LatLon, LocalFrame};

const V_MPS: f64 = 20.0;
const FS_HZ: f64 = 1000.0;
const FIX_HZ: f64 = 10.0;
/// Out to 1600 m east and back: 160 s.
const TURN_S: f64 = 80.0;

fn frame() -> LocalFrame {
    LocalFrame::new(LatLon::new(48.0, 11.0))
}

/// East of the origin at `t_s`, m.
fn x_at(t_s: f64) -> f64 {
    if t_s <= TURN_S {
        V_MPS * t_s
    } else {
        V_MPS * (2.0 * TURN_S - t_s)
    }
}

/// Two road sections on the line y = 0: `A` (label pave) from 205 to 695 m east, `B` (rural)
/// from 905 to 1395 m; corridors 10 m either side.
fn route_file(dir: &std::path::Path) -> std::path::PathBuf {
    let f = frame();
    let lonlat = |x: f64| {
        let p = f.to_lat_lon(x, 0.0);
        format!("[{},{}]", p.lon_deg, p.lat_deg)
    };
    let line = |name: &str, label: &str, x0: f64, x1: f64| {
        format!(
            r#"{{"type":"Feature","properties":{{"name":"{name}","label":"{label}","width_m":10}},
               "geometry":{{"type":"LineString","coordinates":[{},{},{}]}}}}"#,
            lonlat(x0),
            lonlat(0.5 * (x0 + x1)),
            lonlat(x1)
        )
    };
    let text = format!(
        r#"{{"type":"FeatureCollection","features":[{},{}]}}"#,
        line("A", "pave", 205.0, 695.0),
        line("B", "rural", 905.0, 1395.0)
    );
    let path = dir.join("route.geojson");
    std::fs::write(&path, text).unwrap();
    path
}

/// How the drive's position is reported.
#[derive(Clone, Copy)]
struct Drive {
    /// Fixes missing in this time range, s.
    outage: Option<(f64, f64)>,
    /// A fix 5 km off at this time.
    jump_at_s: Option<f64>,
    /// Vehicle speed at 10 Hz beside the fixes.
    speed: bool,
    fixes: bool,
}

const DRIVE: Drive = Drive {
    outage: None,
    jump_at_s: None,
    speed: false,
    fixes: true,
};

/// The drive's events in arrival order: at each fix time the fix (and speed) comes just before
/// the sample of that millisecond.
fn evaluate(
    cfg: &AnalysisConfig,
    d: Drive,
) -> (Vec<SegmentReport>, springride::evaluate::DriveSummary) {
    let f = frame();
    let mut e = Evaluator::new(cfg, FS_HZ, None, None).unwrap();
    let mut segs: Vec<SegmentReport> = e.begin_input("drive").into_iter().collect();
    let n = (2.0 * TURN_S * FS_HZ) as u64;
    let per_fix = (FS_HZ / FIX_HZ) as u64;
    for i in 0..n {
        let t = i as f64 / FS_HZ;
        let host = DEFAULT_START_NS + (i * 1_000_000) as i64;
        if i % per_fix == 0 {
            let missing = d.outage.is_some_and(|(a, b)| t >= a && t < b);
            if d.fixes && !missing {
                let jump = d.jump_at_s.is_some_and(|j| (t - j).abs() < 1e-9);
                let p = f.to_lat_lon(x_at(t), if jump { 5000.0 } else { 0.0 });
                let fix = Fix {
                    speed_mps: Some(V_MPS),
                    satellites: Some(9),
                    hdop: Some(0.9),
                    ..Fix::position(host, p.lat_deg, p.lon_deg)
                };
                segs.extend(e.push_event(&SourceEvent::Fix(Box::new(fix))));
            }
            if d.speed {
                let s = Speed {
                    host_time_ns: host,
                    speed_mps: V_MPS,
                };
                segs.extend(e.push_event(&SourceEvent::Speed(s)));
            }
        }
        let a = 3.0 * (2.0 * std::f64::consts::PI * 1.3 * t).sin()
            + 1.5 * (2.0 * std::f64::consts::PI * 11.0 * t).sin();
        let mut s = Sample::vertical(i, Some(i * 1000), a);
        s.host_time_ns = host;
        segs.extend(e.push_event(&SourceEvent::Sample(s)));
    }
    let (last, summary) = e.finish();
    segs.extend(last);
    (segs, summary)
}

fn route_cfg(dir: &std::path::Path) -> AnalysisConfig {
    AnalysisConfig {
        segment: SegmentMode::Route,
        route_file: Some(route_file(dir)),
        stiffness_n_per_mm: vec![14.0, 20.0, 26.0],
        ..AnalysisConfig::default()
    }
}

/// The first fix time at or after `t_s` (a crossing is seen at the first fix beyond it).
fn next_fix(t_s: f64) -> f64 {
    (t_s * FIX_HZ - 1e-9).ceil() / FIX_HZ
}

#[test]
fn route_segments_open_and_close_at_the_crossings_with_laps_and_distances() {
    let dir = tempfile::tempdir().unwrap();
    let (segs, summary) = evaluate(&route_cfg(dir.path()), DRIVE);
    // Out: A (205–695 m), B (905–1395 m); back: B, A.
    let crossings = [
        ("A", "pave", 1, 205.0 / V_MPS, 695.0 / V_MPS),
        ("B", "rural", 1, 905.0 / V_MPS, 1395.0 / V_MPS),
        (
            "B",
            "rural",
            2,
            2.0 * TURN_S - 1395.0 / V_MPS,
            2.0 * TURN_S - 905.0 / V_MPS,
        ),
        (
            "A",
            "pave",
            2,
            2.0 * TURN_S - 695.0 / V_MPS,
            2.0 * TURN_S - 205.0 / V_MPS,
        ),
    ];
    assert_eq!(segs.len(), crossings.len(), "{segs:#?}");
    let dt = 1.0 / FS_HZ;
    for (s, &(section, label, lap, t_in, t_out)) in segs.iter().zip(&crossings) {
        assert_eq!(s.section.as_deref(), Some(section));
        assert_eq!(s.label, label);
        assert_eq!(s.lap, Some(lap));
        // At the sample of the first fix beyond each boundary, within one fix interval of the
        // exact crossing.
        assert!(
            (s.start_s - next_fix(t_in)).abs() < 0.5 * dt,
            "{} vs {t_in}",
            s.start_s
        );
        assert!(
            (s.end_s - next_fix(t_out)).abs() < 0.5 * dt,
            "{} vs {t_out}",
            s.end_s
        );
        assert!(s.start_s >= t_in && s.start_s - t_in <= 1.0 / FIX_HZ + dt);
        // Distance: between the fixes that opened and closed it, on the straight track.
        let want = V_MPS * (next_fix(t_out) - next_fix(t_in));
        let d = s.distance_m.unwrap();
        assert!((d - want).abs() < 1e-3 * want, "{d} vs {want}");
        let v = s.mean_speed_kmh.unwrap();
        assert!((v - 72.0).abs() < 0.1, "{v} km/h");
        let f = s.gps_fix_fraction.unwrap();
        assert!(f > 0.99 && f <= 1.0, "{f}");
        assert!(s.quality.is_empty(), "{:?}", s.quality);
        for var in &s.variants {
            let per_km = var.damage / (d / 1000.0);
            assert_eq!(var.damage_per_km, Some(per_km));
            assert_eq!(var.km_to_failure, Some(1.0 / per_km));
        }
    }
    // Per label: the kilometres of its segments and the damage per km of their sum.
    for l in &summary.labels {
        let mine: Vec<&SegmentReport> = segs.iter().filter(|s| s.label == l.label).collect();
        let km: f64 = mine.iter().map(|s| s.distance_m.unwrap()).sum::<f64>() / 1000.0;
        assert!((l.distance_km.unwrap() - km).abs() < 1e-12);
        for (i, v) in l.variants.iter().enumerate() {
            let damage: f64 = mine.iter().map(|s| s.variants[i].damage).sum();
            let want = damage / km;
            assert!((v.damage_per_km.unwrap() - want).abs() <= 1e-12 * want);
        }
    }
    // The whole drive: 3.2 km, less the fix interval's step at the turn.
    let total = summary.distance_km.unwrap();
    assert!((total - 3.2).abs() < 0.005, "{total} km");
}

#[test]
fn outside_every_section_is_one_segment_per_stretch_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = AnalysisConfig {
        route_outside: RouteOutside::Segment,
        ..route_cfg(dir.path())
    };
    let (segs, _) = evaluate(&cfg, DRIVE);
    let labels: Vec<&str> = segs.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(
        labels,
        ["outside", "pave", "outside", "rural", "outside", "rural", "outside", "pave", "outside"]
    );
    // Together they cover the drive without a gap.
    for w in segs.windows(2) {
        assert!((w[0].end_s - w[1].start_s).abs() < 1e-9);
    }
    assert!(segs
        .iter()
        .filter(|s| s.label == "outside")
        .all(|s| s.section.is_none()));
}

#[test]
fn a_short_outage_is_bridged_and_a_long_one_ends_the_visit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = route_cfg(dir.path());
    // 3 s without fixes inside A (10.3–34.8 s): one segment, the fix fraction shows it.
    let (segs, _) = evaluate(
        &cfg,
        Drive {
            outage: Some((15.0, 18.0)),
            ..DRIVE
        },
    );
    let a = &segs[0];
    assert_eq!((a.section.as_deref(), a.lap), (Some("A"), Some(1)));
    assert!((a.end_s - 34.8).abs() < 1e-6);
    let dur = a.end_s - a.start_s;
    let f = a.gps_fix_fraction.unwrap();
    // The 30 missing fixes' 3 s, less the 1 s the first fix after the outage covers.
    let want = (dur - 2.0) / dur;
    assert!((f - want).abs() < 0.01, "{f} vs {want}");
    // Distance over the outage is the straight line between the fixes: the same here.
    assert!((a.distance_m.unwrap() - 490.0).abs() < 0.5);

    // 8 s without fixes: the visit ends 5 s after the last fix (14.9 s), flagged; the next fix
    // (23.0 s) inside A opens lap 2.
    let (segs, _) = evaluate(
        &cfg,
        Drive {
            outage: Some((15.0, 23.0)),
            ..DRIVE
        },
    );
    let (a1, a2) = (&segs[0], &segs[1]);
    assert_eq!((a1.section.as_deref(), a1.lap), (Some("A"), Some(1)));
    assert!(
        a1.quality.contains(&"gps_lost".to_string()),
        "{:?}",
        a1.quality
    );
    assert!((a1.end_s - 19.901).abs() < 1e-6, "{}", a1.end_s);
    assert_eq!((a2.section.as_deref(), a2.lap), (Some("A"), Some(2)));
    assert!((a2.start_s - 23.0).abs() < 1e-6, "{}", a2.start_s);
    assert!(a2.quality.is_empty());
}

#[test]
fn a_jump_is_ignored_and_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let (segs, _) = evaluate(
        &route_cfg(dir.path()),
        Drive {
            jump_at_s: Some(20.0),
            ..DRIVE
        },
    );
    assert_eq!(segs.len(), 4, "the jump split nothing");
    assert_eq!(segs[0].gps_jumps, 1);
    assert!(segs[0].quality.contains(&"gps_jumps".to_string()));
    assert!(
        (segs[0].distance_m.unwrap() - 490.0).abs() < 0.5,
        "the jump added no distance"
    );
}

#[test]
fn distance_segments_are_the_asked_length_from_fixes_or_speed() {
    for (fixes, speed) in [(true, false), (false, true), (true, true)] {
        let cfg = AnalysisConfig {
            segment: SegmentMode::Distance,
            segment_m: 500.0,
            stiffness_n_per_mm: vec![20.0],
            ..AnalysisConfig::default()
        };
        let (segs, summary) = evaluate(
            &cfg,
            Drive {
                fixes,
                speed,
                ..DRIVE
            },
        );
        // 3200 m: six of 500 m (+ at most one 0.1 s step of 2 m) and the rest.
        assert_eq!(segs.len(), 7, "fixes {fixes} speed {speed}");
        for s in &segs[..6] {
            let d = s.distance_m.unwrap();
            assert!((500.0..=502.0 + 1e-6).contains(&d), "{d}");
        }
        let total: f64 = segs.iter().map(|s| s.distance_m.unwrap()).sum();
        assert!((total - 3200.0).abs() < 3.0, "{total}");
        assert!((summary.distance_km.unwrap() - total / 1000.0).abs() < 0.003);
        assert_eq!(segs[0].gps_fix_fraction.is_some(), fixes);
    }
}

#[test]
fn without_position_nothing_is_invented() {
    let cfg = AnalysisConfig {
        stiffness_n_per_mm: vec![20.0],
        ..AnalysisConfig::default()
    };
    let (segs, summary) = evaluate(
        &cfg,
        Drive {
            fixes: false,
            ..DRIVE
        },
    );
    assert!(segs.iter().all(|s| s.distance_m.is_none()
        && s.gps_fix_fraction.is_none()
        && s.section.is_none()
        && s.variants.iter().all(|v| v.damage_per_km.is_none())));
    assert_eq!(summary.distance_km, None);
    assert!(summary.labels.iter().all(|l| l.distance_km.is_none()));
}

#[test]
fn a_bad_route_file_is_refused_naming_the_feature() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.geojson");
    std::fs::write(
        &path,
        r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"label":"x"},
            "geometry":{"type":"LineString","coordinates":[[11,48],[11.01,48]]}}]}"#,
    )
    .unwrap();
    let cfg = AnalysisConfig {
        segment: SegmentMode::Route,
        route_file: Some(path),
        ..AnalysisConfig::default()
    };
    let e = Evaluator::new(&cfg, FS_HZ, None, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("analysis.route_file") && e.contains("feature 0"),
        "{e}"
    );
}
