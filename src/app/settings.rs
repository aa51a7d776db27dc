//! The settings a caller overrides over the config's `[analysis]`: one typed set
//! ([`AnalysisOverrides`]) that the command line (`commands::shared::AnalysisFlags` converts
//! into it) and the Python package (keyword arguments as [`OverrideValue`]s, or a JSON object
//! through serde) both fill, with the CLI's messages for a bad value, applied by one
//! [`AnalysisOverrides::apply`] and validated once with the config ([`with_overrides`]); and
//! the trained network the settings name ([`load_model`]).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::Context;

use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};

use crate::config::{AnalysisConfig, Config, ConfigError, RouteOutside, SegmentMode};
use crate::fatigue::StressMap;
use crate::iso2631::Weighting;
use crate::network::Model;
use crate::qa::QaMode;
use crate::quarter_car::Hold;
use crate::rainflow::ResidueMode;
use crate::sources::replay::ReplayOptions;
use crate::strain_life::{LifeModel, LocalModel};
use crate::Named;

/// A parsed sweep of values (springs or dampers).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SweepList(pub Vec<f64>);

/// Parse a sweep as the CLI writes it: a list `14,16,20` or an inclusive range `14:32:2`
/// (`FROM + i·STEP` for `i = 0 … ⌊(TO − FROM)/STEP + 1e-9⌋`, at most 10,000 values).
pub fn parse_sweep(s: &str) -> Result<SweepList, String> {
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .map_err(|_| format!("not a number: {t:?}"))
    };
    if s.contains(':') {
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 3 {
            return Err(format!("a range is FROM:TO:STEP, got {s:?}"));
        }
        let (from, to, step) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        if !(step.is_finite() && step > 0.0) || to < from {
            return Err(format!("range {s:?} needs STEP > 0 and TO ≥ FROM"));
        }
        let n = ((to - from) / step + 1e-9).floor() as usize + 1;
        if n > 10_000 {
            return Err(format!("range {s:?} gives {n} values; at most 10000"));
        }
        Ok(SweepList((0..n).map(|i| from + step * i as f64).collect()))
    } else {
        s.split(',')
            .map(num)
            .collect::<Result<_, _>>()
            .map(SweepList)
    }
}

impl FromStr for SweepList {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_sweep(s)
    }
}

/// How the inputs are cut into segments: one per input, at the recorded markers, by the
/// sections of a route, or fixed durations or distances
/// (`--segment whole|markers|route|SECONDS|METRESm`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SegmentOverride {
    Whole,
    Markers,
    /// The sections of the route file (`--route`).
    Route,
    /// Fixed segments of this length, s.
    Seconds(f64),
    /// Fixed segments of this distance, m (`500m`, `2km`).
    Metres(f64),
}

impl FromStr for SegmentOverride {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let expected =
            || format!("expected whole, markers, route, seconds or metres (500m, 2km), got {s:?}");
        let number = |n: &str, scale: f64| {
            n.trim()
                .parse::<f64>()
                .map(|v| v * scale)
                .map_err(|_| expected())
        };
        match s {
            "whole" => Ok(SegmentOverride::Whole),
            "markers" => Ok(SegmentOverride::Markers),
            "route" => Ok(SegmentOverride::Route),
            _ => {
                if let Some(km) = s.strip_suffix("km") {
                    number(km, 1000.0).map(SegmentOverride::Metres)
                } else if let Some(m) = s.strip_suffix('m') {
                    number(m, 1.0).map(SegmentOverride::Metres)
                } else {
                    number(s.strip_suffix('s').unwrap_or(s), 1.0).map(SegmentOverride::Seconds)
                }
            }
        }
    }
}

/// One override's name in each spelling: the key (the Python keyword, the JSON name) and the
/// CLI flag as clap names it in its errors (with the value name; a switch has none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverrideKey {
    pub key: &'static str,
    pub flag: &'static str,
    /// A switch (`--strict`) takes `true`/`false`, not a value.
    pub switch: bool,
}

