//! Live view: a Foxglove WebSocket server inside the daemon (Foxglove SDK, crate `foxglove`;
//! subprotocol `foxglove.sdk.v1`), so the engineer in the passenger seat watches the drive in
//! the Foxglove app (`Open connection → Foxglove WebSocket → ws://HOST:PORT`).
//!
//! Channels — the recording's topics and schemas, so one layout serves live and recorded data:
//!
//! | topic             | encoding | schema                                   |
//! |-------------------|----------|------------------------------------------|
//! | `/accel/raw`      | protobuf | `springride.AccelSample` (every `accel_decimation`-th sample) |
//! | `/diagnostics`    | protobuf | `springride.Diagnostic`                  |
//! | `/log`            | protobuf | `foxglove.Log` (the Log panel)           |
//! | `/markers`        | protobuf | `springride.SegmentMarker`               |
//! | `/events`         | protobuf | `foxglove.Event`                         |
//! | `/gps`            | protobuf | `foxglove.LocationFix` (the Map panel)   |
//! | `/results`        | json     | `springride.SegmentResult` (jsonschema), as each segment closes |
//! | `/live/metrics`   | json     | `springride.LiveMetrics` (jsonschema), every `metrics_interval_s` |
//!
//! Every message's log time is its data time (ns since the Unix epoch), as in the recording.
//!
//! Isolation: the daemon only `try_send`s into a bounded queue ([`LiveConfig::queue_capacity`]
//! messages — samples travel in batches, handed over when the daemon has drained its source
//! queue and they span [`SAMPLE_HOLD_NS`] (held at most [`SAMPLE_HOLD`]), so the live thread
//! wakes at most once per source burst (every other of the synthetic road's), not per sample;
//! position fixes ride in the next burst's batch, in their place among the samples, so they
//! do not wake it either; `/accel/raw`, `/gps`, `/results` and `/live/metrics` messages are
//! not sent while no client subscribes; a full queue drops the message and counts its
//! events, [`LiveServer::drops`]); one thread
//! (`springride-live`, its own single-threaded tokio runtime) encodes, publishes and runs the
//! server. Each client has the SDK's bounded backlog ([`LiveConfig::client_backlog`]
//! messages), which drops the oldest messages for a slow or stalled client. So neither a slow
//! client nor the server can block acquisition or recording, and memory stays bounded.
//! Nothing is encoded for a channel no client subscribes to.
//!
//! The last [`LOG_REPLAY`] `/log` messages are kept and sent to each new `/log` subscriber,
//! so an engineer who connects mid-drive sees in the Log panel what happened before (the
//! source's `connected`, earlier gaps or CRC errors).
//!
//! Alarms ([`LiveServer::alarm`]): a WARNING `foxglove.Log` on `/log`, a `/diagnostics`
//! message, a `foxglove.Event` on `/events`, and a WebSocket status (level warning, id
//! `alarm/<trigger>`; the app's problems list) that stays until the alarm clears (removed
//! then; sent again to a client that subscribes to `/log` while it is in force). Annotations
//! ([`LiveServer::annotation`]: trigger firings, as recorded) go to `/events`.
//!
//! Services ([`LiveServices`], with `[live] allow_control`): the SDK's services capability,
//! JSON requests and responses (request and response encoding `json`, JSON Schemas given by
//! the caller); a call is handed to the caller's [`ServiceHandler`] on the live thread (it
//! must not block) and answered when its [`ServiceAnswer`] is called (an error is a service
//! call failure with the text).

use std::collections::{BTreeMap, VecDeque};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use foxglove::{PartialMetadata, RawChannel, Schema};
use prost::Message as _;
use serde::{Deserialize, Serialize};
use tokio::sync::{mpsc, oneshot};

use crate::event::{Diagnostic, Fix, Marker, Sample};
use crate::field_error::FieldError as ConfigError;
use crate::recording::schema::{
    self, diagnostic_to_pb, AccelSamplePb, SegmentMarkerPb, DIAGNOSTIC_SCHEMA, MARKER_SCHEMA,
    METRICS_JSON_SCHEMA, METRICS_SCHEMA, RESULT_JSON_SCHEMA, RESULT_SCHEMA, SAMPLE_SCHEMA,
    TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_GPS, TOPIC_LOG, TOPIC_MARKERS,
    TOPIC_METRICS, TOPIC_RESULTS,
};
use crate::recording::Annotation;

/// `/log` messages kept for new subscribers.
pub const LOG_REPLAY: usize = 100;

