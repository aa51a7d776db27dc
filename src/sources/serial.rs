//! Serial DAQ source (tokio-serial): opens the configured device, decodes the wire protocol
//! ([`crate::codec::serial`], `docs/protocol.md`), timestamps samples on reception, reports
//! gaps, CRC/framing errors (aggregated), disconnects and reconnects, and reopens the device with
//! exponential backoff when it disappears (USB unplug).

use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncReadExt};
use tokio_serial::SerialPortBuilderExt;

use super::{SourceContext, Stopped};
use crate::codec::serial::{
    Decoded, FrameDecoder, LineDecoder, WireDecoder, DEFAULT_INT16_SCALE_MPS2_PER_LSB,
};
use crate::event::{Diagnostic, DiagnosticKind, GapDetector, SourceEvent, TimeGapDetector};
use crate::field_error::FieldError;

/// Wire mode of the DAQ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SerialMode {
    /// Binary frames with sync word and CRC-16 (recommended).
    #[default]
    Binary,
    /// `t_us,az` / `t_us,ax,ay,az` text lines.
    Ascii,
}

/// `[source.serial]` of the daemon configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialConfig {
    /// Device path, preferably a stable udev link such as `/dev/serial/by-id/usb-...-if00`.
    pub device: PathBuf,
    /// Baud rate (ignored by USB CDC-ACM devices, which run at USB speed).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// `binary` or `ascii`.
    #[serde(default)]
    pub mode: SerialMode,
    /// m/s² per LSB of int16 axis values (binary mode); default ±16 g over ±32768 counts.
    #[serde(default = "default_scale")]
    pub int16_scale_mps2_per_lsb: f64,
    /// Nominal sample rate, Hz (100–10 000). ASCII lines carry no sequence number, so ASCII mode
    /// finds gaps from `t_us` against this rate.
    #[serde(default = "default_rate")]
    pub sample_rate_hz: f64,
    /// First reopen delay after the device disappears, ms.
    #[serde(default = "default_backoff_min")]
    pub reconnect_backoff_min_ms: u64,
    /// Upper bound of the doubling reopen delay, ms.
    #[serde(default = "default_backoff_max")]
    pub reconnect_backoff_max_ms: u64,
    /// CRC/framing errors are aggregated into at most one diagnostic per kind per interval, ms.
    #[serde(default = "default_diag_interval")]
    pub error_report_interval_ms: u64,
}

fn default_baud() -> u32 {
    921_600
}
fn default_scale() -> f64 {
    DEFAULT_INT16_SCALE_MPS2_PER_LSB
}
fn default_rate() -> f64 {
    1000.0
}
fn default_backoff_min() -> u64 {
    100
}
fn default_backoff_max() -> u64 {
    5000
}
fn default_diag_interval() -> u64 {
    1000
}

impl SerialConfig {
    /// A configuration for `device` with every other field at its default.
    pub fn new(device: impl Into<PathBuf>) -> Self {
        SerialConfig {
            device: device.into(),
            baud: default_baud(),
            mode: SerialMode::default(),
            int16_scale_mps2_per_lsb: default_scale(),
            sample_rate_hz: default_rate(),
            reconnect_backoff_min_ms: default_backoff_min(),
            reconnect_backoff_max_ms: default_backoff_max(),
            error_report_interval_ms: default_diag_interval(),
        }
    }

    /// Checks every field; errors name it as `source.serial.<field>`.
    pub fn validate(&self) -> Result<(), FieldError> {
        let field = |f: &str| format!("source.serial.{f}");
        if self.device.as_os_str().is_empty() {
            return Err(FieldError::new(field("device"), "must not be empty"));
        }
        if !(50..=12_000_000).contains(&self.baud) {
            return Err(FieldError::new(
                field("baud"),
                format!("{} is not in 50..=12000000", self.baud),
            ));
        }
        let s = self.int16_scale_mps2_per_lsb;
        if !(s.is_finite() && s > 0.0 && s <= 1.0) {
            return Err(FieldError::new(
                field("int16_scale_mps2_per_lsb"),
                format!("{s} must be in (0, 1] m/s² per LSB"),
            ));
        }
        let r = self.sample_rate_hz;
        if !(100.0..=10_000.0).contains(&r) {
            return Err(FieldError::new(
                field("sample_rate_hz"),
                format!("{r} Hz is not in 100..=10000 Hz"),
            ));
        }
        validate_reconnect(
            &field,
            self.reconnect_backoff_min_ms,
            self.reconnect_backoff_max_ms,
            self.error_report_interval_ms,
        )
    }

