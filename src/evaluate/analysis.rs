//! `[analysis]`: the settings of the per-segment evaluation and its stiffness sweep (embedded
//! in [`crate::config::Config`], validated here).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::segment::{RouteOutside, SegmentMode};
use super::spectra::SpectraConfig;
use crate::fatigue::{FatigueParams, StressMap};
use crate::field_error::FieldError;
use crate::iso2631::Weighting;
use crate::qa::QaConfig;
use crate::quarter_car::{Hold, QuarterCarParams, DAMPING_NS_PER_M};
use crate::rainflow::ResidueMode;
use crate::strain_life::{LifeModel, LocalModel, Material};
use crate::sweep::{first_repeat, VariantGrid};

/// `[analysis]`: the per-segment evaluation and its stiffness sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Sample rate for the models; `None` = measured from the data's timestamps.
    pub sample_rate_hz: Option<f64>,
    /// Sensor range: an input sample with |a| above this is not a measurement (beyond the full
    /// scale of the accelerometer) and is skipped like a non-finite one, counted and flagged
    /// (`out_of_range_samples`), m/s². Default 500 m/s² ≈ 51 g: lower-arm accelerations on
    /// public roads peak at some 20–30 g on potholes and kerbs, and the usual wheel-side sensors
    /// are ±50 g parts; raise it for a ±100 g or ±200 g sensor. At most 1e5 m/s², so the sums
    /// of squares and fourth powers (a_w, VDV, kurtosis) cannot overflow.
    pub max_abs_accel_mps2: f64,
    pub segment: SegmentMode,
    /// Segment length for `segment = "fixed"`, s.
    pub segment_s: f64,
    /// Segments shorter than this are reported as too short, not evaluated, s.
    pub min_segment_s: f64,
    /// Optional segments file (CSV `start_s,end_s,label`, seconds from the start of the input).
    pub segments_file: Option<PathBuf>,
    /// Segment length for `segment = "distance"`, m (`--segment 500m`).
    pub segment_m: f64,
    /// The route of named sections for `segment = "route"`: a GeoJSON FeatureCollection
    /// (RFC 7946; [`crate::evaluate::route_file`]).
    pub route_file: Option<PathBuf>,
    /// `segment = "route"`: what happens outside every section (`skip`: nothing is evaluated;
    /// `segment`: each stretch outside is a segment labelled `outside`).
    pub route_outside: RouteOutside,
    /// `segment = "route"`: a GPS outage inside a section up to this long is bridged by the
    /// last fix (the segment goes on, its `gps_fix_fraction` shows it); a longer one closes the
    /// segment, flagged `gps_lost`, s.
    pub max_gps_outage_s: f64,
    /// The stiffness sweep, N/mm.
    pub stiffness_n_per_mm: Vec<f64>,
    pub sprung_mass_kg: f64,
    /// The damper sweep, N·s/m: one number or a list (the variants are the grid stiffness ×
    /// damper, damper-major). Default the core's one damper default
    /// [`DAMPING_NS_PER_M`] = 1,556.4 N·s/m, the correction of the paper's printed 15,564
    /// (a decimal slip: ζ ≈ 2.9 at 20 N/mm; 1,556.4 gives ζ ≈ 0.29 and the paper's Table 2
    /// trends).
    #[serde(deserialize_with = "one_or_many")]
    pub damping_ns_per_m: Vec<f64>,
    /// Suspension travel at the wheel from the spring's free length to bump-stop contact, mm:
    /// a variant whose static sag m·g/k exceeds it is implausible; a variant whose sag plus
    /// largest dynamic compression exceeds it, or that touches the bump stop in any segment
    /// (`bump_stop_contacts`), is infeasible in the design decision. Default
    /// [`DEFAULT_TRAVEL_LIMIT_MM`] = 200 mm (a passenger-car corner: ~100–170 mm static sag
    /// plus ~70–100 mm jounce travel).
    pub travel_limit_mm: f64,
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
    /// Design target: fatigue life in km of its road that every road label with a known
    /// distance must reach.
    pub life_target_km: Option<f64>,
    /// A trained network (`springride train`) to predict a_w from f_n and life.
    pub model: Option<PathBuf>,
    /// `[analysis.qa]`: the load-data quality checks and their thresholds
    /// ([`crate::qa::QaConfig`]; `--qa report|exclude`).
    pub qa: QaConfig,
    /// `[analysis.spectra]`: load spectra and the damage-equivalent load.
    pub spectra: SpectraConfig,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        let qc = QuarterCarParams::default();
        let fp = FatigueParams::default();
        AnalysisConfig {
            sample_rate_hz: None,
            max_abs_accel_mps2: 500.0,
            segment: SegmentMode::Fixed,
            segment_s: 60.0,
            min_segment_s: 5.0,
            segments_file: None,
            segment_m: 500.0,
            route_file: None,
            route_outside: RouteOutside::Skip,
            max_gps_outage_s: 5.0,
            stiffness_n_per_mm: (0..10).map(|i| 14.0 + 2.0 * i as f64).collect(),
            sprung_mass_kg: qc.sprung_mass_kg,
            damping_ns_per_m: vec![DAMPING_NS_PER_M],
            travel_limit_mm: DEFAULT_TRAVEL_LIMIT_MM,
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
            life_target_km: None,
            model: None,
            qa: QaConfig::default(),
            spectra: SpectraConfig::default(),
        }
    }
}

