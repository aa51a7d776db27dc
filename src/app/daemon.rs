//! The daemon: sources → one bounded queue → (recorder, segmenter → evaluators → results, live
//! view). Its lifecycle is explicit:
//!
//! 1. [`Daemon::build`] checks and builds everything from the config before anything starts
//!    (shared with `validate`, so a config that validates starts): the sources' pre-flight
//!    checks (a replayed file opens, a serial device exists), the sample rate, the segments
//!    file and the network, the evaluator.
//! 2. [`Daemon::start`] opens the recorder, the results file and the live view, and spawns
//!    every source on a [`DaemonContext`] (the clock, the shutdown, the event queue): a
//!    [`Running`] daemon.
//! 3. [`Running::run`] handles the sources' events in bursts until a shutdown is asked for
//!    ([`Shutdown::request`]; SIGTERM/SIGINT from the process's start: [`signals`]), the `duration` on the context's clock is
//!    reached, or the accelerometer source ends.
//! 4. [`Running::stop`] evaluates the open segment, finalises the recording and writes the
//!    summary: a [`DaemonReport`], or the error that says what was lost.
//!
//! Every event goes through [`DaemonCore::handle`], a synchronous step with no timers of its
//! own: the data time comes from the samples, host time only from the context's clock. Tests
//! drive it with a [`crate::clock::ManualClock`] and an inline [`Recorder`] (no threads, no
//! sleeping).
//!
//! systemd integration (`Type=notify`): `READY=1` once the accelerometer source reports its
//! input open, `WATCHDOG=1` pings only while samples flow, `STOPPING=1` on shutdown.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use sd_notify::NotifyState;
use tokio::sync::mpsc;

use crate::app::control::{ControlRequest, ControlServer};
use crate::clock::{SharedClock, SystemClock};
use crate::codec::control::{Command, Reply};
use crate::config::Config;
use crate::evaluate::evaluator::{DriveSummary, Evaluator, RunningSnapshot, SegmentReport};
use crate::evaluate::report;
use crate::event::{Diagnostic, DiagnosticKind, Marker, QaFlag, SourceEvent};
use crate::live::LiveServer;
use crate::recording::{RecordError, Recorder, RecorderHandle, RecorderJoin, RecorderTask};
use crate::recording::{RecorderStats, RecorderStatus, SinkWrapper, SplitReply, TaskOptions};
use crate::sources::replay::{resolve_sample_rate_hz, RATE_TOLERANCE};
use crate::sources::{Bursts, Shutdown, Source, SourceContext, SourceError, SourceId, Tagged};

pub mod signals;
mod triggers;
pub use self::triggers::ActiveAlarm;
use self::triggers::Triggers;
use crate::recording::{Annotation, SnapshotRequest};

/// `ctl snapshot` without `--before`: the last 10 s.
const DEFAULT_SNAPSHOT_BEFORE_S: f64 = 10.0;

/// Events taken from the source queue at once, at most.
const BURST_MAX: usize = 512;

/// Events the sources' queue holds.
const QUEUE_EVENTS: usize = 4096;

/// The accelerometer source's id: the first of the daemon's sources. Its end ends the run.
pub const ACCEL_SOURCE: SourceId = SourceId(0);

/// What every part of a running daemon shares: the host clock (file names, host stamps,
/// the duration), the shutdown every source watches, and where the sources send.
#[derive(Debug, Clone)]
pub struct DaemonContext {
    pub clock: SharedClock,
    pub shutdown: Shutdown,
}

impl Default for DaemonContext {
    fn default() -> Self {
        DaemonContext {
            clock: SystemClock::shared(),
            shutdown: Shutdown::new(),
        }
    }
}

/// How `run` was asked to run, beyond the config.
#[derive(Debug, Clone, Default)]
pub struct DaemonOptions {
    /// The config file's text, stored in every recording's metadata.
    pub config_text: String,
    /// Stop after this long on the context's clock, s.
    pub duration_s: Option<f64>,
    /// Evaluate at `analysis.sample_rate_hz` even where the source says otherwise.
    pub force_sample_rate: bool,
}

/// A daemon built from its config, not yet started.
pub struct Daemon {
    cfg: Config,
    opts: DaemonOptions,
    eval: Evaluator,
    sources: Vec<Box<dyn Source + Send + Sync>>,
    /// Wraps every recording file ([`Daemon::wrap_recording_files`]); the file itself if none.
    wrap_sink: Option<SinkWrapper>,
    /// `[control] token_file`'s token (read and checked at build).
    control_token: Option<String>,
    /// `[live] token_file`'s token (the live view's services).
    live_token: Option<String>,
}

/// The sample rate the evaluator is built for: the source's (configured for live DAQs and the
/// synthetic road, measured for replayed files). A given `analysis.sample_rate_hz` /
/// `--sample-rate-hz` must agree with it within 1 % unless `force`.
pub fn model_sample_rate_hz(cfg: &Config, force: bool) -> anyhow::Result<f64> {
    sample_rate_of(cfg, &*cfg.accel_source(), force)
}

/// [`model_sample_rate_hz`] for the accelerometer source already built from `cfg`.
fn sample_rate_of(cfg: &Config, source: &dyn Source, force: bool) -> anyhow::Result<f64> {
    let given = cfg.analysis.sample_rate_hz;
    if let Some(r) = cfg.source.replay() {
        let opts = cfg.replay_options();
        let given = r.sample_rate_hz.or(given);
        return Ok(resolve_sample_rate_hz(&r.files[0], &opts, given, force)?);
    }
    let source_fs = source
        .sample_rate_hz()
        .context("the source has no sample rate")?;
    let what = format!("source.{}.sample_rate_hz", source.kind());
    match given {
        Some(g) if (g - source_fs).abs() > RATE_TOLERANCE * source_fs => {
            let msg = format!(
                "the given sample rate {g} Hz (--sample-rate-hz / analysis.sample_rate_hz) \
                 contradicts {what} = {source_fs} Hz"
            );
            anyhow::ensure!(
                force,
                "{msg}; add --force-sample-rate to evaluate at {g} Hz"
            );
            tracing::warn!("{msg}; evaluating at {g} Hz as forced");
            Ok(g)
        }
        Some(g) => Ok(g),
        None => Ok(source_fs),
    }
}

/// Everything `run` checks and builds before its sources start (shared with `validate`):
/// every source's pre-flight check, the sample rate, the segments file and the model, the
/// evaluator. Returns the evaluator and warnings (a serial device that is not there yet).
pub fn startup(cfg: &Config, force_sample_rate: bool) -> anyhow::Result<(Evaluator, Vec<String>)> {
    prepare(cfg, &*cfg.accel_source(), force_sample_rate)
}

/// [`startup`] for the accelerometer source already built from `cfg`.
fn prepare(
    cfg: &Config,
    source: &dyn Source,
    force_sample_rate: bool,
) -> anyhow::Result<(Evaluator, Vec<String>)> {
    let warnings = source
        .preflight()
        .map_err(|e| anyhow::anyhow!(e))
        .with_context(|| format!("the {} source", source.kind()))?;
    let fs = sample_rate_of(cfg, source, force_sample_rate)?;
    let specs = match &cfg.analysis.segments_file {
        Some(p) => Some(
            crate::evaluate::segment::read_segments_file(p).context("analysis.segments_file")?,
        ),
        None => None,
    };
    let model = crate::app::settings::load_model(&cfg.analysis).context("analysis.model")?;
    let eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    crate::evaluate::trigger::TriggerSet::new(&cfg.triggers, &cfg.analysis, fs)?;
    Ok((eval, warnings))
}

impl Daemon {
    /// Check and build everything from `cfg` (see [`startup`]); warnings are logged.
    pub fn build(cfg: Config, opts: DaemonOptions) -> anyhow::Result<Daemon> {
        let accel = cfg.accel_source();
        let (eval, warnings) = prepare(&cfg, &*accel, opts.force_sample_rate)?;
        for w in warnings {
            tracing::warn!("{w}");
        }
        let mut sources = vec![accel];
        for aux in cfg.aux_sources() {
            for w in aux.preflight().map_err(|e| anyhow::anyhow!(e))? {
                tracing::warn!("{w}");
            }
            sources.push(aux);
        }
        let control_token = match &cfg.control {
            Some(c) => {
                c.validate()?;
                crate::app::control::load_token(c)?
            }
            None => None,
        };
        let live_token = match &cfg.live.token_file {
            Some(p) if cfg.live.allow_control => {
                Some(crate::app::control::load_token_file(p, "live.token_file")?)
            }
            _ => None,
        };
        Ok(Daemon {
            cfg,
            opts,
            eval,
            sources,
            wrap_sink: None,
            control_token,
            live_token,
        })
    }

    /// Wrap every recording file the recorder opens from now on (tests: a disk that stalls
    /// or fails under a running daemon).
    pub fn wrap_recording_files(&mut self, wrap: SinkWrapper) {
        self.wrap_sink = Some(wrap);
    }

    /// Run `source` beside the configured ones (on the same clock, queue and shutdown); its
    /// events arrive tagged with the returned id. Its end or failure is logged and recording
    /// goes on; only the accelerometer's end ends the run. Samples are evaluated and
    /// recorded from the accelerometer source only (another source's samples are counted
    /// and reported, see [`Stopped::foreign_samples`]).
    pub fn add_source(&mut self, source: Box<dyn Source + Send + Sync>) -> SourceId {
        self.sources.push(source);
        SourceId((self.sources.len() - 1) as u16)
    }