    fn decoder(&self) -> WireDecoder {
        match self.mode {
            SerialMode::Binary => {
                WireDecoder::Binary(FrameDecoder::new(self.int16_scale_mps2_per_lsb))
            }
            SerialMode::Ascii => WireDecoder::Ascii(LineDecoder::new()),
        }
    }
}

/// Errors that end the serial source. Device errors never do: they are reported as
/// `Disconnected` diagnostics and the device is reopened.
#[derive(Debug, thiserror::Error)]
pub enum SerialError {
    #[error(transparent)]
    Config(#[from] FieldError),
}

/// Checks the reconnect fields every reconnecting source shares (serial DAQ, GPS receiver):
/// `reconnect_backoff_min_ms` ≥ 1, `reconnect_backoff_max_ms` ≥ the minimum and
/// `error_report_interval_ms` ≥ 1; `field` turns a key into the name an error reports.
pub(crate) fn validate_reconnect(
    field: &dyn Fn(&str) -> String,
    backoff_min_ms: u64,
    backoff_max_ms: u64,
    error_report_interval_ms: u64,
) -> Result<(), FieldError> {
    if backoff_min_ms == 0 {
        return Err(FieldError::new(
            field("reconnect_backoff_min_ms"),
            "must be at least 1 ms",
        ));
    }
    if backoff_max_ms < backoff_min_ms {
        return Err(FieldError::new(
            field("reconnect_backoff_max_ms"),
            format!("{backoff_max_ms} ms is below reconnect_backoff_min_ms = {backoff_min_ms} ms"),
        ));
    }
    if error_report_interval_ms == 0 {
        return Err(FieldError::new(
            field("error_report_interval_ms"),
            "must be at least 1 ms",
        ));
    }
    Ok(())
}

/// Doubling delay between `min` and `max` (shared with the GPS and speed sources).
#[derive(Debug, Clone)]
pub(crate) struct Backoff {
    min_ms: u64,
    max_ms: u64,
    next_ms: u64,
}

impl Backoff {
    pub(crate) fn new(min_ms: u64, max_ms: u64) -> Self {
        Backoff {
            min_ms,
            max_ms,
            next_ms: min_ms,
        }
    }
    pub(crate) fn next_delay(&mut self) -> Duration {
        let d = self.next_ms;
        self.next_ms = (self.next_ms.saturating_mul(2)).min(self.max_ms);
        Duration::from_millis(d)
    }
    pub(crate) fn reset(&mut self) {
        self.next_ms = self.min_ms;
    }
}

/// Errors of one kind counted since the last report (shared with the GPS source).
#[derive(Debug, Clone, Default)]
pub(crate) struct ErrorTally {
    count: u64,
    total: u64,
    bytes: u64,
    first_offset: u64,
    last_offset: u64,
}

impl ErrorTally {
    /// Errors counted since the last report?
    pub(crate) fn pending(&self) -> bool {
        self.count > 0
    }

    pub(crate) fn add(&mut self, offset: u64, bytes: u64) {
        if self.count == 0 {
            self.first_offset = offset;
        }
        self.count += 1;
        self.total += 1;
        self.bytes += bytes;
        self.last_offset = offset;
    }

    /// The aggregated diagnostic, if any error was counted since the last one. The detail starts
    /// with `count=<n> total=<m>`; byte offsets count bytes received since the source started
    /// (over all connections).
    pub(crate) fn take(
        &mut self,
        kind: DiagnosticKind,
        device: &str,
        mono_ns: u64,
    ) -> Option<Diagnostic> {
        if self.count == 0 {
            return None;
        }
        let what = match kind {
            DiagnosticKind::CrcError => "CRC errors",
            _ => "framing errors",
        };
        let detail = format!(
            "count={} total={} bytes_skipped={} {what} at stream bytes {}..={} on {device}",
            self.count, self.total, self.bytes, self.first_offset, self.last_offset
        );
        self.count = 0;
        self.bytes = 0;
        Some(Diagnostic {
            mono_time_ns: mono_ns,
            kind,
            detail,
        })
    }
}

/// Per-run state that survives reconnects: gap detectors, aggregated error counts. (The decoder
/// survives too: its `finish` drops a partial frame at each loss, ASCII numbering continues.)
struct Session {
    device: String,
    decoder: WireDecoder,
    /// The decoded items of one read (kept for its allocation).
    items: Vec<Decoded>,
    mode: SerialMode,
    seq_gaps: GapDetector,
    time_gaps: TimeGapDetector,
    crc: ErrorTally,
    framing: ErrorTally,
}

/// Sends a diagnostic stamped now (shared with the GPS source).
pub(crate) async fn diag(
    ctx: &SourceContext,
    kind: DiagnosticKind,
    detail: String,
) -> Result<(), Stopped> {
    ctx.send(SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns: ctx.mono_ns(),
        kind,
        detail,
    }))
    .await
}

