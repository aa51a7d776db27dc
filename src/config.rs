//! TOML configuration, validated once at start-up with errors that name the field.
//!
//! One file configures the daemon and the analysis (see `config/*.toml` for a documented example
//! per source). Every table has defaults, so an empty file is the embedded default: the synthetic
//! residential road at real-time pace, recorded into `./recordings`, analysed in 60 s segments for
//! the paper's stiffness sweep 14, 16, …, 32 N/mm.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fatigue::{FatigueParams, StressMap};
use crate::iso2631::Weighting;
use crate::quarter_car::{Hold, QuarterCarParams};
use crate::rainflow::ResidueMode;
use crate::record::mcap::RecorderConfig;
use crate::road::RoadPreset;
use crate::source::can::CanConfig;
use crate::source::serial::SerialConfig;
use crate::strain_life::{LifeModel, LocalModel, Material};

/// A configuration error that names the offending field (dotted path, e.g. `source.serial.baud`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConfigError {
    pub field: String,
    pub message: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError {
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "config field `{}`: {}", self.field, self.message)
    }
}

/// Errors loading a config file: I/O, TOML syntax/type errors (with line and column), or a
/// semantic [`ConfigError`].
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config file {path}: {source}")]
    Invalid { path: PathBuf, source: ConfigError },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub vehicle: VehicleConfig,
    pub source: SourceConfig,
    pub recorder: RecorderConfig,
    pub analysis: AnalysisConfig,
}

/// Who and where: written into every recording's metadata and its file names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleConfig {
    /// Vehicle name, used in recording file names (`<name>_<UTC start>_<nnn>.mcap`).
    pub name: String,
    /// Where the accelerometer sits.
    pub sensor_position: String,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            name: "springride".into(),
            sensor_position: "front-left lower control arm".into(),
        }
    }
}

/// Which source feeds the daemon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    Serial,
    Can,
    Replay,
    #[default]
    Synthetic,
}

/// `[source]`: the kind and one table per kind (only the chosen one is required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SourceConfig {
    pub kind: SourceKind,
    pub serial: Option<SerialConfig>,
    pub can: Option<CanConfig>,
    pub replay: Option<ReplayConfig>,
    pub synthetic: SyntheticConfig,
}

/// `[source.synthetic]`: the seeded synthetic road (ISO 8608 profile through a 2-DOF quarter car).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticConfig {
    pub road: RoadPreset,
    pub seed: u64,
    pub sample_rate_hz: f64,
    /// Pace relative to real time (1 = real time; 0 = as fast as possible).
    pub speed: f64,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            road: RoadPreset::Residential,
            seed: 1,
            sample_rate_hz: 1000.0,
            speed: 1.0,
        }
    }
}

/// `[source.replay]`: recorded files (MCAP, CSV, candump `-l` logs) replayed in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    pub files: Vec<PathBuf>,
    /// Pace relative to the recording (1 = as recorded; 0 = as fast as possible, every sample).
    pub speed: f64,
    /// Sample rate for one-column CSV files.
    pub sample_rate_hz: Option<f64>,
}

/// How the drive is split into road segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SegmentMode {
    /// Fixed-duration segments of `segment_s`.
    #[default]
    Fixed,
    /// One segment per input (file or run).
    Whole,
    /// A marker event (serial marker frame, CAN marker ID, MCAP marker channel) starts a segment.
    Markers,
}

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
    pub fn validate(&self) -> Result<(), ConfigError> {
        let f = |name: &str, msg: String| ConfigError::new(format!("analysis.{name}"), msg);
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

impl Config {
    /// Parse TOML text; `origin` names the file in errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Config, LoadError> {
        let cfg: Config = toml::from_str(text).map_err(|e| LoadError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|source| LoadError::Invalid {
            path: origin.to_path_buf(),
            source,
        })?;
        Ok(cfg)
    }

    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Config, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Validate every section once; errors name the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.vehicle.name.is_empty()
            || !self
                .vehicle
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(ConfigError::new(
                "vehicle.name",
                format!(
                    "must be non-empty ASCII letters, digits, '-' or '_' (it names files), got {:?}",
                    self.vehicle.name
                ),
            ));
        }
        match self.source.kind {
            SourceKind::Serial => self
                .source
                .serial
                .as_ref()
                .ok_or_else(|| missing("source.serial", "serial"))?
                .validate()?,
            SourceKind::Can => self
                .source
                .can
                .as_ref()
                .ok_or_else(|| missing("source.can", "can"))?
                .validate()?,
            SourceKind::Replay => {
                let r = self
                    .source
                    .replay
                    .as_ref()
                    .ok_or_else(|| missing("source.replay", "replay"))?;
                if r.files.is_empty() {
                    return Err(ConfigError::new(
                        "source.replay.files",
                        "needs at least one file",
                    ));
                }
                // The signal definition that decodes candump logs.
                if let Some(can) = &self.source.can {
                    can.validate()?;
                }
                if !(r.speed.is_finite() && r.speed >= 0.0) {
                    return Err(ConfigError::new(
                        "source.replay.speed",
                        format!("must be ≥ 0 (0 = as fast as possible), got {}", r.speed),
                    ));
                }
            }
            SourceKind::Synthetic => {
                let s = &self.source.synthetic;
                if !(100.0..=10_000.0).contains(&s.sample_rate_hz) {
                    return Err(ConfigError::new(
                        "source.synthetic.sample_rate_hz",
                        format!("must be 100–10000 Hz, got {}", s.sample_rate_hz),
                    ));
                }
                if !(s.speed.is_finite() && s.speed >= 0.0) {
                    return Err(ConfigError::new(
                        "source.synthetic.speed",
                        format!("must be ≥ 0 (0 = as fast as possible), got {}", s.speed),
                    ));
                }
            }
        }
        self.recorder.validate()?;
        self.analysis.validate()
    }
}

fn missing(field: &str, kind: &str) -> ConfigError {
    ConfigError::new(
        field,
        format!("`source.kind = \"{kind}\"` needs a `[{field}]` table"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_embedded_default() {
        let cfg = Config::from_toml("", Path::new("x.toml")).unwrap();
        assert_eq!(cfg, Config::default());
        assert_eq!(cfg.source.kind, SourceKind::Synthetic);
        assert_eq!(cfg.analysis.stiffness_n_per_mm.len(), 10);
        assert_eq!(cfg.analysis.stiffness_n_per_mm[9], 32.0);
    }

    #[test]
    fn errors_name_the_field() {
        let e = Config::from_toml(
            "[analysis]\nstiffness_n_per_mm = [20, -3]\n",
            Path::new("x.toml"),
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("analysis.stiffness_n_per_mm[1]"), "{msg}");

        let e = Config::from_toml("[source]\nkind = \"serial\"\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("source.serial"), "{e}");

        let e = Config::from_toml("[analysis]\nsegment_sx = 3\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("segment_sx"), "{e}");
    }
}