const fn value(key: &'static str, flag: &'static str) -> OverrideKey {
    OverrideKey {
        key,
        flag,
        switch: false,
    }
}

const fn switch(key: &'static str, flag: &'static str) -> OverrideKey {
    OverrideKey {
        key,
        flag,
        switch: true,
    }
}

/// Every override, in the CLI's order (`no_preload` is `preload = false`, as `--no-preload`).
pub const OVERRIDE_KEYS: &[OverrideKey] = &[
    value("mass_kg", "--mass-kg <KG>"),
    value("damping_ns_per_m", "--damping-ns-per-m <LIST|FROM:TO:STEP>"),
    value(
        "stiffness_n_per_mm",
        "--stiffness-n-per-mm <LIST|FROM:TO:STEP>",
    ),
    value("travel_limit_mm", "--travel-limit-mm <MM>"),
    value("motion_ratio", "--motion-ratio <MOTION_RATIO>"),
    value(
        "stress_per_newton_mpa",
        "--stress-per-newton-mpa <MPA_PER_N>",
    ),
    value("wahl_wire_mm", "--wahl-wire-mm <MM>"),
    value("wahl_coil_mm", "--wahl-coil-mm <MM>"),
    switch("preload", "--preload"),
    switch("no_preload", "--no-preload"),
    value("life_model", "--life-model <LIFE_MODEL>"),
    value("local", "--local <LOCAL>"),
    value("residue", "--residue <RESIDUE>"),
    value("hold", "--hold <HOLD>"),
    value("weighting", "--weighting <WEIGHTING>"),
    value("segment", "--segment <whole|markers|route|SECONDS|METRESm>"),
    value("route", "--route <FILE.geojson>"),
    value("route_outside", "--route-outside <ROUTE_OUTSIDE>"),
    value("sample_rate_hz", "--sample-rate-hz <HZ>"),
    switch("force_sample_rate", "--force-sample-rate"),
    switch("strict", "--strict"),
    value("life_target_blocks", "--life-target-blocks <BLOCKS>"),
    value("life_target_km", "--life-target-km <KM>"),
    value("model", "--model <MODEL.json>"),
    value("qa", "--qa <QA>"),
    switch("spectra", "--spectra"),
    value("del_cycles", "--del-cycles <CYCLES>"),
    value("del_slope", "--del-slope <M>"),
];

fn flag(key: &str) -> &'static str {
    OVERRIDE_KEYS
        .iter()
        .find(|k| k.key == key)
        .map_or("", |k| k.flag)
}

/// A bad override, in the words clap uses for the same flag on the command line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error("unknown setting `{key}`; the settings are {}", known_keys())]
    Unknown { key: String },
    #[error("invalid value '{value}' for '{flag}': {reason}")]
    Invalid {
        flag: &'static str,
        value: String,
        reason: String,
    },
    #[error("invalid value '{value}' for '{flag}'\n  [possible values: {choices}]")]
    NotAChoice {
        flag: &'static str,
        value: String,
        choices: String,
    },
    #[error("unexpected value '{value}' for '{flag}' found; no more were expected")]
    NotASwitch { flag: &'static str, value: String },
    #[error("the argument '{flag}' cannot be used with{}", conflicting(others))]
    Conflict {
        flag: &'static str,
        others: Vec<&'static str>,
    },
    #[error("the following required arguments were not provided:\n  {missing}")]
    Missing { missing: &'static str },
}

/// As clap lists them: one quoted, several on lines of their own.
fn conflicting(others: &[&str]) -> String {
    match others {
        [one] => format!(" '{one}'"),
        _ => std::iter::once(":".to_string())
            .chain(others.iter().map(|o| format!("\n  {o}")))
            .collect(),
    }
}

fn known_keys() -> String {
    let keys: Vec<&str> = OVERRIDE_KEYS.iter().map(|k| k.key).collect();
    keys.join(", ")
}

/// An override's value as a caller gives it (Python's `True`, `350`, `"whole"`, `[14, 20]`, a
/// JSON value). Text is read as the CLI reads the flag's argument (`"14:32:2"`, `"repeat"`).
#[derive(Debug, Clone, PartialEq)]
pub enum OverrideValue {
    Bool(bool),
    Number(f64),
    Text(String),
    List(Vec<OverrideValue>),
}

/// As on the command line: a list joined with commas.
impl fmt::Display for OverrideValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OverrideValue::Bool(b) => write!(f, "{b}"),
            OverrideValue::Number(x) => write!(f, "{x}"),
            OverrideValue::Text(s) => f.write_str(s),
            OverrideValue::List(items) => {
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        f.write_str(",")?;
                    }
                    write!(f, "{v}")?;
                }
                Ok(())
            }
        }
    }
}