    /// The recording's metadata: vehicle, sensor, config text, version, source, rate.
    fn metadata(&self) -> BTreeMap<String, String> {
        let mut metadata = BTreeMap::new();
        metadata.insert("vehicle".to_string(), self.cfg.vehicle.name.clone());
        metadata.insert(
            "sensor_position".to_string(),
            self.cfg.vehicle.sensor_position.clone(),
        );
        metadata.insert("config".to_string(), self.opts.config_text.clone());
        metadata.insert(
            "software_version".to_string(),
            format!("springride {}", env!("CARGO_PKG_VERSION")),
        );
        metadata.insert(
            "source_kind".to_string(),
            self.sources[0].kind().to_string(),
        );
        metadata.insert(
            "sample_rate_hz".to_string(),
            format!("{}", self.eval.sample_rate_hz()),
        );
        metadata
    }

    /// Open the recorder, the results file and the live view; spawn every source.
    pub fn start(self, ctx: DaemonContext) -> anyhow::Result<Running> {
        let metadata = self.metadata();
        let Daemon {
            cfg,
            opts,
            eval,
            sources,
            wrap_sink,
            control_token,
            live_token,
        } = self;
        let mut recorder_opts = TaskOptions {
            clock: ctx.clock.clone(),
            ..TaskOptions::default()
        };
        if let Some(w) = wrap_sink {
            recorder_opts.wrap_sink = w;
        }
        // `[upload]`: started before the recorder opens its first file, so the backlog scan
        // sees only finished files; the recorder's thread only `try_send`s finalised paths.
        let upload = start_upload(&cfg)?;
        if let Some((u, _)) = &upload {
            let n = u.notifier();
            recorder_opts.on_finalised =
                Some(std::sync::Arc::new(move |p: &Path| n.file_finalised(p)));
        }
        let (mut recorder, recorder_join) =
            RecorderTask::spawn_with(cfg.recorder.clone(), metadata, recorder_opts)
                .context("opening the recorder")?;
        // One queue of control commands for the control server and the live view's services.
        let (control_tx, control_rx) = if cfg.control.is_some() || cfg.live.allow_control {
            let (tx, rx) = mpsc::channel(crate::app::control::COMMAND_QUEUE);
            (Some(tx), Some(rx))
        } else {
            (None, None)
        };
        let live = match &cfg.live.bind {
            Some(_) => {
                let services = match (&control_tx, cfg.live.allow_control) {
                    (Some(tx), true) => Some(crate::app::control::services::live_services(
                        tx.clone(),
                        live_token,
                    )),
                    _ => None,
                };
                let l = LiveServer::start(&cfg.live, services).context("starting the live view")?;
                tracing::info!(
                    addr = %l.local_addr(),
                    "live view: open ws://{} in Foxglove",
                    l.local_addr()
                );
                if cfg.live.allow_control {
                    tracing::info!(
                        token = cfg.live.token_file.is_some(),
                        "live view: the control commands are WebSocket services (/springride/…)"
                    );
                }
                Some(l)
            }
            None => None,
        };
        let lossless = sources[0].lossless();
        // Lossless: the results and metrics wait for room too, as the samples do.
        recorder.wait_for_room(lossless);
        let mut core = DaemonCore::new(&cfg, eval, ctx.clock.clone(), recorder, live, lossless);
        if let Some((u, _)) = &upload {
            core.set_upload_status(u.status_fn());
        }
        let control = match (&cfg.control, control_tx) {
            (Some(c), Some(tx)) => Some(
                ControlServer::start(c, control_token, tx)
                    .context("starting the control server")?,
            ),
            _ => None,
        };

        let (tx, rx) = mpsc::channel::<Tagged>(QUEUE_EVENTS);
        let base = SourceContext::new(tx, ctx.shutdown.clone(), ctx.clock.clone());
        let bursts = base.bursts.clone();
        let mut tasks = tokio::task::JoinSet::new();
        let mut kinds = Vec::with_capacity(sources.len());
        for (i, source) in sources.iter().enumerate() {
            let id = SourceId(i as u16);
            let task = source.build(base.for_source(id));
            kinds.push(source.kind());
            tasks.spawn(async move { (id, task.await) });
        }
        drop(base);
        tracing::info!(
            sources = ?kinds,
            sample_rate_hz = core.eval.sample_rate_hz(),
            variants = cfg.analysis.variants().len(),
            output_dir = %cfg.recorder.output_dir.display(),
            "springride running"
        );
        let deadline_mono_ns = opts
            .duration_s
            .map(|d| ctx.clock.mono_ns().saturating_add((d * 1e9).round() as u64));
        Ok(Running {
            core,
            recorder_join,
            rx,
            tasks,
            kinds,
            ctx,
            bursts,
            deadline_mono_ns,
            accel_result: None,
            control,
            control_rx,
            upload,
        })
    }

    /// Build, start, run until shutdown and stop: `springride run`. SIGTERM and SIGINT
    /// request the shutdown from the first line ([`signals`]): one during the build or the
    /// start stops the daemon as soon as it runs, cleanly.
    ///
    /// The daemon runs as a spawned task, not as the caller's own future: on a current-thread
    /// runtime (`springride run`'s) a source waking `block_on`'s future writes the runtime's
    /// eventfd and costs one more `epoll_wait` per burst; waking a task is a queue push.
    pub async fn run(cfg: Config, opts: DaemonOptions) -> anyhow::Result<DaemonReport> {
        match tokio::spawn(Self::run_here(cfg, opts)).await {
            Ok(r) => r,
            Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
            Err(e) => Err(anyhow::Error::new(e).context("the daemon's task")),
        }
    }

    /// [`Daemon::run`] in the caller's task.
    async fn run_here(cfg: Config, opts: DaemonOptions) -> anyhow::Result<DaemonReport> {
        let ctx = DaemonContext::default();
        signals::stop_on_signal(&ctx.shutdown)?;
        let daemon = Daemon::build(cfg, opts)?;
        let mut running = daemon.start(ctx)?;
        running.run().await?;
        running.stop().await
    }
}

/// Start the uploader `[upload]` configures (if enabled), with how long it may drain at the
/// stop.
fn start_upload(cfg: &Config) -> anyhow::Result<Option<(crate::upload::UploadHandle, Duration)>> {
    let Some(u) = cfg.upload.as_ref().filter(|u| u.enabled) else {
        return Ok(None);
    };
    let dirs = crate::upload::UploadDirs {
        recording_dir: cfg.recorder.output_dir.clone(),
        snapshot_dir: Some(cfg.recorder.snapshot_dir()),
        vehicle: u
            .vehicle
            .clone()
            .unwrap_or_else(|| cfg.vehicle.name.clone()),
    };
    let h = crate::upload::Uploader::start(u, dirs).context("starting the uploader")?;
    Ok(Some((h, Duration::from_secs_f64(u.drain_on_stop_s))))
}

/// Why [`Running::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// [`Shutdown::request`] (SIGTERM or SIGINT under [`Daemon::run`]).
    Shutdown,
    /// `duration` reached on the context's clock.
    Duration,
    /// The accelerometer source ended (a replay is done, or it failed).
    SourceEnded,
}

/// A started daemon: its sources run, their events wait in the queue.
pub struct Running {
    core: DaemonCore<RecorderHandle>,
    recorder_join: RecorderJoin,
    rx: mpsc::Receiver<Tagged>,
    tasks: tokio::task::JoinSet<(SourceId, Result<(), SourceError>)>,
    kinds: Vec<&'static str>,
    ctx: DaemonContext,
    /// Notified after each burst with accelerometer samples ([`Bursts`]: gpsd is read then).
    bursts: Bursts,
    deadline_mono_ns: Option<u64>,
    /// The accelerometer source's end, once it ended.
    accel_result: Option<Result<(), SourceError>>,
    /// `[control]`: the server and the commands it hands over.
    control: Option<ControlServer>,
    control_rx: Option<mpsc::Receiver<ControlRequest>>,
    /// `[upload]`: the uploader and how long it may drain at the stop.
    upload: Option<(crate::upload::UploadHandle, Duration)>,
}