/// `[live]`: the live view (off unless `bind` is set) and the running-metrics interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiveConfig {
    /// `IP:PORT` to serve on, e.g. `127.0.0.1:8765` (port 0: any free port). None: no server.
    pub bind: Option<String>,
    /// Publish every n-th sample on `/accel/raw` (1 = full rate; e.g. 10 for a remote viewer).
    pub accel_decimation: u32,
    /// Events queued between the daemon and the live thread; beyond, dropped and counted.
    pub queue_capacity: usize,
    /// Messages buffered per client; a client that falls behind loses the oldest.
    pub client_backlog: usize,
    /// Data-time interval of the `/live/metrics` snapshots (live and recorded), s.
    pub metrics_interval_s: f64,
    /// Offer the control commands (`springride ctl`'s) as WebSocket services. On a bind that
    /// is not loopback only with `token_file`.
    pub allow_control: bool,
    /// The bearer token the services require (`"token"` in every request's JSON): its first
    /// line, at least 16 characters; the file must not be readable by others.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token_file: Option<PathBuf>,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            bind: None,
            accel_decimation: 1,
            queue_capacity: 8192,
            client_backlog: 2048,
            metrics_interval_s: 0.5,
            allow_control: false,
            token_file: None,
        }
    }
}

impl LiveConfig {
    /// Check every field; errors name it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bind = self.bind.as_deref().map(parse_bind).transpose()?;
        if self.allow_control {
            match bind {
                None => {
                    return Err(ConfigError::new(
                        "live.allow_control",
                        "needs live.bind (the live view the services are offered on)".to_string(),
                    ))
                }
                Some(b) if !b.ip().is_loopback() && self.token_file.is_none() => {
                    return Err(ConfigError::new(
                        "live.allow_control",
                        format!(
                            "refused on live.bind = {b} (not loopback: anyone who can reach it \
                             could control the recorder) without live.token_file"
                        ),
                    ))
                }
                Some(_) => {}
            }
        } else if self.token_file.is_some() {
            return Err(ConfigError::new(
                "live.token_file",
                "only goes with live.allow_control = true".to_string(),
            ));
        }
        if self.accel_decimation == 0 {
            return Err(ConfigError::new(
                "live.accel_decimation",
                "must be ≥ 1 (1 = every sample)".to_string(),
            ));
        }
        if self.queue_capacity == 0 || self.client_backlog == 0 {
            return Err(ConfigError::new(
                if self.queue_capacity == 0 {
                    "live.queue_capacity"
                } else {
                    "live.client_backlog"
                },
                "must be ≥ 1".to_string(),
            ));
        }
        if !(self.metrics_interval_s.is_finite() && (0.01..=1.0).contains(&self.metrics_interval_s))
        {
            return Err(ConfigError::new(
                "live.metrics_interval_s",
                format!(
                    "must be 0.01–1 s (metrics at least once a second), got {}",
                    self.metrics_interval_s
                ),
            ));
        }
        Ok(())
    }
}

fn parse_bind(b: &str) -> Result<SocketAddr, ConfigError> {
    b.parse::<SocketAddr>().map_err(|e| {
        ConfigError::new(
            "live.bind",
            format!("expected IP:PORT such as 127.0.0.1:8765, got {b:?} ({e})"),
        )
    })
}

/// Errors starting the live server.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("live view on {bind}: {message}")]
    Start { bind: String, message: String },
}

/// Samples batched before they cross to the live thread, at most: two of the synthetic road's
/// 50 ms bursts at 1 kHz ([`SAMPLE_HOLD_NS`]) in one message, so one wake-up of the live thread
/// (a queue of `queue_capacity` such messages holds at most 80 B × 128 each).
const SAMPLE_BATCH: usize = 128;

/// How long fixes without samples are held at most ([`LiveServer::burst_done`]): two of the
/// synthetic source's bursts.
pub const FIX_HOLD: Duration = Duration::from_millis(100);

/// How long samples spanning less than [`SAMPLE_HOLD_NS`] are held at most when no burst
/// follows ([`LiveServer::burst_done`]; a source that stalls). Longer than [`FIX_HOLD`]: the
/// hold's timer is armed at every other burst and dropped at the next, and tokio's timer wheel
/// wakes the thread at the start of the 64 ms slot a deadline falls in; from 250 ms that is
/// always after the next 50 ms burst (with 100 ms: +4 wake-ups/s, measured).
pub const SAMPLE_HOLD: Duration = Duration::from_millis(250);

/// Samples are held for the next source burst while they span less than this much host time
/// (25 ms): a source delivering bursts of 50 ms (the synthetic road's) crosses to the live
/// thread every other burst, one wake-up and one WebSocket write per 100 ms; a source's
/// bursts of ≥ 25 ms are not held.
pub const SAMPLE_HOLD_NS: i64 = 25_000_000;

enum LiveMsg {
    /// Samples, and the fixes that came among them: `(i, fix)` goes before `samples[i]`
    /// (`i == samples.len()`: after the last).
    Batch(Vec<Sample>, Vec<(usize, Box<Fix>)>),
    Alarm(Box<Alarm>),
    Annotation(Box<Annotation>, u64),
    Diagnostic(Diagnostic, u64),
    Marker(Marker, u64),
    Result(String, u64),
    Metrics(String, u64),
}

