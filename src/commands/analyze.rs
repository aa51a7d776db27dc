//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::config::Config;
use crate::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::{read_segments_file, SegmentSpec};
use crate::event::SourceEvent;
use crate::sources::replay::{
    open_file, reconcile_sample_rate_hz, resolve_sample_rate_hz, sample_rate_from_times, EventIter,
    SAMPLES_FOR_RATE,
};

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

Defaults: 60 s fixed segments (shorter than 5 s: not evaluated); sample rate measured from the
timestamps (accepted 100-10000 Hz); springs 14:32:2 N/mm; damper 1556.4 N·s/m (the paper prints
15564, a decimal slip); 350 kg; travel limit 200 mm; no life target (then no decision).")]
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
    /// Kept for the HTML report and the Parquet table only.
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
            held: (args.html || args.format == Format::Parquet).then(Vec::new),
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
            Format::Csv | Format::Parquet => {}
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
    if args.format == Format::Parquet && args.out.is_none() {
        bail!("--format parquet writes DIR/results.parquet: give --out DIR");
    }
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
        Format::Json | Format::Parquet => {}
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
        write("summary.json", report::summary_json(&summary))?;
        if args.format == Format::Parquet {
            write_parquet(dir, sink.held.as_deref().unwrap_or_default())?;
        }
        if let (true, Some(segments)) = (args.html, &sink.held) {
            let settings = toml::to_string(&cfg.analysis).unwrap_or_default();
            let variant = detail_variant(&summary, &cfg.analysis);
            let (inputs, detail) = second_pass(&args.inputs, &opts, &cfg.analysis, fs, variant)?;
            let html = report::html::render(&report::html::Report {
                segments,
                summary: &summary,
                cfg: &cfg.analysis,
                sample_rate_hz: fs,
                inputs: &inputs,
                detail: detail.as_ref(),
                settings_toml: &settings,
            });
            write("report.html", html)?;
        }
        eprintln!("reports written to {}", dir.display());
    }
    Ok(())
}

/// The variant the report details: the decision's choice, else the one closest to the paper's
/// nominal 20 N/mm with the first damper.
fn detail_variant(
    summary: &crate::evaluate::evaluator::DriveSummary,
    cfg: &crate::evaluate::analysis::AnalysisConfig,
) -> usize {
    summary
        .design
        .as_ref()
        .and_then(|d| d.chosen)
        .unwrap_or_else(|| {
            (0..cfg.stiffness_n_per_mm.len())
                .min_by(|&a, &b| {
                    (cfg.stiffness_n_per_mm[a] - 20.0)
                        .abs()
                        .total_cmp(&(cfg.stiffness_n_per_mm[b] - 20.0).abs())
                })
                .unwrap_or(0)
        })
}

/// The report's second pass over the inputs: file facts (samples, duration, SHA-256) and the
/// drive detail of one variant (rainflow matrix, running r.m.s.).
fn second_pass(
    inputs: &[PathBuf],
    opts: &crate::sources::replay::ReplayOptions,
    cfg: &crate::evaluate::analysis::AnalysisConfig,
    fs: f64,
    variant: usize,
) -> anyhow::Result<(
    Vec<report::html::InputInfo>,
    Option<crate::evaluate::detail::DriveDetail>,
)> {
    use sha2::Digest;
    let mut pass =
        crate::evaluate::detail::DetailPass::new(cfg, variant, fs).map_err(anyhow::Error::msg)?;
    let mut infos = Vec::new();
    for path in inputs {
        let mut hasher = sha2::Sha256::new();
        let mut f =
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        std::io::copy(&mut f, &mut hasher)
            .with_context(|| format!("reading {}", path.display()))?;
        let sha256: String = hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        let (mut n, mut t0, mut t1) = (0u64, f64::NAN, f64::NAN);
        open_file(path, opts)?.for_each_event(|ev| {
            if let crate::event::SourceEvent::Sample(s) = ev {
                let t = s.time_s();
                if n == 0 {
                    t0 = t;
                }
                t1 = t;
                n += 1;
                pass.push(s.az_mps2);
            }
        })?;
        infos.push(report::html::InputInfo {
            path: path.display().to_string(),
            samples: n,
            duration_s: if n > 0 { t1 - t0 + 1.0 / fs } else { 0.0 },
            sample_rate_hz: fs,
            sha256,
        });
    }
    Ok((infos, Some(pass.finish())))
}

