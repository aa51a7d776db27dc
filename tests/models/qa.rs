//! The load-data quality checks in the evaluator: `--qa exclude` against a clean signal and
//! the interpolation written here, `qa_failed` leaving a segment out of the design decision,
//! and `report` mode leaving every result as it is without the checks.

use springride::evaluate::report::{decision_text, segment_json};
use springride::evaluate::AnalysisConfig;
use springride::event::Sample;
use springride::qa::QaMode;
use springride::road::RoadPreset;

use crate::common::{evaluate, road};

fn with(mut s: Vec<Sample>, f: impl Fn(usize, &mut f64)) -> Vec<Sample> {
    for (i, x) in s.iter_mut().enumerate() {
        f(i, &mut x.az_mps2);
    }
    s
}

fn cfg(mode: QaMode) -> AnalysisConfig {
    let mut c = AnalysisConfig {
        stiffness_n_per_mm: vec![14.0, 20.0, 26.0],
        segment_s: 20.0,
        ..AnalysisConfig::default()
    };
    c.qa.mode = mode;
    c
}

/// Spikes on samples the clean signal has exactly on the line between their neighbours: the
/// cleaned signal is the clean one, so the results equal the clean signal's.
#[test]
fn exclude_replaces_spikes_by_the_interpolation_and_gives_the_clean_results() {
    // Spikes after each segment's first block (judged against the previous block's scale),
    // in all three 20 s segments.
    let spikes = [2_500usize, 7_001, 19_998, 25_000, 44_444, 51_234];
    let line = |s: &[Sample], i: usize| 0.5 * (s[i - 1].az_mps2 + s[i + 1].az_mps2);
    let raw = road(RoadPreset::Rural, 60.0, 21);
    let clean = {
        let r = raw.clone();
        with(raw, |i, x| {
            if spikes.contains(&i) {
                *x = line(&r, i);
            }
        })
    };
    let spiky = with(clean.clone(), |i, x| {
        if spikes.contains(&i) {
            *x += if i % 2 == 0 { 80.0 } else { -80.0 };
        }
    });
    let (want, want_sum) = evaluate(&cfg(QaMode::Report), &[("rural", &clean)]);
    let (got, got_sum) = evaluate(&cfg(QaMode::Exclude), &[("rural", &spiky)]);
    assert_eq!(got.len(), 3);
    let mut replaced = 0;
    for (g, w) in got.iter().zip(&want) {
        replaced += g.qa_replaced_samples.unwrap();
        assert_eq!(g.qa.spikes.check.count, g.qa_replaced_samples.unwrap());
        assert!(!g.quality.iter().any(|q| q == "qa_failed"));
        for (a, b) in g.variants.iter().zip(&w.variants) {
            // The interpolation xl + (xr − xl)·½ and the clean (xl + xr)/2 may differ in the
            // last bit: the results agree to 1e-9 relative.
            for (x, y) in [
                (a.aw_mps2, b.aw_mps2),
                (a.damage, b.damage),
                (a.spring_force_max_n, b.spring_force_max_n),
                (a.deflection_max_mm, b.deflection_max_mm),
            ] {
                assert!((x - y).abs() <= 1e-9 * y.abs(), "{x} vs {y}");
            }
        }
    }
    assert_eq!(replaced, spikes.len() as u64);
    for (a, b) in got_sum.drive.iter().zip(&want_sum.drive) {
        assert!((a.damage - b.damage).abs() <= 1e-9 * b.damage);
    }
    let times: Vec<f64> = got
        .iter()
        .flat_map(|s| s.qa.spikes.check.times_s.clone())
        .collect();
    let expected: Vec<f64> = spikes
        .iter()
        .map(|&i| clean[i].time_s() - clean[0].time_s())
        .collect();
    for (t, e) in times.iter().zip(&expected) {
        assert!((t - e).abs() < 1e-9, "{times:?} vs {expected:?}");
    }
    let json: serde_json::Value = serde_json::from_str(&segment_json(&got[0])).unwrap();
    assert_eq!(json["qa_replaced_samples"], 3);
    assert_eq!(json["qa"]["spikes"]["count"], 3);
    assert_eq!(json["qa"]["mode"], "exclude");
}