impl Running {
    /// Handle the sources' events until a shutdown, the duration, or the end of the
    /// accelerometer source (then what it sent is drained first).
    pub async fn run(&mut self) -> anyhow::Result<StopReason> {
        let watchdog = sd_notify::watchdog_enabled();
        let mut watchdog_tick =
            tokio::time::interval(watchdog.map_or(Duration::from_secs(3600), |d| d / 2));
        // Events are taken in bursts (a DAQ read, the synthetic source's 50 ms burst): one
        // pass of the select per burst, not per sample.
        let mut burst: Vec<Tagged> = Vec::with_capacity(BURST_MAX);
        // Made once, not per pass of the select: a fresh timer entry and listener per burst
        // cost more than the burst's samples.
        let shutdown = self.ctx.shutdown.clone();
        let requested = shutdown.requested();
        tokio::pin!(requested);
        // The duration is kept on the context's clock; this timer only wakes the loop.
        let deadline = self.deadline_mono_ns.map(|d| {
            let left = d.saturating_sub(self.ctx.clock.mono_ns());
            tokio::time::Instant::now() + Duration::from_nanos(left)
        });
        let deadline_sleep = sleep_until_opt(deadline);
        tokio::pin!(deadline_sleep);
        // What the live view holds for the next burst (fixes, samples spanning < 25 ms),
        // flushed by this if none comes (made only while some are held, dropped as soon as
        // none is: no wake-up otherwise).
        let mut live_hold: Option<std::pin::Pin<Box<tokio::time::Sleep>>> = None;
        let mut live_hold_for = Duration::ZERO;
        let reason = loop {
            tokio::select! {
                n = self.rx.recv_many(&mut burst, BURST_MAX) => {
                    if n == 0 {
                        break StopReason::SourceEnded;
                    }
                    let mut accel = false;
                    for ev in burst.drain(..) {
                        accel |= ev.source == ACCEL_SOURCE;
                        self.core.handle(ev);
                    }
                    if accel {
                        self.bursts.notify();
                    }
                    if self.rx.is_empty() {
                        // Armed anew when what is held changes (fixes alone to samples): a
                        // fix's 100 ms timer kept over two bursts would often wake the
                        // loop at the start of its 64 ms timer-wheel slot.
                        match self.core.burst_done() {
                            None => live_hold = None,
                            Some(d) if live_hold.is_none() || live_hold_for != d => {
                                live_hold = Some(Box::pin(tokio::time::sleep(d)));
                                live_hold_for = d;
                            }
                            Some(_) => {}
                        }
                    }
                    if self.deadline_reached() {
                        tracing::info!("duration reached: finishing");
                        break StopReason::Duration;
                    }
                }
                _ = watchdog_tick.tick(), if watchdog.is_some() => {
                    if self.core.take_samples_since_ping() > 0 {
                        notify(&[NotifyState::Watchdog]);
                    }
                }
                _ = &mut requested => { tracing::info!("shutdown requested: finishing"); break StopReason::Shutdown; }
                _ = &mut deadline_sleep => {
                    if self.deadline_reached() {
                        tracing::info!("duration reached: finishing");
                        break StopReason::Duration;
                    }
                    // The context's clock is behind tokio's: look again in a while.
                    deadline_sleep.set(sleep_until_opt(Some(tokio::time::Instant::now() + Duration::from_millis(100))));
                }
                _ = wait_opt(&mut live_hold) => {
                    live_hold = None;
                    self.core.flush_live();
                }
                req = recv_control(&mut self.control_rx) => match req {
                    Some(r) => self.core.control(r.command, r.reply),
                    None => self.control_rx = None,
                },
                Some(done) = self.tasks.join_next(), if self.accel_result.is_none() => {
                    if let Some(reason) = self.source_ended(done) {
                        break reason;
                    }
                }
            }
        };
        Ok(reason)
    }

    fn deadline_reached(&self) -> bool {
        self.deadline_mono_ns
            .is_some_and(|d| self.ctx.clock.mono_ns() >= d)
    }

    /// A source task ended. The accelerometer's end ends the run once its events are
    /// drained (the queue closes when every sender is gone, or is drained here); another
    /// source's end is logged and recording goes on.
    fn source_ended(
        &mut self,
        done: Result<(SourceId, Result<(), SourceError>), tokio::task::JoinError>,
    ) -> Option<StopReason> {
        let (id, result) = match done {
            Ok(d) => d,
            Err(e) => (ACCEL_SOURCE, Err(format!("source task: {e}").into())),
        };
        let kind = self.kinds.get(id.0 as usize).copied().unwrap_or("?");
        if id != ACCEL_SOURCE {
            match result {
                Ok(()) => tracing::info!(source = kind, "source ended"),
                Err(e) => tracing::error!(source = kind, "source failed: {e}; recording goes on"),
            }
            return None;
        }
        self.accel_result = Some(result);
        // Other sources stop with the accelerometer; what is queued is still handled.
        self.ctx.shutdown.request();
        self.tasks.abort_all();
        while let Ok(ev) = self.rx.try_recv() {
            self.core.handle(ev);
        }
        Some(StopReason::SourceEnded)
    }

    /// The control server's TCP address, if it listens on one.
    pub fn control_tcp_addr(&self) -> Option<std::net::SocketAddr> {
        self.control.as_ref().and_then(ControlServer::tcp_addr)
    }

    /// Stop every source, evaluate the open segment, finalise the recording, write the summary.
    pub async fn stop(mut self) -> anyhow::Result<DaemonReport> {
        notify(&[NotifyState::Stopping]);
        // No more commands: the socket file goes first.
        if let Some(c) = self.control.take() {
            c.stop();
        }
        self.control_rx = None;
        self.ctx.shutdown.request();
        drop(self.rx);
        self.tasks.abort_all();
        let (stopped, summary, recorder) = self.core.stop();
        drop(recorder);
        let (files, stats, finish_err) = self.recorder_join.finish_with_stats().await;
        if let Some((u, drain)) = self.upload.take() {
            // The last recording file is queued by the recorder's hook; results and summary
            // are finalised now.
            let summary = stopped.results_path.with_extension("summary.json");
            for p in [&stopped.results_path, &summary] {
                if p.exists() {
                    u.file_finalised(p);
                }
            }
            u.stop(drain).await;
        }
        let report = DaemonReport {
            files,
            stats,
            samples: stopped.samples,
            summary,
        };
        // Events that never reached a file: not written, or dropped with the queue full.
        let stats = &report.stats;
        let lost = stats.samples_not_written + stats.events_not_written + stats.queue_drops;
        log_stopped(&report, &stopped, lost == 0 && finish_err.is_none());
        if let Some(Err(e)) = self.accel_result {
            return Err(anyhow::anyhow!(e).context("source failed"));
        }
        outcome(&report, lost, finish_err, &stopped)?;
        Ok(report)
    }
}

/// What a stopped daemon did.
#[derive(Debug)]
pub struct DaemonReport {
    /// The recording's files, in order.
    pub files: Vec<PathBuf>,
    pub stats: RecorderStats,
    /// Samples received.
    pub samples: u64,
    pub summary: DriveSummary,
}

/// Log the stop: each finalised file when `complete` (nothing lost, the last file
/// finalised), else what was lost.
fn log_stopped(report: &DaemonReport, stopped: &Stopped, complete: bool) {
    let stats = &report.stats;
    if complete {
        for f in &report.files {
            tracing::info!(file = %f.display(), "recording finalised");
        }
    } else {
        tracing::error!(
            samples_not_written = stats.samples_not_written,
            events_not_written = stats.events_not_written,
            queue_drops = stats.queue_drops,
            write_errors = stats.write_errors,
            files = ?report.files,
            "recording INCOMPLETE: data was lost (every file stays readable up to its last complete chunk)"
        );
    }
    tracing::info!(
        samples = report.samples,
        queue_drops = stopped.queue_drops,
        live_queue_drops = stopped.live_drops,
        segments = report.summary.segments,
        "springride stopped"
    );
}

/// The run's error, if any: `lost` events not written, the last file not finalised,
/// results lost.
fn outcome(
    report: &DaemonReport,
    lost: u64,
    finish_err: Option<RecordError>,
    stopped: &Stopped,
) -> anyhow::Result<()> {
    let stats = &report.stats;
    // One error that says both what was lost and, if it also failed, why the last file could
    // not be finalised: which of the two shows up first depends on when the disk filled.
    // Events dropped because the recorder's queue was full never reached the file either.
    let incomplete = (lost > 0 || stats.write_errors > 0).then(|| {
        format!(
            "recording incomplete: {} samples and {} other events were not written ({} write errors, {} dropped with the recorder's queue full); see the log",
            stats.samples_not_written,
            stats.events_not_written,
            stats.write_errors,
            stats.queue_drops
        )
    });
    if let Some(e) = finish_err {
        let what = match &incomplete {
            Some(lost) => format!("{lost}; finalising the recording"),
            None => "finalising the recording".to_string(),
        };
        return Err(anyhow::Error::new(e).context(what));
    }
    if let Some(lost) = incomplete {
        anyhow::bail!(lost);
    }
    if stopped.foreign_samples > 0 {
        anyhow::bail!(
            "{} samples came from a source other than the accelerometer and were neither \
             evaluated nor recorded",
            stopped.foreign_samples
        );
    }
    if stopped.results_lost > 0 || !stopped.summary_written {
        anyhow::bail!(
            "{} result lines could not be written to {}{}",
            stopped.results_lost,
            stopped.results_path.display(),
            if stopped.summary_written {
                ""
            } else {
                "; the summary file was not written"
            }
        );
    }
    Ok(())
}

/// Where the daemon's records go: the recorder's queue in front of its writer thread
/// ([`RecorderHandle`], the daemon's), or a [`Recorder`] written inline (tests: every write
/// and timer decision happens in the caller's step, in order).
pub trait RecordPort {
    /// Record an event; `lossless`: wait for room rather than drop.
    fn event(&mut self, ev: SourceEvent, lossless: bool);
    /// A segment's result row (JSON) at data time `time_ns`.
    fn result(&mut self, time_ns: i64, json: String);
    /// A `/live/metrics` message at data time `time_ns`.
    fn metrics(&mut self, time_ns: i64, json: String);
    /// Events dropped so far with the queue full.
    fn drops(&self) -> u64;
    /// Start a snapshot file (written by the recorder; see [`crate::recording::snapshot`]).
    fn snapshot(&mut self, req: SnapshotRequest);
    /// The end of snapshot `id`, data time.
    fn snapshot_end(&mut self, id: u64, end_ns: u64);
    /// An annotation on `/events` (a trigger's firing, an operator's note).
    fn annotate(&mut self, a: Annotation);
    /// An operator's note on `/notes` at data time `time_ns`.
    fn note(&mut self, time_ns: i64, text: String);
    /// Finalise the file after what was sent before, open the next; `reply` gets both names.
    fn split(&mut self, reply: SplitReply);
    /// The file being written and the free disk space.
    fn status(&self) -> RecorderStatus;
}

