//! What `analyze` and `run` share: the engineering flags over `[analysis]`, loading the config
//! and the trained network.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::commands::choice::choice;
use crate::config::{AnalysisConfig, Config, SegmentMode};
use crate::fatigue::StressMap;
use crate::iso2631::Weighting;
use crate::network::Model;
use crate::quarter_car::Hold;
use crate::rainflow::ResidueMode;
use crate::strain_life::{LifeModel, LocalModel};

/// Engineering options shared by `analyze` and `run`; each overrides `[analysis]` in the config.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct AnalysisFlags {
    /// Sprung (corner) mass, kg [paper: 350].
    #[arg(long, value_name = "KG")]
    pub mass_kg: Option<f64>,
    /// Damper sweep, N·s/m: one value, a list `1000,1556.4` or a range `1000:3000:500`
    /// [default: 1556.4, the correction of the paper's printed 15564 (a decimal slip)].
    #[arg(long, value_name = "LIST|FROM:TO:STEP", value_parser = parse_stiffness)]
    pub damping_ns_per_m: Option<StiffnessList>,
    /// Spring stiffness sweep: a list `14,16,20` or a range `14:32:2` (N/mm) [default: 14:32:2].
    #[arg(long, value_name = "LIST|FROM:TO:STEP", value_parser = parse_stiffness)]
    pub stiffness_n_per_mm: Option<StiffnessList>,
    /// Suspension travel from the spring's free length to the bump stop, mm [default: 200].
    #[arg(long, value_name = "MM")]
    pub travel_limit_mm: Option<f64>,
    /// Accelerometer-to-wheel motion ratio (a_wheel = a_measured / ratio).
    #[arg(long)]
    pub motion_ratio: Option<f64>,
    /// Nominal stress per newton of spring force, MPa/N (an FE unit-load case).
    #[arg(long, value_name = "MPA_PER_N", conflicts_with_all = ["wahl_wire_mm", "wahl_coil_mm"])]
    pub stress_per_newton_mpa: Option<f64>,
    /// Wahl formula: wire diameter d, mm (with --wahl-coil-mm).
    #[arg(long, value_name = "MM", requires = "wahl_coil_mm")]
    pub wahl_wire_mm: Option<f64>,
    /// Wahl formula: mean coil diameter D, mm (with --wahl-wire-mm).
    #[arg(long, value_name = "MM", requires = "wahl_wire_mm")]
    pub wahl_coil_mm: Option<f64>,
    /// Include the static preload m·g in the spring force (default).
    #[arg(long, overrides_with = "no_preload")]
    pub preload: bool,
    /// Leave the static preload out of the spring force.
    #[arg(long)]
    pub no_preload: bool,
    /// Strain-life model.
    #[arg(long, value_parser = choice::<LifeModel>())]
    pub life_model: Option<LifeModel>,
    /// Local stress-strain: Neuber + Ramberg–Osgood, or linear elastic.
    #[arg(long, value_parser = choice::<LocalModel>())]
    pub local: Option<LocalModel>,
    /// Rainflow residue: half cycles (ASTM) or closed as a repeated block.
    #[arg(long, value_parser = choice::<ResidueMode>())]
    pub residue: Option<ResidueMode>,
    /// Quarter-car discretisation hold: first-order (default) or zero-order.
    #[arg(long, value_parser = choice::<Hold>())]
    pub hold: Option<Hold>,
    /// ISO 2631-1 frequency weighting of the sprung-mass acceleration.
    #[arg(long, value_parser = choice::<Weighting>())]
    pub weighting: Option<Weighting>,
    /// Segments: `whole` (one per input), `markers`, or a length in seconds [default: 60 s
    /// fixed segments; shorter than 5 s are not evaluated].
    #[arg(long, value_name = "whole|markers|SECONDS")]
    pub segment: Option<String>,
    /// Sample rate, Hz, 100–10000 (needed for one-column CSV) [default: measured from the
    /// timestamps; a given rate more than 1 % off the time stamps' is an error].
    #[arg(long, value_name = "HZ")]
    pub sample_rate_hz: Option<f64>,
    /// Evaluate at --sample-rate-hz even when the file's time stamps say otherwise (a warning).
    #[arg(long, requires = "sample_rate_hz")]
    pub force_sample_rate: bool,
    /// A bad CSV row or candump line is an error (default: counted, skipped, flagged `bad_rows`).
    #[arg(long)]
    pub strict: bool,
    /// Design target: fatigue life in blocks every road label must reach.
    #[arg(long, value_name = "BLOCKS")]
    pub life_target_blocks: Option<f64>,
    /// A trained network (`springride train`): adds predicted a_w per variant.
    #[arg(long, value_name = "MODEL.json")]
    pub model: Option<PathBuf>,
}