impl Session {
    /// Turns decoded items of one read into events (host times = the read's reception time).
    async fn forward(
        &mut self,
        items: &mut Vec<Decoded>,
        host_time_ns: i64,
        mono_time_ns: u64,
        ctx: &SourceContext,
    ) -> Result<(), Stopped> {
        for item in items.drain(..) {
            match item {
                Decoded::Sample(mut s) => {
                    s.host_time_ns = host_time_ns;
                    s.mono_time_ns = mono_time_ns;
                    let gap = match self.mode {
                        SerialMode::Binary => self.seq_gaps.check(s.seq),
                        SerialMode::Ascii => {
                            s.daq_time_us.and_then(|t| self.time_gaps.check(s.seq, t))
                        }
                    };
                    if let Some(kind) = gap {
                        let detail = format!("{}: before seq {}", self.device, s.seq);
                        tracing::warn!(device = %self.device, ?kind, "sample gap");
                        diag(ctx, kind, detail).await?;
                    }
                    ctx.send(SourceEvent::Sample(s)).await?;
                }
                Decoded::Marker(m) => ctx.send(SourceEvent::Marker(m)).await?,
                Decoded::CrcError { offset } => self.crc.add(offset, 0),
                Decoded::FramingError {
                    offset,
                    skipped_bytes,
                    ..
                } => self.framing.add(offset, skipped_bytes),
            }
        }
        Ok(())
    }

    /// The decoder's partial frame at a connection's loss: dropped, counted, forwarded.
    async fn finish(&mut self, ctx: &SourceContext) -> Result<(), Stopped> {
        let mut items = std::mem::take(&mut self.items);
        self.decoder.finish(&mut |d| items.push(d));
        let (host, mono) = (ctx.wall_ns(), ctx.mono_ns());
        let sent = self.forward(&mut items, host, mono, ctx).await;
        self.items = items;
        sent
    }
}

impl StreamSession for Session {
    async fn bytes(&mut self, bytes: &[u8], ctx: &SourceContext) -> Result<(), Stopped> {
        let (host, mono) = (ctx.wall_ns(), ctx.mono_ns());
        let mut items = std::mem::take(&mut self.items);
        self.decoder.push_bytes(bytes, &mut |d| items.push(d));
        let sent = self.forward(&mut items, host, mono, ctx).await;
        self.items = items;
        sent
    }

    async fn flush_errors(&mut self, ctx: &SourceContext) -> Result<(), Stopped> {
        for (kind, tally) in [
            (DiagnosticKind::CrcError, &mut self.crc),
            (DiagnosticKind::FramingError, &mut self.framing),
        ] {
            if let Some(d) = tally.take(kind, &self.device, ctx.mono_ns()) {
                tracing::warn!(device = %self.device, detail = %d.detail, "{}", d.kind.name());
                ctx.send(SourceEvent::Diagnostic(d)).await?;
            }
        }
        Ok(())
    }

    fn errors_pending(&self) -> bool {
        self.crc.pending() || self.framing.pending()
    }
}

/// What a byte-stream source does with its input, for [`read_connection`] (the serial DAQ and
/// the GPS receiver share the loop).
pub(crate) trait StreamSession {
    /// The bytes of one read, received now (on `ctx`'s clock).
    async fn bytes(&mut self, bytes: &[u8], ctx: &SourceContext) -> Result<(), Stopped>;
    /// The error-report interval elapsed: send the errors counted since the last report.
    async fn flush_errors(&mut self, ctx: &SourceContext) -> Result<(), Stopped>;
    /// Are errors counted that [`StreamSession::flush_errors`] has not reported yet?
    fn errors_pending(&self) -> bool;
}

/// A connection's error-report timer: due `report_every` after the first error counted since
/// the last report, never armed while there is none (an error-free input wakes its task only
/// for its reads).
pub(crate) struct ReportTimer {
    sleep: std::pin::Pin<Box<tokio::time::Sleep>>,
    every: Duration,
    armed: bool,
}

