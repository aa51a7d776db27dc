//! ns per fix of route segmentation: `Route::locate` on a 20-section route (10 areas of 24
//! vertices, 10 road corridors of 12 vertices along a 20 km drive), the tracker's `push_fix`
//! (jump check + locate), the odometer's, and `check_outage` per sample.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::geo::{LatLon, LocalFrame, Polygon};
use springride::route::{
    Odometer, OdometerConfig, Route, RouteTracker, Section, Shape, TrackerConfig,
};
use std::hint::black_box;

const N: usize = 10_000;

fn route(f: &LocalFrame) -> Route {
    let mut sections = Vec::new();
    for i in 0..20 {
        let cx = i as f64 * 1000.0;
        let shape = if i % 2 == 0 {
            let mut ring: Vec<LatLon> = (0..24)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 24.0;
                    let r = 300.0 + 80.0 * (3.0 * a).sin();
                    f.to_lat_lon(cx + r * a.cos(), r * a.sin())
                })
                .collect();
            ring.push(ring[0]);
            Shape::Area(vec![Polygon {
                exterior: ring,
                holes: vec![],
            }])
        } else {
            let line = (0..12)
                .map(|k| f.to_lat_lon(cx - 400.0 + k as f64 * 70.0, 30.0 * (k as f64).sin()))
                .collect();
            Shape::Road {
                line,
                half_width_m: 10.0,
            }
        };
        sections.push(Section {
            name: format!("s{i}"),
            label: "road".into(),
            shape,
        });
    }
    Route::new(sections).unwrap()
}

fn benches(c: &mut Criterion) {
    let f = LocalFrame::new(LatLon::new(48.78, 9.18));
    let route = route(&f);
    // 10 Hz at 20 m/s along the sections: 2 m steps over 20 km.
    let fixes: Vec<LatLon> = (0..N)
        .map(|i| f.to_lat_lon(i as f64 * 2.0, 5.0 * (i as f64 * 0.01).sin()))
        .collect();
    let mut g = c.benchmark_group("route_10hz");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("locate_20_sections", |b| {
        b.iter(|| {
            fixes
                .iter()
                .filter_map(|&p| route.locate(black_box(p)))
                .count()
        })
    });
    g.bench_function("tracker_push_fix", |b| {
        b.iter(|| {
            let mut t = RouteTracker::new(route.clone(), TrackerConfig::default());
            let mut n = 0;
            for (i, &p) in fixes.iter().enumerate() {
                n += t
                    .push_fix(i as f64 * 0.1, black_box(p), Some(20.0))
                    .change
                    .is_some() as usize;
            }
            n
        })
    });
    g.bench_function("odometer_push_fix", |b| {
        b.iter(|| {
            let mut o = Odometer::new(OdometerConfig::default());
            for (i, &p) in fixes.iter().enumerate() {
                o.push_fix(i as f64 * 0.1, black_box(p), Some(20.0), Some(0.9));
            }
            o.distance_m()
        })
    });
    g.bench_function("check_outage_per_sample", |b| {
        let mut t = RouteTracker::new(route.clone(), TrackerConfig::default());
        t.push_fix(0.0, fixes[0], None);
        b.iter(|| {
            let mut n = 0;
            for i in 0..N {
                n += t.check_outage(black_box(i as f64 * 1e-4)).is_some() as usize;
            }
            n
        })
    });
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
