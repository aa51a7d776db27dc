//! The per-segment evaluation: segment boundaries, whole-drive damage, labels, design answer.

use springride::config::{AnalysisConfig, SegmentMode};
use springride::evaluate::design::Rejection;
use springride::evaluate::evaluator::{Evaluator, SegmentReport};
use springride::event::SourceEvent;
use springride::fatigue::SpringFatigue;
use springride::quarter_car::QuarterCar;
use springride::rainflow::ResidueMode;
use springride::road::RoadPreset;

use crate::common::{evaluate, road, FS};

fn cfg(mode: SegmentMode, segment_s: f64) -> AnalysisConfig {
    AnalysisConfig {
        segment: mode,
        segment_s,
        min_segment_s: 1.0,
        stiffness_n_per_mm: vec![14.0, 20.0, 32.0],
        residue: ResidueMode::Half,
        ..AnalysisConfig::default()
    }
}

#[test]
fn split_segments_equal_each_piece_evaluated_alone() {
    let signal = road(RoadPreset::Residential, 30.0, 7);
    let (split, _) = evaluate(&cfg(SegmentMode::Fixed, 10.0), &[("road", &signal)]);
    assert_eq!(split.len(), 3);
    for (i, seg) in split.iter().enumerate() {
        let piece = &signal[i * 10_000..(i + 1) * 10_000];
        let (alone, _) = evaluate(&cfg(SegmentMode::Whole, 10.0), &[("road", piece)]);
        assert_eq!(alone.len(), 1);
        assert_eq!(seg.samples, 10_000);
        assert_eq!(seg.input, alone[0].input, "segment {i} input statistics");
        assert_eq!(seg.variants, alone[0].variants, "segment {i} variants");
        assert!((seg.start_s - i as f64 * 10.0).abs() < 1e-9);
        assert!((seg.end_s - (i + 1) as f64 * 10.0).abs() < 1e-9);
    }
}

#[test]
fn whole_drive_damage_equals_the_unsplit_signal() {
    let signal = road(RoadPreset::Rural, 40.0, 3);
    let c = cfg(SegmentMode::Fixed, 7.0);
    let (segs, split) = evaluate(&c, &[("road", &signal)]);
    assert_eq!(segs.len(), 6);
    let (_, whole) = evaluate(&cfg(SegmentMode::Whole, 7.0), &[("road", &signal)]);
    // Independent reference: one quarter car and one fatigue chain over the whole signal.
    for (i, &k) in c.stiffness_n_per_mm.iter().enumerate() {
        let mut car = QuarterCar::new(&c.quarter_car(k, c.damping_ns_per_m[0]), FS).unwrap();
        let mut fat = SpringFatigue::new(&c.fatigue()).unwrap();
        for s in &signal {
            fat.push(car.push(s.az_mps2).spring_force_n);
        }
        let reference = fat.finish(ResidueMode::Half);
        assert!(reference.damage > 0.0);
        for got in [&split.drive[i], &whole.drive[i]] {
            let rel = (got.damage - reference.damage).abs() / reference.damage;
            assert!(
                rel < 1e-9,
                "k={k}: drive damage {} vs unsplit {}",
                got.damage,
                reference.damage
            );
            assert_eq!(got.cycles, reference.cycles);
        }
        // The per-segment sum differs (each segment closes its own residue), which is why the
        // drive chain exists: make sure the test would notice if the drive used the segments.
        let seg_sum: f64 = segs.iter().map(|s| s.variants[i].damage).sum();
        assert!(seg_sum != reference.damage);
    }
}

