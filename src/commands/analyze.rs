//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::commands::choice::choice;
use crate::config::{AnalysisConfig, Config, SegmentMode};
use crate::fatigue::StressMap;
use crate::iso2631::Weighting;
use crate::network::Model;
use crate::pipeline::{DriveSummary, Evaluator, SegmentReport};
use crate::record::RecordedEvent;
use crate::quarter_car::Hold;
use crate::rainflow::ResidueMode;
use crate::report;
use crate::segment::{read_segments_file, SegmentSpec};
use crate::source::replay::{
    estimate_sample_rate_hz, open_file, sample_rate_from_times, EventIter, ReplayError,
    ReplayOptions, SAMPLES_FOR_RATE,
};
use crate::source::SourceEvent;
use crate::strain_life::{LifeModel, LocalModel};

/// Output format of `analyze` on stdout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// A readable summary table.
    Table,
    /// One JSON object per segment (JSON Lines), then nothing else.
    Json,
    /// The paper's Table 2 as CSV.
    Csv,
    /// Nothing on stdout; `results.parquet` (the long table: one row per segment × variant,
    /// columns named as the JSON fields, flattened) into `--out`.
    Parquet,
}

/// Engineering options shared by `analyze` and `run`; each overrides `[analysis]` in the config.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct AnalysisFlags {
    /// Sprung (corner) mass, kg [paper: 350].
    #[arg(long, value_name = "KG")]
    pub mass_kg: Option<f64>,
    /// Damper coefficient, N·s/m [paper: 15564; 1556.4 is the likely intended value].
    #[arg(long, value_name = "NS_PER_M")]
    pub damping_ns_per_m: Option<f64>,
    /// Spring stiffness sweep: a list `14,16,20` or a range `14:32:2` (N/mm).
    #[arg(long, value_name = "LIST|FROM:TO:STEP", value_parser = parse_stiffness)]
    pub stiffness_n_per_mm: Option<StiffnessList>,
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
    /// Segments: `whole` (one per input), `markers`, or a length in seconds.
    #[arg(long, value_name = "whole|markers|SECONDS")]
    pub segment: Option<String>,
    /// Sample rate, Hz (needed for one-column CSV; otherwise measured from the timestamps).
    #[arg(long, value_name = "HZ")]
    pub sample_rate_hz: Option<f64>,
    /// Design target: fatigue life in blocks every road label must reach.
    #[arg(long, value_name = "BLOCKS")]
    pub life_target_blocks: Option<f64>,
    /// A trained network (`springride train`): adds predicted a_w per variant.
    #[arg(long, value_name = "MODEL.json")]
    pub model: Option<PathBuf>,
}

/// A parsed stiffness sweep.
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
        if n > 64 {
            return Err(format!("range {s:?} gives {n} variants; at most 64"));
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
        if let Some(v) = self.damping_ns_per_m {
            a.damping_ns_per_m = v;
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

/// Arguments of `springride analyze`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    springride analyze fixtures/residential.mcap fixtures/rural.mcap --segment whole --life-target-blocks 1e5\n  \
    springride analyze drive.mcap --segments segments.csv --format json > results.jsonl\n  \
    springride analyze accel.csv --sample-rate-hz 1000 --stiffness-n-per-mm 14:32:2 --out report --html")]
pub struct Args {
    /// Recorded files: springride MCAP, CSV (`time_s,accel_mps2` or one column), candump `-l` logs.
    /// Each file's segments are labelled with its file stem unless markers/segments say otherwise.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Config file (its `[analysis]` table; `[source.can]` decodes candump logs).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Segments file: CSV `start_s,end_s,label`, seconds from the start of each input.
    #[arg(long, value_name = "FILE")]
    pub segments: Option<PathBuf>,
    /// What to print on stdout.
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
    /// Write results.jsonl, table2.csv and segments.csv (and report.html with --html,
    /// results.parquet with --format parquet) here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also write a self-contained HTML report with SVG plots into --out (default `.`).
    #[arg(long)]
    pub html: bool,
    #[command(flatten)]
    pub flags: AnalysisFlags,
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
    cfg.model
        .as_ref()
        .map(|p| Model::load(p).with_context(|| format!("loading model {}", p.display())))
        .transpose()
}

/// The label of an input: its file stem.
pub fn input_label(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "input".into())
}

/// Run `springride analyze`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.format == Format::Parquet && args.out.is_none() {
        bail!("--format parquet writes DIR/results.parquet: give --out DIR");
    }
    let cfg = load_config(args.config.as_deref(), &args.flags)?;
    let opts = ReplayOptions::from_config(&cfg);
    // The models' rate: the configured one, else measured from each input's timestamps.
    let rate_of = |path: &Path| match opts.sample_rate_hz {
        Some(fs) => Ok(fs),
        None => estimate_sample_rate_hz(path, &opts),
    };
    let specs = match args
        .segments
        .as_ref()
        .or(cfg.analysis.segments_file.as_ref())
    {
        Some(p) => Some(read_segments_file(p)?),
        None => None,
    };
    let fs = rate_of(&args.inputs[0])?;
    let model = load_model(&cfg.analysis)?;
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    let progress = progress_bar(args.inputs.len());
    let mut segments: Vec<SegmentReport> = Vec::new();
    let emit = |seg: SegmentReport, segments: &mut Vec<SegmentReport>| {
        if args.format == Format::Json {
            println!("{}", report::segment_json(&seg));
        }
        segments.push(seg);
    };
    let mut total: u64 = 0;
    let started = std::time::Instant::now();
    for (i, path) in args.inputs.iter().enumerate() {
        if i > 0 {
            let file_fs = rate_of(path)?;
            if (file_fs - fs).abs() > 1e-6 * fs {
                bail!(
                    "{}: sample rate {file_fs} Hz differs from the first input's {fs} Hz; analyse them separately",
                    path.display()
                );
            }
        }
        if let Some(seg) = eval.begin_input(&input_label(path)) {
            emit(seg, &mut segments);
        }
        progress.set_message(format!("{}", path.display()));
        open_file(path, &opts)?.for_each_event(|ev| {
            if let Some(seg) = eval.push_event(ev) {
                emit(seg, &mut segments);
            }
            total += 1;
            if total % 65_536 == 0 {
                progress.set_message(format!("{} ({} events)", path.display(), total));
            }
        })?;
        progress.inc(1);
    }
    let (last, summary) = eval.finish();
    if let Some(seg) = last {
        emit(seg, &mut segments);
    }
    progress.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    tracing::info!(
        samples = summary.samples,
        seconds = secs,
        realtime_factor = summary.samples as f64 / fs / secs.max(1e-9),
        "analysis done"
    );
    match args.format {
        Format::Table => print!("{}", report::summary_table(&segments, &summary)),
        Format::Csv => print!("{}", report::table2_csv(&summary)),
        Format::Json | Format::Parquet => {}
    }
    if args.out.is_some() || args.html {
        let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("."));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating output directory {}", dir.display()))?;
        let write = |name: &str, text: String| -> anyhow::Result<()> {
            let p = dir.join(name);
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
        };
        let mut jsonl = Vec::new();
        report::write_jsonl(&mut jsonl, &segments)?;
        write("results.jsonl", String::from_utf8(jsonl)?)?;
        write("table2.csv", report::table2_csv(&summary))?;
        write("segments.csv", report::segments_csv(&segments))?;
        if args.format == Format::Parquet {
            let p = dir.join("results.parquet");
            let file = std::fs::File::create(&p)
                .with_context(|| format!("creating {}", p.display()))?;
            let batch = report::table::segments_batch(&segments)?;
            report::table::write_parquet(std::io::BufWriter::new(file), &batch)
                .with_context(|| format!("writing {}", p.display()))?;
        }
        if args.html {
            let settings = toml::to_string(&cfg.analysis).unwrap_or_default();
            write(
                "report.html",
                report::html::render(&segments, &summary, &settings),
            )?;
        }
        eprintln!("reports written to {}", dir.display());
    }
    Ok(())
}

