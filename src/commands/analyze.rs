//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::commands::choice::choice;
use crate::config::{AnalysisConfig, Config, SegmentMode};
use crate::fatigue::StressMap;
use crate::iso2631::Weighting;
use crate::network::Model;
use crate::pipeline::{Evaluator, SegmentReport};
use crate::quarter_car::Hold;
use crate::rainflow::ResidueMode;
use crate::report;
use crate::segment::read_segments_file;
use crate::source::replay::{open_file, resolve_sample_rate_hz, ReplayOptions};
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
    /// Sample rate, Hz (needed for one-column CSV; otherwise measured from the timestamps, and
    /// a given rate more than 1 % off the time stamps' is an error).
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
    /// Write results.jsonl, table2.csv and segments.csv (and report.html with --html) here.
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
    cfg.model.as_deref().map(load_model_file).transpose()
}

/// Load a model file; warns when it predates the stored training range.
pub fn load_model_file(p: &Path) -> anyhow::Result<Model> {
    let m = Model::load(p).with_context(|| format!("loading model {}", p.display()))?;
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

/// The label of an input: its file stem.
pub fn input_label(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "input".into())
}

/// Where the per-segment results go as each segment ends (nothing is held, except for the
/// HTML report, which plots every segment).
struct Sink {
    format: Format,
    stdout: std::io::BufWriter<std::io::Stdout>,
    jsonl: Option<std::io::BufWriter<std::fs::File>>,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    /// Kept for the HTML report only.
    held: Option<Vec<SegmentReport>>,
    text: String,
}

impl Sink {
    fn new(args: &Args, dir: Option<&Path>) -> anyhow::Result<Sink> {
        let create = |name: &str| -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
            let p = dir.map(|d| d.join(name)).unwrap_or_else(|| PathBuf::from(name));
            let f = std::fs::File::create(&p).with_context(|| format!("writing {}", p.display()))?;
            Ok(std::io::BufWriter::new(f))
        };
        let (jsonl, csv) = match dir {
            Some(_) => {
                let mut csv = create("segments.csv")?;
                csv.write_all(report::SEGMENTS_CSV_HEADER.as_bytes())?;
                (Some(create("results.jsonl")?), Some(csv))
            }
            None => (None, None),
        };
        Ok(Sink {
            format: args.format,
            stdout: std::io::BufWriter::new(std::io::stdout()),
            jsonl,
            csv,
            held: args.html.then(Vec::new),
            text: String::new(),
        })
    }

    fn emit(&mut self, seg: SegmentReport) -> anyhow::Result<()> {
        let json = (self.format == Format::Json || self.jsonl.is_some())
            .then(|| report::segment_json(&seg));
        match self.format {
            Format::Json => writeln!(self.stdout, "{}", json.as_deref().unwrap_or_default())?,
            Format::Table => {
                self.text.clear();
                report::push_segment_table(&mut self.text, &seg);
                self.stdout.write_all(self.text.as_bytes())?;
            }
            Format::Csv => {}
        }
        if let (Some(w), Some(j)) = (self.jsonl.as_mut(), json.as_deref()) {
            writeln!(w, "{j}")?;
        }
        if let Some(w) = self.csv.as_mut() {
            self.text.clear();
            report::push_segment_csv_rows(&mut self.text, &seg);
            w.write_all(self.text.as_bytes())?;
        }
        if let Some(held) = self.held.as_mut() {
            held.push(seg);
        }
        Ok(())
    }
}

/// Run `springride analyze`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = load_config(args.config.as_deref(), &args.flags)?;
    let mut opts = ReplayOptions::from_config(&cfg);
    opts.strict = args.flags.strict;
    let given_rate = opts.sample_rate_hz;
    let force = args.flags.force_sample_rate;
    // The models' rate: the file's time stamps', or the given one if they agree.
    let rate_of = |path: &Path| resolve_sample_rate_hz(path, &opts, given_rate, force);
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
    let dir = (args.out.is_some() || args.html)
        .then(|| args.out.clone().unwrap_or_else(|| PathBuf::from(".")));
    if let Some(dir) = &dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating output directory {}", dir.display()))?;
    }
    let mut sink = Sink::new(&args, dir.as_deref())?;
    let progress = progress_bar(args.inputs.len());
    let mut total: u64 = 0;
    let mut failed: Option<anyhow::Error> = None;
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
            sink.emit(seg)?;
        }
        progress.set_message(format!("{}", path.display()));
        let bad = open_file(path, &opts)?.for_each_event(|ev| {
            if let Some(seg) = eval.push_event(ev) {
                if failed.is_none() {
                    if let Err(e) = sink.emit(seg) {
                        failed = Some(e);
                    }
                }
            }
            total += 1;
            if total % 65_536 == 0 {
                progress.set_message(format!("{} ({} events)", path.display(), total));
            }
        })?;
        if let Some(e) = failed.take() {
            return Err(e);
        }
        if let Some(msg) = bad.summary(path) {
            progress.suspend(|| tracing::warn!("{msg}"));
        }
        progress.inc(1);
    }
    let (last, summary) = eval.finish();
    if let Some(seg) = last {
        sink.emit(seg)?;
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
        Format::Table => sink
            .stdout
            .write_all(report::summary_tail(&summary).as_bytes())?,
        Format::Csv => sink
            .stdout
            .write_all(report::table2_csv(&summary).as_bytes())?,
        Format::Json => {}
    }
    sink.stdout.flush()?;
    if let Some(dir) = &dir {
        for w in [sink.jsonl.as_mut(), sink.csv.as_mut()].into_iter().flatten() {
            w.flush()
                .with_context(|| format!("writing into {}", dir.display()))?;
        }
        let write = |name: &str, text: String| -> anyhow::Result<()> {
            let p = dir.join(name);
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
        };
        write("table2.csv", report::table2_csv(&summary))?;
        if let Some(segments) = &sink.held {
            let settings = toml::to_string(&cfg.analysis).unwrap_or_default();
            write(
                "report.html",
                report::html::render(segments, &summary, &settings),
            )?;
        }
        eprintln!("reports written to {}", dir.display());
    }
    Ok(())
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
