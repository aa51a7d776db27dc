//! `[analysis]`: the settings of the per-segment evaluation and its stiffness sweep (embedded
//! in [`crate::config::Config`], validated here).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::segment::SegmentMode;
use crate::fatigue::{FatigueParams, StressMap};
use crate::field_error::FieldError;
use crate::iso2631::Weighting;
use crate::quarter_car::{Hold, QuarterCarParams};
use crate::rainflow::ResidueMode;
use crate::strain_life::{LifeModel, LocalModel, Material};

/// `[analysis]`: the per-segment evaluation and its stiffness sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Sample rate for the models; `None` = measured from the data's timestamps.
    pub sample_rate_hz: Option<f64>,
    pub segment: SegmentMode,
    /// Segment length for `segment = "fixed"`, s.
    pub segment_s: f64,
    /// Segments shorter than this are reported as too short, not evaluated, s.
    pub min_segment_s: f64,
    /// Optional segments file (CSV `start_s,end_s,label`, seconds from the start of the input).
    pub segments_file: Option<PathBuf>,
    /// The stiffness sweep, N/mm.
    pub stiffness_n_per_mm: Vec<f64>,
    pub sprung_mass_kg: f64,
    pub damping_ns_per_m: f64,
    /// Accelerometer-to-wheel motion ratio (a_wheel = a_measured / motion_ratio).
    pub motion_ratio: f64,
    /// Include the static preload m·g in the spring force.
    pub preload: bool,
    pub hold: Hold,
    pub weighting: Weighting,
    pub life_model: LifeModel,
    pub local: LocalModel,
    pub residue: ResidueMode,
    pub stress: StressMap,
    pub material: Material,
    /// Rainflow hysteresis gate on the spring force, N.
    pub hysteresis_n: f64,
    /// Welch PSD segment length of the input statistics (samples, power of two).
    pub welch_segment_len: usize,
    /// Design target: fatigue life in blocks that every road label must reach.
    pub life_target_blocks: Option<f64>,
    /// A trained network (`springride train`) to predict a_w from f_n and life.
    pub model: Option<PathBuf>,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        let qc = QuarterCarParams::default();
        let fp = FatigueParams::default();
        AnalysisConfig {
            sample_rate_hz: None,
            segment: SegmentMode::Fixed,
            segment_s: 60.0,
            min_segment_s: 5.0,
            segments_file: None,
            stiffness_n_per_mm: (0..10).map(|i| 14.0 + 2.0 * i as f64).collect(),
            sprung_mass_kg: qc.sprung_mass_kg,
            damping_ns_per_m: qc.damping_ns_per_m,
            motion_ratio: qc.motion_ratio,
            preload: qc.include_preload,
            hold: qc.hold,
            weighting: Weighting::Wk,
            life_model: fp.life_model,
            local: fp.local_model,
            residue: ResidueMode::Half,
            stress: fp.stress_map,
            material: fp.material,
            hysteresis_n: fp.hysteresis_n,
            welch_segment_len: 8192,
            life_target_blocks: None,
            model: None,
        }
    }
}

impl AnalysisConfig {
    /// Quarter-car parameters of one stiffness variant.
    pub fn quarter_car(&self, stiffness_n_per_mm: f64) -> QuarterCarParams {
        QuarterCarParams {
            sprung_mass_kg: self.sprung_mass_kg,
            damping_ns_per_m: self.damping_ns_per_m,
            stiffness_n_per_mm,
            motion_ratio: self.motion_ratio,
            include_preload: self.preload,
            hold: self.hold,
        }
    }

    /// Fatigue-chain parameters (shared by every variant).
    pub fn fatigue(&self) -> FatigueParams {
        FatigueParams {
            stress_map: self.stress.clone(),
            material: self.material.clone(),
            life_model: self.life_model,
            local_model: self.local,
            hysteresis_n: self.hysteresis_n,
        }
    }

    /// Check every field once; the error names it as `analysis.<field>`.
    pub fn validate(&self) -> Result<(), FieldError> {
        let f = |name: &str, msg: String| FieldError::new(format!("analysis.{name}"), msg);
        if let Some(fs) = self.sample_rate_hz {
            if !(100.0..=10_000.0).contains(&fs) {
                return Err(f(
                    "sample_rate_hz",
                    format!("must be 100–10000 Hz, got {fs}"),
                ));
            }
        }
        if !(self.segment_s.is_finite() && self.segment_s > 0.0) {
            return Err(f(
                "segment_s",
                format!("must be > 0 s, got {}", self.segment_s),
            ));
        }
        if !(self.min_segment_s.is_finite() && self.min_segment_s >= 0.0) {
            return Err(f(
                "min_segment_s",
                format!("must be ≥ 0 s, got {}", self.min_segment_s),
            ));
        }
        for (name, v, min_ok) in [
            ("sprung_mass_kg", self.sprung_mass_kg, false),
            ("damping_ns_per_m", self.damping_ns_per_m, true),
            ("motion_ratio", self.motion_ratio, false),
        ] {
            let ok = v.is_finite() && (v > 0.0 || (min_ok && v == 0.0));
            if !ok {
                return Err(f(
                    name,
                    format!("must be {} 0, got {v}", if min_ok { "≥" } else { ">" }),
                ));
            }
        }
        if self.stiffness_n_per_mm.is_empty() {
            return Err(f(
                "stiffness_n_per_mm",
                "needs at least one stiffness".into(),
            ));
        }
        if self.stiffness_n_per_mm.len() > 64 {
            return Err(f(
                "stiffness_n_per_mm",
                format!("at most 64 variants, got {}", self.stiffness_n_per_mm.len()),
            ));
        }
        for (i, &k) in self.stiffness_n_per_mm.iter().enumerate() {
            self.quarter_car(k)
                .validate()
                .map_err(|e| f(&format!("stiffness_n_per_mm[{i}]"), e.to_string()))?;
        }
        self.fatigue()
            .stress_map
            .validate()
            .map_err(|e| f("stress", e.to_string()))?;
        self.material
            .validate()
            .map_err(|e| f("material", e.to_string()))?;
        if !(self.hysteresis_n.is_finite() && self.hysteresis_n >= 0.0) {
            return Err(f(
                "hysteresis_n",
                format!("must be ≥ 0 N, got {}", self.hysteresis_n),
            ));
        }
        if !self.welch_segment_len.is_power_of_two() || self.welch_segment_len < 64 {
            return Err(f(
                "welch_segment_len",
                format!(
                    "must be a power of two ≥ 64, got {}",
                    self.welch_segment_len
                ),
            ));
        }
        if let Some(t) = self.life_target_blocks {
            if !(t.is_finite() && t > 0.0) {
                return Err(f("life_target_blocks", format!("must be > 0, got {t}")));
            }
        }
        Ok(())
    }
}
