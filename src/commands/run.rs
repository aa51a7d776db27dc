//! `springride run`: the daemon. Source → bounded queue → (recorder, segmenter → evaluators →
//! results). With no config it runs the embedded default: the synthetic residential road at
//! real-time pace, recorded into `./recordings`.
//!
//! systemd integration (`Type=notify`): `READY=1` once the source reports its input open,
//! `WATCHDOG=1` pings only while samples flow, `STOPPING=1` on SIGTERM/SIGINT, after which the
//! open segment is evaluated and the MCAP file finalised with its summary and indexes.
//!
//! With `--live ADDR` (or `[live] bind`), a Foxglove WebSocket server ([`crate::live`]) shows
//! the drive as it is recorded; it stops with the daemon. Running per-variant metrics
//! ([`Evaluator::snapshot`]) go to `/live/metrics` in the recording (and live) every
//! `[live] metrics_interval_s` of data time.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use sd_notify::NotifyState;
use tokio::sync::mpsc;

use super::shared::{load_config, load_model, AnalysisFlags};
use crate::clock::{SharedClock, SystemClock};
use crate::config::{Config, SourceKind};
use crate::evaluate::evaluator::{Evaluator, RunningSnapshot};
use crate::evaluate::report;
use crate::event::{DiagnosticKind, SourceEvent};
use crate::live::LiveServer;
use crate::recording::TaskOptions;
use crate::recording::{RecorderHandle, RecorderTask};
use crate::sources::replay::{resolve_sample_rate_hz, ReplayOptions, RATE_TOLERANCE};
use crate::sources::{self, Shutdown, SourceContext};

/// Arguments of `springride run`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride run
  springride run --config /etc/springride/serial.toml
  springride run --config config/replay.toml --duration 60 --output-dir /tmp/rec
  springride run --live 127.0.0.1:8765

With no config: the synthetic residential road at real-time pace, recorded into ./recordings,
analysed in 60 s segments. With --live, watch it in Foxglove: ws://127.0.0.1:8765.")]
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
    /// Serve a Foxglove live view on IP:PORT (overrides `[live] bind`; port 0 = any free port).
    #[arg(long, value_name = "IP:PORT")]
    pub live: Option<String>,
    #[command(flatten)]
    pub flags: AnalysisFlags,
}

/// Events taken from the source queue at once, at most.
const BURST_MAX: usize = 512;

/// Run `springride run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = load_config(args.config.as_deref(), &args.flags)?;
    if let Some(dir) = &args.output_dir {
        cfg.recorder.output_dir = dir.clone();
    }
    if let Some(addr) = &args.live {
        cfg.live.bind = Some(addr.clone());
        cfg.live.validate().context("--live")?;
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
    rt.block_on(daemon(
        cfg,
        config_text,
        args.duration,
        args.flags.force_sample_rate,
    ))
}