#[test]
fn labels_aggregate_and_the_design_answer_picks_the_softest_ride_meeting_the_target() {
    let res = road(RoadPreset::Residential, 20.0, 1);
    let rur = road(RoadPreset::Rural, 20.0, 2);
    let mut c = cfg(SegmentMode::Fixed, 10.0);
    c.stiffness_n_per_mm = vec![14.0, 20.0, 26.0, 32.0];
    // A limit that the dynamic travel decides for some variants (20 N/mm sags 171.6 mm).
    c.travel_limit_mm = 190.0;
    let (segs, summary) = evaluate(&c, &[("residential", &res), ("rural", &rur)]);
    assert_eq!(segs.len(), 4);
    assert_eq!(summary.labels.len(), 2);
    for (li, label) in summary.labels.iter().enumerate() {
        let mine: Vec<&SegmentReport> = segs.iter().filter(|s| s.label == label.label).collect();
        assert_eq!(mine.len(), 2);
        for (i, v) in label.variants.iter().enumerate() {
            let dmg: f64 = mine.iter().map(|s| s.variants[i].damage).sum();
            assert!(
                (v.damage - dmg).abs() <= 1e-12 * dmg.max(1e-300),
                "label {li}"
            );
            let t: f64 = mine.iter().map(|s| s.samples as f64 / FS).sum();
            let aw2: f64 = mine
                .iter()
                .map(|s| s.variants[i].aw_mps2.powi(2) * s.samples as f64 / FS)
                .sum();
            assert!((v.aw_mps2 - (aw2 / t).sqrt()).abs() < 1e-12);
            // Travel: extremes and contact sums over the label's segments.
            let lo = mine
                .iter()
                .map(|s| s.variants[i].deflection_min_mm)
                .fold(f64::INFINITY, f64::min);
            let hi = mine
                .iter()
                .map(|s| s.variants[i].deflection_max_mm)
                .fold(f64::NEG_INFINITY, f64::max);
            let n: u64 = mine.iter().map(|s| s.variants[i].bump_stop_contacts).sum();
            assert_eq!(
                (
                    v.deflection_min_mm,
                    v.deflection_max_mm,
                    v.bump_stop_contacts
                ),
                (lo, hi, n)
            );
        }
    }
    // Brute force over the label table for a target between the extremes.
    let lives: Vec<f64> = (0..4)
        .map(|i| {
            summary
                .labels
                .iter()
                .map(|l| l.variants[i].blocks_to_failure)
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let target = lives.iter().copied().fold(f64::INFINITY, f64::min) * 1.0001;
    let limit = c.travel_limit_mm;
    let params = c.variants();
    let life_target = springride::evaluate::design::LifeTarget {
        blocks: Some(target),
        km: None,
    };
    let d = springride::evaluate::evaluator::design_decision(
        life_target,
        limit,
        &params,
        &summary.labels,
    );
    // Feasible, by brute force over the segments: life on every label; static sag m·g/k plus
    // the largest compression of any segment within the travel (14 N/mm sags 245 mm); no
    // bump-stop contact in any segment.
    let max_compression: Vec<f64> = (0..4)
        .map(|i| {
            segs.iter()
                .map(|s| s.variants[i].deflection_max_mm)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let contacts: Vec<u64> = (0..4)
        .map(|i| segs.iter().map(|s| s.variants[i].bump_stop_contacts).sum())
        .collect();
    let sag = |i: usize| c.sprung_mass_kg * 9.80665 / c.stiffness_n_per_mm[i];
    let feasible: Vec<usize> = (0..4)
        .filter(|&i| {
            lives[i] >= target && sag(i) + max_compression[i].max(0.0) <= limit && contacts[i] == 0
        })
        .collect();
    let got: Vec<usize> = (0..4).filter(|&i| d.verdicts[i].feasible).collect();
    assert_eq!(got, feasible);
    for i in 0..4 {
        let v = &d.verdicts[i];
        assert_eq!(v.max_compression_mm, Some(max_compression[i]));
        assert_eq!(v.bump_stop_contacts, Some(contacts[i]));
        assert_eq!(v.travel_used_mm, sag(i) + max_compression[i].max(0.0));
        let travel = v
            .rejected_because
            .iter()
            .any(|r| matches!(r, Rejection::BeyondTravel { .. }));
        let stop = v
            .rejected_because
            .iter()
            .any(|r| matches!(r, Rejection::BumpStopContacts { contacts: n } if *n == contacts[i]));
        assert_eq!(travel, v.travel_used_mm > limit, "variant {i}");
        assert_eq!(stop, contacts[i] > 0, "variant {i}");
    }
    // The case exercises the dynamic check: a variant whose static sag fits but whose travel
    // in motion does not (or that touched the stop).
    assert!(
        (0..4).any(|i| sag(i) <= limit && (sag(i) + max_compression[i] > limit || contacts[i] > 0)),
        "{max_compression:?} {contacts:?}"
    );
    // Pareto front per label by brute force: no other variant at least as good in both
    // (a_w lower-or-equal, life higher-or-equal) and better in one.
    for (li, l) in summary.labels.iter().enumerate() {
        let front: Vec<usize> = (0..4)
            .filter(|&i| {
                let (a, b) = (l.variants[i].aw_mps2, l.variants[i].blocks_to_failure);
                !(0..4).any(|j| {
                    let (aj, bj) = (l.variants[j].aw_mps2, l.variants[j].blocks_to_failure);
                    aj <= a && bj >= b && (aj < a || bj > b)
                })
            })
            .collect();
        assert_eq!(d.pareto[li].variants, front, "{}", l.label);
    }
    let best = feasible
        .iter()
        .map(|&i| {
            (
                i,
                summary
                    .labels
                    .iter()
                    .map(|l| l.variants[i].aw_mps2)
                    .sum::<f64>()
                    / 2.0,
            )
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    assert_eq!(d.chosen, best.map(|b| b.0));
    assert!(
        !d.verdicts[0].feasible,
        "14 N/mm sits beyond the 190 mm travel"
    );
}

#[test]
fn short_segments_are_flagged_not_evaluated_and_gaps_are_counted() {
    let signal = road(RoadPreset::Residential, 12.5, 5);
    let mut c = cfg(SegmentMode::Fixed, 5.0);
    c.min_segment_s = 4.0;
    let mut e = Evaluator::new(&c, FS, None, None).unwrap();
    e.begin_input("r");
    let mut out = Vec::new();
    for (i, s) in signal.iter().enumerate() {
        if i == 1234 {
            out.extend(
                e.push_event(&SourceEvent::Diagnostic(springride::event::Diagnostic {
                    mono_time_ns: 0,
                    kind: springride::event::DiagnosticKind::Gap {
                        after_seq: 1233,
                        missing: 3,
                    },
                    detail: String::new(),
                })),
            );
        }
        out.extend(e.push_event(&SourceEvent::Sample(*s)));
    }
    let (last, _) = e.finish();
    out.extend(last);
    assert_eq!(out.len(), 3);
    assert_eq!((out[0].gaps, out[0].missing_samples), (1, 3));
    assert!(out[0].quality.contains(&"gaps".to_string()));
    assert!(out[0].evaluated && out[1].evaluated);
    assert!(!out[2].evaluated, "2.5 s < 4 s minimum");
    assert!(out[2].quality.contains(&"too_short".to_string()));
    assert!(out[2].variants.is_empty());
}

/// The live view's running values ([`Evaluator::snapshot`]): taken often, they leave every
/// result bit for bit as without them; the running a_w is the ISO 2631-1 a_w of the segment's
/// samples through the weighting filter so far (all but the < 256 buffered), checked against
/// an independent scalar chain (quarter car → `RideEvaluator`); the drive values are those of
/// one unsplit quarter car + fatigue chain over the signal so far.
#[test]
fn running_snapshots_leave_results_unchanged_and_match_scalar_references() {
    use springride::iso2631::RideEvaluator;
    let signal = road(RoadPreset::Residential, 25.0, 4);
    let c = cfg(SegmentMode::Fixed, 10.0);
    let (plain, plain_summary) = evaluate(&c, &[("road", &signal)]);

    let mut e = Evaluator::new(&c, FS, None, None).unwrap();
    e.begin_input("road");
    let mut segs = Vec::new();
    let probe_at = 15_000; // 5 s into segment 1: 5001 samples in it, 5001 % 256 = 137 buffered
    let mut probe = None;
    for (i, s) in signal.iter().enumerate() {
        segs.extend(e.push_event(&SourceEvent::Sample(*s)));
        if i % 137 == 0 {
            let snap = e.snapshot();
            assert_eq!(snap.samples, i as u64 + 1);
        }
        if i == probe_at {
            probe = Some(e.snapshot());
        }
    }
    let (last, summary) = e.finish();
    segs.extend(last);
    assert_eq!(segs, plain, "segment results with snapshots");
    assert_eq!(summary, plain_summary, "drive summary with snapshots");

    let snap = probe.unwrap();
    assert_eq!(snap.segment, Some(1));
    assert_eq!(snap.segments_closed, 1);
    assert_eq!(snap.segment_label.as_deref(), Some("road"));
    let in_segment = snap.segment_samples as usize;
    assert_eq!(in_segment, probe_at + 1 - 10_000);
    let filtered = in_segment - in_segment % 256;
    for (i, &k) in c.stiffness_n_per_mm.iter().enumerate() {
        let v = &snap.variants[i];
        assert_eq!(v.stiffness_n_per_mm, k);
        // Segment 1 starts from rest at sample 10 000.
        let mut car = QuarterCar::new(&c.quarter_car(k, c.damping_ns_per_m[0]), FS).unwrap();
        let mut ride = RideEvaluator::new(c.weighting, FS).unwrap();
        for s in &signal[10_000..10_000 + filtered] {
            ride.push(car.push(s.az_mps2).sprung_accel_mps2);
        }
        let want = ride.summary().aw_mps2;
        let got = v.segment_aw_mps2.unwrap();
        assert!(want > 0.0);
        assert!(
            (got - want).abs() <= 1e-10 * want,
            "k={k}: running a_w {got} vs scalar {want}"
        );
        // Whole drive up to the probe: one continuous chain.
        let mut car = QuarterCar::new(&c.quarter_car(k, c.damping_ns_per_m[0]), FS).unwrap();
        let mut fat = SpringFatigue::new(&c.fatigue()).unwrap();
        for s in &signal[..=probe_at] {
            fat.push(car.push(s.az_mps2).spring_force_n);
        }
        let reference = fat.finish(ResidueMode::Half);
        assert!(reference.damage > 0.0);
        assert_eq!(v.drive_cycles, reference.cycles, "k={k}");
        assert!(
            (v.drive_damage - reference.damage).abs() <= 1e-9 * reference.damage,
            "k={k}: drive damage {} vs {}",
            v.drive_damage,
            reference.damage
        );
        assert_eq!(v.drive_blocks_to_failure, 1.0 / v.drive_damage);
    }
}