/// An alarm raised or cleared (see [`LiveServer::alarm`]).
struct Alarm {
    trigger: String,
    text: String,
    time_ns: u64,
    active: bool,
}

/// A service call's answer: the response (JSON bytes) or the error text. Call it once.
pub type ServiceAnswer = Box<dyn FnOnce(Result<Vec<u8>, String>) + Send>;

/// Handles a call of service `name` with its request payload; runs on the live thread, so it
/// must not block (hand the work over and answer later).
pub type ServiceHandler = Arc<dyn Fn(&str, &[u8], ServiceAnswer) + Send + Sync>;

/// One service: its name and the JSON Schemas of its request and response.
#[derive(Debug, Clone)]
pub struct LiveService {
    pub name: String,
    /// The service schema's name (e.g. `springride/Mark`).
    pub schema_name: String,
    pub request_schema: String,
    pub response_schema: String,
}

/// The services the live view offers and what answers them.
#[derive(Clone)]
pub struct LiveServices {
    pub services: Vec<LiveService>,
    pub handler: ServiceHandler,
}

/// The SDK's handler: hands the call to the [`ServiceHandler`].
struct CallHandler(ServiceHandler);

impl foxglove::websocket::service::Handler for CallHandler {
    fn call(
        &self,
        request: foxglove::websocket::service::Request,
        responder: foxglove::websocket::service::Responder,
    ) {
        let name = request.service_name().to_string();
        (self.0)(
            &name,
            request.payload(),
            Box::new(move |r: Result<Vec<u8>, String>| responder.respond(r)),
        );
    }
}