impl RecordPort for RecorderHandle {
    fn event(&mut self, ev: SourceEvent, lossless: bool) {
        if lossless {
            self.send_event_blocking(ev);
        } else {
            self.send_event(ev);
        }
    }

    fn result(&mut self, time_ns: i64, json: String) {
        self.send_result(time_ns, json);
    }

    fn metrics(&mut self, time_ns: i64, json: String) {
        self.send_metrics(time_ns, json);
    }

    fn drops(&self) -> u64 {
        RecorderHandle::drops(self)
    }

    fn snapshot(&mut self, req: SnapshotRequest) {
        self.send_snapshot(req);
    }

    fn snapshot_end(&mut self, id: u64, end_ns: u64) {
        self.send_snapshot_end(id, end_ns);
    }

    fn annotate(&mut self, a: Annotation) {
        self.send_annotation(a);
    }

    fn note(&mut self, time_ns: i64, text: String) {
        self.send_note(time_ns, text);
    }

    fn split(&mut self, reply: SplitReply) {
        RecorderHandle::split(self, reply);
    }

    fn status(&self) -> RecorderStatus {
        RecorderHandle::status(self)
    }
}

/// Inline: a write error is counted in the recorder's stats (as on its thread).
impl RecordPort for Recorder {
    fn event(&mut self, ev: SourceEvent, _lossless: bool) {
        let _ = self.write_event(&ev);
    }

    fn result(&mut self, time_ns: i64, json: String) {
        let _ = self.write_result(time_ns, &json);
    }

    fn metrics(&mut self, time_ns: i64, json: String) {
        let _ = self.write_metrics(time_ns, &json);
    }

    fn drops(&self) -> u64 {
        0
    }

    fn snapshot(&mut self, req: SnapshotRequest) {
        let path = req.path.clone();
        if let Err(e) = self.open_snapshot(req) {
            tracing::error!(path = %path.display(), error = %e, "cannot start the snapshot file");
        }
    }

    fn snapshot_end(&mut self, id: u64, end_ns: u64) {
        self.close_snapshot(id, end_ns);
    }

    fn annotate(&mut self, a: Annotation) {
        let _ = self.write_annotation(&a);
    }
    fn note(&mut self, time_ns: i64, text: String) {
        let _ = self.write_note(time_ns, &text);
    }

    fn split(&mut self, reply: SplitReply) {
        reply(Recorder::split(self).map_err(|e| e.to_string()));
    }

    fn status(&self) -> RecorderStatus {
        RecorderStatus {
            file: self.current_file().map(Path::to_path_buf),
            free_disk_bytes: self.last_free_bytes(),
        }
    }
}

/// The daemon's synchronous step: each event to the live view, the evaluator and the
/// recorder; closed segments to the results; metrics on schedule. No timers, no I/O waits
/// beyond the recorder port's.
pub struct DaemonCore<R: RecordPort> {
    eval: Evaluator,
    out: Outputs<R>,
    lossless: bool,
    ready: bool,
    samples: u64,
    samples_since_ping: u64,
    foreign_samples: u64,
    /// Position fixes and vehicle-speed readings received (the first of each is logged).
    fixes: u64,
    speeds: u64,
    /// `[[trigger]]`s: snapshots, `/events`, alarms.
    triggers: Triggers,
    /// The latest accelerometer sample's time ([`crate::event::Sample::time_s`]): where a
    /// `ctl mark` goes.
    last_time_s: Option<f64>,
    /// The accelerometer source's state, from its diagnostics (`ctl status`).
    source_state: &'static str,
    /// `segment = "markers"` without a segments file: markers start segments.
    markers_segment: bool,
    /// `[upload]`'s counters for `ctl status`.
    upload_status: Option<UploadStatusFn>,
}

/// Gives the uploader's counters ([`crate::upload::UploadHandle::status_fn`]).
pub type UploadStatusFn = std::sync::Arc<dyn Fn() -> crate::upload::UploadStatus + Send + Sync>;

/// What [`DaemonCore::stop`] counted.
#[derive(Debug)]
pub struct Stopped {
    pub samples: u64,
    /// Samples that came from a source other than the accelerometer (neither evaluated nor
    /// recorded; a run with any fails).
    pub foreign_samples: u64,
    pub queue_drops: u64,
    pub live_drops: u64,
    pub results_path: PathBuf,
    /// Result lines that could not be written.
    pub results_lost: u64,
    pub summary_written: bool,
}

impl<R: RecordPort> DaemonCore<R> {
    /// A core for `cfg` with its evaluator built; the results file
    /// (`<vehicle>_<UTC>_results.jsonl` in the recording directory) is named by the data time
    /// of the first sample, as the recording's files are (`clock`'s wall time until then).
    pub fn new(
        cfg: &Config,
        mut eval: Evaluator,
        clock: SharedClock,
        recorder: R,
        live: Option<LiveServer>,
        lossless: bool,
    ) -> Self {
        eval.begin_input(&cfg.vehicle.name);
        let triggers = Triggers::new(cfg, eval.sample_rate_hz());
        let results =
            ResultsFile::new(&cfg.recorder.output_dir, &cfg.vehicle.name, clock.wall_ns());
        DaemonCore {
            eval,
            out: Outputs {
                data_clock: DataClock::new(cfg.live.metrics_interval_s, clock),
                recorder,
                live,
                results,
            },
            lossless,
            ready: false,
            samples: 0,
            samples_since_ping: 0,
            foreign_samples: 0,
            fixes: 0,
            speeds: 0,
            triggers,
            last_time_s: None,
            source_state: "starting",
            markers_segment: cfg.analysis.segment == crate::evaluate::segment::SegmentMode::Markers
                && cfg.analysis.segments_file.is_none(),
            upload_status: None,
        }
    }

    /// Show the uploader's counters in `ctl status` (`upload`).
    pub fn set_upload_status(&mut self, f: UploadStatusFn) {
        self.upload_status = Some(f);
    }

    /// Write a snapshot of `[now − before_s, now + after_s]` (data time; now = the latest
    /// sample) as a separate MCAP file on the recorder's thread, in either recorder mode;
    /// returns its path. `before_s` is at most `recorder.snapshot_buffer_s`.
    pub fn snapshot(&mut self, before_s: f64, after_s: f64) -> Result<PathBuf, String> {
        let now = self.out.data_clock.now_ns();
        self.triggers
            .snapshot(&mut self.out.recorder, now, before_s, after_s)
    }

    /// Record an annotation on `/events` (a `foxglove.Event`; e.g. an operator's note).
    pub fn annotate(&mut self, a: Annotation) {
        self.out.recorder.annotate(a);
    }

    /// The alarms in force (triggers with `alarm = true` whose firing has not ended).
    pub fn active_alarms(&self) -> Vec<ActiveAlarm> {
        self.triggers.active_alarms()
    }

    /// Trigger firings so far.
    pub fn trigger_firings(&self) -> u64 {
        self.triggers.fired
    }

    /// The results file (JSON Lines, one line per segment).
    pub fn results_path(&self) -> &Path {
        &self.out.results.path
    }

    /// Handle one event from a source.
    pub fn handle(&mut self, tagged: Tagged) {
        let Tagged { source, event: ev } = tagged;
        match &ev {
            SourceEvent::Sample(_) if source != ACCEL_SOURCE => {
                if self.foreign_samples == 0 {
                    tracing::error!(
                        source = source.0,
                        "a sample from a source other than the accelerometer: not evaluated, \
                         not recorded (counted in foreign_samples)"
                    );
                }
                self.foreign_samples += 1;
                return;
            }
            SourceEvent::Sample(s) => {
                self.samples += 1;
                if self.samples == 1 {
                    self.out.results.name_by_data_time(s.host_time_ns);
                }
                self.samples_since_ping += 1;
                self.last_time_s = Some(s.time_s());
                self.out.data_clock.sample(s.host_time_ns);
                if let Some(l) = self.out.live.as_mut() {
                    l.sample(s);
                }
            }
            SourceEvent::Diagnostic(d) => {
                if source == ACCEL_SOURCE {
                    match d.kind {
                        DiagnosticKind::Connected | DiagnosticKind::Reconnected { .. } => {
                            self.source_state = "connected"
                        }
                        DiagnosticKind::Disconnected => self.source_state = "disconnected",
                        _ => {}
                    }
                }
                if matches!(d.kind, DiagnosticKind::Connected)
                    && !self.ready
                    && source == ACCEL_SOURCE
                {
                    self.ready = true;
                    notify(&[NotifyState::Ready, NotifyState::Status("recording")]);
                    tracing::info!("input open: {}", d.detail);
                } else if matches!(d.kind, DiagnosticKind::Connected) {
                    tracing::info!(source = source.0, "connected: {}", d.detail);
                } else {
                    tracing::warn!(source = source.0, kind = d.kind.name(), "{}", d.detail);
                }
                if let Some(l) = self.out.live.as_mut() {
                    l.diagnostic(d, self.out.data_clock.now_ns());
                }
            }
            SourceEvent::Marker(m) => {
                tracing::info!(label = %m.label, "segment marker");
                if let Some(l) = self.out.live.as_mut() {
                    l.marker(m, self.out.data_clock.now_ns());
                }
            }
            SourceEvent::Fix(f) => {
                if self.fixes == 0 {
                    tracing::info!(
                        source = source.0,
                        lat_deg = f.lat_deg,
                        lon_deg = f.lon_deg,
                        quality = f.quality.name(),
                        "first position fix"
                    );
                }
                self.fixes += 1;
                if let Some(l) = self.out.live.as_mut() {
                    l.fix(f);
                }
            }
            SourceEvent::Speed(s) => {
                if self.speeds == 0 {
                    tracing::info!(
                        source = source.0,
                        speed_mps = s.speed_mps,
                        "first vehicle-speed reading"
                    );
                }
                self.speeds += 1;
            }
        }
        // Before the evaluator: a firing that ends at this sample ends before its segment's
        // result (logged at this sample's time) is recorded, so the result is not in the
        // snapshot's window.
        self.triggers.handle(
            &ev,
            &mut self.out.recorder,
            self.out.live.as_mut(),
            self.out.data_clock.now_ns(),
        );
        if let Some(seg) = self.eval.push_event(&ev) {
            self.out.publish(&seg);
        }
        if self.out.data_clock.metrics_due() {
            let snap = self.eval.snapshot();
            let json = metrics_json(
                &snap,
                &self.out.data_clock,
                self.out.recorder.drops(),
                self.out.live.as_ref(),
            );
            let t = self.out.data_clock.now_ns();
            if let Some(l) = self.out.live.as_mut() {
                l.metrics(&json, t);
            }
            self.out.recorder.metrics(t as i64, json);
        }
        self.out.recorder.event(ev, self.lossless);
    }