/// The sample rate the evaluator is built for: the source's (configured for live DAQs and the
/// synthetic road, measured for replayed files). A given `analysis.sample_rate_hz` /
/// `--sample-rate-hz` must agree with it within 1 % unless `force`.
pub fn model_sample_rate_hz(cfg: &Config, force: bool) -> anyhow::Result<f64> {
    let given = cfg.analysis.sample_rate_hz;
    let (source_fs, what) = match cfg.source.kind {
        SourceKind::Synthetic => (
            cfg.source.synthetic.sample_rate_hz,
            "source.synthetic.sample_rate_hz",
        ),
        SourceKind::Replay => {
            let r = cfg.source.replay.as_ref().context("[source.replay]")?;
            let opts = cfg.replay_options();
            let given = r.sample_rate_hz.or(given);
            return Ok(resolve_sample_rate_hz(&r.files[0], &opts, given, force)?);
        }
        SourceKind::Serial => (
            cfg.source
                .serial
                .as_ref()
                .context("[source.serial]")?
                .sample_rate_hz,
            "source.serial.sample_rate_hz",
        ),
        SourceKind::Can => (
            cfg.source
                .can
                .as_ref()
                .context("[source.can]")?
                .sample_rate_hz,
            "source.can.sample_rate_hz",
        ),
    };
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

/// What `run` checks and builds before its source starts (shared with `validate`, so a
/// config that validates starts): every replayed file opens and its header parses, the sample
/// rate is known and consistent, the segments file and the model load, the evaluator builds.
/// Returns the evaluator and warnings (a serial device that is not there yet).
pub fn startup(cfg: &Config, force_sample_rate: bool) -> anyhow::Result<(Evaluator, Vec<String>)> {
    let mut warnings = Vec::new();
    match cfg.source.kind {
        SourceKind::Replay => {
            let r = cfg.source.replay.as_ref().context("[source.replay]")?;
            let opts = cfg.replay_options();
            for f in &r.files {
                sources::replay::open_file(f, &opts).context("source.replay.files")?;
            }
        }
        SourceKind::Serial => {
            let s = cfg.source.serial.as_ref().context("[source.serial]")?;
            if !s.device.exists() {
                warnings.push(format!(
                    "source.serial.device {} does not exist (yet): the daemon will wait for it",
                    s.device.display()
                ));
            }
        }
        SourceKind::Can | SourceKind::Synthetic => {}
    }
    let fs = model_sample_rate_hz(cfg, force_sample_rate)?;
    let specs = match &cfg.analysis.segments_file {
        Some(p) => Some(
            crate::evaluate::segment::read_segments_file(p).context("analysis.segments_file")?,
        ),
        None => None,
    };
    let model = load_model(&cfg.analysis).context("analysis.model")?;
    let eval = Evaluator::new(&cfg.analysis, fs, specs, model)?;
    Ok((eval, warnings))
}

async fn daemon(
    cfg: Config,
    config_text: String,
    duration_s: Option<f64>,
    force_sample_rate: bool,
) -> anyhow::Result<()> {
    let (mut eval, warnings) = startup(&cfg, force_sample_rate)?;
    for w in warnings {
        tracing::warn!("{w}");
    }
    let fs = eval.sample_rate_hz();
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

    let mut live = match &cfg.live.bind {
        Some(_) => {
            let l = LiveServer::start(&cfg.live).context("starting the live view")?;
            tracing::info!(
                addr = %l.local_addr(),
                "live view: open ws://{} in Foxglove",
                l.local_addr()
            );
            Some(l)
        }
        None => None,
    };
    let mut data_clock = DataClock::new(cfg.live.metrics_interval_s, clock.clone());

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

    // Events are taken in bursts (a DAQ read, the synthetic source's 50 ms burst): one pass of
    // the select per burst, not per sample.
    let mut burst: Vec<SourceEvent> = Vec::with_capacity(BURST_MAX);
    // Made once, not per pass of the select: a fresh timer entry and signal listener per burst
    // cost more than the burst's samples.
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let deadline_sleep = sleep_until_opt(deadline);
    tokio::pin!(deadline_sleep);
    loop {
        tokio::select! {
            n = rx.recv_many(&mut burst, BURST_MAX) => {
                if n == 0 { break }
                for ev in burst.drain(..) {
                match &ev {
                    SourceEvent::Sample(s) => {
                        samples += 1;
                        samples_since_ping += 1;
                        data_clock.sample(s.host_time_ns);
                        if let Some(l) = live.as_mut() {
                            l.sample(s);
                        }
                    }
                    SourceEvent::Diagnostic(d) => {
                        if matches!(d.kind, DiagnosticKind::Connected) && !ready {
                            ready = true;
                            notify(&[NotifyState::Ready, NotifyState::Status("recording")]);
                            tracing::info!("input open: {}", d.detail);
                        } else {
                            tracing::warn!(kind = d.kind.name(), "{}", d.detail);
                        }
                        if let Some(l) = live.as_mut() {
                            l.diagnostic(d, data_clock.now_ns());
                        }
                    }
                    SourceEvent::Marker(m) => {
                        tracing::info!(label = %m.label, "segment marker");
                        if let Some(l) = live.as_mut() {
                            l.marker(m, data_clock.now_ns());
                        }
                    }
                }
                if let Some(seg) = eval.push_event(&ev) {
                    publish(&seg, data_clock.now_ns(), &recorder, live.as_mut(), &mut results);
                }
                if data_clock.metrics_due() {
                    let snap = eval.snapshot();
                    let json = metrics_json(&snap, &data_clock, &recorder, live.as_ref());
                    let t = data_clock.now_ns();
                    recorder.send_metrics(t as i64, json.clone());
                    if let Some(l) = live.as_mut() {
                        l.metrics(&json, t);
                    }
                }
                if lossless {
                    recorder.send_event_blocking(ev);
                } else {
                    recorder.send_event(ev);
                }
                }
                if rx.is_empty() {
                    // The source's burst is handled: hand the batched samples to the live view.
                    if let Some(l) = live.as_mut() {
                        l.flush();
                    }
                }
            }
            _ = watchdog_tick.tick(), if watchdog.is_some() => {
                if samples_since_ping > 0 {
                    notify(&[NotifyState::Watchdog]);
                    samples_since_ping = 0;
                }
            }
            _ = sigterm.recv() => { tracing::info!("SIGTERM: finishing"); break; }
            _ = &mut ctrl_c => { tracing::info!("SIGINT: finishing"); break; }
            _ = &mut deadline_sleep => { tracing::info!("duration reached: finishing"); break; }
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
        publish(
            &seg,
            data_clock.now_ns(),
            &recorder,
            live.as_mut(),
            &mut results,
        );
    }
    let live_drops = live.as_ref().map_or(0, |l| l.drops());
    if let Some(l) = live.take() {
        l.stop();
    }
    let drops = recorder.drops();
    drop(recorder);
    let (files, stats, finish_err) = recorder_join.finish_with_stats().await;
    let lost = stats.samples_not_written + stats.events_not_written + stats.queue_drops;
    if lost == 0 && finish_err.is_none() {
        for f in &files {
            tracing::info!(file = %f.display(), "recording finalised");
        }
    } else {
        tracing::error!(
            samples_not_written = stats.samples_not_written,
            events_not_written = stats.events_not_written,
            queue_drops = stats.queue_drops,
            write_errors = stats.write_errors,
            files = ?files,
            "recording INCOMPLETE: data was lost (every file stays readable up to its last complete chunk)"
        );
    }
    tracing::info!(
        samples,
        queue_drops = drops,
        live_queue_drops = live_drops,
        segments = summary.segments,
        "springride stopped"
    );
    let summary_path = results_path.with_extension("summary.json");
    let summary_ok = match write_atomically(
        &summary_path,
        serde_json::to_string_pretty(&summary)
            .unwrap_or_default()
            .as_bytes(),
    ) {
        Ok(()) => true,
        Err(e) => {
            tracing::error!("writing {}: {e}", summary_path.display());
            false
        }
    };
    if let Some(Err(e)) = source_result {
        return Err(e.context("source failed"));
    }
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
    if results.lost > 0 || !summary_ok {
        anyhow::bail!(
            "{} result lines could not be written to {}{}",
            results.lost,
            results.path.display(),
            if summary_ok {
                ""
            } else {
                "; the summary file was not written"
            }
        );
    }
    Ok(())
}

/// Write `bytes` to `path` whole or not at all: a temporary file in the same directory,
/// `fsync`, then `rename` over `path`. A failure leaves no partial file.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// Send a segment's results (at data time `time_ns`) to the MCAP results channel, the live
/// view and the JSON Lines file, and log it.
fn publish(
    seg: &crate::evaluate::evaluator::SegmentReport,
    time_ns: u64,
    recorder: &RecorderHandle,
    live: Option<&mut LiveServer>,
    results: &mut ResultsFile,
) {
    let json = report::segment_json(seg);
    recorder.send_result(time_ns as i64, json.clone());
    if let Some(l) = live {
        l.result(&json, time_ns);
    }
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
    recorder: &RecorderHandle,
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
        recorder_queue_drops: recorder.drops(),
    })
    .expect("metrics serialise")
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
    path: PathBuf,
    /// Lines not written.
    lost: u64,
}

impl ResultsFile {
    fn new(path: &Path) -> Self {
        ResultsFile {
            path: path.to_path_buf(),
            lost: 0,
        }
    }

    fn append(&mut self, line: &str) {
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
    use super::DataClock;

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
}
