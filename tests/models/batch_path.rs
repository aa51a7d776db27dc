//! The evaluator's batch path (`Evaluator::push_samples`, which `analyze` feeds with each
//! chunk's runs of samples) against one `push_event` per event, on an input with every kind of
//! irregularity: gaps (a gap diagnostic and a hole in the DAQ times), NaN and out-of-range
//! samples, a time going back, markers, GPS fixes with an outage, a bad row and segment
//! boundaries inside a run. Every result must be the same, in every segmentation mode, with the
//! QA checks off, reporting and excluding, with the spectra on, and for an input evaluated alone
//! (`for_one_input`, the drive chain's tape).

use springride::evaluate::analysis::AnalysisConfig;
use springride::evaluate::evaluator::Evaluator;
use springride::evaluate::segment::{SegmentMode, SegmentSpec};
use springride::event::{
    Diagnostic, DiagnosticKind, Fix, Marker, Sample, SourceEvent, DEFAULT_START_NS,
};
use springride::geo::{LatLon, LocalFrame};
use springride::qa::QaMode;

const FS_HZ: f64 = 1000.0;
const V_MPS: f64 = 20.0;
const N: u64 = 14_000;

fn frame() -> LocalFrame {
    LocalFrame::new(LatLon::new(48.0, 11.0))
}

/// One section (`S`, label `pave`) from 60 to 180 m east, 10 m either side.
fn route_file(dir: &std::path::Path) -> std::path::PathBuf {
    let f = frame();
    let lonlat = |x: f64| {
        let p = f.to_lat_lon(x, 0.0);
        format!("[{},{}]", p.lon_deg, p.lat_deg)
    };
    let text = format!(
        r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","properties":{{"name":"S","label":"pave","width_m":10}},"geometry":{{"type":"LineString","coordinates":[{},{},{}]}}}}]}}"#,
        lonlat(60.0),
        lonlat(120.0),
        lonlat(180.0)
    );
    let path = dir.join("route.geojson");
    std::fs::write(&path, text).unwrap();
    path
}

fn diagnostic(kind: DiagnosticKind) -> SourceEvent {
    SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns: 0,
        kind,
        detail: String::new(),
    })
}

/// The drive: 1 kHz samples with every irregularity, 10 Hz fixes along a straight road east
/// (none from 4 to 7 s: an outage longer than `max_gps_outage_s`).
fn events() -> Vec<SourceEvent> {
    let f = frame();
    let mut out = Vec::new();
    let mut i = 0u64;
    while i < N {
        // A hole in the DAQ times (50 samples missing) with its gap diagnostic.
        if i == 5_000 {
            out.push(diagnostic(DiagnosticKind::Gap {
                after_seq: i - 1,
                missing: 50,
            }));
            i += 50;
        }
        let t = i as f64 / FS_HZ;
        let host = DEFAULT_START_NS + (i * 1_000_000) as i64;
        if i % 100 == 0 && !(4.0..7.0).contains(&t) {
            let p = f.to_lat_lon(V_MPS * t, 0.0);
            let fix = Fix {
                speed_mps: Some(V_MPS),
                ..Fix::position(host, p.lat_deg, p.lon_deg)
            };
            out.push(SourceEvent::Fix(Box::new(fix)));
        }
        if i == 3_333 || i == 9_777 {
            out.push(SourceEvent::Marker(Marker {
                time_s: t,
                label: format!("m{i}"),
            }));
        }
        if i == 2_001 {
            out.push(diagnostic(DiagnosticKind::Gap {
                after_seq: i,
                missing: 3,
            }));
        }
        if i == 4_444 {
            out.push(diagnostic(DiagnosticKind::BadRow));
        }
        let mut a = 3.0 * (2.0 * std::f64::consts::PI * 1.3 * t).sin()
            + 1.5 * (2.0 * std::f64::consts::PI * 11.0 * t).sin()
            + 0.1 * ((i * 2_654_435_761) % 1000) as f64 / 1000.0;
        if i % 997 == 500 {
            a = f64::NAN;
        }
        if i % 1_499 == 700 {
            a = 1e6;
        }
        if i == 8_000 {
            a = f64::INFINITY;
        }
        // One time going back by 2 ms.
        let daq = if i == 6_100 { (i - 2) * 1000 } else { i * 1000 };
        let mut s = Sample::vertical(i, Some(daq), a);
        s.host_time_ns = host;
        out.push(SourceEvent::Sample(s));
        i += 1;
    }
    out
}