    /// The sources' burst is handled: hand the batched samples to the live view. Returns
    /// how long the live view may hold what it kept for the next burst
    /// ([`LiveServer::burst_done`]): call [`DaemonCore::flush_live`] then if no burst came.
    pub fn burst_done(&mut self) -> Option<Duration> {
        self.out.live.as_mut().and_then(LiveServer::burst_done)
    }

    /// Hand everything batched to the live view now.
    pub fn flush_live(&mut self) {
        if let Some(l) = self.out.live.as_mut() {
            l.flush();
        }
    }

    /// Answer a control command (`springride ctl`, [`crate::codec::control`]) between two
    /// bursts; `reply` gets the answer (a split's once the writer thread has done it).
    ///
    /// - `mark LABEL`: a [`Marker`] with the latest sample's time goes the way a DAQ marker
    ///   goes ([`DaemonCore::handle`]: the evaluator's segmenter, `/markers` and `/events`, the
    ///   live view). With `segment = "markers"` the open segment closes with the latest
    ///   sample and the next sample (the one after the marker's time) starts a segment
    ///   labelled LABEL. The reply: `label`, `time_s` (the marker's), `segment` (the new
    ///   segment's index; null when markers do not segment).
    /// - `end`: an unlabelled marker (label `""`, as a DAQ marker without a label): the next
    ///   sample starts a segment with the input's label, as before the first marker. The reply
    ///   names the segment it `closed`.
    /// - `note TEXT`: a `foxglove.Log` on `/notes` at the data time (`time_ns`).
    /// - `split`: the recorder finalises its file after every event sent before and opens the
    ///   next; the reply has both (`closed`, `file`).
    /// - `status`: see [`DaemonCore::status`].
    /// - `snapshot`: "not configured" (the snapshot recorder is not part of this daemon yet).
    pub fn control(&mut self, cmd: Command, reply: tokio::sync::oneshot::Sender<Reply>) {
        let answer: Reply = match cmd {
            Command::Status => Ok(self.status()),
            Command::Mark { label } => self.mark(label),
            Command::End => {
                let closed = self.eval.snapshot().segment_label;
                self.mark(String::new()).map(|mut m| {
                    m.insert("closed".into(), closed.into());
                    m
                })
            }
            Command::Note { text } => {
                let t = self.out.data_clock.now_ns() as i64;
                // On /notes as a foxglove.Log, and on /events (the timeline's marks).
                self.out.recorder.annotate(Annotation {
                    start_ns: t as u64,
                    end_ns: t as u64,
                    kind: "note".into(),
                    metadata: vec![("text".into(), text.clone())],
                });
                self.out.recorder.note(t, text);
                let mut m = serde_json::Map::new();
                m.insert("time_ns".into(), t.into());
                Ok(m)
            }
            Command::Split => {
                self.out.recorder.split(Box::new(move |r| {
                    let _ = reply.send(r.map(|(closed, file)| {
                        let mut m = serde_json::Map::new();
                        m.insert("closed".into(), closed.display().to_string().into());
                        m.insert("file".into(), file.display().to_string().into());
                        m
                    }));
                }));
                return;
            }
            Command::Snapshot { before_s, after_s } => self
                .snapshot(
                    before_s.unwrap_or(DEFAULT_SNAPSHOT_BEFORE_S),
                    after_s.unwrap_or(0.0),
                )
                .map(|path| {
                    let mut m = serde_json::Map::new();
                    m.insert("file".into(), path.display().to_string().into());
                    m
                }),
        };
        let _ = reply.send(answer);
    }

    /// A marker with `label` at the latest sample (see [`DaemonCore::control`]).
    fn mark(&mut self, label: String) -> Reply {
        let Some(time_s) = self.last_time_s else {
            return Err("no sample received yet: nothing to mark".into());
        };
        let snap = self.eval.snapshot();
        let segment = self
            .markers_segment
            .then(|| snap.segment.map_or(snap.segments_closed, |open| open + 1));
        let marker = Marker {
            time_s,
            label: label.clone(),
        };
        self.handle(Tagged {
            source: ACCEL_SOURCE,
            event: SourceEvent::Marker(marker),
        });
        let mut m = serde_json::Map::new();
        m.insert("label".into(), label.into());
        m.insert("time_s".into(), time_s.into());
        m.insert("segment".into(), segment.into());
        Ok(m)
    }

    /// `ctl status`: `source` (the accelerometer's state: `starting`, `connected`,
    /// `disconnected`), `samples` (received), `file` (being recorded), `segment` (`{index,
    /// label}` of the open one, or null), `free_disk_bytes` (the recorder's last reading),
    /// `queue_drops` (events the recorder's queue dropped), `live_drops` (the live view's),
    /// `alarms` (active alarms; empty: no triggers yet), `data_time_s` (since the first
    /// sample), and with `[upload]` `upload` ([`crate::upload::UploadStatus`]: state, queued,
    /// in_progress, done, failed, retries, bytes_uploaded, journal_errors, last_error).
    pub fn status(&self) -> serde_json::Map<String, serde_json::Value> {
        use serde_json::json;
        let snap = self.eval.snapshot();
        let rec = self.out.recorder.status();
        let segment = snap
            .segment
            .map(|i| json!({"index": i, "label": snap.segment_label}));
        let mut m = serde_json::Map::new();
        m.insert("source".into(), self.source_state.into());
        m.insert("samples".into(), self.samples.into());
        m.insert(
            "file".into(),
            rec.file.map(|f| f.display().to_string()).into(),
        );
        m.insert("segment".into(), segment.into());
        m.insert("free_disk_bytes".into(), rec.free_disk_bytes.into());
        m.insert("queue_drops".into(), self.out.recorder.drops().into());
        m.insert(
            "live_drops".into(),
            self.out.live.as_ref().map_or(0, |l| l.drops()).into(),
        );
        m.insert(
            "alarms".into(),
            serde_json::to_value(self.active_alarms()).unwrap_or_else(|_| json!([])),
        );
        m.insert("data_time_s".into(), self.out.data_clock.elapsed_s().into());
        if let Some(f) = &self.upload_status {
            m.insert(
                "upload".into(),
                serde_json::to_value(f()).unwrap_or_default(),
            );
        }
        m
    }

    /// Samples since the last call (the systemd watchdog pings only while samples flow).
    pub fn take_samples_since_ping(&mut self) -> u64 {
        std::mem::take(&mut self.samples_since_ping)
    }

    /// The recorder port (tests read the inline recorder's files).
    pub fn recorder(&mut self) -> &mut R {
        &mut self.out.recorder
    }

    /// Evaluate the open segment, stop the live view, write the summary next to the results;
    /// the recorder port is handed back (to be finalised).
    pub fn stop(mut self) -> (Stopped, DriveSummary, R) {
        self.triggers
            .finish(&mut self.out.recorder, self.out.data_clock.now_ns());
        let (last, summary) = self.eval.finish();
        if let Some(seg) = last {
            self.out.publish(&seg);
        }
        let live_drops = self.out.live.as_ref().map_or(0, |l| l.drops());
        if let Some(l) = self.out.live.take() {
            l.stop();
        }
        let summary_path = self.out.results.path.with_extension("summary.json");
        let queue_drops = self.out.recorder.drops();
        // Events dropped with the recorder's queue full are in the summary too (only then:
        // the summary of a run without drops is the drive summary alone).
        let text = if queue_drops > 0 {
            let mut v = serde_json::to_value(&summary).unwrap_or_default();
            if let Some(m) = v.as_object_mut() {
                m.insert("recorder_queue_drops".into(), queue_drops.into());
            }
            serde_json::to_string_pretty(&v)
        } else {
            serde_json::to_string_pretty(&summary)
        };
        let summary_written =
            match write_atomically(&summary_path, text.unwrap_or_default().as_bytes()) {
                Ok(()) => true,
                Err(e) => {
                    tracing::error!("writing {}: {e}", summary_path.display());
                    false
                }
            };
        let stopped = Stopped {
            samples: self.samples,
            foreign_samples: self.foreign_samples,
            queue_drops,
            live_drops,
            results_path: self.out.results.path.clone(),
            results_lost: self.out.results.lost,
            summary_written,
        };
        (stopped, summary, self.out.recorder)
    }
}