/// The settings given on the command line or by keyword, each `None`/`false` when not given;
/// [`AnalysisOverrides::apply`] puts them over `[analysis]`. Built from named values with
/// [`AnalysisOverrides::from_values`] or serde (an object of [`OVERRIDE_KEYS`]; an unknown key
/// or a bad value is an error, `null` is not given).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AnalysisOverrides {
    /// Sprung (corner) mass, kg.
    pub mass_kg: Option<f64>,
    /// The damper sweep, N·s/m.
    pub damping_ns_per_m: Option<Vec<f64>>,
    /// The spring sweep, N/mm.
    pub stiffness_n_per_mm: Option<Vec<f64>>,
    /// Suspension travel to the bump stop, mm.
    pub travel_limit_mm: Option<f64>,
    pub motion_ratio: Option<f64>,
    /// A linear stress map, MPa/N (not with the Wahl diameters).
    pub stress_per_newton_mpa: Option<f64>,
    /// The Wahl stress map's wire diameter d, mm (with `wahl_coil_mm`).
    pub wahl_wire_mm: Option<f64>,
    /// The Wahl stress map's mean coil diameter D, mm (with `wahl_wire_mm`).
    pub wahl_coil_mm: Option<f64>,
    /// The static preload m·g in the spring force (`--preload`, `--no-preload`).
    pub preload: Option<bool>,
    pub life_model: Option<LifeModel>,
    pub local: Option<LocalModel>,
    pub residue: Option<ResidueMode>,
    pub hold: Option<Hold>,
    pub weighting: Option<Weighting>,
    pub segment: Option<SegmentOverride>,
    /// The route file (GeoJSON) for route segmentation.
    pub route: Option<PathBuf>,
    /// What the route segmentation does outside every section.
    pub route_outside: Option<RouteOutside>,
    /// The sample rate, Hz.
    pub sample_rate_hz: Option<f64>,
    /// Evaluate at `sample_rate_hz` even where the time stamps disagree (needs it).
    pub force_sample_rate: bool,
    /// A bad CSV row or candump line is an error (a reading option, not a setting).
    pub strict: bool,
    /// The design target, blocks.
    pub life_target_blocks: Option<f64>,
    /// The design target, km.
    pub life_target_km: Option<f64>,
    /// A trained network's file.
    pub model: Option<PathBuf>,
    /// The load-data checks' mode (`[analysis.qa] mode`).
    pub qa: Option<QaMode>,
    /// Count the load spectra and the damage-equivalent load (`analysis.spectra.enabled`;
    /// `false` leaves the config's setting).
    pub spectra: bool,
    /// The damage-equivalent load's cycles `N_eq` (`analysis.spectra.del_cycles`).
    pub del_cycles: Option<f64>,
    /// The damage-equivalent load's slope `m` (`analysis.spectra.del_slope`).
    pub del_slope: Option<f64>,
}

