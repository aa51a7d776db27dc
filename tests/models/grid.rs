//! Spring × damper grids: every (k, c) variant of a grid run equals a single-variant run with
//! those values, exactly (segments, labels, whole drive), and the grid is damper-major.

use springride::config::{AnalysisConfig, SegmentMode};
use springride::evaluate::evaluator::{DriveVariant, LabelVariant, VariantReport};
use springride::rainflow::ResidueMode;
use springride::road::RoadPreset;
use springride::sweep::VariantIndex;
use springride::Sample;

use crate::common::{evaluate, road};

#[test]
fn every_grid_variant_equals_its_single_variant_run_exactly() {
    let res = road(RoadPreset::Residential, 25.0, 3);
    let rur = road(RoadPreset::Rural, 12.0, 4);
    let inputs: [(&str, &[Sample]); 2] = [("residential", &res), ("rural", &rur)];
    let ks = [14.0, 20.0, 26.0, 32.0];
    // Overdamped, the corrected default, and light damping: different lane contents per block.
    let cs = [15_564.0, 1_556.4, 700.0];
    let base = AnalysisConfig {
        segment: SegmentMode::Fixed,
        segment_s: 10.0,
        min_segment_s: 1.0,
        residue: ResidueMode::Half,
        life_target_blocks: Some(1e4),
        ..AnalysisConfig::default()
    };
    let grid_cfg = AnalysisConfig {
        stiffness_n_per_mm: ks.to_vec(),
        damping_ns_per_m: cs.to_vec(),
        ..base.clone()
    };
    let (grid_segs, grid_sum) = evaluate(&grid_cfg, &inputs);
    assert_eq!(grid_segs.len(), 5);
    assert_eq!(grid_sum.drive.len(), ks.len() * cs.len());
    for (ci, &c) in cs.iter().enumerate() {
        for (ki, &k) in ks.iter().enumerate() {
            let i = ci * ks.len() + ki; // damper-major
            let one = AnalysisConfig {
                stiffness_n_per_mm: vec![k],
                damping_ns_per_m: vec![c],
                ..base.clone()
            };
            let (segs, sum) = evaluate(&one, &inputs);
            assert_eq!(segs.len(), grid_segs.len());
            // Each row knows its place in the grid (the single run's is the 1 × 1 grid's).
            let at = VariantIndex {
                damper: ci,
                spring: ki,
                index: i,
            };
            let alone = VariantIndex::default();
            for (g, s) in grid_segs.iter().zip(&segs) {
                let gv = &g.variants[i];
                assert_eq!((gv.stiffness_n_per_mm, gv.damping_ns_per_m), (k, c));
                assert_eq!((gv.variant, s.variants[0].variant), (at, alone));
                // Every other field, bit for bit (PartialEq on f64 is exact).
                let gv = VariantReport {
                    variant: alone,
                    ..gv.clone()
                };
                assert_eq!(gv, s.variants[0], "segment {} k {k} c {c}", g.segment);
            }
            let gd = &grid_sum.drive[i];
            assert_eq!((gd.variant, sum.drive[0].variant), (at, alone));
            let gd = DriveVariant {
                variant: alone,
                ..gd.clone()
            };
            assert_eq!(gd, sum.drive[0], "drive k {k} c {c}");
            for (gl, sl) in grid_sum.labels.iter().zip(&sum.labels) {
                let gv = &gl.variants[i];
                assert_eq!((gv.variant, sl.variants[0].variant), (at, alone));
                let gv = LabelVariant {
                    variant: alone,
                    ..gv.clone()
                };
                assert_eq!(gv, sl.variants[0], "label {} k {k} c {c}", gl.label);
            }
        }
    }
    // The decision sees the whole grid: 14 N/mm (245 mm sag) is never chosen at 200 mm.
    let d = grid_sum.design.as_ref().unwrap();
    assert_eq!(d.verdicts.len(), 12);
    assert!(d.verdicts.iter().step_by(4).all(|v| !v.feasible));
    // ζ > 1 for the printed damper on every stiffness: one warning naming those four variants.
    let over: Vec<_> = grid_sum
        .warnings
        .iter()
        .filter(|w| w.kind == "overdamped")
        .collect();
    assert_eq!(over.len(), 1);
    assert_eq!(over[0].variants.len(), 4);
    assert!(over[0]
        .variants
        .iter()
        .all(|v| v.damping_ns_per_m == 15_564.0));
}
