//! `springride run`: the daemon. Source → bounded queue → (recorder, segmenter → evaluators →
//! results). With no config it runs the embedded default: the synthetic residential road at
//! real-time pace, recorded into `./recordings`.
//!
//! systemd integration (`Type=notify`): `READY=1` once the source reports its input open,
//! `WATCHDOG=1` pings only while samples flow, `STOPPING=1` on SIGTERM/SIGINT, after which the
//! open segment is evaluated and the MCAP file finalised with its summary and indexes.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use sd_notify::NotifyState;
use tokio::sync::mpsc;

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::clock::{Clock, SystemClock};
use crate::config::{Config, SourceKind};
use crate::evaluate::evaluator::Evaluator;
use crate::evaluate::report;
use crate::event::{DiagnosticKind, SourceEvent};
use crate::recording::TaskOptions;
use crate::recording::{RecorderHandle, RecorderTask};
use crate::sources::replay::{estimate_sample_rate_hz, ReplayOptions};
use crate::sources::{self, Shutdown, SourceContext};

/// Arguments of `springride run`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    springride run                                   # synthetic road, real time, ./recordings\n  \
    springride run --config /etc/springride/serial.toml\n  \
    springride run --config config/replay.toml --duration 60 --output-dir /tmp/rec")]
pub struct Args {
    /// Config file (TOML; see config/*.toml). Without it: the embedded synthetic default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Recording directory (overrides `recorder.output_dir`).
    #[arg(long, value_name = "DIR")]
    pub output_dir: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT or the source ends).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    #[command(flatten)]
    pub flags: AnalysisFlags,
}

/// Run `springride run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = load_config(args.config.as_deref(), &args.flags)?;
    if let Some(dir) = &args.output_dir {
        cfg.recorder.output_dir = dir.clone();
    }
    // One name for the vehicle: `[vehicle] name` names the recording files.
    cfg.recorder.vehicle = cfg.vehicle.name.clone();
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be > 0 s, got {d}"
        );
    }
    let config_text = match &args.config {
        Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
        None => String::from("# embedded default (no --config)\n"),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(daemon(cfg, config_text, args.duration))
}

/// The sample rate the evaluator is built for.
fn model_sample_rate_hz(cfg: &Config) -> anyhow::Result<f64> {
    if let Some(fs) = cfg.analysis.sample_rate_hz {
        return Ok(fs);
    }
    Ok(match cfg.source.kind {
        SourceKind::Synthetic => cfg.source.synthetic.sample_rate_hz,
        SourceKind::Replay => {
            let r = cfg.source.replay.as_ref().context("[source.replay]")?;
            estimate_sample_rate_hz(&r.files[0], &cfg.replay_options())?
        }
        // Live DAQs: the accelerometer's nominal rate.
        SourceKind::Serial | SourceKind::Can => 1000.0,
    })
}

/// Spawn the configured source; it sends into `ctx.tx` until the receiver is dropped or
/// `ctx.shutdown` is requested.
fn spawn_source(cfg: &Config, ctx: SourceContext) -> tokio::task::JoinHandle<anyhow::Result<()>> {
    let src = cfg.source.clone();
    let opts = ReplayOptions {
        clock: ctx.clock.clone(),
        ..cfg.replay_options()
    };
    tokio::spawn(async move {
        match src.kind {
            SourceKind::Serial => {
                let c = src.serial.context("[source.serial]")?;
                sources::serial::run(c, ctx).await?;
            }
            SourceKind::Can => {
                let c = src.can.context("[source.can]")?;
                sources::can::run(c, ctx).await?;
            }
            SourceKind::Replay => {
                let r = src.replay.context("[source.replay]")?;
                sources::replay::run(r.files, opts, r.speed, ctx).await?;
            }
            SourceKind::Synthetic => sources::synthetic::run(src.synthetic, ctx).await?,
        }
        Ok(())
    })
}

fn notify(state: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(state) {
        tracing::debug!("sd_notify: {e}");
    }
}