impl AnalysisOverrides {
    /// The overrides of `(key, value)` pairs in order (a later one wins, as a later flag on
    /// the command line does), checked as clap checks the flags ([`Self::check`]).
    pub fn from_values<K: AsRef<str>>(
        values: impl IntoIterator<Item = (K, OverrideValue)>,
    ) -> Result<Self, OverrideError> {
        let mut o = AnalysisOverrides::default();
        for (key, v) in values {
            o.set(key.as_ref(), v)?;
        }
        o.check()?;
        Ok(o)
    }

    /// Set the override `key` (one of [`OVERRIDE_KEYS`]) to `v`.
    pub fn set(&mut self, key: &str, v: OverrideValue) -> Result<(), OverrideError> {
        match key {
            "mass_kg" => self.mass_kg = Some(number(key, v)?),
            "damping_ns_per_m" => self.damping_ns_per_m = Some(sweep(key, v)?),
            "stiffness_n_per_mm" => self.stiffness_n_per_mm = Some(sweep(key, v)?),
            "travel_limit_mm" => self.travel_limit_mm = Some(number(key, v)?),
            "motion_ratio" => self.motion_ratio = Some(number(key, v)?),
            "stress_per_newton_mpa" => self.stress_per_newton_mpa = Some(number(key, v)?),
            "wahl_wire_mm" => self.wahl_wire_mm = Some(number(key, v)?),
            "wahl_coil_mm" => self.wahl_coil_mm = Some(number(key, v)?),
            // `preload=False` and `no_preload=True` are `--no-preload`, the others `--preload`.
            "preload" => self.preload = Some(switch_value(key, v)?),
            "no_preload" => self.preload = Some(!switch_value(key, v)?),
            "life_model" => self.life_model = Some(choice(key, v)?),
            "local" => self.local = Some(choice(key, v)?),
            "residue" => self.residue = Some(choice(key, v)?),
            "qa" => self.qa = Some(choice(key, v)?),
            "hold" => self.hold = Some(choice(key, v)?),
            "weighting" => self.weighting = Some(choice(key, v)?),
            "segment" => self.segment = Some(segment(key, v)?),
            "route" => self.route = Some(path(key, v)?),
            "route_outside" => self.route_outside = Some(choice(key, v)?),
            "sample_rate_hz" => self.sample_rate_hz = Some(number(key, v)?),
            "force_sample_rate" => self.force_sample_rate = switch_value(key, v)?,
            "strict" => self.strict = switch_value(key, v)?,
            "life_target_blocks" => self.life_target_blocks = Some(number(key, v)?),
            "life_target_km" => self.life_target_km = Some(number(key, v)?),
            "model" => self.model = Some(path(key, v)?),
            "spectra" => self.spectra = switch_value(key, v)?,
            "del_cycles" => self.del_cycles = Some(number(key, v)?),
            "del_slope" => self.del_slope = Some(number(key, v)?),
            _ => return Err(OverrideError::Unknown { key: key.into() }),
        }
        Ok(())
    }

    /// The rules clap enforces between the flags: a linear stress map or the Wahl formula,
    /// both Wahl diameters, `force_sample_rate` with a `sample_rate_hz`.
    pub fn check(&self) -> Result<(), OverrideError> {
        let stress = flag("stress_per_newton_mpa");
        let (wire, coil) = (flag("wahl_wire_mm"), flag("wahl_coil_mm"));
        let others: Vec<&'static str> = [(self.wahl_wire_mm, wire), (self.wahl_coil_mm, coil)]
            .into_iter()
            .filter_map(|(v, f)| v.map(|_| f))
            .collect();
        if self.stress_per_newton_mpa.is_some() && !others.is_empty() {
            return Err(OverrideError::Conflict {
                flag: stress,
                others,
            });
        }
        match (self.wahl_wire_mm, self.wahl_coil_mm) {
            (Some(_), None) => return Err(OverrideError::Missing { missing: coil }),
            (None, Some(_)) => return Err(OverrideError::Missing { missing: wire }),
            _ => {}
        }
        if self.force_sample_rate && self.sample_rate_hz.is_none() {
            return Err(OverrideError::Missing {
                missing: flag("sample_rate_hz"),
            });
        }
        Ok(())
    }

