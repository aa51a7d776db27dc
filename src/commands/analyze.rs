//! `springride analyze`: evaluate recordings per road segment and stiffness variant, as fast as
//! the machine allows, and write the reports.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Condvar, Mutex};

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::config::Config;
use crate::evaluate::analysis::AnalysisConfig;
use crate::evaluate::evaluator::{DriveSummary, Evaluator, InputTail, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::segment::{read_segments_file, SegmentSpec};
use crate::event::SourceEvent;
use crate::network::Model;
use crate::sources::replay::{
    open_file, reconcile_sample_rate_hz, resolve_sample_rate_hz, sample_rate_from_times, EventIter,
    ReplayError, ReplayOptions, SAMPLES_FOR_RATE,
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
                csv.write_all(report::segments_csv_header().as_bytes())?;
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
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs.clone(), model.clone())?;
    let dir = (args.out.is_some() || args.html)
        .then(|| args.out.clone().unwrap_or_else(|| PathBuf::from(".")));
    if let Some(dir) = &dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating output directory {}", dir.display()))?;
    }
    let mut sink = Sink::new(&args, dir.as_deref())?;
    let progress = progress_bar(args.inputs.len());
    let started = std::time::Instant::now();
    let jobs = args.jobs.map_or_else(default_jobs, |j| j as usize);
    let run = Run {
        inputs: &args.inputs,
        opts: &opts,
        cfg: &cfg.analysis,
        fs,
        rate_of: &rate_of,
        progress: &progress,
    };
    if jobs > 1 && args.inputs.len() > 1 {
        run.parallel(jobs, &specs, &model, args.html, &mut eval, &mut sink)?;
    } else {
        // One input and a second core: reading and decoding on their own thread.
        run.sequential(&mut eval, &mut sink, jobs > 1)?;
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

/// `--jobs` default: the cores this process may use.
fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// What every input's evaluation shares.
struct Run<'a> {
    inputs: &'a [PathBuf],
    opts: &'a ReplayOptions,
    cfg: &'a AnalysisConfig,
    /// The first input's sample rate (the models').
    fs: f64,
    rate_of: &'a (dyn Fn(&Path) -> Result<f64, ReplayError> + Sync),
    progress: &'a indicatif::ProgressBar,
}

/// One input evaluated alone ([`Evaluator::for_one_input`]), in the order the sequential run
/// produces and checks things.
struct Outcome {
    /// The sample-rate check (before the previous input's last segment is emitted).
    rate: anyhow::Result<()>,
    /// The segments closed while reading.
    reports: Vec<SegmentReport>,
    /// The segment open at the end (emitted when the next input passes its rate check).
    last: Option<SegmentReport>,
    /// The rest, or the reading error after `reports`.
    read: anyhow::Result<(InputTail, Option<String>)>,
}