/// The results, as text (NaN compares equal to itself there).
fn evaluate(
    cfg: &AnalysisConfig,
    specs: Option<Vec<SegmentSpec>>,
    evs: &[SourceEvent],
    batched: bool,
    alone: bool,
) -> String {
    let mut e = if alone {
        Evaluator::for_one_input(cfg, FS_HZ, specs, None).unwrap()
    } else {
        Evaluator::new(cfg, FS_HZ, specs, None).unwrap()
    };
    let mut segs: Vec<_> = e.begin_input("drive").into_iter().collect();
    // Run lengths cycle through these, so runs end anywhere (and cross every boundary).
    let lengths = [1usize, 7, 256, 100, 33, 2, 511];
    let mut k = 0;
    let mut run: Vec<Sample> = Vec::new();
    for ev in evs {
        match ev {
            SourceEvent::Sample(s) if batched => {
                run.push(*s);
                if run.len() == lengths[k % lengths.len()] {
                    e.push_samples(&run, |seg| segs.push(seg));
                    run.clear();
                    k += 1;
                }
            }
            ev => {
                if !run.is_empty() {
                    e.push_samples(&run, |seg| segs.push(seg));
                    run.clear();
                    k += 1;
                }
                segs.extend(e.push_event(ev));
            }
        }
    }
    if !run.is_empty() {
        e.push_samples(&run, |seg| segs.push(seg));
    }
    if alone {
        let (last, tail) = e.finish_input();
        segs.extend(last);
        format!("{segs:?}\n{tail:?}")
    } else {
        let (last, summary) = e.finish();
        segs.extend(last);
        format!("{segs:?}\n{summary:?}")
    }
}

#[test]
fn batch_path_gives_the_per_event_results_on_every_irregularity() {
    let dir = tempfile::tempdir().unwrap();
    let evs = events();
    let base = AnalysisConfig {
        stiffness_n_per_mm: vec![14.0, 20.0, 26.0, 32.0, 38.0],
        segment_s: 1.3,
        max_abs_accel_mps2: 100.0,
        ..AnalysisConfig::default()
    };
    let mut cfgs = Vec::new();
    for mode in [
        SegmentMode::Fixed,
        SegmentMode::Whole,
        SegmentMode::Markers,
        SegmentMode::Route,
        SegmentMode::Distance,
    ] {
        cfgs.push(AnalysisConfig {
            segment: mode,
            route_file: (mode == SegmentMode::Route).then(|| route_file(dir.path())),
            segment_m: 30.0,
            ..base.clone()
        });
    }
    for qa in [QaMode::Off, QaMode::Exclude] {
        let mut c = base.clone();
        c.qa.mode = qa;
        cfgs.push(c);
    }
    let mut spectra = base.clone();
    spectra.spectra.enabled = true;
    cfgs.push(spectra);
    let specs = vec![
        SegmentSpec {
            start_s: 0.5,
            end_s: 2.25,
            label: "a".into(),
        },
        SegmentSpec {
            start_s: 3.0,
            end_s: 11.0,
            label: "b".into(),
        },
    ];
    let runs = cfgs.iter().map(|c| (c, None)).chain([(&base, Some(specs))]);
    for (cfg, specs) in runs {
        for alone in [false, true] {
            let one = evaluate(cfg, specs.clone(), &evs, false, alone);
            let batched = evaluate(cfg, specs.clone(), &evs, true, alone);
            assert!(
                one == batched,
                "{:?} {:?} specs {} alone {alone}: the batch path differs",
                cfg.segment,
                cfg.qa.mode,
                specs.is_some()
            );
            assert!(one.contains("non_finite_samples"), "{:?}", cfg.segment);
        }
    }
}