/// Where the daemon's step sends things: the recorder port, the live view, the results file,
/// and the data clock that stamps them.
struct Outputs<R: RecordPort> {
    data_clock: DataClock,
    recorder: R,
    live: Option<LiveServer>,
    results: ResultsFile,
}

impl<R: RecordPort> Outputs<R> {
    /// Send a segment's results (at the data time) to the recording, the live view and the
    /// JSON Lines file, and log it.
    fn publish(&mut self, seg: &SegmentReport) {
        let time_ns = self.data_clock.now_ns();
        let json = report::segment_json(seg);
        if let Some(l) = self.live.as_mut() {
            l.result(&json, time_ns);
        }
        for d in qa_diagnostics(seg) {
            if let Some(l) = self.live.as_mut() {
                l.diagnostic(&d, time_ns);
            }
            self.recorder.event(SourceEvent::Diagnostic(d), false);
        }
        self.results.append(&json);
        self.recorder.result(time_ns as i64, json);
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
}

/// A closed segment's QA flags as `qa` diagnostics ([`crate::evaluate::qa::SegmentQa::flags`]),
/// the detail naming the segment and the check.
fn qa_diagnostics(seg: &SegmentReport) -> Vec<Diagnostic> {
    let failed = seg.quality.iter().any(|q| q == QaFlag::FAILED);
    seg.qa
        .flags(failed)
        .into_iter()
        .map(|q| Diagnostic {
            mono_time_ns: 0,
            detail: format!("segment {} ({}): qa/{}", seg.segment, seg.label, q.check),
            kind: DiagnosticKind::Qa(Box::new(q)),
        })
        .collect()
}

fn notify(state: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(state) {
        tracing::debug!("sd_notify: {e}");
    }
}

/// Write `bytes` to `path` whole or not at all: a temporary file in the same directory,
/// `fsync`, `rename` over `path`, then `fsync` of the directory (so the new name survives a power
/// cut). A failure leaves no partial file.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename survives a power cut only once the directory is synced too.
        match path.parent().filter(|d| !d.as_os_str().is_empty()) {
            Some(dir) => std::fs::File::open(dir)?.sync_all(),
            None => std::fs::File::open(".")?.sync_all(),
        }
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// The run's data clock: the latest sample's data time (`host_time_ns`, ns since the Unix
/// epoch), which stamps diagnostics, markers, results and metrics; and the metrics schedule.
struct DataClock {
    /// Host clock, for the time before the first sample.
    host: SharedClock,
    first_ns: Option<i64>,
    last_ns: Option<i64>,
    interval_ns: i64,
    next_metrics_ns: Option<i64>,
}

impl DataClock {
    fn new(interval_s: f64, host: SharedClock) -> Self {
        DataClock {
            host,
            first_ns: None,
            last_ns: None,
            interval_ns: (interval_s * 1e9).round().max(1.0) as i64,
            next_metrics_ns: None,
        }
    }

    fn sample(&mut self, host_time_ns: i64) {
        self.first_ns.get_or_insert(host_time_ns);
        self.last_ns = Some(host_time_ns);
    }

    /// Data time now: the latest sample's, the wall clock before the first.
    fn now_ns(&self) -> u64 {
        self.last_ns.unwrap_or_else(|| self.host.wall_ns()).max(0) as u64
    }