/// A parsed sweep of values (stiffnesses or dampers).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StiffnessList(pub Vec<f64>);

/// Parse `14,16,20` or `14:32:2` (inclusive range).
pub fn parse_stiffness(s: &str) -> Result<StiffnessList, String> {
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
        Ok(StiffnessList(
            (0..n).map(|i| from + step * i as f64).collect(),
        ))
    } else {
        s.split(',')
            .map(num)
            .collect::<Result<_, _>>()
            .map(StiffnessList)
    }
}

impl AnalysisFlags {
    /// Apply the flags over a config's `[analysis]`.
    pub fn apply(&self, a: &mut AnalysisConfig) -> anyhow::Result<()> {
        if let Some(v) = self.mass_kg {
            a.sprung_mass_kg = v;
        }
        if let Some(v) = &self.damping_ns_per_m {
            a.damping_ns_per_m = v.0.clone();
        }
        if let Some(v) = self.travel_limit_mm {
            a.travel_limit_mm = v;
        }
        if let Some(v) = &self.stiffness_n_per_mm {
            a.stiffness_n_per_mm = v.0.clone();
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
        if self.no_preload {
            a.preload = false;
        } else if self.preload {
            a.preload = true;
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
        if let Some(v) = self.hold {
            a.hold = v;
        }
        if let Some(v) = self.weighting {
            a.weighting = v;
        }
        if let Some(s) = &self.segment {
            match s.as_str() {
                "whole" => a.segment = SegmentMode::Whole,
                "markers" => a.segment = SegmentMode::Markers,
                secs => {
                    a.segment = SegmentMode::Fixed;
                    a.segment_s = secs.parse().with_context(|| {
                        format!("--segment: expected whole, markers or seconds, got {secs:?}")
                    })?;
                }
            }
        }
        if let Some(v) = self.sample_rate_hz {
            a.sample_rate_hz = Some(v);
        }
        if let Some(v) = self.life_target_blocks {
            a.life_target_blocks = Some(v);
        }
        if let Some(v) = &self.model {
            a.model = Some(v.clone());
        }
        Ok(())
    }
}

/// Load the config (or the default), apply flags, validate once.
pub fn load_config(path: Option<&Path>, flags: &AnalysisFlags) -> anyhow::Result<Config> {
    let mut cfg = match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    flags.apply(&mut cfg.analysis)?;
    cfg.validate()
        .context("after applying the command-line flags")?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_lists_and_ranges() {
        assert_eq!(
            parse_stiffness("14,16,20").unwrap().0,
            vec![14.0, 16.0, 20.0]
        );
        let r = parse_stiffness("14:32:2").unwrap().0;
        assert_eq!(r.len(), 10);
        assert_eq!(r[0], 14.0);
        assert_eq!(r[9], 32.0);
        assert!(parse_stiffness("14:32").is_err());
        assert!(parse_stiffness("14,x").unwrap_err().contains("x"));
        assert!(parse_stiffness("32:14:2").is_err());
    }
}