    /// Put the overrides over a config's `[analysis]` (unchecked: validate the config after).
    pub fn apply(&self, a: &mut AnalysisConfig) {
        if let Some(v) = self.mass_kg {
            a.sprung_mass_kg = v;
        }
        if let Some(v) = &self.damping_ns_per_m {
            a.damping_ns_per_m = v.clone();
        }
        if let Some(v) = self.travel_limit_mm {
            a.travel_limit_mm = v;
        }
        if let Some(v) = &self.stiffness_n_per_mm {
            a.stiffness_n_per_mm = v.clone();
        }
        if let Some(v) = self.motion_ratio {
            a.motion_ratio = v;
        }
        if let Some(v) = self.stress_per_newton_mpa {
            a.stress = StressMap::Linear {
                stress_per_newton_mpa: v,
            };
        }
        if let (Some(d), Some(dd)) = (self.wahl_wire_mm, self.wahl_coil_mm) {
            a.stress = StressMap::Wahl {
                wire_diameter_mm: d,
                coil_diameter_mm: dd,
            };
        }
        if let Some(v) = self.preload {
            a.preload = v;
        }
        if let Some(v) = self.life_model {
            a.life_model = v;
        }
        if let Some(v) = self.local {
            a.local = v;
        }
        if let Some(v) = self.residue {
            a.residue = v;
        }
        if let Some(v) = self.qa {
            a.qa.mode = v;
        }
        if let Some(v) = self.hold {
            a.hold = v;
        }
        if let Some(v) = self.weighting {
            a.weighting = v;
        }
        match self.segment {
            Some(SegmentOverride::Whole) => a.segment = SegmentMode::Whole,
            Some(SegmentOverride::Markers) => a.segment = SegmentMode::Markers,
            Some(SegmentOverride::Route) => a.segment = SegmentMode::Route,
            Some(SegmentOverride::Seconds(s)) => {
                a.segment = SegmentMode::Fixed;
                a.segment_s = s;
            }
            Some(SegmentOverride::Metres(m)) => {
                a.segment = SegmentMode::Distance;
                a.segment_m = m;
            }
            None => {}
        }
        if let Some(v) = &self.route {
            a.route_file = Some(v.clone());
            // A route given alone means: segment by it.
            if self.segment.is_none() {
                a.segment = SegmentMode::Route;
            }
        }
        if let Some(v) = self.route_outside {
            a.route_outside = v;
        }
        if let Some(v) = self.sample_rate_hz {
            a.sample_rate_hz = Some(v);
        }
        if let Some(v) = self.life_target_blocks {
            a.life_target_blocks = Some(v);
        }
        if let Some(v) = self.life_target_km {
            a.life_target_km = Some(v);
        }
        if let Some(v) = &self.model {
            a.model = Some(v.clone());
        }
        if self.spectra {
            a.spectra.enabled = true;
        }
        if let Some(v) = self.del_cycles {
            a.spectra.del_cycles = v;
        }
        if let Some(v) = self.del_slope {
            a.spectra.del_slope = Some(v);
        }
    }

    /// How the inputs are read under `cfg` with these overrides (`strict`).
    pub fn replay_options(&self, cfg: &Config) -> ReplayOptions {
        ReplayOptions {
            strict: self.strict,
            ..cfg.replay_options()
        }
    }
}

/// `cfg` with the overrides over its `[analysis]`, validated once.
pub fn with_overrides(mut cfg: Config, o: &AnalysisOverrides) -> Result<Config, ConfigError> {
    o.apply(&mut cfg.analysis);
    cfg.validate()?;
    Ok(cfg)
}

/// Load the configured network, if any.
pub fn load_model(cfg: &AnalysisConfig) -> anyhow::Result<Option<Model>> {
    cfg.model.as_deref().map(load_model_file).transpose()
}

