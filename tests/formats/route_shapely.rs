//! Route containment and the route tracker against shapely (GEOS, pinned in
//! tests/python/requirements.txt).
//!
//! A random route about Stuttgart — star-shaped polygons (one with a hole, one a MultiPolygon)
//! and road corridors of 5–15 m half-width with turns up to ±70° — is written as a GeoJSON file
//! and read back with `parse_route`; a random 10 Hz drive at 15 m/s through it, plus points
//! scattered near the roads, go to tests/python/route_shapely.py, which says which features
//! cover each point (roads buffered with flat caps in the route's own plane). Every point's
//! answer for every feature must agree with `Route::contains`, except within 1 mm of that
//! feature's boundary (the arcs' polygonal approximation, rounding on an edge); `locate` is the
//! first covering feature; the tracker's Enter/Leave sequence and laps along the drive are the
//! ones the shapely answers give.

use std::path::Path;
use std::process::Command;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use springride::evaluate::route_file::parse_route;
use springride::geo::{LatLon, LocalFrame};
use springride::route::{RouteChange, RouteTracker, TrackerConfig};

const ORIGIN: LatLon = LatLon {
    lat_deg: 48.78,
    lon_deg: 9.18,
};

/// [lon, lat] of a point of the plane about ORIGIN.
fn pos(f: &LocalFrame, x: f64, y: f64) -> Value {
    let p = f.to_lat_lon(x, y);
    json!([p.lon_deg, p.lat_deg])
}

/// A closed star-shaped ring about (cx, cy): sorted angles, radii in [r0, r1] (simple).
fn star(rng: &mut ChaCha8Rng, f: &LocalFrame, c: (f64, f64), r0: f64, r1: f64) -> Vec<Value> {
    let n = rng.random_range(8..30);
    let mut a: Vec<f64> = (0..n)
        .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
        .collect();
    a.sort_by(f64::total_cmp);
    let mut ring: Vec<Value> = a
        .iter()
        .map(|&t| {
            let r = rng.random_range(r0..r1);
            pos(f, c.0 + r * t.cos(), c.1 + r * t.sin())
        })
        .collect();
    ring.push(ring[0].clone());
    ring
}

fn route_json(rng: &mut ChaCha8Rng, f: &LocalFrame) -> Value {
    let mut features = Vec::new();
    let mut feature = |name: String, props: Value, geometry: Value| {
        let mut p = props;
        p["name"] = json!(name);
        features.push(json!({"type": "Feature", "properties": p, "geometry": geometry}));
    };
    let centre = |rng: &mut ChaCha8Rng| {
        (
            rng.random_range(-800.0..800.0),
            rng.random_range(-800.0..800.0),
        )
    };
    for i in 0..5 {
        let c = centre(rng);
        feature(
            format!("area{i}"),
            json!({"label": "town"}),
            json!({"type": "Polygon", "coordinates": [star(rng, f, c, 60.0, 260.0)]}),
        );
    }
    let c = centre(rng);
    let outer = star(rng, f, c, 150.0, 300.0);
    let hole = star(rng, f, c, 30.0, 120.0);
    feature(
        "holed".into(),
        json!({}),
        json!({"type": "Polygon", "coordinates": [outer, hole]}),
    );
    // Two stars 400 m apart (radii ≤ 150 m): a valid MultiPolygon.
    let c1 = centre(rng);
    let c2 = (c1.0 + 400.0, c1.1);
    let (p1, p2) = (star(rng, f, c1, 40.0, 150.0), star(rng, f, c2, 40.0, 150.0));
    feature(
        "multi".into(),
        json!({"label": "pave"}),
        json!({"type": "MultiPolygon", "coordinates": [[p1], [p2]]}),
    );
    for i in 0..8 {
        let (mut x, mut y) = centre(rng);
        let mut h: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let mut line = vec![pos(f, x, y)];
        for _ in 0..rng.random_range(1..10) {
            let l = rng.random_range(40.0..300.0);
            x += l * h.cos();
            y += l * h.sin();
            line.push(pos(f, x, y));
            h += rng.random_range(-1.2..1.2);
        }
        let w: f64 = rng.random_range(5.0..15.0);
        feature(
            format!("road{i}"),
            json!({"label": "rural", "width_m": w}),
            json!({"type": "LineString", "coordinates": line}),
        );
    }
    json!({"type": "FeatureCollection", "features": features})
}

