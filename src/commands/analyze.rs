//! `springride analyze`: the command line of an [`AnalysisRun`] (evaluate recordings per road
//! segment and stiffness variant, as fast as the machine allows, and write the reports), with
//! a progress bar on a terminal.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::bail;

use super::shared::{load_config, AnalysisFlags};
use crate::app::analysis::{default_jobs, AnalysisRun, Outputs, Progress, TextFormat};
use crate::app::settings::AnalysisOverrides;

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

/// Arguments of `springride analyze`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride analyze fixtures/residential.mcap fixtures/rural.mcap --segment whole --life-target-blocks 1e4
  springride analyze fixtures/residential.mcap --stiffness-n-per-mm 14:32:2 --damping-ns-per-m 1000,1556.4,3000
  springride analyze fixtures/residential.mcap --damping-ns-per-m 15564
  springride analyze drive.mcap --segments segments.csv --format json > results.jsonl
  springride analyze accel.csv --sample-rate-hz 1000 --out report --html
  springride analyze drives/*.mcap --jobs 2 --format csv --out fleet

Defaults: 60 s fixed segments (shorter than 5 s: not evaluated); sample rate measured from the
timestamps (accepted 100-10000 Hz); springs 14:32:2 N/mm; damper 1556.4 N·s/m (the paper prints
15564, a decimal slip); 350 kg; travel limit 200 mm; no life target (then no decision).
Several inputs run in parallel on all cores (--jobs), with output identical to --jobs 1.")]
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
    /// Write results.jsonl, summary.json, table2.csv and segments.csv (and report.html with
    /// --html, results.parquet with --format parquet) here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also write a self-contained HTML report with SVG plots into --out (default `.`).
    #[arg(long)]
    pub html: bool,
    /// Inputs evaluated in parallel [default: the available cores]; `--jobs 1` evaluates them
    /// one after another. The output (order and every byte) does not depend on it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub jobs: Option<u32>,
    #[command(flatten)]
    pub flags: AnalysisFlags,
}

/// Run `springride analyze`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.format == Format::Parquet && args.out.is_none() {
        bail!("--format parquet writes DIR/results.parquet: give --out DIR");
    }
    let config = load_config(args.config.as_deref(), &args.flags)?;
    let dir = (args.out.is_some() || args.html)
        .then(|| args.out.clone().unwrap_or_else(|| PathBuf::from(".")));
    let run = AnalysisRun {
        replay: AnalysisOverrides::from(&args.flags).replay_options(&config),
        config,
        force_sample_rate: args.flags.force_sample_rate,
        segments: args.segments,
        outputs: Outputs {
            text: match args.format {
                Format::Table => TextFormat::Table,
                Format::Json => TextFormat::Json,
                Format::Csv => TextFormat::Csv,
                Format::Parquet => TextFormat::Nothing,
            },
            dir: dir.clone(),
            html: args.html,
            parquet: args.format == Format::Parquet,
        },
        jobs: args.jobs.map_or_else(default_jobs, |j| j as usize),
        inputs: args.inputs,
    };
    let bar = Bar(progress_bar(run.inputs.len()));
    let mut stdout = std::io::BufWriter::new(std::io::stdout());
    run.run(&mut stdout, &bar)?;
    if let Some(dir) = &dir {
        eprintln!("reports written to {}", dir.display());
    }
    Ok(())
}

/// The progress bar on a terminal's stderr (hidden otherwise); warnings are logged above it.
struct Bar(indicatif::ProgressBar);

impl Progress for Bar {
    fn input(&self, path: &Path) {
        self.0.set_message(format!("{}", path.display()));
    }
    fn events(&self, path: &Path, events: u64) {
        self.0
            .set_message(format!("{} ({} events)", path.display(), events));
    }
    fn input_done(&self) {
        self.0.inc(1);
    }
    fn warn(&self, msg: &str) {
        self.0.suspend(|| tracing::warn!("{msg}"));
    }
    fn finished(&self) {
        self.0.finish_and_clear();
    }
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