/// Load a model file; warns when it predates the stored training range.
pub fn load_model_file(p: &Path) -> anyhow::Result<Model> {
    let m = crate::model_file::load(p).with_context(|| format!("loading model {}", p.display()))?;
    if m.training_range().is_none() {
        let msg = format!(
            "model {}: no training range stored (written by an older springride); \
             extrapolation is judged from its input scaling ranges — retrain to store it",
            p.display()
        );
        eprintln!("warning: {msg}");
        tracing::warn!("{msg}");
    }
    Ok(m)
}

fn invalid(key: &str, v: &OverrideValue, reason: impl Into<String>) -> OverrideError {
    OverrideError::Invalid {
        flag: flag(key),
        value: v.to_string(),
        reason: reason.into(),
    }
}

/// A number, or text parsed as clap parses an `f64` argument.
fn number(key: &str, v: OverrideValue) -> Result<f64, OverrideError> {
    match &v {
        OverrideValue::Number(x) => Ok(*x),
        OverrideValue::Text(s) => s
            .parse::<f64>()
            .map_err(|e| invalid(key, &v, e.to_string())),
        _ => Err(invalid(key, &v, "expected a number")),
    }
}

/// One number, a list of numbers, or text in the CLI's sweep syntax ([`parse_sweep`]).
fn sweep(key: &str, v: OverrideValue) -> Result<Vec<f64>, OverrideError> {
    let parsed = |v: &OverrideValue| parse_sweep(&v.to_string()).map(|s| s.0);
    match &v {
        OverrideValue::Number(x) => Ok(vec![*x]),
        OverrideValue::List(items) if !items.is_empty() => items
            .iter()
            .map(|x| match x {
                OverrideValue::Number(x) => Some(*x),
                _ => None,
            })
            .collect::<Option<Vec<f64>>>()
            .map_or_else(|| parsed(&v), Ok)
            .map_err(|e| invalid(key, &v, e)),
        OverrideValue::Text(_) | OverrideValue::List(_) => {
            parsed(&v).map_err(|e| invalid(key, &v, e))
        }
        OverrideValue::Bool(_) => Err(invalid(key, &v, "expected a number or a list")),
    }
}

fn switch_value(key: &str, v: OverrideValue) -> Result<bool, OverrideError> {
    match v {
        OverrideValue::Bool(b) => Ok(b),
        v => Err(OverrideError::NotASwitch {
            flag: flag(key),
            value: v.to_string(),
        }),
    }
}