#[test]
fn route_containment_and_tracker_match_shapely() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let plane = LocalFrame::new(ORIGIN);
    let geojson = route_json(&mut rng, &plane);
    let dir = tempfile::tempdir().unwrap();
    let route_path = dir.path().join("route.geojson");
    let text = serde_json::to_string_pretty(&geojson).unwrap();
    std::fs::write(&route_path, &text).unwrap();
    let route = parse_route(&text, &route_path).unwrap();
    let n_features = route.sections().len();
    assert_eq!(n_features, 15);

    // The drive: 15 m/s at 10 Hz, heading a random walk, turned back inside ±1100 m.
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
    let mut points = Vec::new();
    for _ in 0..30_000 {
        h += rng.random_range(-0.15..0.15);
        if x.abs() > 1100.0 || y.abs() > 1100.0 {
            h = (-y).atan2(-x) + rng.random_range(-0.5..0.5);
        }
        x += 1.5 * h.cos();
        y += 1.5 * h.sin();
        points.push(plane.to_lat_lon(x, y));
    }
    let drive = points.len();
    // Scatter near the roads' vertices (ends and joins: caps and round joins).
    for feat in geojson["features"].as_array().unwrap() {
        if feat["geometry"]["type"] != "LineString" {
            continue;
        }
        for v in feat["geometry"]["coordinates"].as_array().unwrap() {
            let (vx, vy) =
                plane.to_xy_m(LatLon::new(v[1].as_f64().unwrap(), v[0].as_f64().unwrap()));
            for _ in 0..400 {
                points.push(plane.to_lat_lon(
                    vx + rng.random_range(-25.0..25.0),
                    vy + rng.random_range(-25.0..25.0),
                ));
            }
        }
    }
    let origin = route.frame().origin();
    let pts = json!({
        "origin": [origin.lat_deg, origin.lon_deg],
        "points": points.iter().map(|p| json!([p.lon_deg, p.lat_deg])).collect::<Vec<_>>(),
    });
    let pts_path = dir.path().join("points.json");
    std::fs::write(&pts_path, pts.to_string()).unwrap();

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/route_shapely.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&route_path)
        .arg(&pts_path)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "shapely reference failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reference: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reference["shapely"], "2.2.0");
    let feats = reference["features"].as_array().unwrap();
    assert_eq!(feats.len(), n_features);

    // truth[j][i]: shapely says feature j covers point i; near: within 1 mm of its boundary.
    let flags = |key: &str| -> Vec<Vec<bool>> {
        feats
            .iter()
            .map(|f| {
                let mut v = vec![false; points.len()];
                for i in f[key].as_array().unwrap() {
                    v[i.as_u64().unwrap() as usize] = true;
                }
                v
            })
            .collect()
    };
    let (truth, near) = (flags("inside"), flags("near"));
    let mut mismatches_near = 0;
    let mut agreed: Vec<Vec<bool>> = truth.clone();
    for j in 0..n_features {
        assert_eq!(feats[j]["name"], route.sections()[j].name.as_str());
        let covered = truth[j].iter().filter(|&&b| b).count();
        assert!(
            covered >= 20,
            "{}: only {covered} points inside, a weak test",
            route.sections()[j].name
        );
        for (i, p) in points.iter().enumerate() {
            let mine = route.contains(j, *p);
            if mine != truth[j][i] {
                assert!(
                    near[j][i],
                    "{} point {i} {p:?}: springride {mine}, shapely {}, and not within 1 mm of the boundary",
                    route.sections()[j].name,
                    truth[j][i]
                );
                mismatches_near += 1;
                agreed[j][i] = mine;
            }
        }
    }
    eprintln!("{} points × {n_features} features; {mismatches_near} answers within 1 mm of a boundary differ", points.len());
    // locate = the first covering feature (file order).
    let first = |i: usize| (0..n_features).find(|&j| agreed[j][i]);
    for (i, p) in points.iter().enumerate() {
        assert_eq!(route.locate(*p), first(i), "point {i}");
    }

    // The tracker along the drive: changes and laps as the reference's first-covering feature
    // changes from fix to fix.
    let mut tracker = RouteTracker::new(route, TrackerConfig::default());
    let (mut expected, mut got) = (Vec::new(), Vec::new());
    let mut laps = vec![0u32; n_features];
    let mut prev = None;
    for (i, p) in points[..drive].iter().enumerate() {
        let here = first(i);
        if here != prev {
            expected.push(match here {
                Some(s) => {
                    laps[s] += 1;
                    RouteChange::Enter {
                        section: s,
                        lap: laps[s],
                    }
                }
                None => RouteChange::Leave,
            });
            prev = here;
        }
        let t = i as f64 * 0.1;
        assert_eq!(tracker.check_outage(t), None);
        let o = tracker.push_fix(t, *p, Some(15.0));
        assert!(o.accepted);
        got.extend(o.change);
    }
    assert!(expected.len() > 50, "only {} crossings", expected.len());
    assert_eq!(got, expected);
    assert_eq!(tracker.laps(), &laps[..]);
}