impl ReportTimer {
    pub(crate) fn new(every: Duration) -> Self {
        ReportTimer {
            sleep: Box::pin(tokio::time::sleep(Duration::ZERO)),
            every,
            armed: false,
        }
    }

    /// Arms the timer when `session` has errors pending and it is not armed yet.
    pub(crate) fn arm_if_pending<S: StreamSession>(&mut self, session: &S) {
        if !self.armed && session.errors_pending() {
            self.sleep
                .as_mut()
                .reset(tokio::time::Instant::now() + self.every);
            self.armed = true;
        }
    }

    /// Is a report due at [`ReportTimer::due`]? (A `select!` branch's precondition.)
    pub(crate) fn armed(&self) -> bool {
        self.armed
    }

    /// Waits for the armed timer, then disarms it.
    pub(crate) async fn due(&mut self) {
        self.sleep.as_mut().await;
        self.armed = false;
    }
}

/// How one connection ended.
pub(crate) enum ConnectionEnd {
    /// The source was stopped (shutdown, or the daemon's queue closed).
    Closed,
    /// EOF or a read error, in words.
    Lost(String),
}

/// Reads one open input into `session` until it fails, returns EOF or the source is stopped;
/// the session's errors are reported at most once per `report_every`: `report_every` after
/// the first error counted since the last report (no timer runs while there is none, so an
/// error-free input wakes the task only for its reads).
pub(crate) async fn read_connection<R: AsyncRead + Unpin, S: StreamSession>(
    input: &mut R,
    session: &mut S,
    report_every: Duration,
    ctx: &SourceContext,
) -> ConnectionEnd {
    let mut buf = vec![0u8; 4096];
    // Made once, not per read.
    let stopped = ctx.stopped();
    tokio::pin!(stopped);
    let mut report = ReportTimer::new(report_every);
    loop {
        report.arm_if_pending(session);
        let read = tokio::select! {
            r = input.read(&mut buf) => r,
            _ = report.due(), if report.armed() => {
                if session.flush_errors(ctx).await.is_err() {
                    return ConnectionEnd::Closed;
                }
                continue;
            }
            _ = &mut stopped => return ConnectionEnd::Closed,
        };
        let n = match read {
            Ok(0) => return ConnectionEnd::Lost("read returned 0 bytes (EOF)".into()),
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::Interrupted | std::io::ErrorKind::WouldBlock
                ) =>
            {
                continue
            }
            Err(e) => return ConnectionEnd::Lost(format!("read failed: {e}")),
        };
        if session.bytes(&buf[..n], ctx).await.is_err() {
            return ConnectionEnd::Closed;
        }
    }
}

fn open_port(cfg: &SerialConfig) -> Result<tokio_serial::SerialStream, tokio_serial::Error> {
    tokio_serial::new(cfg.device.to_string_lossy(), cfg.baud).open_native_async()
}