/// One input analysed on its own, as `springride analyze INPUT` analyses it.
#[derive(Debug)]
pub struct Analysis {
    pub segments: Vec<SegmentReport>,
    pub summary: DriveSummary,
    /// The models' rate: configured, or measured from the first samples.
    pub sample_rate_hz: f64,
    /// The MCAP's top-level metadata records (name, key → value), in file order.
    pub metadata: Vec<(String, std::collections::BTreeMap<String, String>)>,
}

/// Analyse one input read once front to back (a stream: the Python package's `analyze`), with
/// the results `springride analyze` gives for it as its only input. Without a configured rate
/// the first events are kept while the rate is measured from their first 2048 samples, as
/// [`estimate_sample_rate_hz`] measures it from a file.
pub fn analyze_events(
    cfg: &Config,
    specs: Option<Vec<SegmentSpec>>,
    label: &str,
    mut events: EventIter,
) -> anyhow::Result<Analysis> {
    let opts = ReplayOptions::from_config(cfg);
    let mut head = Vec::new();
    let fs = match opts.sample_rate_hz {
        Some(fs) => fs,
        None => {
            let mut times = Vec::with_capacity(SAMPLES_FOR_RATE);
            while times.len() < SAMPLES_FOR_RATE {
                let Some(ev) = events.next() else { break };
                let ev = ev?;
                if let SourceEvent::Sample(s) = &ev {
                    times.push(s.time_s());
                }
                head.push(ev);
            }
            sample_rate_from_times(&times).ok_or_else(|| ReplayError::Read {
                path: events.path().to_path_buf(),
                message:
                    "too few timestamped samples to measure the sample rate (give --sample-rate-hz)"
                        .into(),
            })?
        }
    };
    let model = load_model(&cfg.analysis)?;
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    let mut segments = Vec::new();
    segments.extend(eval.begin_input(label));
    for ev in &head {
        segments.extend(eval.push_event(ev));
    }
    let mut metadata = Vec::new();
    match events {
        EventIter::Mcap { path, mut reader } => {
            let r = reader.for_each_event(|ev| {
                if let RecordedEvent::Source(ev) = ev {
                    segments.extend(eval.push_event(ev));
                }
            });
            r.map_err(|e| ReplayError::Read {
                path,
                message: e.to_string(),
            })?;
            metadata = reader
                .metadata()
                .iter()
                .map(|m| (m.name.clone(), m.metadata.clone()))
                .collect();
        }
        other => other.for_each_event(|ev| segments.extend(eval.push_event(ev)))?,
    }
    let (last, summary) = eval.finish();
    segments.extend(last);
    Ok(Analysis {
        segments,
        summary,
        sample_rate_hz: fs,
        metadata,
    })
}

fn progress_bar(files: usize) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(files as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed}] file {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb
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