async fn daemon(cfg: Config, config_text: String, duration_s: Option<f64>) -> anyhow::Result<()> {
    let fs = model_sample_rate_hz(&cfg)?;
    let specs = match &cfg.analysis.segments_file {
        Some(p) => Some(crate::evaluate::segment::read_segments_file(p)?),
        None => None,
    };
    let model = load_model(&cfg.analysis)?;
    let mut eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    eval.begin_input(&cfg.vehicle.name);

    let mut metadata = BTreeMap::new();
    metadata.insert("vehicle".to_string(), cfg.vehicle.name.clone());
    metadata.insert(
        "sensor_position".to_string(),
        cfg.vehicle.sensor_position.clone(),
    );
    metadata.insert("config".to_string(), config_text);
    metadata.insert(
        "software_version".to_string(),
        format!("springride {}", env!("CARGO_PKG_VERSION")),
    );
    metadata.insert(
        "source_kind".to_string(),
        format!("{:?}", cfg.source.kind).to_lowercase(),
    );
    metadata.insert("sample_rate_hz".to_string(), format!("{fs}"));

    let clock = SystemClock::shared();
    let recorder_opts = TaskOptions {
        clock: clock.clone(),
        ..TaskOptions::default()
    };
    let (recorder, recorder_join) =
        RecorderTask::spawn_with(cfg.recorder.clone(), metadata, recorder_opts)
            .context("opening the recorder")?;
    let results_path = cfg.recorder.output_dir.join(format!(
        "{}_{}_results.jsonl",
        cfg.vehicle.name,
        chrono::Utc::now().format("%Y%m%dT%H%M%SZ")
    ));
    let mut results = ResultsFile::new(&results_path);

    let (tx, mut rx) = mpsc::channel::<SourceEvent>(4096);
    let shutdown = Shutdown::new();
    let mut source_task = spawn_source(
        &cfg,
        SourceContext::new(tx, shutdown.clone(), clock.clone()),
    );
    tracing::info!(
        source = ?cfg.source.kind,
        sample_rate_hz = fs,
        variants = cfg.analysis.stiffness_n_per_mm.len(),
        output_dir = %cfg.recorder.output_dir.display(),
        "springride running"
    );

    let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("installing the SIGTERM handler")?;
    let deadline = duration_s.map(|d| tokio::time::Instant::now() + Duration::from_secs_f64(d));
    let watchdog = sd_notify::watchdog_enabled();
    let mut watchdog_tick =
        tokio::time::interval(watchdog.map_or(Duration::from_secs(3600), |d| d / 2));
    // As-fast-as-possible replay / synthesis waits for the recorder instead of dropping.
    let lossless = match cfg.source.kind {
        SourceKind::Replay => cfg.source.replay.as_ref().is_some_and(|r| r.speed == 0.0),
        SourceKind::Synthetic => cfg.source.synthetic.speed == 0.0,
        _ => false,
    };
    let mut ready = false;
    let mut samples_since_ping: u64 = 0;
    let mut samples: u64 = 0;
    let mut source_result: Option<anyhow::Result<()>> = None;

    loop {
        tokio::select! {
            ev = rx.recv() => {
                let Some(ev) = ev else { break };
                match &ev {
                    SourceEvent::Sample(_) => {
                        samples += 1;
                        samples_since_ping += 1;
                    }
                    SourceEvent::Diagnostic(d) => {
                        if matches!(d.kind, DiagnosticKind::Connected) && !ready {
                            ready = true;
                            notify(&[NotifyState::Ready, NotifyState::Status("recording")]);
                            tracing::info!("input open: {}", d.detail);
                        } else {
                            tracing::warn!(kind = d.kind.name(), "{}", d.detail);
                        }
                    }
                    SourceEvent::Marker(m) => tracing::info!(label = %m.label, "segment marker"),
                }
                if let Some(seg) = eval.push_event(&ev) {
                    publish(&seg, &recorder, &mut results, clock.as_ref());
                }
                if lossless {
                    recorder.send_event_blocking(ev);
                } else {
                    recorder.send_event(ev);
                }
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => {
                if samples_since_ping > 0 {
                    notify(&[NotifyState::Watchdog]);
                    samples_since_ping = 0;
                }
            }
            _ = sigterm.recv() => { tracing::info!("SIGTERM: finishing"); break; }
            _ = tokio::signal::ctrl_c() => { tracing::info!("SIGINT: finishing"); break; }
            _ = sleep_until_opt(deadline) => { tracing::info!("duration reached: finishing"); break; }
            r = &mut source_task, if source_result.is_none() => {
                // The source ended (replay done, or a fatal error): drain what it sent.
                source_result = Some(r.unwrap_or_else(|e| Err(anyhow::anyhow!("source task: {e}"))));
            }
        }
    }
    notify(&[NotifyState::Stopping]);
    shutdown.request();
    drop(rx);
    if source_result.is_none() {
        source_task.abort();
    }
    let (last, summary) = eval.finish();
    if let Some(seg) = last {
        publish(&seg, &recorder, &mut results, clock.as_ref());
    }
    let drops = recorder.drops();
    drop(recorder);
    let files = recorder_join
        .finish()
        .await
        .context("finalising the recording")?;
    for f in &files {
        tracing::info!(file = %f.display(), "recording finalised");
    }
    tracing::info!(
        samples,
        queue_drops = drops,
        segments = summary.segments,
        "springride stopped"
    );
    let summary_path = results_path.with_extension("summary.json");
    if let Err(e) = std::fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    ) {
        tracing::error!("writing {}: {e}", summary_path.display());
    }
    match source_result {
        Some(Err(e)) => Err(e.context("source failed")),
        _ => Ok(()),
    }
}

/// Send a segment's results to the MCAP results channel and the JSON Lines file, and log it.
fn publish(
    seg: &crate::evaluate::evaluator::SegmentReport,
    recorder: &RecorderHandle,
    results: &mut ResultsFile,
    clock: &dyn Clock,
) {
    let json = report::segment_json(seg);
    recorder.send_result(clock.wall_ns(), json.clone());
    results.append(&json);
    let nominal = seg.variants.iter().min_by(|a, b| {
        (a.stiffness_n_per_mm - 20.0)
            .abs()
            .total_cmp(&(b.stiffness_n_per_mm - 20.0).abs())
    });
    match nominal {
        Some(v) => tracing::info!(
            segment = seg.segment,
            label = %seg.label,
            samples = seg.samples,
            gaps = seg.gaps,
            stiffness_n_per_mm = v.stiffness_n_per_mm,
            aw_mps2 = v.aw_mps2,
            blocks_to_failure = v.blocks_to_failure,
            "segment evaluated"
        ),
        None => tracing::info!(
            segment = seg.segment,
            samples = seg.samples,
            quality = ?seg.quality,
            "segment not evaluated"
        ),
    }
}

async fn sleep_until_opt(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

/// The per-run JSON Lines results file; I/O errors are logged, never fatal to recording.
struct ResultsFile {
    path: PathBuf,
    failed: bool,
}

impl ResultsFile {
    fn new(path: &Path) -> Self {
        ResultsFile {
            path: path.to_path_buf(),
            failed: false,
        }
    }

    fn append(&mut self, line: &str) {
        let r = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .and_then(|mut f| writeln!(f, "{line}"));
        if let Err(e) = r {
            if !self.failed {
                tracing::error!("writing results to {}: {e}", self.path.display());
                self.failed = true;
            }
        }
    }
}