/// Default [`AnalysisConfig::travel_limit_mm`], mm: the core sweep's one default (200 mm).
pub use crate::sweep::DEFAULT_TRAVEL_LIMIT_MM;

/// Accept `damping_ns_per_m = 1556.4` as well as `[1000, 1556.4]`.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(f64),
        Many(Vec<f64>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(v) => vec![v],
        OneOrMany::Many(v) => v,
    })
}

impl AnalysisConfig {
    /// The variant grid damper × stiffness, damper-major: each variant's identity
    /// ([`VariantIndex`](crate::sweep::VariantIndex)) from here to every report.
    pub fn grid(&self) -> VariantGrid {
        VariantGrid::new(
            self.damping_ns_per_m.clone(),
            self.stiffness_n_per_mm.clone(),
        )
    }

    /// The variants in [`Self::grid`]'s order (all stiffnesses of the first damper, then of
    /// the second, …), each with its own quarter-car parameters.
    pub fn variants(&self) -> Vec<QuarterCarParams> {
        let grid = self.grid();
        grid.iter()
            .map(|v| {
                let (k, c) = grid.values(v);
                self.quarter_car(k, c)
            })
            .collect()
    }

    /// Quarter-car parameters of one (stiffness, damper) variant.
    pub fn quarter_car(&self, stiffness_n_per_mm: f64, damping_ns_per_m: f64) -> QuarterCarParams {
        QuarterCarParams {
            sprung_mass_kg: self.sprung_mass_kg,
            damping_ns_per_m,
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
        let a_max = self.max_abs_accel_mps2;
        if !(a_max.is_finite() && a_max > 0.0 && a_max <= 1e5) {
            return Err(f(
                "max_abs_accel_mps2",
                format!("must be in (0, 1e5] m/s², got {a_max}"),
            ));
        }
        if !(self.segment_s.is_finite() && self.segment_s > 0.0) {
            return Err(f(
                "segment_s",
                format!("must be > 0 s, got {}", self.segment_s),
            ));
        }
        if !(self.segment_m.is_finite() && self.segment_m > 0.0) {
            return Err(f(
                "segment_m",
                format!("must be > 0 m, got {}", self.segment_m),
            ));
        }
        if self.segment == SegmentMode::Route && self.route_file.is_none() {
            return Err(f(
                "route_file",
                "segment = \"route\" needs a route file (GeoJSON; --route FILE)".to_string(),
            ));
        }
        if !(self.max_gps_outage_s.is_finite() && self.max_gps_outage_s > 0.0) {
            return Err(f(
                "max_gps_outage_s",
                format!("must be > 0 s, got {}", self.max_gps_outage_s),
            ));
        }
        if !(self.min_segment_s.is_finite() && self.min_segment_s >= 0.0) {
            return Err(f(
                "min_segment_s",
                format!("must be ≥ 0 s, got {}", self.min_segment_s),
            ));
        }
        if !(self.travel_limit_mm.is_finite() && self.travel_limit_mm > 0.0) {
            return Err(f(
                "travel_limit_mm",
                format!("must be > 0 mm, got {}", self.travel_limit_mm),
            ));
        }
        if self.damping_ns_per_m.is_empty() {
            return Err(f("damping_ns_per_m", "needs at least one damper".into()));
        }
        for (i, &c) in self.damping_ns_per_m.iter().enumerate() {
            if !(c.is_finite() && c >= 0.0) {
                return Err(f(
                    &format!("damping_ns_per_m[{i}]"),
                    format!("must be ≥ 0, got {c}"),
                ));
            }
        }
        let repeat = |name: &str, values: &[f64]| match first_repeat(values) {
            Some((i, first)) => Err(f(
                &format!("{name}[{i}]"),
                format!("{} repeats [{first}]", values[i]),
            )),
            None => Ok(()),
        };
        repeat("damping_ns_per_m", &self.damping_ns_per_m)?;
        for (name, v, min_ok) in [
            ("sprung_mass_kg", self.sprung_mass_kg, false),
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
        for (i, &k) in self.stiffness_n_per_mm.iter().enumerate() {
            self.quarter_car(k, self.damping_ns_per_m[0])
                .validate()
                .map_err(|e| f(&format!("stiffness_n_per_mm[{i}]"), e.to_string()))?;
        }
        repeat("stiffness_n_per_mm", &self.stiffness_n_per_mm)?;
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
        if let Some(t) = self.life_target_km {
            if !(t.is_finite() && t > 0.0) {
                return Err(f("life_target_km", format!("must be > 0 km, got {t}")));
            }
        }
        self.qa
            .validate()
            .map_err(|e| f(&format!("qa.{}", e.field), e.message))?;
        self.spectra.validate(&self.material)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_grid_value_is_refused_naming_both_places() {
        let cfg = AnalysisConfig {
            damping_ns_per_m: vec![1556.4, 3000.0, 1556.4],
            ..AnalysisConfig::default()
        };
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.field, "analysis.damping_ns_per_m[2]");
        assert_eq!(e.message, "1556.4 repeats [0]");
        let cfg = AnalysisConfig {
            stiffness_n_per_mm: vec![14.0, 20.0, 26.0, 20.0],
            ..AnalysisConfig::default()
        };
        let e = cfg.validate().unwrap_err();
        assert_eq!(e.field, "analysis.stiffness_n_per_mm[3]");
        assert_eq!(e.message, "20 repeats [1]");
        assert!(AnalysisConfig::default().validate().is_ok());
    }

    #[test]
    fn variants_follow_the_grid() {
        let cfg = AnalysisConfig {
            stiffness_n_per_mm: vec![14.0, 20.0],
            damping_ns_per_m: vec![700.0, 1556.4, 3000.0],
            ..AnalysisConfig::default()
        };
        let grid = cfg.grid();
        let cars = cfg.variants();
        assert_eq!(cars.len(), grid.len());
        for (v, p) in grid.iter().zip(&cars) {
            assert_eq!(grid.values(v), (p.stiffness_n_per_mm, p.damping_ns_per_m));
        }
        assert_eq!(cars[3].damping_ns_per_m, 1556.4);
        assert_eq!(cars[3].stiffness_n_per_mm, 20.0);
    }
}