/// `DIR/results.parquet`: the long table of `segments` (see [`report::table`]).
#[cfg(feature = "parquet")]
fn write_parquet(dir: &Path, segments: &[SegmentReport]) -> anyhow::Result<()> {
    let p = dir.join("results.parquet");
    let file = std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
    let batch = report::table::segments_batch(segments)?;
    report::table::write_parquet(std::io::BufWriter::new(file), &batch)
        .with_context(|| format!("writing {}", p.display()))
}

#[cfg(not(feature = "parquet"))]
fn write_parquet(_dir: &Path, _segments: &[SegmentReport]) -> anyhow::Result<()> {
    bail!("this springride was built without the `parquet` feature (--format parquet)")
}

/// One input analysed on its own, as `springride analyze INPUT` analyses it.
#[derive(Debug)]
pub struct Analysis {
    pub segments: Vec<SegmentReport>,
    pub summary: DriveSummary,
    /// The models' rate: the time stamps', or the given one where they agree.
    pub sample_rate_hz: f64,
    /// The MCAP's top-level metadata records (name, key → value), in file order.
    pub metadata: Vec<(String, std::collections::BTreeMap<String, String>)>,
}

/// Analyse one input read once front to back (a stream: the Python package's `analyze`), with
/// the results `springride analyze INPUT` gives for it. The rate is checked as `analyze`
/// checks it ([`resolve_sample_rate_hz`]): measured from the first
/// [`SAMPLES_FOR_RATE`] samples' times, which are held meanwhile (the CLI reads the file
/// twice; a stream cannot be). `force_sample_rate` is the CLI's `--force-sample-rate`.
pub fn analyze_events(
    cfg: &Config,
    specs: Option<Vec<SegmentSpec>>,
    label: &str,
    mut events: EventIter,
    force_sample_rate: bool,
) -> anyhow::Result<Analysis> {
    let given = cfg.replay_options().sample_rate_hz;
    let mut head = Vec::new();
    let mut times = Vec::with_capacity(SAMPLES_FOR_RATE);
    let mut head_error = None;
    while times.len() < SAMPLES_FOR_RATE {
        match events.next() {
            None => break,
            Some(Ok(ev)) => {
                if let SourceEvent::Sample(s) = &ev {
                    times.push(s.time_s());
                }
                head.push(ev);
            }
            Some(Err(e)) => {
                head_error = Some(e);
                break;
            }
        }
    }
    let path = events.path().to_path_buf();
    // The CLI's measuring pass stops at the same error: without a given rate that is the
    // error; with one, a warning, and its second pass meets the error again.
    let measured = match head_error.take() {
        Some(e) if given.is_none() => return Err(e.into()),
        Some(e) => {
            let text = e.to_string();
            head_error = Some(e);
            Err(crate::sources::replay::ReplayError::Read {
                path: path.clone(),
                message: text,
            })
        }
        None => sample_rate_from_times(&path, &times),
    };
    let fs = reconcile_sample_rate_hz(&path, measured, given, force_sample_rate)?;
    let model = load_model(&cfg.analysis)?;
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    let mut segments = Vec::new();
    segments.extend(eval.begin_input(label));
    for ev in &head {
        segments.extend(eval.push_event(ev));
    }
    if let Some(e) = head_error {
        return Err(e.into());
    }
    let bad = events.drain(|ev| segments.extend(eval.push_event(ev)))?;
    if let Some(msg) = bad.summary(&path) {
        tracing::warn!("{msg}");
    }
    let (last, summary) = eval.finish();
    segments.extend(last);
    let metadata = events
        .mcap_metadata()
        .iter()
        .map(|m| (m.name.clone(), m.metadata.clone()))
        .collect();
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
