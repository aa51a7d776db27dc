//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::evaluate::evaluator::{Evaluator, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::read_segments_file;
use crate::sources::replay::{estimate_sample_rate_hz, open_file};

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
    /// --html) here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also write a self-contained HTML report with SVG plots into --out (default `.`).
    #[arg(long)]
    pub html: bool,
    /// Fail on a damaged MCAP input (truncated, a chunk failing its CRC) instead of
    /// evaluating what can be read and flagging the segments `truncated` / `corrupt_chunk`.
    #[arg(long)]
    pub strict: bool,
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
    let cfg = load_config(args.config.as_deref(), &args.flags)?;
    let mut opts = cfg.replay_options();
    opts.strict = args.strict;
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
        Format::Json => {}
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
        write("summary.json", report::summary_json(&summary))?;
        write("segments.csv", report::segments_csv(&segments))?;
        if args.html {
            let settings = toml::to_string(&cfg.analysis).unwrap_or_default();
            let variant = detail_variant(&summary, &cfg.analysis);
            let (inputs, detail) = second_pass(&args.inputs, &opts, &cfg.analysis, fs, variant)?;
            let html = report::html::render(&report::html::Report {
                segments: &segments,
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