impl Run<'_> {
    /// The sample rate of input `i > 0` agrees with the first input's.
    fn check_rate(&self, i: usize) -> anyhow::Result<()> {
        let path = &self.inputs[i];
        if i > 0 {
            let file_fs = (self.rate_of)(path)?;
            if (file_fs - self.fs).abs() > 1e-6 * self.fs {
                bail!(
                    "{}: sample rate {file_fs} Hz differs from the first input's {} Hz; analyse them separately",
                    path.display(),
                    self.fs
                );
            }
        }
        Ok(())
    }

    /// `--jobs 1` (or one input): the inputs one after another through the run's evaluator,
    /// each segment emitted as it closes; `pipelined`: each input read and decoded on a
    /// thread of its own ([`Run::read_pipelined`]).
    fn sequential(
        &self,
        eval: &mut Evaluator,
        sink: &mut Sink,
        pipelined: bool,
    ) -> anyhow::Result<()> {
        let mut total: u64 = 0;
        let mut failed: Option<anyhow::Error> = None;
        for (i, path) in self.inputs.iter().enumerate() {
            self.check_rate(i)?;
            if let Some(seg) = eval.begin_input(&input_label(path)) {
                sink.emit(seg)?;
            }
            self.progress.set_message(format!("{}", path.display()));
            let each = |ev: &SourceEvent| {
                if let Some(seg) = eval.push_event(ev) {
                    if failed.is_none() {
                        if let Err(e) = sink.emit(seg) {
                            failed = Some(e);
                        }
                    }
                }
                total += 1;
                if total % 65_536 == 0 {
                    self.progress
                        .set_message(format!("{} ({} events)", path.display(), total));
                }
            };
            let bad = if pipelined {
                self.read_pipelined(path, each)?
            } else {
                open_file(path, self.opts)?.for_each_event(each)?
            };
            if let Some(e) = failed.take() {
                return Err(e);
            }
            if let Some(msg) = bad.summary(path) {
                self.progress.suspend(|| tracing::warn!("{msg}"));
            }
            self.progress.inc(1);
        }
        Ok(())
    }

    /// The events of `path`, in order, to `f` — as `open_file(path)?.for_each_event(f)` —
    /// read and decoded on a second thread, handed over in batches.
    fn read_pipelined(
        &self,
        path: &Path,
        mut f: impl FnMut(&SourceEvent),
    ) -> Result<crate::sources::replay::BadRows, ReplayError> {
        const BATCH: usize = 4096;
        std::thread::scope(|scope| {
            let (full_tx, full_rx) = mpsc::sync_channel::<Vec<SourceEvent>>(4);
            let (empty_tx, empty_rx) = mpsc::channel::<Vec<SourceEvent>>();
            let reader = scope.spawn(move || {
                let mut batch = Vec::with_capacity(BATCH);
                let bad = open_file(path, self.opts)?.for_each_event(|ev| {
                    batch.push(ev.clone());
                    if batch.len() == BATCH {
                        let next = empty_rx
                            .try_recv()
                            .unwrap_or_else(|_| Vec::with_capacity(BATCH));
                        // The receiver lives until this thread ends.
                        let _ = full_tx.send(std::mem::replace(&mut batch, next));
                    }
                });
                if !batch.is_empty() {
                    let _ = full_tx.send(batch);
                }
                bad
            });
            for mut batch in full_rx {
                batch.iter().for_each(&mut f);
                batch.clear();
                let _ = empty_tx.send(batch);
            }
            reader
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
    }

    /// Input `i` alone (a worker of [`Run::parallel`]); `stop` cuts the work short.
    #[allow(clippy::too_many_arguments)]
    fn evaluate_one(
        &self,
        i: usize,
        specs: &Option<Vec<SegmentSpec>>,
        model: &Option<Model>,
        keep_plots: bool,
        events: &AtomicU64,
        stop: &AtomicBool,
        tapes: &Mutex<Vec<Vec<f64>>>,
    ) -> Outcome {
        let path = &self.inputs[i];
        let mut reports = Vec::new();
        let mut last = None;
        let rate = self.check_rate(i);
        if rate.is_err() {
            return Outcome {
                rate,
                reports,
                last,
                read: Ok(Default::default()),
            };
        }
        let mut read = || -> anyhow::Result<(InputTail, Option<String>)> {
            let mut eval =
                Evaluator::for_one_input(self.cfg, self.fs, specs.clone(), model.clone())?;
            let tape = tapes.lock().unwrap_or_else(|e| e.into_inner()).pop();
            if let Some(tape) = tape {
                eval.reuse_drive_tape(tape);
            }
            eval.begin_input(&input_label(path));
            let mut keep = |mut seg: SegmentReport| {
                if !keep_plots {
                    seg.plots = Default::default();
                }
                seg
            };
            let mut n: u64 = 0;
            let bad = open_file(path, self.opts)?.for_each_event(|ev| {
                n += 1;
                if n % 65_536 == 0 {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let total = events.fetch_add(65_536, Ordering::Relaxed) + 65_536;
                    self.progress
                        .set_message(format!("{} ({} events)", path.display(), total));
                }
                if let Some(seg) = eval.push_event(ev) {
                    reports.push(keep(seg));
                }
            })?;
            let (closed, tail) = eval.finish_input();
            last = closed.map(&mut keep);
            Ok((tail, bad.summary(path)))
        };
        let read = read();
        Outcome {
            rate,
            reports,
            last,
            read,
        }
    }

    /// `--jobs N`: the inputs evaluated alone on `jobs` threads, merged in input order into
    /// the run's evaluator ([`Evaluator::absorb_input`]: segment numbers, labels, pending input
    /// damage and the whole-drive chain, the state that crosses inputs), so every output byte
    /// is that of [`Run::sequential`]. An input's segments are emitted when it and all before
    /// it are done. At most `2 × jobs` inputs are in flight or waiting to be merged, each
    /// holding its drive-chain samples (8 bytes a sample): with `jobs + 1`, inputs of equal
    /// length finishing together left a worker idle while the first was merged.
    fn parallel(
        &self,
        jobs: usize,
        specs: &Option<Vec<SegmentSpec>>,
        model: &Option<Model>,
        keep_plots: bool,
        eval: &mut Evaluator,
        sink: &mut Sink,
    ) -> anyhow::Result<()> {
        let n = self.inputs.len();
        let window = 2 * jobs;
        // (next input to start, inputs merged)
        let gate = (Mutex::new((0usize, 0usize)), Condvar::new());
        let stop = AtomicBool::new(false);
        let events = AtomicU64::new(0);
        // Drive-chain buffers of merged inputs, for the next ones.
        let tapes = Mutex::new(Vec::new());
        let (tx, rx) = mpsc::channel::<(usize, Outcome)>();
        std::thread::scope(|scope| {
            for _ in 0..jobs.min(n) {
                let tx = tx.clone();
                let (gate, stop, events, tapes) = (&gate, &stop, &events, &tapes);
                scope.spawn(move || loop {
                    let i = {
                        let mut g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
                        while !stop.load(Ordering::Relaxed) && g.0 < n && g.0 >= g.1 + window {
                            g = gate.1.wait(g).unwrap_or_else(|e| e.into_inner());
                        }
                        if stop.load(Ordering::Relaxed) || g.0 >= n {
                            return;
                        }
                        g.0 += 1;
                        g.0 - 1
                    };
                    let out = self.evaluate_one(i, specs, model, keep_plots, events, stop, tapes);
                    if tx.send((i, out)).is_err() {
                        return;
                    }
                });
            }
            drop(tx);
            let merged = self.merge(n, &rx, &gate, &tapes, eval, sink);
            {
                // Under the lock, so that no worker misses the wake-up between its check and
                // its wait.
                let _g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
                stop.store(true, Ordering::Relaxed);
            }
            gate.1.notify_all();
            merged
        })
    }

    /// The workers' outcomes in input order into `eval` and `sink`.
    fn merge(
        &self,
        n: usize,
        rx: &mpsc::Receiver<(usize, Outcome)>,
        gate: &(Mutex<(usize, usize)>, Condvar),
        tapes: &Mutex<Vec<Vec<f64>>>,
        eval: &mut Evaluator,
        sink: &mut Sink,
    ) -> anyhow::Result<()> {
        let mut waiting = std::collections::BTreeMap::new();
        let mut held_last: Option<SegmentReport> = None;
        let mut next = 0;
        while next < n {
            let Some(out) = waiting.remove(&next) else {
                let (i, out) = rx.recv().context("an analysis thread stopped")?;
                waiting.insert(i, out);
                continue;
            };
            let Outcome {
                rate,
                mut reports,
                last,
                read,
            } = out;
            rate?;
            if let Some(seg) = held_last.take() {
                sink.emit(seg)?;
            }
            let (tail, msg, failed) = match read {
                Ok((tail, msg)) => (Some(tail), msg, None),
                Err(e) => (None, None, Some(e)),
            };
            let closed = reports.len();
            reports.extend(last);
            if let Some(tape) = eval.absorb_input(&mut reports, tail) {
                tapes.lock().unwrap_or_else(|e| e.into_inner()).push(tape);
            }
            let mut reports = reports.into_iter();
            for seg in reports.by_ref().take(closed) {
                sink.emit(seg)?;
            }
            if let Some(e) = failed {
                return Err(e);
            }
            held_last = reports.next();
            if let Some(msg) = msg {
                self.progress.suspend(|| tracing::warn!("{msg}"));
            }
            self.progress.inc(1);
            next += 1;
            let mut g = gate.0.lock().unwrap_or_else(|e| e.into_inner());
            g.1 = next;
            gate.1.notify_all();
        }
        if let Some(seg) = held_last {
            sink.emit(seg)?;
        }
        Ok(())
    }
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
    // error; with one, a warning (as `reconcile_sample_rate_hz` gives), and its second pass
    // meets the error again.
    let fs = match (head_error.as_ref(), given) {
        (Some(_), None) => return Err(head_error.take().expect("matched Some").into()),
        (Some(e), Some(given)) => {
            tracing::warn!("{e}; evaluating at the given {given} Hz");
            given
        }
        (None, _) => reconcile_sample_rate_hz(
            &path,
            sample_rate_from_times(&path, &times),
            given,
            force_sample_rate,
        )?,
    };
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
