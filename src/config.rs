//! TOML configuration, validated once at start-up with errors that name the field.
//!
//! One file configures the daemon and the analysis (see `config/*.toml` for a documented example
//! per source). Every table has defaults, so an empty file is the embedded default: the synthetic
//! residential road at real-time pace, recorded into `./recordings`, analysed in 60 s segments for
//! the paper's stiffness sweep 14, 16, …, 32 N/mm.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::recording::writer::RecorderConfig;
use crate::sources::can::CanConfig;
use crate::sources::replay::ReplayOptions;
use crate::sources::serial::SerialConfig;

pub use crate::evaluate::analysis::AnalysisConfig;
pub use crate::evaluate::segment::SegmentMode;
pub use crate::field_error::FieldError as ConfigError;
pub use crate::sources::replay::ReplayConfig;
pub use crate::sources::synthetic::SyntheticConfig;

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
    /// `[live]`: the Foxglove live view (off by default) and the metrics interval.
    pub live: crate::live::LiveConfig,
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

impl Config {
    /// The options replaying files needs: the CSV rate from `[source.replay]`, else
    /// `[analysis]`; the CAN signal from `[source.can]`. Shared by `run` and `analyze`.
    pub fn replay_options(&self) -> ReplayOptions {
        ReplayOptions {
            sample_rate_hz: self
                .source
                .replay
                .as_ref()
                .and_then(|r| r.sample_rate_hz)
                .or(self.analysis.sample_rate_hz),
            can: self.source.can.clone(),
            ..ReplayOptions::default()
        }
    }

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
        self.live.validate()?;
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
        assert_eq!(cfg.analysis.damping_ns_per_m, vec![1556.4]);
    }

    #[test]
    fn damper_is_one_number_or_a_list_and_the_grid_is_damper_major() {
        let one = Config::from_toml(
            "[analysis]\ndamping_ns_per_m = 15564.0\n",
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(one.analysis.damping_ns_per_m, vec![15564.0]);
        let cfg = Config::from_toml(
            "[analysis]\ndamping_ns_per_m = [1000, 2000]\nstiffness_n_per_mm = [14, 20, 32]\n",
            Path::new("x.toml"),
        )
        .unwrap();
        let v = cfg.analysis.variants();
        let kc: Vec<(f64, f64)> = v
            .iter()
            .map(|p| (p.stiffness_n_per_mm, p.damping_ns_per_m))
            .collect();
        assert_eq!(
            kc,
            [
                (14., 1000.),
                (20., 1000.),
                (32., 1000.),
                (14., 2000.),
                (20., 2000.),
                (32., 2000.)
            ]
        );
        let e = Config::from_toml(
            "[analysis]\ndamping_ns_per_m = [1000, -1]\n",
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("analysis.damping_ns_per_m[1]"), "{e}");
        let e = Config::from_toml("[analysis]\ntravel_limit_mm = 0\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("analysis.travel_limit_mm"), "{e}");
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