/// A variant of `T` by its name, as clap's possible values.
fn choice<T: Named>(key: &str, v: OverrideValue) -> Result<T, OverrideError> {
    match &v {
        OverrideValue::Text(s) => T::from_name(s),
        _ => None,
    }
    .ok_or_else(|| OverrideError::NotAChoice {
        flag: flag(key),
        value: v.to_string(),
        choices: T::ALL
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

fn segment(key: &str, v: OverrideValue) -> Result<SegmentOverride, OverrideError> {
    match &v {
        OverrideValue::Number(x) => Ok(SegmentOverride::Seconds(*x)),
        OverrideValue::Text(s) => s.parse().map_err(|e: String| invalid(key, &v, e)),
        _ => Err(invalid(
            key,
            &v,
            "expected whole, markers, route, seconds or metres (500m, 2km)",
        )),
    }
}

fn path(key: &str, v: OverrideValue) -> Result<PathBuf, OverrideError> {
    match v {
        OverrideValue::Text(s) => Ok(PathBuf::from(s)),
        v => Err(invalid(key, &v, "expected a path")),
    }
}

impl<'de> Deserialize<'de> for OverrideValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = OverrideValue;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a boolean, a number, a string or a list")
            }
            fn visit_bool<E>(self, b: bool) -> Result<OverrideValue, E> {
                Ok(OverrideValue::Bool(b))
            }
            fn visit_i64<E>(self, x: i64) -> Result<OverrideValue, E> {
                Ok(OverrideValue::Number(x as f64))
            }
            fn visit_u64<E>(self, x: u64) -> Result<OverrideValue, E> {
                Ok(OverrideValue::Number(x as f64))
            }
            fn visit_f64<E>(self, x: f64) -> Result<OverrideValue, E> {
                Ok(OverrideValue::Number(x))
            }
            fn visit_str<E>(self, s: &str) -> Result<OverrideValue, E> {
                Ok(OverrideValue::Text(s.to_owned()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<OverrideValue, A::Error> {
                let mut items = Vec::new();
                while let Some(v) = seq.next_element()? {
                    items.push(v);
                }
                Ok(OverrideValue::List(items))
            }
        }
        d.deserialize_any(V)
    }
}

/// An object of [`OVERRIDE_KEYS`] (unknown keys refused, `null` = not given), checked.
impl<'de> Deserialize<'de> for AnalysisOverrides {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = AnalysisOverrides;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a map of analysis settings")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut o = AnalysisOverrides::default();
                while let Some(key) = map.next_key::<String>()? {
                    if let Some(v) = map.next_value::<Option<OverrideValue>>()? {
                        o.set(&key, v).map_err(de::Error::custom)?;
                    }
                }
                o.check().map_err(de::Error::custom)?;
                Ok(o)
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_lists_and_ranges() {
        assert_eq!(parse_sweep("14,16,20").unwrap().0, vec![14.0, 16.0, 20.0]);
        let r = parse_sweep("14:32:2").unwrap().0;
        assert_eq!(r.len(), 10);
        assert_eq!(r[0], 14.0);
        assert_eq!(r[9], 32.0);
        assert!(parse_sweep("14:32").is_err());
        assert!(parse_sweep("14,x").unwrap_err().contains("x"));
        assert!(parse_sweep("32:14:2").is_err());
    }

    #[test]
    fn values_are_read_as_the_cli_reads_them() {
        use OverrideValue::*;
        let o = AnalysisOverrides::from_values([
            ("stiffness_n_per_mm", Text("14:20:2".into())),
            ("damping_ns_per_m", Number(1556.4)),
            ("segment", Number(10.0)),
            ("residue", Text("repeat".into())),
            ("preload", Bool(true)),
            ("no_preload", Bool(true)),
            ("mass_kg", Text("350".into())),
        ])
        .unwrap();
        assert_eq!(o.stiffness_n_per_mm, Some(vec![14.0, 16.0, 18.0, 20.0]));
        assert_eq!(o.damping_ns_per_m, Some(vec![1556.4]));
        assert_eq!(o.segment, Some(SegmentOverride::Seconds(10.0)));
        assert_eq!(o.residue, Some(ResidueMode::Repeat));
        assert_eq!(o.preload, Some(false));
        assert_eq!(o.mass_kg, Some(350.0));
        let e = AnalysisOverrides::from_values([("stiffness", Number(1.0))]).unwrap_err();
        assert!(e.to_string().contains("`stiffness`"), "{e}");
        assert!(e.to_string().contains("stiffness_n_per_mm"), "{e}");
        let e = AnalysisOverrides::from_values([(
            "stiffness_n_per_mm",
            List(vec![Number(14.0), Text("x".into())]),
        )])
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid value '14,x' for '--stiffness-n-per-mm <LIST|FROM:TO:STEP>': \
             not a number: \"x\""
        );
    }

    #[test]
    fn json_objects_are_overrides() {
        let o: AnalysisOverrides = serde_json::from_str(
            r#"{"segment": "whole", "stiffness_n_per_mm": [14, 20.5], "strict": true,
                "model": null}"#,
        )
        .unwrap();
        assert_eq!(o.segment, Some(SegmentOverride::Whole));
        assert_eq!(o.stiffness_n_per_mm, Some(vec![14.0, 20.5]));
        assert!(o.strict && o.model.is_none());
        let e = serde_json::from_str::<AnalysisOverrides>(r#"{"hold": "third"}"#).unwrap_err();
        assert!(e.to_string().contains("[possible values: foh, zoh]"), "{e}");
    }
}