/// Runs the serial source until the receiver is dropped or a shutdown is requested (then
/// `Ok(())`); host times come from `ctx.clock`.
///
/// Events: `Connected` after the first open, then samples/markers; `Gap` before a sample that
/// follows missing sequence numbers (binary) or a time jump > 1.5 / `sample_rate_hz` (ASCII);
/// `CrcError`/`FramingError` aggregated per `error_report_interval_ms` (detail
/// `count=<n> total=<m> ...`); on EOF or read error `Disconnected`, then reopen attempts with
/// exponential backoff and `Reconnected { downtime_ms }` when the device is back. Only an invalid
/// configuration is an error.
pub async fn run(cfg: SerialConfig, ctx: SourceContext) -> Result<(), SerialError> {
    cfg.validate()?;
    let device = cfg.device.display().to_string();
    let mut session = Session {
        device: device.clone(),
        decoder: cfg.decoder(),
        items: Vec::with_capacity(256),
        mode: cfg.mode,
        seq_gaps: GapDetector::new(),
        time_gaps: TimeGapDetector::new(1e6 / cfg.sample_rate_hz),
        crc: ErrorTally::default(),
        framing: ErrorTally::default(),
    };
    let report_every = Duration::from_millis(cfg.error_report_interval_ms);
    let mut backoff = Backoff::new(cfg.reconnect_backoff_min_ms, cfg.reconnect_backoff_max_ms);
    // Monotonic time the device was lost; `None` before the first open.
    let mut lost_at_ns: Option<u64> = None;
    let mut open_failures: u64 = 0;
    loop {
        let mut port = match open_port(&cfg) {
            Ok(p) => p,
            Err(e) => {
                open_failures += 1;
                let delay = backoff.next_delay();
                if open_failures.is_power_of_two() {
                    tracing::warn!(device = %device, error = %e, attempts = open_failures, retry_in_ms = delay.as_millis() as u64, "cannot open serial device");
                }
                tokio::select! {
                    _ = ctx.stopped() => return Ok(()),
                    _ = tokio::time::sleep(delay) => continue,
                }
            }
        };
        backoff.reset();
        open_failures = 0;
        let sent = match lost_at_ns {
            None => {
                tracing::info!(device = %device, baud = cfg.baud, mode = ?cfg.mode, "serial device connected");
                diag(
                    &ctx,
                    DiagnosticKind::Connected,
                    format!("{device} at {} baud", cfg.baud),
                )
                .await
            }
            Some(lost) => {
                let downtime_ms = ctx.mono_ns().saturating_sub(lost) / 1_000_000;
                tracing::info!(device = %device, downtime_ms, "serial device reconnected");
                diag(
                    &ctx,
                    DiagnosticKind::Reconnected { downtime_ms },
                    format!("{device} back after {downtime_ms} ms"),
                )
                .await
            }
        };
        if sent.is_err() {
            return Ok(());
        }
        let end = read_connection(&mut port, &mut session, report_every, &ctx).await;
        drop(port);
        // A partial frame/line from before the loss can never complete.
        if session.finish(&ctx).await.is_err() || session.flush_errors(&ctx).await.is_err() {
            return Ok(());
        }
        match end {
            ConnectionEnd::Closed => return Ok(()),
            ConnectionEnd::Lost(why) => {
                lost_at_ns = Some(ctx.mono_ns());
                tracing::warn!(device = %device, reason = %why, "serial device lost");
                if diag(
                    &ctx,
                    DiagnosticKind::Disconnected,
                    format!("{device}: {why}"),
                )
                .await
                .is_err()
                {
                    return Ok(());
                }
            }
        }
    }
}

