//! What `analyze` and `run` share: the engineering flags over `[analysis]` (clap's side of
//! [`AnalysisOverrides`]), loading the config with them, and the trained network.

use std::path::{Path, PathBuf};

use anyhow::Context;

pub use crate::app::settings::{load_model, load_model_file};
use crate::app::settings::{
    parse_sweep, with_overrides, AnalysisOverrides, SegmentOverride, SweepList,
};
use crate::commands::choice::choice;
use crate::config::{Config, RouteOutside};
use crate::iso2631::Weighting;
use crate::qa::QaMode;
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
    #[arg(long, value_name = "LIST|FROM:TO:STEP", value_parser = parse_sweep)]
    pub damping_ns_per_m: Option<SweepList>,
    /// Spring stiffness sweep: a list `14,16,20` or a range `14:32:2` (N/mm) [default: 14:32:2].
    #[arg(long, value_name = "LIST|FROM:TO:STEP", value_parser = parse_sweep)]
    pub stiffness_n_per_mm: Option<SweepList>,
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
    /// Segments: `whole` (one per input), `markers`, `route` (the sections of --route), a
    /// length in seconds (`60`), or a distance driven (`500m`, `2km`; from GPS or the vehicle
    /// speed) [default: 60 s fixed segments; shorter than 5 s are not evaluated].
    #[arg(long, value_name = "whole|markers|route|SECONDS|METRESm")]
    pub segment: Option<SegmentOverride>,
    /// Route of named road sections, GeoJSON (RFC 7946: LineString roads with a `width_m`
    /// corridor half-width, Polygon areas; `name`, `label` properties); implies --segment route.
    #[arg(long, value_name = "FILE.geojson")]
    pub route: Option<PathBuf>,
    /// --segment route: outside every section, evaluate nothing (`skip`) or one segment per
    /// stretch labelled `outside` (`segment`) [default: skip].
    #[arg(long, value_parser = choice::<RouteOutside>())]
    pub route_outside: Option<RouteOutside>,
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
    /// Design target: fatigue life in km of its road every road label with a known distance
    /// (GPS or vehicle speed) must reach.
    #[arg(long, value_name = "KM")]
    pub life_target_km: Option<f64>,
    /// A trained network (`springride train`): adds predicted a_w per variant.
    #[arg(long, value_name = "MODEL.json")]
    pub model: Option<PathBuf>,
    /// Load-data quality checks: `report` flags spikes, flat lines, clipping, dropouts,
    /// offset, drift and the noise floor (results unchanged); `exclude` also replaces flagged
    /// samples by linear interpolation before the models see them; `off` runs no check (the
    /// segment's `qa` is `{"mode": "off"}`) [default: report].
    #[arg(long, value_parser = choice::<QaMode>())]
    pub qa: Option<QaMode>,
    /// Load spectra (from–to and range–mean matrices, level crossings, time-at-level; with
    /// --out also spectra.parquet) and the damage-equivalent load `del_n` [default: off,
    /// `[analysis.spectra] enabled`].
    #[arg(long)]
    pub spectra: bool,
    /// Damage-equivalent load (with --spectra): the constant-amplitude cycles N_eq
    /// [default: 1e6].
    #[arg(long, value_name = "CYCLES")]
    pub del_cycles: Option<f64>,
    /// Damage-equivalent load (with --spectra): the S–N slope m [default: −1/b, the material's
    /// Basquin exponent b: 12.5 for SAE 5160].
    #[arg(long, value_name = "M")]
    pub del_slope: Option<f64>,
}

impl From<&AnalysisFlags> for AnalysisOverrides {
    fn from(f: &AnalysisFlags) -> AnalysisOverrides {
        AnalysisOverrides {
            mass_kg: f.mass_kg,
            damping_ns_per_m: f.damping_ns_per_m.as_ref().map(|v| v.0.clone()),
            stiffness_n_per_mm: f.stiffness_n_per_mm.as_ref().map(|v| v.0.clone()),
            travel_limit_mm: f.travel_limit_mm,
            motion_ratio: f.motion_ratio,
            stress_per_newton_mpa: f.stress_per_newton_mpa,
            wahl_wire_mm: f.wahl_wire_mm,
            wahl_coil_mm: f.wahl_coil_mm,
            // clap keeps the later of the two (`overrides_with`)
            preload: if f.no_preload {
                Some(false)
            } else {
                f.preload.then_some(true)
            },
            life_model: f.life_model,
            local: f.local,
            residue: f.residue,
            hold: f.hold,
            weighting: f.weighting,
            segment: f.segment,
            route: f.route.clone(),
            route_outside: f.route_outside,
            sample_rate_hz: f.sample_rate_hz,
            force_sample_rate: f.force_sample_rate,
            strict: f.strict,
            life_target_blocks: f.life_target_blocks,
            life_target_km: f.life_target_km,
            model: f.model.clone(),
            qa: f.qa,
            spectra: f.spectra,
            del_cycles: f.del_cycles,
            del_slope: f.del_slope,
        }
    }
}