    /// Data time since the first sample, s.
    fn elapsed_s(&self) -> f64 {
        match (self.first_ns, self.last_ns) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// True once per `interval` of data time (first at the first sample + interval).
    fn metrics_due(&mut self) -> bool {
        let Some(t) = self.last_ns else { return false };
        let next = *self
            .next_metrics_ns
            .get_or_insert(t.saturating_add(self.interval_ns));
        if t < next {
            return false;
        }
        // Next slot after `t` (a data-time jump does not produce a burst of snapshots).
        self.next_metrics_ns = Some(next + ((t - next) / self.interval_ns + 1) * self.interval_ns);
        true
    }
}

/// One `/live/metrics` message (`docs/foxglove/live-metrics.schema.json`).
fn metrics_json(
    snap: &RunningSnapshot,
    clock: &DataClock,
    recorder_drops: u64,
    live: Option<&LiveServer>,
) -> String {
    #[derive(serde::Serialize)]
    struct Metrics<'a> {
        time_s: f64,
        #[serde(flatten)]
        snapshot: &'a RunningSnapshot,
        live_queue_drops: u64,
        recorder_queue_drops: u64,
    }
    serde_json::to_string(&Metrics {
        time_s: clock.elapsed_s(),
        snapshot: snap,
        live_queue_drops: live.map_or(0, |l| l.drops()),
        recorder_queue_drops: recorder_drops,
    })
    .expect("metrics serialise")
}

/// The next control command, or never without a control server.
async fn recv_control(rx: &mut Option<mpsc::Receiver<ControlRequest>>) -> Option<ControlRequest> {
    match rx {
        Some(r) => r.recv().await,
        None => std::future::pending().await,
    }
}

/// Wait for `sleep`; never if None.
async fn wait_opt(sleep: &mut Option<std::pin::Pin<Box<tokio::time::Sleep>>>) {
    match sleep {
        Some(s) => s.as_mut().await,
        None => std::future::pending().await,
    }
}

async fn sleep_until_opt(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

/// The per-run JSON Lines results file; I/O errors are logged and counted, never fatal to
/// recording. Lines are written whole: a line that fails (a full disk) is cut off again, so
/// the file never ends in half a line.
struct ResultsFile {
    dir: PathBuf,
    vehicle: String,
    path: PathBuf,
    /// Lines written or tried (the name is fixed from the first one on).
    lines: u64,
    /// Lines not written.
    lost: u64,
}

impl ResultsFile {
    /// `<dir>/<vehicle>_<UTC of time_ns>_results.jsonl`, a provisional name until
    /// [`ResultsFile::name_by_data_time`].
    fn new(dir: &Path, vehicle: &str, time_ns: i64) -> Self {
        ResultsFile {
            dir: dir.to_path_buf(),
            vehicle: vehicle.to_string(),
            path: Self::path_for(dir, vehicle, time_ns),
            lines: 0,
            lost: 0,
        }
    }

    fn path_for(dir: &Path, vehicle: &str, time_ns: i64) -> PathBuf {
        let t = chrono::DateTime::from_timestamp_nanos(time_ns);
        dir.join(format!(
            "{vehicle}_{}_results.jsonl",
            t.format("%Y%m%dT%H%M%SZ")
        ))
    }

    /// Name the file by the first sample's data time (ns since the epoch), the clock of the
    /// recording's file names; nothing is written before (lines come at segment ends), so
    /// no file is renamed.
    fn name_by_data_time(&mut self, data_ns: i64) {
        if self.lines == 0 {
            self.path = Self::path_for(&self.dir, &self.vehicle, data_ns);
        }
    }

    fn append(&mut self, line: &str) {
        self.lines += 1;
        let mut buf = Vec::with_capacity(line.len() + 1);
        buf.extend_from_slice(line.as_bytes());
        buf.push(b'\n');
        let r = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.path)
            .and_then(|mut f| {
                let len = f.metadata()?.len();
                f.write_all(&buf).inspect_err(|_| {
                    // Take back a partial line.
                    let _ = f.set_len(len);
                })
            });
        if let Err(e) = r {
            if self.lost == 0 {
                tracing::error!("writing results to {}: {e}", self.path.display());
            }
            self.lost += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::{Clock, ManualClock};
    use crate::config::SourceConfig;
    use crate::event::Sample;
    use crate::sources::synthetic::SyntheticSamples;
    use std::sync::Arc;

    /// 2026-01-01T00:00:00Z, ns.
    const T0_NS: i64 = 1_767_225_600_000_000_000;

    /// A source beside the accelerometer: one diagnostic, then a sample it should not send,
    /// then it fails.
    struct FailingAux;

    impl Source for FailingAux {
        fn kind(&self) -> &'static str {
            "aux"
        }

        fn build(&self, ctx: SourceContext) -> crate::sources::SourceTask {
            Box::pin(async move {
                let d = crate::event::Diagnostic {
                    mono_time_ns: ctx.mono_ns(),
                    kind: DiagnosticKind::Connected,
                    detail: "aux up".into(),
                };
                let _ = ctx.send(SourceEvent::Diagnostic(d)).await;
                let _ = ctx
                    .send(SourceEvent::Sample(Sample::vertical(0, None, 1.0)))
                    .await;
                Err("aux receiver lost".into())
            })
        }
    }

    /// Two sources on one queue: the replayed accelerometer and a source that fails. The
    /// failure does not stop recording; every replayed sample is recorded and evaluated, the
    /// second source's diagnostic is recorded, its sample is counted, and the run ends when the
    /// replay does — with an error that names the foreign sample.
    #[tokio::test]
    async fn several_sources_run_on_one_queue_and_only_the_accelerometer_ends_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/residential.mcap");
        let mut cfg = Config::from_toml(
            &format!(
                "[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\nspeed = 0.0\n\
                 [analysis]\nsegment = \"whole\"\nstiffness_n_per_mm = [20.0]\n",
                fixture.display().to_string()
            ),
            Path::new("two.toml"),
        )
        .unwrap();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        let mut daemon = Daemon::build(cfg, DaemonOptions::default()).unwrap();
        assert_eq!(daemon.add_source(Box::new(FailingAux)), SourceId(1));
        let mut running = daemon.start(DaemonContext::default()).unwrap();
        assert_eq!(running.run().await.unwrap(), StopReason::SourceEnded);
        let e = running.stop().await.unwrap_err().to_string();
        assert!(e.contains("1 samples came from a source other than"), "{e}");
        let files: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        assert_eq!(files.len(), 1);
        let report = crate::recording::inspect_file(&files[0]).unwrap();
        let count = |topic: &str| {
            report
                .channels
                .iter()
                .find(|c| c.topic == topic)
                .map_or(0, |c| c.message_count)
        };
        assert_eq!(
            count("/accel/raw"),
            60_000,
            "every replayed sample, none of aux's"
        );
        assert_eq!(count("/diagnostics"), 2, "the replay's and aux's Connected");
        assert_eq!(count("/results"), 1, "the whole replay as one segment");
    }

    /// A file sink whose writes wait while `stalled` is set (a disk that stops answering),
    /// telling through `waiting` that a write is held.
    struct StalledDisk {
        file: std::fs::File,
        gate: Arc<(std::sync::Mutex<bool>, std::sync::Condvar)>,
        waiting: Arc<std::sync::atomic::AtomicBool>,
    }

    impl StalledDisk {
        fn wait_while_stalled(&self) {
            let (stalled, cv) = &*self.gate;
            let mut s = stalled.lock().unwrap();
            while *s {
                self.waiting
                    .store(true, std::sync::atomic::Ordering::SeqCst);
                s = cv.wait(s).unwrap();
            }
        }
    }

    impl crate::recording::FileSink for StalledDisk {
        fn write_all_at(&mut self, offset: u64, bytes: &[u8]) -> std::io::Result<()> {
            self.wait_while_stalled();
            crate::recording::FileSink::write_all_at(&mut self.file, offset, bytes)
        }
        fn set_len(&mut self, len: u64) -> std::io::Result<()> {
            self.wait_while_stalled();
            crate::recording::FileSink::set_len(&mut self.file, len)
        }
        fn sync_data(&mut self) -> std::io::Result<()> {
            self.wait_while_stalled();
            crate::recording::FileSink::sync_data(&mut self.file)
        }
    }

    /// A disk writer that stalls while a fast replay (not lossless: speed > 0) runs: the
    /// recorder's queue overflows; the drop is counted (the recorder's stats, a `queue_drop`
    /// diagnostic in the file), reported (the log's "recording INCOMPLETE", the summary's
    /// `recorder_queue_drops`, the error) and `run` fails. The stall is released only after
    /// the replay has ended, so the overflow is certain (no sleep decides it).
    #[tokio::test]
    async fn a_stalled_disk_writer_overflows_the_queue_and_the_run_fails() {
        use std::sync::atomic::{AtomicBool, Ordering};
        let dir = tempfile::tempdir().unwrap();
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/residential.mcap");
        let mut cfg = Config::from_toml(
            &format!(
                "[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\nspeed = 1000.0\n\
                 [analysis]\nsegment = \"whole\"\nstiffness_n_per_mm = [20.0]\n\
                 [recorder]\nqueue_capacity = 256\nchunk_size_bytes = 1024\n",
                fixture.display().to_string()
            ),
            Path::new("stall.toml"),
        )
        .unwrap();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        let gate = Arc::new((std::sync::Mutex::new(false), std::sync::Condvar::new()));
        let waiting = Arc::new(AtomicBool::new(false));
        let (g, w) = (gate.clone(), waiting.clone());
        let mut daemon = Daemon::build(cfg, DaemonOptions::default()).unwrap();
        daemon.wrap_recording_files(Arc::new(move |file| {
            Box::new(StalledDisk {
                file,
                gate: g.clone(),
                waiting: w.clone(),
            }) as Box<dyn crate::recording::FileSink>
        }));
        let log = Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
        let l = log.clone();
        let _guard = tracing::subscriber::set_default(
            tracing_subscriber::fmt()
                .with_ansi(false)
                .with_writer(move || LogSink(l.clone()))
                .finish(),
        );
        let mut running = daemon.start(DaemonContext::default()).unwrap();
        // The first file is open (written before the stall); from now on the writer hangs at
        // its first chunk.
        *gate.0.lock().unwrap() = true;
        assert_eq!(running.run().await.unwrap(), StopReason::SourceEnded);
        // The writer thread wakes (at most a drain period after the first event), takes what
        // the queue held and is held at its first chunk: wait for that, then release it.
        let t0 = std::time::Instant::now();
        while !waiting.load(Ordering::SeqCst) {
            assert!(
                t0.elapsed() < std::time::Duration::from_secs(30),
                "the writer is held"
            );
            std::thread::yield_now();
        }
        *gate.0.lock().unwrap() = false;
        gate.1.notify_all();
        let e = running.stop().await.unwrap_err().to_string();
        let drops: u64 = e
            .split(" dropped with the recorder's queue full")
            .next()
            .and_then(|head| head.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{e}"));
        assert!(drops > 50_000, "60 000 samples, a 256-event queue: {e}");
        let log = String::from_utf8(log.lock().unwrap().clone()).unwrap();
        assert!(log.contains("recording INCOMPLETE"), "{log}");
        assert!(log.contains(&format!("queue_drops={drops}")), "{log}");
        let summary = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().ends_with(".summary.json"))
            .expect("a summary");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap();
        assert_eq!(summary["recorder_queue_drops"], drops);
        let files: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        let report = crate::recording::inspect_file(&files[0]).unwrap();
        assert!(
            report
                .diagnostics
                .get("queue_drop")
                .is_some_and(|n| *n >= 1),
            "{:?}",
            report.diagnostics
        );
    }

    /// A `MakeWriter` target for the captured log.
    struct LogSink(Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for LogSink {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// The daemon's step driven by a manual clock with an inline recorder: 1 kHz samples
    /// stamped from the clock, which moves 1 ms per sample. Flushes come exactly every
    /// `flush_interval_s` of clock time, files rotate every `max_file_duration_s` of log
    /// time, segments close every `segment_s` of data time — no thread, no sleep, so every
    /// count is exact.
    #[test]
    fn the_daemon_step_runs_on_the_manual_clock() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::default();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        cfg.recorder.vehicle = "clocked".into();
        cfg.vehicle.name = "clocked".into();
        cfg.recorder.flush_interval_s = 1.0;
        cfg.recorder.sync_interval_s = 5.0;
        cfg.recorder.max_file_duration_s = 20.0;
        cfg.analysis.segment_s = 10.0;
        cfg.analysis.stiffness_n_per_mm = vec![20.0];
        cfg.validate().unwrap();
        let clock = ManualClock::new(1_000_000_000, T0_NS);
        let (eval, warnings) = startup(&cfg, false).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        let recorder = Recorder::create_with(
            &cfg.recorder,
            &BTreeMap::new(),
            Arc::new(|_: &Path| Ok(u64::MAX)),
            clock.shared(),
        )
        .unwrap();
        let mut core = DaemonCore::new(&cfg, eval, clock.shared(), recorder, None, false);
        let results_path = core.results_path().to_path_buf();
        assert!(
            results_path.ends_with("clocked_20260101T000000Z_results.jsonl"),
            "the results file is named from the clock: {}",
            results_path.display()
        );
        let SourceConfig::Synthetic(synthetic) = &cfg.source else {
            panic!("the default source is synthetic")
        };
        let mut road = SyntheticSamples::new(synthetic).unwrap();
        let mut sample = |clock: &ManualClock| -> Tagged {
            let mut s: Sample = road.next_sample();
            s.host_time_ns = clock.wall_ns();
            s.mono_time_ns = clock.mono_ns();
            Tagged {
                source: ACCEL_SOURCE,
                event: SourceEvent::Sample(s),
            }
        };
        let segments = |p: &Path| {
            std::fs::read_to_string(p)
                .map(|t| t.lines().count())
                .unwrap_or(0)
        };
        // Samples at 0, 1, …, 999 ms of clock time: no flush yet.
        for _ in 0..1_000 {
            core.handle(sample(&clock));
            clock.advance_ns(1_000_000);
        }
        assert_eq!(core.recorder().stats().flushes, 0);
        // The sample at 1.000 s: the first flush.
        core.handle(sample(&clock));
        clock.advance_ns(1_000_000);
        assert_eq!(core.recorder().stats().flushes, 1);
        // Up to 45 s: a flush per second, a segment per 10 s, a file per 20 s.
        for _ in 1_001..45_000 {
            core.handle(sample(&clock));
            clock.advance_ns(1_000_000);
        }
        let stats = core.recorder().stats();
        assert_eq!(stats.samples_written, 45_000);
        assert!(
            (43..=45).contains(&stats.flushes),
            "a flush per second of clock time (rotations flush too): {}",
            stats.flushes
        );
        assert_eq!(stats.files_opened, 3, "files for 0–20 s, 20–40 s, 40– s");
        assert_eq!(
            segments(&results_path),
            4,
            "segments 0–10, …, 30–40 s closed"
        );
        // The flush due at 45.000 s, then a sample and a stopped clock (a stalled source):
        // no flush is due however often the recorder is asked, until a second has passed.
        core.recorder().tick().unwrap();
        let before = core.recorder().stats().flushes;
        core.handle(sample(&clock));
        for _ in 0..100 {
            core.recorder().tick().unwrap();
        }
        clock.advance_ns(999_999_999);
        core.recorder().tick().unwrap();
        assert_eq!(core.recorder().stats().flushes, before);
        clock.advance_ns(1);
        core.recorder().tick().unwrap();
        assert_eq!(core.recorder().stats().flushes, before + 1);

        let (stopped, summary, recorder) = core.stop();
        assert_eq!(stopped.samples, 45_001);
        assert_eq!(
            summary.segments, 5,
            "the open 40–45 s segment is evaluated at stop"
        );
        assert_eq!(segments(&results_path), 5);
        assert!(stopped.summary_written);
        let files = recorder.finish().unwrap();
        assert_eq!(files.len(), 3);
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "clocked_20260101T000000Z_000.mcap",
                "clocked_20260101T000020Z_001.mcap",
                "clocked_20260101T000040Z_002.mcap"
            ]
        );
    }

