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
pub use crate::sources::gps::GpsConfig;
use crate::sources::replay::{ReplayOptions, ReplaySource};
use crate::sources::serial::SerialConfig;
pub use crate::sources::speed::SpeedConfig;
use crate::sources::Source;

pub use crate::evaluate::analysis::AnalysisConfig;
pub use crate::evaluate::segment::{RouteOutside, SegmentMode};
pub use crate::evaluate::trigger::TriggerConfig;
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
    /// `[gps]`: the position source run beside the accelerometer (none by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gps: Option<GpsConfig>,
    /// `[speed]`: the vehicle-speed source run beside the accelerometer (none by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed: Option<SpeedConfig>,
    /// `[[trigger]]`: triggers with pre/post-time and holdoff (none by default).
    #[serde(rename = "trigger", skip_serializing_if = "Vec::is_empty")]
    pub triggers: Vec<TriggerConfig>,
    /// `[control]`: the control socket `springride ctl` talks to (none by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlConfig>,
    /// `[upload]`: finalised files to an S3-compatible bucket (none by default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub upload: Option<crate::upload::UploadConfig>,
}

/// `[control]`: where the daemon takes `springride ctl` requests (the protocol:
/// [`crate::codec::control`]). A Unix socket (`socket`, mode 0660: its owner and group may
/// control), a TCP listener (`tcp`, every request with the bearer token of `token_file`), or
/// both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// The Unix socket's path, e.g. `/run/springride/control.sock` (its directory must exist:
    /// the systemd unit's `RuntimeDirectory=springride`).
    pub socket: Option<PathBuf>,
    /// The group the socket is given (`chown`); its members may control. Default: the
    /// daemon's group.
    pub group: Option<String>,
    /// `IP:PORT` of a TCP listener (needs `token_file`).
    pub tcp: Option<String>,
    /// The file holding the TCP listener's bearer token (one line; not readable by others).
    pub token_file: Option<PathBuf>,
    /// Connections served at once; more are answered with an error and closed.
    pub max_connections: usize,
    /// A connection that sends part of a line and then nothing is closed after this, s (one
    /// that sends nothing at all, after ten times this).
    pub read_timeout_s: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            socket: None,
            group: None,
            tcp: None,
            token_file: None,
            max_connections: 8,
            read_timeout_s: 5.0,
        }
    }
}

impl ControlConfig {
    /// Checks every field; errors name it. A TCP listener needs a token file (loopback or
    /// not: every local user can reach a loopback port).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.socket.is_none() && self.tcp.is_none() {
            return Err(ConfigError::new(
                "control.socket",
                "[control] needs a `socket` path or a `tcp` address".to_string(),
            ));
        }
        if let Some(p) = &self.socket {
            if p.as_os_str().is_empty() || p.file_name().is_none() {
                return Err(ConfigError::new(
                    "control.socket",
                    format!("must be a file path, got {p:?}"),
                ));
            }
        }
        if let Some(g) = &self.group {
            if g.is_empty() || g.contains('\0') {
                return Err(ConfigError::new(
                    "control.group",
                    format!("must be a group name, got {g:?}"),
                ));
            }
        }
        if let Some(t) = &self.tcp {
            let addr: std::net::SocketAddr = t.parse().map_err(|_| {
                ConfigError::new(
                    "control.tcp",
                    format!("must be IP:PORT, e.g. 127.0.0.1:8766, got {t:?}"),
                )
            })?;
            if self.token_file.is_none() {
                let where_ = if addr.ip().is_loopback() {
                    "any local user can connect to it"
                } else {
                    "it is reachable from the network"
                };
                return Err(ConfigError::new(
                    "control.token_file",
                    format!("control.tcp = {t:?} needs a token file ({where_})"),
                ));
            }
        } else if self.token_file.is_some() {
            return Err(ConfigError::new(
                "control.token_file",
                "only goes with control.tcp".to_string(),
            ));
        }
        if self.max_connections == 0 || self.max_connections > 1024 {
            return Err(ConfigError::new(
                "control.max_connections",
                format!("must be 1..=1024, got {}", self.max_connections),
            ));
        }
        if !(self.read_timeout_s.is_finite() && self.read_timeout_s > 0.0) {
            return Err(ConfigError::new(
                "control.read_timeout_s",
                format!("must be > 0 s, got {}", self.read_timeout_s),
            ));
        }
        Ok(())
    }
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