/// The daemon's side of the live view: cheap, non-blocking publishing calls.
pub struct LiveServer {
    tx: mpsc::Sender<LiveMsg>,
    drops: Arc<AtomicU64>,
    addr: SocketAddr,
    decimation: u32,
    phase: u32,
    batch: Vec<Sample>,
    /// Fixes batched with the samples (see [`LiveMsg::Batch`]).
    fixes: Vec<(usize, Box<Fix>)>,
    /// Does a client subscribe to `/accel/raw`? Looked at once per batch (at each flush), not
    /// per sample: a new subscriber's samples start with the next batch.
    accel_on: bool,
    /// `/accel/raw` and `/gps`: with no subscriber, their events are not sent to the live
    /// thread at all (it would drop them), so it is not woken for them. None: always sent.
    accel: Option<Arc<RawChannel>>,
    gps: Option<Arc<RawChannel>>,
    /// `/results` and `/live/metrics`, likewise (neither is replayed to a later subscriber).
    results: Option<Arc<RawChannel>>,
    metrics: Option<Arc<RawChannel>>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LiveServer {
    /// Start the server thread and bind `cfg.bind` (which must be set). Returns once the
    /// socket listens, so a bad address is an error here, not later.
    /// `services`: offered to clients (with `allow_control`).
    pub fn start(
        cfg: &LiveConfig,
        services: Option<LiveServices>,
    ) -> Result<LiveServer, LiveError> {
        cfg.validate()?;
        let bind_text = cfg.bind.clone().unwrap_or_default();
        let bind = parse_bind(&bind_text)?;
        let start_err = |message: String| LiveError::Start {
            bind: bind_text.clone(),
            message,
        };
        let (tx, rx) = mpsc::channel(cfg.queue_capacity);
        let (stop_tx, stop_rx) = oneshot::channel();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let backlog = cfg.client_backlog;
        let thread = std::thread::Builder::new()
            .name("springride-live".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("tokio runtime: {e}")));
                        return;
                    }
                };
                rt.block_on(serve(bind, backlog, services, rx, stop_rx, ready_tx));
            })
            .map_err(|e| start_err(format!("cannot start the thread: {e}")))?;
        let ready = match ready_rx.recv() {
            Ok(Ok(ready)) => ready,
            Ok(Err(message)) => return Err(start_err(message)),
            Err(_) => return Err(start_err("server thread ended".into())),
        };
        Ok(LiveServer {
            tx,
            drops: Arc::new(AtomicU64::new(0)),
            addr: SocketAddr::new(bind.ip(), ready.port),
            decimation: cfg.accel_decimation.max(1),
            phase: 0,
            batch: Vec::with_capacity(SAMPLE_BATCH),
            fixes: Vec::new(),
            accel_on: ready.accel.has_sinks(),
            accel: Some(ready.accel),
            gps: Some(ready.gps),
            results: Some(ready.results),
            metrics: Some(ready.metrics),
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// The address the server listens on (the actual port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Events dropped so far because the live queue was full.
    pub fn drops(&self) -> u64 {
        self.drops.load(Ordering::Relaxed)
    }

    fn offer(&self, m: LiveMsg) {
        let events = match &m {
            LiveMsg::Batch(b, f) => (b.len() + f.len()) as u64,
            _ => 1,
        };
        if self.tx.try_send(m).is_err() {
            self.drops.fetch_add(events, Ordering::Relaxed);
        }
    }

    /// A sample (every `accel_decimation`-th is published; its log time is `host_time_ns`).
    /// Batched: call [`LiveServer::flush`] when no more samples are waiting.
    pub fn sample(&mut self, s: &Sample) {
        let publish = self.phase == 0;
        self.phase += 1;
        if self.phase == self.decimation {
            self.phase = 0;
        }
        if publish && self.accel_on {
            self.batch.push(*s);
            if self.batch.len() == SAMPLE_BATCH {
                self.flush();
            }
        }
    }

    /// Hand the batched samples and fixes to the live thread.
    pub fn flush(&mut self) {
        if !self.batch.is_empty() || !self.fixes.is_empty() {
            let b = std::mem::replace(&mut self.batch, Vec::with_capacity(SAMPLE_BATCH));
            let f = std::mem::take(&mut self.fixes);
            self.offer(LiveMsg::Batch(b, f));
        }
        self.accel_on = subscribed(&self.accel);
    }

    /// The daemon has drained its sources' queue: hand the samples over once they span
    /// [`SAMPLE_HOLD_NS`] of host time (the last sample's against the first held). Fixes
    /// alone, and samples spanning less, are held for the next burst (one wake-up of the live
    /// thread and one WebSocket write per 25 ms or more of samples, not one per source burst
    /// and one more per fix); returns how long they may wait if some are held
    /// ([`SAMPLE_HOLD`] for samples, [`FIX_HOLD`] for fixes alone): the caller flushes them
    /// ([`LiveServer::flush`]) then if no burst came.
    pub fn burst_done(&mut self) -> Option<Duration> {
        let hold = match (self.batch.first(), self.batch.last()) {
            (Some(first), Some(last)) => (last.host_time_ns.saturating_sub(first.host_time_ns)
                < SAMPLE_HOLD_NS)
                .then_some(SAMPLE_HOLD),
            _ => (!self.fixes.is_empty()).then_some(FIX_HOLD),
        };
        if hold.is_none() {
            self.flush();
        }
        hold
    }

    /// A diagnostic at data time `time_ns` (on `/diagnostics` and `/log`).
    pub fn diagnostic(&mut self, d: &Diagnostic, time_ns: u64) {
        self.flush();
        self.offer(LiveMsg::Diagnostic(d.clone(), time_ns));
    }

    /// A segment marker at data time `time_ns` (on `/markers` and `/events`).
    pub fn marker(&mut self, m: &Marker, time_ns: u64) {
        self.flush();
        self.offer(LiveMsg::Marker(m.clone(), time_ns));
    }

    /// A position fix at its data time (on `/gps`, as `foxglove.LocationFix`).
    pub fn fix(&mut self, f: &Fix) {
        if !subscribed(&self.gps) {
            return;
        }
        // Batched with the samples, in order (see [`LiveServer::burst_done`]).
        self.fixes.push((self.batch.len(), Box::new(f.clone())));
    }

    /// An alarm of trigger `trigger` raised (`active`) or cleared, at data time `time_ns`:
    /// `/log` (WARNING when raised, INFO when cleared), `/diagnostics`, `/events`, and the
    /// WebSocket status `alarm/<trigger>` while it is in force.
    pub fn alarm(&mut self, trigger: &str, text: String, time_ns: u64, active: bool) {
        self.flush();
        self.offer(LiveMsg::Alarm(Box::new(Alarm {
            trigger: trigger.to_string(),
            text,
            time_ns,
            active,
        })));
    }

    /// An annotation (a trigger's firing) on `/events`, at data time `time_ns`.
    pub fn annotation(&mut self, a: &Annotation, time_ns: u64) {
        self.flush();
        self.offer(LiveMsg::Annotation(Box::new(a.clone()), time_ns));
    }

    /// A segment's result (JSON, `springride.SegmentResult`) at data time `time_ns`.
    pub fn result(&mut self, json: &str, time_ns: u64) {
        if !subscribed(&self.results) {
            return;
        }
        self.flush();
        self.offer(LiveMsg::Result(json.to_string(), time_ns));
    }

    /// A running-metrics snapshot (JSON, `springride.LiveMetrics`) at data time `time_ns`.
    pub fn metrics(&mut self, json: &str, time_ns: u64) {
        if !subscribed(&self.metrics) {
            return;
        }
        self.flush();
        self.offer(LiveMsg::Metrics(json.to_string(), time_ns));
    }

    /// Publish what is queued, close every client connection and stop the server (the SDK's
    /// server outlives its handle otherwise). Waits at most ~3 s.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.flush();
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Does a client subscribe to `ch` (None: as if one did)?
fn subscribed(ch: &Option<Arc<RawChannel>>) -> bool {
    ch.as_ref().is_none_or(|c| c.has_sinks())
}

/// The server's channels.
struct Channels {
    accel: Arc<RawChannel>,
    diagnostics: Arc<RawChannel>,
    log: Arc<RawChannel>,
    markers: Arc<RawChannel>,
    events: Arc<RawChannel>,
    gps: Arc<RawChannel>,
    results: Arc<RawChannel>,
    metrics: Arc<RawChannel>,
}

impl Channels {
    fn new(ctx: &Arc<foxglove::Context>) -> Result<Self, foxglove::FoxgloveError> {
        let pb = schema::schema_bytes();
        let proto = |topic: &str, name: &str, data: Vec<u8>| {
            ctx.channel_builder(topic)
                .message_encoding("protobuf")
                .schema(Schema::new(name, "protobuf", data))
                .build_raw()
        };
        let json = |topic: &str, name: &str, schema: &'static str| {
            ctx.channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", schema.as_bytes()))
                .build_raw()
        };
        let (log_name, log_pb) = schema::foxglove_schema::<foxglove::messages::Log>();
        let (event_name, event_pb) = schema::foxglove_schema::<foxglove::messages::Event>();
        let (fix_name, fix_pb) = schema::foxglove_schema::<foxglove::messages::LocationFix>();
        Ok(Channels {
            gps: proto(TOPIC_GPS, &fix_name, fix_pb)?,
            accel: proto(TOPIC_ACCEL, SAMPLE_SCHEMA, pb.clone())?,
            diagnostics: proto(TOPIC_DIAGNOSTICS, DIAGNOSTIC_SCHEMA, pb.clone())?,
            log: proto(TOPIC_LOG, &log_name, log_pb)?,
            markers: proto(TOPIC_MARKERS, MARKER_SCHEMA, pb)?,
            events: proto(TOPIC_EVENTS, &event_name, event_pb)?,
            results: json(TOPIC_RESULTS, RESULT_SCHEMA, RESULT_JSON_SCHEMA)?,
            metrics: json(TOPIC_METRICS, METRICS_SCHEMA, METRICS_JSON_SCHEMA)?,
        })
    }

    /// A fix on `/gps` (if someone subscribes).
    fn publish_fix(&self, f: &Fix, buf: &mut Vec<u8>) {
        if self.gps.has_sinks() {
            let t = f.host_time_ns.max(0) as u64;
            buf.clear();
            let _ = foxglove::Encode::encode(&schema::fix_location(f, t), buf);
            self.gps
                .log_with_meta(buf, PartialMetadata::with_log_time(t));
        }
    }

    /// Encode (into `buf`) and publish one event, only for channels someone subscribes to;
    /// `/log` messages are also kept in `kept` (the last [`LOG_REPLAY`]).
    fn publish(&self, m: LiveMsg, buf: &mut Vec<u8>, kept: &mut VecDeque<(Vec<u8>, u64)>) {
        let at = PartialMetadata::with_log_time;
        match m {
            LiveMsg::Batch(batch, fixes) => {
                let accel = self.accel.has_sinks();
                let mut fixes = fixes.into_iter().peekable();
                for (i, s) in batch.iter().enumerate() {
                    while let Some((_, f)) = fixes.next_if(|(at_i, _)| *at_i <= i) {
                        self.publish_fix(&f, buf);
                    }
                    if accel {
                        buf.clear();
                        let _ = AccelSamplePb::from(s).encode(buf);
                        self.accel
                            .log_with_meta(buf, at(s.host_time_ns.max(0) as u64));
                    }
                }
                for (_, f) in fixes {
                    self.publish_fix(&f, buf);
                }
            }
            LiveMsg::Diagnostic(d, t) => {
                if self.diagnostics.has_sinks() {
                    buf.clear();
                    let _ = diagnostic_to_pb(&d).encode(buf);
                    self.diagnostics.log_with_meta(buf, at(t));
                }
                buf.clear();
                let _ = foxglove::Encode::encode(&schema::diagnostic_log(&d, t), buf);
                self.log.log_with_meta(buf, at(t));
                if kept.len() == LOG_REPLAY {
                    kept.pop_front();
                }
                kept.push_back((buf.clone(), t));
            }
            LiveMsg::Marker(m, t) => {
                if self.markers.has_sinks() {
                    buf.clear();
                    let pb = SegmentMarkerPb {
                        time_s: m.time_s,
                        label: m.label.clone(),
                    };
                    let _ = pb.encode(buf);
                    self.markers.log_with_meta(buf, at(t));
                }
                if self.events.has_sinks() {
                    buf.clear();
                    let _ = foxglove::Encode::encode(&schema::marker_event(&m, t), buf);
                    self.events.log_with_meta(buf, at(t));
                }
            }
            LiveMsg::Alarm(a) => {
                let t = a.time_ns;
                if self.diagnostics.has_sinks() {
                    buf.clear();
                    let d = Diagnostic {
                        mono_time_ns: 0,
                        kind: crate::event::DiagnosticKind::Other,
                        detail: a.text.clone(),
                    };
                    let _ = diagnostic_to_pb(&d).encode(buf);
                    self.diagnostics.log_with_meta(buf, at(t));
                }
                if self.events.has_sinks() {
                    buf.clear();
                    let ev = Annotation {
                        start_ns: t,
                        end_ns: t,
                        kind: "alarm".into(),
                        metadata: vec![
                            ("trigger".into(), a.trigger.clone()),
                            (
                                "state".into(),
                                if a.active { "raised" } else { "cleared" }.into(),
                            ),
                            ("text".into(), a.text.clone()),
                        ],
                    };
                    let _ = foxglove::Encode::encode(&ev.to_event(), buf);
                    self.events.log_with_meta(buf, at(t));
                }
                use foxglove::messages::log::Level;
                let log = foxglove::messages::Log {
                    timestamp: Some(schema::foxglove_timestamp(t)),
                    level: if a.active {
                        Level::Warning
                    } else {
                        Level::Info
                    } as i32,
                    message: a.text.clone(),
                    name: "springride".to_string(),
                    file: String::new(),
                    line: 0,
                };
                buf.clear();
                let _ = foxglove::Encode::encode(&log, buf);
                self.log.log_with_meta(buf, at(t));
                if kept.len() == LOG_REPLAY {
                    kept.pop_front();
                }
                kept.push_back((buf.clone(), t));
            }
            LiveMsg::Annotation(a, t) => {
                if self.events.has_sinks() {
                    buf.clear();
                    let _ = foxglove::Encode::encode(&a.to_event(), buf);
                    self.events.log_with_meta(buf, at(t));
                }
            }
            LiveMsg::Result(json, t) => self.results.log_with_meta(json.as_bytes(), at(t)),
            LiveMsg::Metrics(json, t) => self.metrics.log_with_meta(json.as_bytes(), at(t)),
        }
    }
}

/// Tells the live thread which client just subscribed to `/log` (to replay the kept messages
/// and the alarms in force).
struct LogSubscribers(mpsc::UnboundedSender<foxglove::websocket::Client>);

impl foxglove::websocket::ServerListener for LogSubscribers {
    fn on_subscribe(
        &self,
        client: foxglove::websocket::Client,
        channel: foxglove::websocket::ChannelView,
    ) {
        if channel.topic() == TOPIC_LOG {
            let _ = self.0.send(client);
        }
    }
}

/// What the live thread hands back once it listens: its port and the channels whose
/// subscription the daemon's side looks at.
struct Ready {
    port: u16,
    accel: Arc<RawChannel>,
    gps: Arc<RawChannel>,
    results: Arc<RawChannel>,
    metrics: Arc<RawChannel>,
}

/// The live thread: start the server, then publish queued events until told to stop.
async fn serve(
    bind: SocketAddr,
    backlog: usize,
    services: Option<LiveServices>,
    mut rx: mpsc::Receiver<LiveMsg>,
    mut stop: oneshot::Receiver<()>,
    ready: std::sync::mpsc::Sender<Result<Ready, String>>,
) {
    let ctx = foxglove::Context::new();
    let channels = match Channels::new(&ctx) {
        Ok(c) => c,
        Err(e) => {
            let _ = ready.send(Err(format!("channels: {e}")));
            return;
        }
    };
    let (sub_tx, mut sub_rx) = mpsc::unbounded_channel();
    let mut server = foxglove::WebSocketServer::new()
        .listener(Arc::new(LogSubscribers(sub_tx)))
        .name(format!("springride {}", env!("CARGO_PKG_VERSION")))
        .bind(bind.ip().to_string(), bind.port())
        .context(&ctx)
        .message_backlog_size(backlog);
    if let Some(s) = services {
        use foxglove::websocket::service::{Service, ServiceSchema};
        let json =
            |name: &str, text: &str| Schema::new(name, "jsonschema", text.as_bytes().to_vec());
        let list: Vec<Service> = s
            .services
            .iter()
            .map(|d| {
                let schema = ServiceSchema::new(d.schema_name.clone())
                    .with_request(
                        "json",
                        json(&format!("{}_Request", d.schema_name), &d.request_schema),
                    )
                    .with_response(
                        "json",
                        json(&format!("{}_Response", d.schema_name), &d.response_schema),
                    );
                Service::builder(d.name.clone(), schema).handler(CallHandler(s.handler.clone()))
            })
            .collect();
        server = server.supported_encodings(["json"]).services(list);
    }
    let started = server.start().await;
    let handle = match started {
        Ok(h) => h,
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return;
        }
    };
    let _ = ready.send(Ok(Ready {
        port: handle.port(),
        accel: channels.accel.clone(),
        gps: channels.gps.clone(),
        results: channels.results.clone(),
        metrics: channels.metrics.clone(),
    }));
    let mut batch = Vec::with_capacity(256);
    let mut buf = Vec::with_capacity(256);
    let mut kept = VecDeque::with_capacity(LOG_REPLAY);
    // The alarms in force: their WebSocket statuses, by id.
    let mut alarms: BTreeMap<String, foxglove::websocket::Status> = BTreeMap::new();
    loop {
        tokio::select! {
            // Events first: what was queued before the stop is still published.
            biased;
            n = rx.recv_many(&mut batch, 256) => {
                if n == 0 {
                    break;
                }
                for m in batch.drain(..) {
                    if let LiveMsg::Alarm(a) = &m {
                        let id = format!("alarm/{}", a.trigger);
                        if a.active {
                            let st = foxglove::websocket::Status::warning(a.text.clone()).with_id(id.clone());
                            handle.publish_status(st.clone());
                            alarms.insert(id, st);
                        } else if alarms.remove(&id).is_some() {
                            handle.remove_status(vec![id]);
                        }
                    }
                    channels.publish(m, &mut buf, &mut kept);
                }
            }
            Some(client) = sub_rx.recv() => {
                if let Some(sink) = client.sink_id() {
                    for (msg, t) in &kept {
                        channels
                            .log
                            .log_with_meta_to_sink(msg, PartialMetadata::with_log_time(*t), Some(sink));
                    }
                }
                for st in alarms.values() {
                    client.send_status(st.clone());
                }
            }
            _ = &mut stop => break,
        }
    }
    // Let the client tasks send what was published, then close the connections.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let shutdown = handle.stop();
    if tokio::time::timeout(Duration::from_secs(3), shutdown.wait())
        .await
        .is_err()
    {
        tracing::warn!("live view: server did not stop within 3 s");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_errors_name_the_field() {
        let mut c = LiveConfig {
            bind: Some("localhost".into()),
            ..LiveConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "live.bind");
        c.bind = Some("127.0.0.1:0".into());
        assert!(c.validate().is_ok());
        c.accel_decimation = 0;
        assert_eq!(c.validate().unwrap_err().field, "live.accel_decimation");
        c.accel_decimation = 1;
        c.metrics_interval_s = 2.0;
        assert_eq!(c.validate().unwrap_err().field, "live.metrics_interval_s");
        c.metrics_interval_s = 0.5;
        // Control over the live view: loopback, or a token.
        c.allow_control = true;
        assert!(c.validate().is_ok());
        c.bind = Some("0.0.0.0:8765".into());
        let e = c.validate().unwrap_err();
        assert_eq!(e.field, "live.allow_control");
        assert!(
            e.to_string().contains("live.bind") && e.to_string().contains("live.token_file"),
            "{e}"
        );
        c.token_file = Some("token".into());
        assert!(c.validate().is_ok());
        c.allow_control = false;
        assert_eq!(c.validate().unwrap_err().field, "live.token_file");
        c.allow_control = true;
        c.bind = None;
        assert_eq!(c.validate().unwrap_err().field, "live.allow_control");
    }

    /// Voluntary context switches (wake-ups) of this process's `springride-live` thread.
    #[cfg(target_os = "linux")]
    fn live_thread_wakeups() -> u64 {
        let mut found = None;
        for t in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
            let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            if comm.trim() == "springride-live" {
                let status = std::fs::read_to_string(t.path().join("status")).unwrap();
                let n = status
                    .lines()
                    .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
                    .and_then(|v| v.trim().parse().ok())
                    .expect("voluntary_ctxt_switches");
                assert!(found.is_none(), "one live thread in this test process");
                found = Some(n);
            }
        }
        found.expect("the live thread")
    }

    /// An idle server's thread sleeps: the SDK's client-task reaper runs when a client's task
    /// ends (vendor/foxglove/SPRINGRIDE.md, change 3), not on a 1 s interval (which woke the
    /// thread ~2.4 times a second); connections still come and go.
    #[cfg(target_os = "linux")]
    #[test]
    fn an_idle_server_does_not_wake_its_thread() {
        use std::io::{Read, Write};
        let cfg = LiveConfig {
            bind: Some("127.0.0.1:0".into()),
            ..LiveConfig::default()
        };
        let live = LiveServer::start(&cfg, None).unwrap();
        // A connection that is not a WebSocket: its task ends (the handshake fails) and is
        // reaped; the server then accepts the next one.
        for _ in 0..2 {
            let mut c = std::net::TcpStream::connect(live.local_addr()).unwrap();
            c.write_all(b"not a websocket\r\n\r\n").unwrap();
            c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let mut rest = Vec::new();
            // The server closes the connection after the failed handshake.
            let _ = c.read_to_end(&mut rest);
        }
        std::thread::sleep(Duration::from_millis(200));
        let before = live_thread_wakeups();
        std::thread::sleep(Duration::from_millis(2_500));
        let woke = live_thread_wakeups() - before;
        assert!(woke <= 1, "the idle live thread woke {woke} times in 2.5 s");
        live.stop();
    }

    /// A server's front end on `tx` with no server thread behind it.
    fn unstarted(tx: mpsc::Sender<LiveMsg>, decimation: u32) -> LiveServer {
        LiveServer {
            tx,
            drops: Arc::new(AtomicU64::new(0)),
            addr: "127.0.0.1:1".parse().unwrap(),
            decimation,
            phase: 0,
            batch: Vec::new(),
            fixes: Vec::new(),
            accel_on: true,
            accel: None,
            gps: None,
            results: None,
            metrics: None,
            stop: None,
            thread: None,
        }
    }

    #[test]
    fn decimation_publishes_every_nth_sample_and_a_full_queue_counts_drops() {
        let (tx, mut rx) = mpsc::channel(4);
        let mut live = unstarted(tx, 3);
        for i in 0..9 {
            live.sample(&Sample::vertical(i, None, 0.0));
        }
        assert!(rx.try_recv().is_err(), "batched until flushed");
        live.flush();
        let Ok(LiveMsg::Batch(batch, _)) = rx.try_recv() else {
            panic!("one batch")
        };
        let seqs: Vec<u64> = batch.iter().map(|s| s.seq).collect();
        assert_eq!(seqs, vec![0, 3, 6]);
        // A full batch goes on its own.
        for i in 0..(3 * SAMPLE_BATCH as u64) {
            live.sample(&Sample::vertical(i, None, 0.0));
        }
        let Ok(LiveMsg::Batch(batch, _)) = rx.try_recv() else {
            panic!("a full batch")
        };
        assert_eq!(batch.len(), SAMPLE_BATCH);
        // Nobody drains: 4 messages fit, the next 2 are dropped and counted.
        for _ in 0..6 {
            live.metrics("{}", 1);
        }
        assert_eq!(live.drops(), 2);
        // A dropped batch counts its samples.
        for i in 0..5 {
            live.sample(&Sample::vertical(i, None, 0.0));
        }
        live.flush();
        assert_eq!(live.drops(), 2 + 2);
    }

    #[test]
    fn fixes_ride_with_the_samples_in_order_and_alone_are_held() {
        let (tx, mut rx) = mpsc::channel(8);
        let mut live = unstarted(tx, 1);
        let fix = |t: i64| Fix::position(t, 48.0, 11.0);
        // A fix alone is held, not sent.
        live.fix(&fix(1));
        assert_eq!(live.burst_done(), Some(FIX_HOLD), "held");
        assert!(rx.try_recv().is_err());
        // The next bursts carry it before their samples; a fix among them keeps its place.
        // Samples spanning less than SAMPLE_HOLD_NS of host time are held for the next burst.
        let at_ms = |i: u64, ms: i64| {
            let mut s = Sample::vertical(i, None, 0.0);
            s.host_time_ns = ms * 1_000_000;
            s
        };
        for i in 0..3 {
            live.sample(&at_ms(i, 0));
        }
        assert_eq!(
            live.burst_done(),
            Some(SAMPLE_HOLD),
            "one burst of samples is held"
        );
        assert!(rx.try_recv().is_err());
        live.fix(&fix(2));
        live.sample(&at_ms(3, 50));
        live.fix(&fix(3));
        assert_eq!(live.burst_done(), None, "50 ms of samples go");
        let Ok(LiveMsg::Batch(batch, fixes)) = rx.try_recv() else {
            panic!("one batch")
        };
        assert_eq!(batch.len(), 4);
        let at: Vec<(usize, i64)> = fixes.iter().map(|(i, f)| (*i, f.host_time_ns)).collect();
        assert_eq!(at, vec![(0, 1), (3, 2), (4, 3)]);
        // Held fixes go with a forced flush (the hold's deadline), and before any other
        // message (a diagnostic flushes first).
        live.fix(&fix(4));
        assert_eq!(live.burst_done(), Some(FIX_HOLD));
        live.metrics("{}", 5);
        assert!(matches!(rx.try_recv(), Ok(LiveMsg::Batch(b, f)) if b.is_empty() && f.len() == 1));
        assert!(matches!(rx.try_recv(), Ok(LiveMsg::Metrics(..))));
    }
}
