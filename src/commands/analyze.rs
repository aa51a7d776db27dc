//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::config::Config;
use crate::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::{read_segments_file, SegmentSpec};
use crate::event::SourceEvent;
use crate::recording::RecordedEvent;
use crate::sources::replay::{
    estimate_sample_rate_hz, open_file, sample_rate_from_times, EventIter, ReplayError,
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
    let opts = cfg.replay_options();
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
        #[cfg(not(feature = "parquet"))]
        if args.format == Format::Parquet {
            bail!("this springride was built without the `parquet` feature");
        }
        #[cfg(feature = "parquet")]
        if args.format == Format::Parquet {
            let p = dir.join("results.parquet");
            let file =
                std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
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
/// the first events are kept while the rate is measured from their first samples, as
/// [`estimate_sample_rate_hz`] measures it from a file.
pub fn analyze_events(
    cfg: &Config,
    specs: Option<Vec<SegmentSpec>>,
    label: &str,
    mut events: EventIter,
) -> anyhow::Result<Analysis> {
    let opts = cfg.replay_options();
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