/// Load the config (or the default), apply flags, validate once.
pub fn load_config(path: Option<&Path>, flags: &AnalysisFlags) -> anyhow::Result<Config> {
    let cfg = match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    with_overrides(cfg, &flags.into()).context("after applying the command-line flags")
}

/// The quarter car of `--variant K` (`export --to rpc3`, `edit`): K must be one of the configured spring rates, and the
/// damper the only configured one (or the one given).
pub fn variant_car(
    cfg: &Config,
    k_n_per_mm: f64,
    flags: &AnalysisFlags,
) -> anyhow::Result<crate::quarter_car::QuarterCarParams> {
    let a = &cfg.analysis;
    let same = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
    if !a.stiffness_n_per_mm.iter().any(|s| same(*s, k_n_per_mm)) {
        anyhow::bail!(
            "--variant {k_n_per_mm}: no such spring rate; the configured ones are {:?} N/mm \
             (set them with --stiffness-n-per-mm)",
            a.stiffness_n_per_mm
        );
    }
    let c = match a.damping_ns_per_m.as_slice() {
        [c] => *c,
        many => anyhow::bail!(
            "--variant {k_n_per_mm}: {} dampers are configured ({many:?} N·s/m); choose one \
             with --damping-ns-per-m{}",
            many.len(),
            if flags.damping_ns_per_m.is_some() {
                " (a single value)"
            } else {
                ""
            }
        ),
    };
    let p = a.quarter_car(k_n_per_mm, c);
    p.validate().context("--variant")?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::settings::{OverrideValue, OVERRIDE_KEYS};
    use crate::config::AnalysisConfig;
    use clap::{CommandFactory, Parser};
    use OverrideValue::{Bool, List, Number, Text};

    #[derive(Parser, Debug)]
    #[command(name = "analyze", no_binary_name = true)]
    struct Cli {
        #[command(flatten)]
        flags: AnalysisFlags,
    }

    /// The flags as `springride analyze` parses them, or clap's message without its `error: `
    /// and the hints after it.
    fn cli(args: &[&str]) -> Result<AnalysisFlags, String> {
        Cli::try_parse_from(args).map(|c| c.flags).map_err(|e| {
            let text = e.to_string();
            let text = text.strip_prefix("error: ").unwrap_or(&text);
            text.split("\n\n").next().unwrap_or_default().to_string()
        })
    }

    fn typed(values: Vec<(&str, OverrideValue)>) -> Result<AnalysisOverrides, String> {
        AnalysisOverrides::from_values(values).map_err(|e| e.to_string())
    }

    fn applied(o: &AnalysisOverrides) -> AnalysisConfig {
        let mut a = AnalysisConfig::default();
        o.apply(&mut a);
        a
    }

    #[test]
    fn typed_overrides_are_the_flags() {
        let flags = cli(&[
            "--mass-kg",
            "400",
            "--damping-ns-per-m",
            "1000,1556.4",
            "--stiffness-n-per-mm",
            "14:20:2",
            "--travel-limit-mm",
            "150",
            "--motion-ratio",
            "0.9",
            "--wahl-wire-mm",
            "12",
            "--wahl-coil-mm",
            "90",
            "--preload",
            "--no-preload",
            "--life-model",
            "morrow",
            "--local",
            "elastic",
            "--residue",
            "repeat",
            "--hold",
            "zoh",
            "--weighting",
            "wd",
            "--segment",
            "30",
            "--sample-rate-hz",
            "1000",
            "--force-sample-rate",
            "--strict",
            "--life-target-blocks",
            "1e5",
            "--life-target-km",
            "2e4",
            "--route",
            "r.geojson",
            "--route-outside",
            "segment",
            "--model",
            "m.json",
            "--qa",
            "exclude",
            "--spectra",
            "--del-cycles",
            "2e6",
            "--del-slope",
            "5",
        ])
        .unwrap();
        let o = typed(vec![
            ("mass_kg", Number(400.0)),
            (
                "damping_ns_per_m",
                List(vec![Number(1000.0), Number(1556.4)]),
            ),
            ("stiffness_n_per_mm", Text("14:20:2".into())),
            ("travel_limit_mm", Number(150.0)),
            ("motion_ratio", Text("0.9".into())),
            ("wahl_wire_mm", Number(12.0)),
            ("wahl_coil_mm", Number(90.0)),
            ("preload", Bool(true)),
            ("no_preload", Bool(true)),
            ("life_model", Text("morrow".into())),
            ("local", Text("elastic".into())),
            ("residue", Text("repeat".into())),
            ("hold", Text("zoh".into())),
            ("weighting", Text("wd".into())),
            ("segment", Number(30.0)),
            ("sample_rate_hz", Number(1000.0)),
            ("force_sample_rate", Bool(true)),
            ("strict", Bool(true)),
            ("life_target_blocks", Number(1e5)),
            ("life_target_km", Number(2e4)),
            ("route", Text("r.geojson".into())),
            ("route_outside", Text("segment".into())),
            ("model", Text("m.json".into())),
            ("qa", Text("exclude".into())),
            ("spectra", Bool(true)),
            ("del_cycles", Number(2e6)),
            ("del_slope", Number(5.0)),
        ])
        .unwrap();
        assert_eq!(AnalysisOverrides::from(&flags), o);
        assert_eq!(applied(&AnalysisOverrides::from(&flags)), applied(&o));
        assert_ne!(applied(&o), AnalysisConfig::default());
        for (args, values) in [
            (
                &["--stress-per-newton-mpa", "2.5", "--segment", "whole"][..],
                vec![
                    ("stress_per_newton_mpa", Number(2.5)),
                    ("segment", Text("whole".into())),
                ],
            ),
            (
                &["--segment", "markers", "--preload"],
                vec![
                    ("segment", Text("markers".into())),
                    ("no_preload", Bool(false)),
                ],
            ),
            (&[], vec![("strict", Bool(false))]),
        ] {
            let (f, o) = (cli(args).unwrap(), typed(values).unwrap());
            assert_eq!(AnalysisOverrides::from(&f), o, "{args:?}");
            assert_eq!(applied(&AnalysisOverrides::from(&f)), applied(&o));
        }
    }

    #[test]
    fn a_bad_value_gets_the_cli_message() {
        let bad = |key: &str| -> &'static str {
            match key {
                "damping_ns_per_m" | "stiffness_n_per_mm" => "14:x:2",
                "life_model" | "local" | "residue" | "hold" | "weighting" | "route_outside"
                | "qa" => "nonsense",
                "segment" => "long",
                _ => "abc",
            }
        };
        let mut checked = 0;
        for k in OVERRIDE_KEYS {
            let long = k.flag.split(' ').next().unwrap();
            let (args, value) = if k.switch {
                (vec![format!("{long}=yes")], Text("yes".into()))
            } else if k.key == "model" || k.key == "route" {
                continue; // any text is a path
            } else {
                (
                    vec![long.to_string(), bad(k.key).to_string()],
                    Text(bad(k.key).into()),
                )
            };
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let clap = cli(&args).unwrap_err();
            assert_eq!(typed(vec![(k.key, value)]).unwrap_err(), clap, "{}", k.key);
            checked += 1;
        }
        assert_eq!(checked, OVERRIDE_KEYS.len() - 2);
        // the rules between the flags
        for (args, values) in [
            (
                &[
                    "--stress-per-newton-mpa",
                    "1",
                    "--wahl-wire-mm",
                    "1",
                    "--wahl-coil-mm",
                    "2",
                ][..],
                vec![
                    ("stress_per_newton_mpa", Number(1.0)),
                    ("wahl_wire_mm", Number(1.0)),
                    ("wahl_coil_mm", Number(2.0)),
                ],
            ),
            (
                &["--wahl-wire-mm", "1"],
                vec![("wahl_wire_mm", Number(1.0))],
            ),
            (
                &["--wahl-coil-mm", "1"],
                vec![("wahl_coil_mm", Number(1.0))],
            ),
            (
                &["--force-sample-rate"],
                vec![("force_sample_rate", Bool(true))],
            ),
        ] {
            assert_eq!(
                typed(values).unwrap_err(),
                cli(args).unwrap_err(),
                "{args:?}"
            );
        }
        // an unknown keyword names itself and the valid ones
        let e = typed(vec![("stifness_n_per_mm", Number(14.0))]).unwrap_err();
        assert!(
            e.contains("`stifness_n_per_mm`") && e.contains("stiffness_n_per_mm"),
            "{e}"
        );
    }

    #[test]
    fn every_flag_has_its_key() {
        let cmd = Cli::command();
        let longs: Vec<&str> = cmd.get_arguments().filter_map(|a| a.get_long()).collect();
        let keys: Vec<String> = OVERRIDE_KEYS
            .iter()
            .map(|k| {
                k.flag
                    .split(' ')
                    .next()
                    .unwrap()
                    .trim_start_matches("--")
                    .to_string()
            })
            .collect();
        assert_eq!(longs, keys);
    }
}
