//! An analysis run over recorded files ([`AnalysisRun`]: the inputs, the validated config,
//! the scheduling over `jobs` threads, the sinks, the HTML report's second pass and the Parquet
//! table; `springride analyze` is its command line), and one input analysed from a stream
//! ([`analyze_events`], the Python package's `analyze`).

mod schedule;
mod sink;

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use self::schedule::Run;
use self::sink::{write_parquet, Sink};
use super::settings::load_model;
use crate::config::Config;
use crate::evaluate::analysis::AnalysisConfig;
use crate::evaluate::evaluator::{DriveSummary, Evaluator, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::{read_segments_file, SegmentSpec};
use crate::event::SourceEvent;
use crate::sources::replay::{open_file, EventIter, MeasuredInput, ReplayOptions, Replayed};

/// What a run writes to its text output as the segments end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextFormat {
    /// A readable table per segment, then the drive summary.
    Table,
    /// One JSON object per segment (JSON Lines), then nothing else.
    Json,
    /// Nothing per segment, then the paper's Table 2 as CSV.
    Csv,
    /// Nothing.
    Nothing,
}

/// Where the results go besides the text output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outputs {
    pub text: TextFormat,
    /// results.jsonl, summary.json, table2.csv and segments.csv go here (created if missing).
    pub dir: Option<PathBuf>,
    /// Also `report.html` (self-contained, SVG plots) into `dir`, after a second pass over the
    /// inputs (their SHA-256 and one variant's drive detail).
    pub html: bool,
    /// Also `results.parquet` (the long table, one row per segment × variant) into `dir`.
    pub parquet: bool,
}

/// What a run reports as it goes (the CLI shows a progress bar); every method has a default.
pub trait Progress: Sync {
    /// Input `path` starts (the sequential run).
    fn input(&self, _path: &Path) {}
    /// Every 65,536 events: `events` read so far (of the input, or of all inputs when they run
    /// in parallel) while reading `path`.
    fn events(&self, _path: &Path, _events: u64) {}
    /// One more input is done (evaluated and merged, in input order).
    fn input_done(&self) {}
    /// An input's warning (its skipped bad rows); logged.
    fn warn(&self, msg: &str) {
        tracing::warn!("{msg}");
    }
    /// The evaluation is done; the summary and the reports are written next.
    fn finished(&self) {}
}

/// A run that reports nothing but its warnings (logged).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// `--jobs` default: the cores this process may use.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The label of an input: its file stem.
pub fn input_label(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "input".into())
}

/// An analysis of recorded files, evaluated per road segment and variant, as fast as the
/// machine allows; the results are those of one input after another whatever `jobs` is.
#[derive(Debug, Clone)]
pub struct AnalysisRun {
    /// Recorded files (springride MCAP, CSV, candump logs), in order; at least one. Each file's
    /// segments are labelled with its file stem unless markers or segments say otherwise.
    pub inputs: Vec<PathBuf>,
    /// The validated config: its `[analysis]`, and `[source.*]` for reading the files.
    pub config: Config,
    /// How the files are read (`Config::replay_options`, with `strict`).
    pub replay: ReplayOptions,
    /// Evaluate at the given sample rate even where the time stamps disagree (a warning).
    pub force_sample_rate: bool,
    /// A segments file (CSV `start_s,end_s,label`), else the config's `segments_file`.
    pub segments: Option<PathBuf>,
    pub outputs: Outputs,
    /// Inputs evaluated in parallel ([`default_jobs`]: the cores); 1: one after another.
    pub jobs: usize,
}