/// `[source.serial]` as a daemon source: [`run`] on its own task.
impl super::Source for SerialConfig {
    fn kind(&self) -> &'static str {
        "serial"
    }

    fn sample_rate_hz(&self) -> Option<f64> {
        Some(self.sample_rate_hz)
    }

    /// A device that is not there yet is a warning: the source waits for it.
    fn preflight(&self) -> Result<Vec<String>, super::SourceError> {
        Ok(if self.device.exists() {
            Vec::new()
        } else {
            vec![format!(
                "source.serial.device {} does not exist (yet): the daemon will wait for it",
                self.device.display()
            )]
        })
    }

    fn build(&self, ctx: SourceContext) -> super::SourceTask {
        let cfg = self.clone();
        Box::pin(async move { run(cfg, ctx).await.map_err(Into::into) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::sync::mpsc;

    #[test]
    fn config_defaults_and_toml() {
        let cfg: SerialConfig =
            toml::from_str(r#"device = "/dev/ttyACM0""#).expect("minimal config parses");
        assert_eq!(cfg, SerialConfig::new("/dev/ttyACM0"));
        assert_eq!(cfg.baud, 921_600);
        assert_eq!(cfg.mode, SerialMode::Binary);
        assert!((cfg.int16_scale_mps2_per_lsb * 32768.0 - 16.0 * 9.80665).abs() < 1e-9);
        cfg.validate().expect("defaults are valid");
        let ascii: SerialConfig =
            toml::from_str("device = \"/dev/x\"\nmode = \"ascii\"\nbaud = 115200").expect("parses");
        assert_eq!((ascii.mode, ascii.baud), (SerialMode::Ascii, 115_200));
        assert!(
            toml::from_str::<SerialConfig>("device = \"/dev/x\"\nbaudrate = 9600").is_err(),
            "unknown field rejected"
        );
        assert!(
            toml::from_str::<SerialConfig>("baud = 9600").is_err(),
            "device is required"
        );
    }

    #[test]
    fn validate_names_the_field() {
        let base = SerialConfig::new("/dev/ttyACM0");
        let cases: Vec<(SerialConfig, &str)> = vec![
            (
                SerialConfig {
                    device: PathBuf::new(),
                    ..base.clone()
                },
                "source.serial.device",
            ),
            (
                SerialConfig {
                    baud: 0,
                    ..base.clone()
                },
                "source.serial.baud",
            ),
            (
                SerialConfig {
                    int16_scale_mps2_per_lsb: f64::NAN,
                    ..base.clone()
                },
                "source.serial.int16_scale_mps2_per_lsb",
            ),
            (
                SerialConfig {
                    int16_scale_mps2_per_lsb: -1.0,
                    ..base.clone()
                },
                "source.serial.int16_scale_mps2_per_lsb",
            ),
            (
                SerialConfig {
                    sample_rate_hz: 50.0,
                    ..base.clone()
                },
                "source.serial.sample_rate_hz",
            ),
            (
                SerialConfig {
                    reconnect_backoff_min_ms: 0,
                    ..base.clone()
                },
                "source.serial.reconnect_backoff_min_ms",
            ),
            (
                SerialConfig {
                    reconnect_backoff_max_ms: 10,
                    ..base.clone()
                },
                "source.serial.reconnect_backoff_max_ms",
            ),
            (
                SerialConfig {
                    error_report_interval_ms: 0,
                    ..base.clone()
                },
                "source.serial.error_report_interval_ms",
            ),
        ];
        for (cfg, field) in cases {
            let err = cfg.validate().expect_err(field);
            assert_eq!(err.field, field);
        }
    }

    #[test]
    fn backoff_doubles_to_max_and_resets() {
        let mut b = Backoff::new(100, 500);
        let got: Vec<u64> = (0..5).map(|_| b.next_delay().as_millis() as u64).collect();
        assert_eq!(got, vec![100, 200, 400, 500, 500]);
        b.reset();
        assert_eq!(b.next_delay(), Duration::from_millis(100));
    }

    #[tokio::test]
    async fn ends_ok_when_receiver_dropped_while_device_absent() {
        let (tx, rx) = mpsc::channel(4);
        let mut cfg = SerialConfig::new("/nonexistent/springride-test-device");
        cfg.reconnect_backoff_min_ms = 10;
        drop(rx);
        let r =
            tokio::time::timeout(Duration::from_secs(5), run(cfg, SourceContext::system(tx))).await;
        assert!(matches!(r, Ok(Ok(()))), "{r:?}");
    }

    #[tokio::test]
    async fn reads_from_any_async_reader_and_reports_eof() {
        use crate::codec::serial::{encode_sample, AxisValues};
        let cfg = SerialConfig::new("/dev/null");
        let mut session = Session {
            device: "test".into(),
            decoder: cfg.decoder(),
            items: Vec::new(),
            mode: SerialMode::Binary,
            seq_gaps: GapDetector::new(),
            time_gaps: TimeGapDetector::new(1000.0),
            crc: ErrorTally::default(),
            framing: ErrorTally::default(),
        };
        let mut bytes = Vec::new();
        for s in [0u32, 1, 4] {
            bytes.extend(encode_sample(
                s,
                u64::from(s) * 1000,
                AxisValues::I16 {
                    ax: None,
                    ay: None,
                    az: 100,
                },
            ));
        }
        bytes.extend_from_slice(b"junk");
        let (tx, mut rx) = mpsc::channel(64);
        let ctx = SourceContext::system(tx);
        let mut reader: &[u8] = &bytes;
        let end = read_connection(&mut reader, &mut session, Duration::from_secs(60), &ctx).await;
        assert!(matches!(end, ConnectionEnd::Lost(_)));
        drop(ctx);
        let mut evs = Vec::new();
        while let Some(e) = rx.recv().await {
            assert_eq!(
                e.source,
                super::super::SourceId(0),
                "tagged with the context's id"
            );
            evs.push(e.event);
        }
        let seqs: Vec<u64> = evs
            .iter()
            .filter_map(|e| match e {
                SourceEvent::Sample(s) => Some(s.seq),
                _ => None,
            })
            .collect();
        assert_eq!(seqs, vec![0, 1, 4]);
        assert!(evs.iter().any(|e| matches!(
            e,
            SourceEvent::Diagnostic(Diagnostic {
                kind: DiagnosticKind::Gap {
                    after_seq: 1,
                    missing: 2
                },
                ..
            })
        )));
        // Samples got reception times.
        assert!(evs.iter().all(|e| match e {
            SourceEvent::Sample(s) => s.host_time_ns > 0 && s.mono_time_ns > 0,
            _ => true,
        }));
    }
}