/// `[source]`: the accelerometer source, one of four kinds. In the file it is the `kind` key
/// and the table of that kind (`kind = "serial"` with `[source.serial]`, …; no `kind` is the
/// synthetic road); a replay may also carry `[source.can]`, the signal that decodes candump
/// logs. Parsed once into this enum (the table's shape is [`SourceTable`]), so nothing else
/// matches on optional tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SourceTable", into = "SourceTable")]
pub enum SourceConfig {
    Serial(SerialConfig),
    Can(CanConfig),
    Replay {
        replay: ReplayConfig,
        /// The signal that decodes candump logs.
        can: Option<CanConfig>,
    },
    Synthetic(SyntheticConfig),
}

impl Default for SourceConfig {
    fn default() -> Self {
        SourceConfig::Synthetic(SyntheticConfig::default())
    }
}

/// Which kind of source `[source]` configures (its `kind` key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    Serial,
    Can,
    Replay,
    #[default]
    Synthetic,
}

/// `[source]` as written in the file: the kind and one table per kind (only the chosen one is
/// required; the others are ignored, except `[source.can]` beside a replay).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SourceTable {
    pub kind: SourceKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub serial: Option<SerialConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub can: Option<CanConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayConfig>,
    pub synthetic: SyntheticConfig,
}

impl TryFrom<SourceTable> for SourceConfig {
    type Error = ConfigError;

    fn try_from(t: SourceTable) -> Result<Self, ConfigError> {
        Ok(match t.kind {
            SourceKind::Serial => {
                SourceConfig::Serial(t.serial.ok_or_else(|| missing("source.serial", "serial"))?)
            }
            SourceKind::Can => {
                SourceConfig::Can(t.can.ok_or_else(|| missing("source.can", "can"))?)
            }
            SourceKind::Replay => SourceConfig::Replay {
                replay: t.replay.ok_or_else(|| missing("source.replay", "replay"))?,
                can: t.can,
            },
            SourceKind::Synthetic => SourceConfig::Synthetic(t.synthetic),
        })
    }
}

impl From<SourceConfig> for SourceTable {
    fn from(c: SourceConfig) -> Self {
        let mut t = SourceTable {
            kind: c.kind(),
            ..SourceTable::default()
        };
        match c {
            SourceConfig::Serial(s) => t.serial = Some(s),
            SourceConfig::Can(c) => t.can = Some(c),
            SourceConfig::Replay { replay, can } => {
                t.replay = Some(replay);
                t.can = can;
            }
            SourceConfig::Synthetic(s) => t.synthetic = s,
        }
        t
    }
}

impl SourceConfig {
    /// The `kind` key.
    pub fn kind(&self) -> SourceKind {
        match self {
            SourceConfig::Serial(_) => SourceKind::Serial,
            SourceConfig::Can(_) => SourceKind::Can,
            SourceConfig::Replay { .. } => SourceKind::Replay,
            SourceConfig::Synthetic(_) => SourceKind::Synthetic,
        }
    }

    /// The CAN signal definition: the CAN source's, or the one beside a replay.
    pub fn can(&self) -> Option<&CanConfig> {
        match self {
            SourceConfig::Can(c) => Some(c),
            SourceConfig::Replay { can, .. } => can.as_ref(),
            _ => None,
        }
    }

    /// The replayed files' table, for a replay.
    pub fn replay(&self) -> Option<&ReplayConfig> {
        match self {
            SourceConfig::Replay { replay, .. } => Some(replay),
            _ => None,
        }
    }

    /// Checks the chosen kind's table; errors name the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            SourceConfig::Serial(s) => s.validate(),
            SourceConfig::Can(c) => c.validate(),
            SourceConfig::Replay { replay, can } => {
                replay.validate()?;
                // The signal definition that decodes candump logs.
                can.as_ref().map_or(Ok(()), CanConfig::validate)
            }
            SourceConfig::Synthetic(s) => s.validate(),
        }
    }
}