    /// A segment's QA flags reach the recording's `/diagnostics` (and, by the same call, the
    /// live view): a spike injected at 4.000 s gives one `qa` diagnostic `spikes` at the end of
    /// the segment, with its count and time; a clean segment gives none.
    #[test]
    fn a_segment_s_qa_flags_are_published_as_diagnostics() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::default();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        cfg.recorder.vehicle = "qa".into();
        cfg.vehicle.name = "qa".into();
        cfg.analysis.segment_s = 10.0;
        cfg.analysis.stiffness_n_per_mm = vec![20.0];
        cfg.validate().unwrap();
        let clock = ManualClock::new(1_000_000_000, T0_NS);
        let (eval, _) = startup(&cfg, false).unwrap();
        let recorder = Recorder::create_with(
            &cfg.recorder,
            &BTreeMap::new(),
            Arc::new(|_: &Path| Ok(u64::MAX)),
            clock.shared(),
        )
        .unwrap();
        let mut core = DaemonCore::new(&cfg, eval, clock.shared(), recorder, None, false);
        let SourceConfig::Synthetic(synthetic) = &cfg.source else {
            panic!("the default source is synthetic")
        };
        let mut road = SyntheticSamples::new(synthetic).unwrap();
        for i in 0..20_500 {
            let mut s: Sample = road.next_sample();
            if i == 4_000 {
                s.az_mps2 += 80.0;
            }
            s.host_time_ns = clock.wall_ns();
            s.mono_time_ns = clock.mono_ns();
            core.handle(Tagged {
                source: ACCEL_SOURCE,
                event: SourceEvent::Sample(s),
            });
            clock.advance_ns(1_000_000);
        }
        let (_, _, recorder) = core.stop();
        let mut flags = Vec::new();
        for f in recorder.finish().unwrap() {
            for ev in crate::recording::read_events(&f).unwrap() {
                if let Ok(crate::recording::RecordedEvent::Source(SourceEvent::Diagnostic(d))) = ev
                {
                    if let DiagnosticKind::Qa(q) = d.kind {
                        flags.push((d.detail, *q));
                    }
                }
            }
        }
        let spikes: Vec<_> = flags.iter().filter(|(_, q)| q.check == "spikes").collect();
        assert_eq!(spikes.len(), 1, "{flags:?}");
        let (detail, q) = spikes[0];
        assert!(detail.starts_with("segment 0 "), "{detail}");
        assert_eq!(q.count, 1);
        assert!((q.times_s[0] - 4.0).abs() < 1e-6, "{:?}", q.times_s);
        assert!(
            flags.iter().all(|(d, _)| d.starts_with("segment 0 ")),
            "the clean segments flag nothing: {flags:?}"
        );
    }

    /// One clock for every file name: a replay started on 2026-12-23 of data from
    /// 2026-01-01 names its recording files, its snapshot, its results and its summary by the
    /// data time (the first file too, which is created before its first sample under the wall
    /// clock and renamed at it), so sorted by name they are in data order.
    #[test]
    fn a_replays_files_are_all_named_by_the_data_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::default();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        cfg.recorder.vehicle = "soak".into();
        cfg.vehicle.name = "soak".into();
        cfg.recorder.max_file_duration_s = 10.0;
        cfg.recorder.snapshot_buffer_s = 5.0;
        cfg.analysis.segment_s = 10.0;
        cfg.analysis.stiffness_n_per_mm = vec![20.0];
        cfg.validate().unwrap();
        // The wall clock: 2026-12-23T15:25:53Z; the data: 2026-01-01T00:00:00Z on.
        let wall_ns = 1_798_039_553_000_000_000;
        let clock = ManualClock::new(1_000_000_000, wall_ns);
        let (eval, _) = startup(&cfg, false).unwrap();
        let recorder = Recorder::create_with(
            &cfg.recorder,
            &BTreeMap::new(),
            Arc::new(|_: &Path| Ok(u64::MAX)),
            clock.shared(),
        )
        .unwrap();
        let mut core = DaemonCore::new(&cfg, eval, clock.shared(), recorder, None, false);
        let SourceConfig::Synthetic(synthetic) = &cfg.source else {
            panic!("the default source is synthetic")
        };
        let mut road = SyntheticSamples::new(synthetic).unwrap();
        let mut snapshot = None;
        for i in 0..25_000i64 {
            let mut s: Sample = road.next_sample();
            s.host_time_ns = T0_NS + i * 1_000_000;
            s.mono_time_ns = clock.mono_ns();
            core.handle(Tagged {
                source: ACCEL_SOURCE,
                event: SourceEvent::Sample(s),
            });
            if i == 12_500 {
                snapshot = Some(core.snapshot(1.0, 1.0).unwrap());
            }
            clock.advance_ns(1_000);
        }
        let (stopped, _, recorder) = core.stop();
        let (files, stats, err) = recorder.finish_with_stats();
        assert!(err.is_none(), "{err:?}");
        let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
        let names: Vec<String> = files.iter().map(|f| name(f)).collect();
        assert_eq!(
            names,
            [
                "soak_20260101T000000Z_000.mcap",
                "soak_20260101T000010Z_001.mcap",
                "soak_20260101T000020Z_002.mcap"
            ]
        );
        assert_eq!(
            name(&snapshot.unwrap()),
            "soak_20260101T000011Z_snapshot.mcap"
        );
        assert_eq!(stats.snapshot_files.len(), 1);
        assert_eq!(
            name(&stopped.results_path),
            "soak_20260101T000000Z_results.jsonl"
        );
        assert!(stopped.results_path.exists());
        assert!(dir
            .path()
            .join("soak_20260101T000000Z_results.summary.json")
            .exists());
        let mut on_disk: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| name(&e.unwrap().path()))
            .filter(|n| n != "snapshots")
            .collect();
        on_disk.sort();
        assert!(
            on_disk.iter().all(|n| n.starts_with("soak_20260101T")),
            "no file named by the wall clock: {on_disk:?}"
        );
    }

    /// Metrics every interval of data time: the first one interval after the first sample,
    /// one per slot however the samples fall, and no burst after a jump in data time.
    #[test]
    fn metrics_are_due_once_per_interval_of_data_time() {
        let mut c = DataClock::new(0.5, crate::clock::SystemClock::shared());
        assert!(!c.metrics_due(), "nothing before the first sample");
        let t0 = 1_767_225_600_000_000_000i64;
        let mut due = Vec::new();
        for ms in 0..2_000i64 {
            c.sample(t0 + ms * 1_000_000);
            if c.metrics_due() {
                due.push(ms);
            }
        }
        assert_eq!(due, vec![500, 1000, 1500]);
        assert_eq!(c.now_ns(), (t0 + 1_999_000_000) as u64);
        assert!((c.elapsed_s() - 1.999).abs() < 1e-12);
        // A 10 s gap: one snapshot, then every 0.5 s again from there.
        c.sample(t0 + 12_000_000_000);
        assert!(c.metrics_due());
        c.sample(t0 + 12_100_000_000);
        assert!(!c.metrics_due());
        c.sample(t0 + 12_500_000_000);
        assert!(c.metrics_due());
    }

    /// `[gps]` runs beside the accelerometer: a gpsd that is not there (connection refused,
    /// retried) neither delays nor stops the recording, and the run ends with the replay.
    #[tokio::test]
    async fn a_gps_that_is_not_there_does_not_stop_the_recording() {
        let dir = tempfile::tempdir().unwrap();
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/residential.mcap");
        let mut cfg = Config::from_toml(
            &format!(
                "[source]\nkind = \"replay\"\n[source.replay]\nfiles = [{:?}]\nspeed = 0.0\n\
                 [analysis]\nsegment = \"whole\"\nstiffness_n_per_mm = [20.0]\n\
                 [gps]\nkind = \"gpsd\"\naddress = \"127.0.0.1:1\"\nreconnect_backoff_min_ms = 10\n",
                fixture.display().to_string()
            ),
            Path::new("gps.toml"),
        )
        .unwrap();
        cfg.recorder.output_dir = dir.path().to_path_buf();
        let daemon = Daemon::build(cfg, DaemonOptions::default()).unwrap();
        let kinds: Vec<&str> = daemon.sources.iter().map(|s| s.kind()).collect();
        assert_eq!(kinds, ["replay", "gps"]);
        let mut running = daemon.start(DaemonContext::default()).unwrap();
        assert_eq!(running.run().await.unwrap(), StopReason::SourceEnded);
        running.stop().await.unwrap();
        let files: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        let report = crate::recording::inspect_file(&files[0]).unwrap();
        let accel = report
            .channels
            .iter()
            .find(|c| c.topic == "/accel/raw")
            .map_or(0, |c| c.message_count);
        assert_eq!(accel, 60_000, "every replayed sample");
    }
}