impl AnalysisRun {
    /// Evaluate the inputs, writing each segment's results to `out` and the output directory
    /// as it ends, then the summary and the reports; returns the drive summary.
    pub fn run(
        &self,
        out: &mut dyn Write,
        progress: &dyn Progress,
    ) -> anyhow::Result<DriveSummary> {
        let cfg = &self.config;
        let opts = &self.replay;
        let outputs = &self.outputs;
        let Some(first) = self.inputs.first() else {
            anyhow::bail!("no input to analyse");
        };
        if (outputs.parquet || outputs.html) && outputs.dir.is_none() {
            anyhow::bail!("results.parquet and report.html need an output directory");
        }
        let given_rate = opts.sample_rate_hz;
        let force = self.force_sample_rate;
        // The models' rate: the file's time stamps', or the given one if they agree; the file
        // stays open for its evaluation, which starts with the samples measured.
        let open_of = |path: &Path| MeasuredInput::open(path, opts, given_rate, force);
        let specs = match self
            .segments
            .as_ref()
            .or(cfg.analysis.segments_file.as_ref())
        {
            Some(p) => Some(read_segments_file(p)?),
            None => None,
        };
        let (fs, first_input) = open_of(first)?;
        let model = load_model(&cfg.analysis)?;
        let mut eval = Evaluator::new(&cfg.analysis, fs, specs.clone(), model.clone())?;
        let dir = outputs.dir.as_deref();
        if let Some(dir) = dir {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating output directory {}", dir.display()))?;
        }
        let mut sink = Sink::new(outputs, dir, out)?;
        if let (Some(dir), true) = (dir, cfg.analysis.spectra.enabled) {
            sink = sink.with_spectra(dir, 1.0 / fs)?;
        }
        let started = std::time::Instant::now();
        let jobs = self.jobs.max(1);
        let run = Run {
            inputs: &self.inputs,
            cfg: &cfg.analysis,
            fs,
            open_of: &open_of,
            first: std::sync::Mutex::new(Some(first_input)),
            progress,
        };
        if jobs > 1 && self.inputs.len() > 1 {
            run.parallel(jobs, &specs, &model, outputs.html, &mut eval, &mut sink)?;
        } else {
            // One input and a second core: reading and decoding on their own thread.
            run.sequential(&mut eval, &mut sink, jobs > 1)?;
        }
        let (last, summary) = eval.finish();
        if let Some(seg) = last {
            sink.emit(seg)?;
        }
        sink.finish_spectra(&summary)?;
        progress.finished();
        let secs = started.elapsed().as_secs_f64();
        tracing::info!(
            samples = summary.samples,
            seconds = secs,
            realtime_factor = summary.samples as f64 / fs / secs.max(1e-9),
            "analysis done"
        );
        match outputs.text {
            TextFormat::Table => sink
                .out
                .write_all(report::summary_tail(&summary).as_bytes())?,
            TextFormat::Csv => sink
                .out
                .write_all(report::table2_csv(&summary).as_bytes())?,
            TextFormat::Json | TextFormat::Nothing => {}
        }
        sink.out.flush()?;
        if let Some(dir) = dir {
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
            if outputs.parquet {
                write_parquet(dir, sink.held.as_deref().unwrap_or_default())?;
            }
            if let (true, Some(segments)) = (outputs.html, &sink.held) {
                let settings = toml::to_string(&cfg.analysis).unwrap_or_default();
                let variant = detail_variant(&summary, &cfg.analysis);
                let (inputs, detail) = second_pass(&self.inputs, opts, &cfg.analysis, fs, variant)?;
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
        }
        Ok(summary)
    }
}

/// The variant the report details: the decision's choice, else the one closest to the paper's
/// nominal 20 N/mm with the first damper.
fn detail_variant(summary: &DriveSummary, cfg: &AnalysisConfig) -> usize {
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
    opts: &ReplayOptions,
    cfg: &AnalysisConfig,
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
            if let SourceEvent::Sample(s) = ev {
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
/// checks it ([`MeasuredInput::measure`]): measured from the first
/// [`crate::sources::replay::SAMPLES_FOR_RATE`] samples' times, which are held meanwhile, as the CLI holds them.
/// `force_sample_rate` is the CLI's `--force-sample-rate`.
pub fn analyze_events(
    cfg: &Config,
    specs: Option<Vec<SegmentSpec>>,
    label: &str,
    events: EventIter,
    force_sample_rate: bool,
) -> anyhow::Result<Analysis> {
    let given = cfg.replay_options().sample_rate_hz;
    let path = events.path().to_path_buf();
    let (fs, mut input) = MeasuredInput::measure(events, given, force_sample_rate)?;
    let model = load_model(&cfg.analysis)?;
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    let mut segments = Vec::new();
    segments.extend(eval.begin_input(label));
    let bad = input.drain_runs(|item| match item {
        Replayed::Event(ev) => segments.extend(eval.push_event(ev)),
        Replayed::Samples(run) => eval.push_samples(run, |seg| segments.push(seg)),
    })?;
    if let Some(msg) = bad.summary(&path) {
        tracing::warn!("{msg}");
    }
    let (last, summary) = eval.finish();
    segments.extend(last);
    let metadata = input
        .events()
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