impl Config {
    /// The options replaying files needs: the CSV rate from `[source.replay]`, else
    /// `[analysis]`; the CAN signal from `[source.can]`. Shared by `run` and `analyze`.
    pub fn replay_options(&self) -> ReplayOptions {
        ReplayOptions {
            sample_rate_hz: self
                .source
                .replay()
                .and_then(|r| r.sample_rate_hz)
                .or(self.analysis.sample_rate_hz),
            can: self.source.can().cloned(),
            ..ReplayOptions::default()
        }
    }

    /// The accelerometer source `[source]` configures, ready to build.
    pub fn accel_source(&self) -> Box<dyn Source + Send + Sync> {
        match &self.source {
            SourceConfig::Serial(s) => Box::new(s.clone()),
            SourceConfig::Can(c) => Box::new(c.clone()),
            SourceConfig::Replay { replay, .. } => Box::new(ReplaySource {
                files: replay.files.clone(),
                speed: replay.speed,
                opts: self.replay_options(),
            }),
            SourceConfig::Synthetic(s) => Box::new(s.clone()),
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
        self.source.validate()?;
        self.recorder.validate()?;
        self.live.validate()?;
        if let Some(g) = &self.gps {
            g.validate()?;
        }
        if let Some(s) = &self.speed {
            s.validate()?;
        }
        crate::evaluate::trigger::validate_triggers(
            &self.triggers,
            self.recorder.snapshot_buffer_s,
            &self.analysis,
        )?;
        if let Some(c) = &self.control {
            c.validate()?;
        }
        if let Some(u) = self.upload.as_ref().filter(|u| u.enabled) {
            u.validate()?;
        }
        self.analysis.validate()
    }

    /// The sources run beside the accelerometer: `[gps]`, then `[speed]`, where configured.
    pub fn aux_sources(&self) -> Vec<Box<dyn Source + Send + Sync>> {
        let mut v: Vec<Box<dyn Source + Send + Sync>> = Vec::new();
        if let Some(g) = &self.gps {
            v.push(Box::new(g.clone()));
        }
        if let Some(s) = &self.speed {
            v.push(Box::new(s.clone()));
        }
        v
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
        assert_eq!(cfg.source.kind(), SourceKind::Synthetic);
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

        let e = Config::from_toml(
            "[gps]\nkind = \"gpsd\"\naddress = \"nohost\"\n",
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("gps.address"), "{e}");
        let e = Config::from_toml(
            "[speed]\nkind = \"can\"\ninterface = \"can0\"\ndbc_file = \"/nonexistent.dbc\"\n\
             message = \"M\"\nsignal = \"S\"\n",
            Path::new("x.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("speed.dbc_file"), "{e}");
        let g = Config::from_toml(
            "[gps]\nkind = \"nmea\"\ndevice = \"/dev/ttyACM0\"\n",
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(g.gps.as_ref().map(|g| g.baud_rate()), Some(9600));
        assert_eq!(g.aux_sources().len(), 1);

        for (text, field) in [
            ("[control]\n", "control.socket"),
            ("[control]\ntcp = \"0.0.0.0:9\"\n", "control.token_file"),
            ("[control]\ntcp = \"127.0.0.1:9\"\n", "control.token_file"),
            (
                "[control]\ntcp = \"localhost\"\ntoken_file = \"t\"\n",
                "control.tcp",
            ),
            (
                "[control]\nsocket = \"s\"\ntoken_file = \"t\"\n",
                "control.token_file",
            ),
            (
                "[control]\nsocket = \"s\"\nread_timeout_s = 0\n",
                "control.read_timeout_s",
            ),
        ] {
            let e = Config::from_toml(text, Path::new("x.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{text}: {e}");
        }
        let c = Config::from_toml(
            "[control]\nsocket = \"/run/springride/control.sock\"\n",
            Path::new("x.toml"),
        )
        .unwrap();
        assert_eq!(c.control.unwrap().max_connections, 8);

        let e = Config::from_toml("[analysis]\nsegment_sx = 3\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("segment_sx"), "{e}");
    }
}