/// `report` mode flags and computes as is: every variant result equals the evaluation of the
/// same samples with QA off in effect (the checks' thresholds so wide nothing fires).
#[test]
fn report_mode_leaves_the_results_as_they_are() {
    let spiky = with(road(RoadPreset::Residential, 40.0, 3), |i, x| {
        if i % 5_000 == 2_500 {
            *x += 90.0;
        }
    });
    let (a, sa) = evaluate(&cfg(QaMode::Report), &[("res", &spiky)]);
    let mut blind = cfg(QaMode::Report);
    blind.qa.spike_k = 1e12;
    let (b, sb) = evaluate(&blind, &[("res", &spiky)]);
    assert!(a.iter().map(|s| s.qa.spikes.check.count).sum::<u64>() >= 6);
    assert_eq!(b.iter().map(|s| s.qa.spikes.check.count).sum::<u64>(), 0);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.variants, y.variants);
        assert_eq!(x.input, y.input);
        assert_eq!(x.qa_replaced_samples, None);
    }
    assert_eq!(sa.drive, sb.drive);
    assert_eq!(sa.labels, sb.labels);
}

/// A segment with a stuck sensor for 30 % of it is `qa_failed`: out of its label and, named,
/// out of the design decision.
#[test]
fn a_heavily_flagged_segment_is_left_out_of_the_decision() {
    let samples = with(road(RoadPreset::Rural, 60.0, 5), |i, x| {
        if (20_000..26_000).contains(&i) {
            *x = 1.25;
        }
    });
    let mut c = cfg(QaMode::Report);
    c.life_target_blocks = Some(1.0);
    let (segs, summary) = evaluate(&c, &[("rural", &samples)]);
    assert_eq!(segs.len(), 3);
    assert_eq!(segs[1].quality, ["qa_failed"]);
    assert_eq!(segs[1].qa.flat.samples, 6_000);
    assert_eq!(segs[1].qa.flat.check.times_s.len(), 1);
    assert!(segs[1].evaluated && !segs[1].variants.is_empty());
    assert!(segs[0].quality.is_empty() && segs[2].quality.is_empty());
    assert_eq!(summary.qa_failed_segments, [1]);
    let label = &summary.labels[0];
    assert_eq!(label.segments, 2);
    // The label's damage is that of segments 0 and 2 only.
    let d: f64 = segs[0].variants[0].damage + segs[2].variants[0].damage;
    assert!((label.variants[0].damage - d).abs() <= 1e-12 * d);
    let decision = summary.design.as_ref().unwrap();
    assert_eq!(decision.left_out_segments, [1]);
    assert!(decision_text(decision).contains("left out: segments 1 (qa_failed"));
    let json = springride::evaluate::report::summary_json(&summary);
    assert!(
        json.contains("\"left_out_segments\": [\n      1\n    ]"),
        "{json}"
    );
}

#[test]
fn a_bad_qa_threshold_names_its_field() {
    let toml = "[qa]\nspike_k = -1\n";
    let c: AnalysisConfig = toml::from_str(toml).unwrap();
    let e = c.validate().unwrap_err();
    assert_eq!(e.field, "analysis.qa.spike_k");
    let e = toml::from_str::<AnalysisConfig>("[qa]\nspike = 3\n").unwrap_err();
    assert!(e.to_string().contains("unknown field `spike`"), "{e}");
}

/// `off`: no check runs. The results are those of `report` (which computes as is); the `qa`
/// object is only the mode; a segment that `report` finds stuck for 30 % of it is not
/// `qa_failed` and stays in its label and the decision.
#[test]
fn off_runs_no_check_and_never_fails_a_segment() {
    let samples = with(road(RoadPreset::Rural, 60.0, 5), |i, x| {
        if (20_000..26_000).contains(&i) {
            *x = 1.25;
        }
        if i % 5_000 == 2_500 {
            *x += 90.0;
        }
    });
    let mut on = cfg(QaMode::Report);
    on.life_target_blocks = Some(1.0);
    let mut off = on.clone();
    off.qa.mode = QaMode::Off;
    let (a, sa) = evaluate(&on, &[("rural", &samples)]);
    let (b, sb) = evaluate(&off, &[("rural", &samples)]);
    assert_eq!(a[1].quality, ["qa_failed"]);
    assert_eq!(sa.qa_failed_segments, [1]);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.variants, y.variants);
        assert_eq!(x.input, y.input);
        assert!(y.quality.is_empty(), "{:?}", y.quality);
        assert_eq!(y.qa, springride::evaluate::qa::SegmentQa::off());
        assert_eq!(y.qa_replaced_samples, None);
        let json: serde_json::Value = serde_json::from_str(&segment_json(y)).unwrap();
        assert_eq!(json["qa"], serde_json::json!({"mode": "off"}));
        assert!(json.get("qa_replaced_samples").is_none());
    }
    assert!(sb.qa_failed_segments.is_empty());
    assert_eq!(sa.drive, sb.drive);
    assert_eq!(sb.labels[0].segments, 3);
    assert!(sb.design.as_ref().unwrap().left_out_segments.is_empty());
}
