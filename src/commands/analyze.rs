//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::evaluate::evaluator::{Evaluator, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::read_segments_file;
use crate::sources::replay::{open_file, resolve_sample_rate_hz};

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
            let p = dir
                .map(|d| d.join(name))
                .unwrap_or_else(|| PathBuf::from(name));
            let f =
                std::fs::File::create(&p).with_context(|| format!("writing {}", p.display()))?;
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
    let mut opts = cfg.replay_options();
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
        for w in [sink.jsonl.as_mut(), sink.csv.as_mut()]
            .into_iter()
            .flatten()
        {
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
