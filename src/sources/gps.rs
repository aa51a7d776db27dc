//! The position source `[gps]`: gpsd over TCP (its JSON protocol, [`crate::codec::gpsd`]) or
//! NMEA 0183 straight from a serial receiver ([`crate::codec::nmea`], tokio-serial). It runs
//! beside the accelerometer on the same clock and never ends the run.
//!
//! Events: `Connected` at the first connection, then [`SourceEvent::Fix`]es stamped with
//! `host_time_ns` on the context's clock (the samples' clock: gpsd's `TPV` at its arrival, an
//! NMEA epoch at the reception of its first sentence).
//!
//! gpsd's socket does not wake the daemon: it is read at the daemon's next burst
//! ([`super::Bursts`]), or [`GPSD_READ_FALLBACK`] after the last read when no burst comes,
//! and each read is stamped with the arrival time the kernel recorded (`SO_TIMESTAMPNS`: the
//! last TCP segment read, so never later than a stamp taken at the read), mapped onto the
//! context's clock. A serial NMEA receiver is read as its bytes come (no such stamp). A receiver without a fix gives one
//! `NoFix` diagnostic per no-fix period (the next fix ends the period), not one per sentence.
//! Bad checksums (`CrcError`) and unparsable lines (`FramingError`) are aggregated into at most
//! one diagnostic per kind per `error_report_interval_ms`, detail
//! `count=<n> total=<m> ... at stream bytes <first>..=<last>`. A lost connection (EOF, read
//! error) gives `Disconnected`; the source reconnects with a doubling back-off and sends
//! `Reconnected { downtime_ms }` when back. Only an invalid configuration ends it with an error.

use std::os::fd::{AsRawFd, RawFd};
use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::io::{AsyncRead, AsyncWriteExt};
use tokio_serial::SerialPortBuilderExt;

use super::serial::{
    diag, read_connection, validate_reconnect, Backoff, ConnectionEnd, ErrorTally, ReportTimer,
    StreamSession,
};
use super::ticker::Ticker;
use super::{SourceContext, Stopped};
use crate::codec::gpsd::{GpsdDecoder, GpsdStep, WATCH_REQUEST};
use crate::codec::nmea::{BadSentence, NmeaDecoder, NmeaStep};
use crate::event::{DiagnosticKind, Fix, SourceEvent};
use crate::field_error::FieldError;

/// gpsd's default address.
pub const DEFAULT_GPSD_ADDRESS: &str = "127.0.0.1:2947";

/// gpsd's socket is read this long after the last read when no burst of the daemon came
/// (a stalled or disconnected accelerometer): the bound on a fix's delay, not on its stamp.
pub const GPSD_READ_FALLBACK: Duration = Duration::from_millis(100);

/// Default NMEA baud rate: 9600, what most current receivers (u-blox, MediaTek, SiRF USB
/// pucks) ship with; NMEA 0183's own 4800 must be set (`baud_rate = 4800`) for older ones.
pub const DEFAULT_NMEA_BAUD: u32 = 9600;

/// Where the fixes come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GpsKind {
    /// gpsd's JSON protocol over TCP (`address`).
    Gpsd,
    /// NMEA 0183 sentences from a serial receiver (`device`, `baud_rate`).
    Nmea,
}

/// `[gps]` of the daemon configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    pub kind: GpsKind,
    /// gpsd's `host:port` (`kind = "gpsd"`; default `127.0.0.1:2947`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub address: Option<String>,
    /// The receiver's serial device (`kind = "nmea"`), e.g. `/dev/serial/by-id/usb-u-blox_...`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<PathBuf>,
    /// Baud rate (`kind = "nmea"`; default 9600).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baud_rate: Option<u32>,
    /// First reconnect delay, ms.
    #[serde(default = "default_backoff_min")]
    pub reconnect_backoff_min_ms: u64,
    /// Upper bound of the doubling reconnect delay, ms.
    #[serde(default = "default_backoff_max")]
    pub reconnect_backoff_max_ms: u64,
    /// Checksum/framing errors are aggregated into one diagnostic per kind per interval, ms.
    #[serde(default = "default_diag_interval")]
    pub error_report_interval_ms: u64,
}

fn default_backoff_min() -> u64 {
    200
}
fn default_backoff_max() -> u64 {
    5000
}
fn default_diag_interval() -> u64 {
    1000
}

fn field(f: &str) -> String {
    format!("gps.{f}")
}

impl GpsConfig {
    /// gpsd at `address`, other fields at their defaults.
    pub fn gpsd(address: impl Into<String>) -> Self {
        GpsConfig {
            kind: GpsKind::Gpsd,
            address: Some(address.into()),
            device: None,
            baud_rate: None,
            reconnect_backoff_min_ms: default_backoff_min(),
            reconnect_backoff_max_ms: default_backoff_max(),
            error_report_interval_ms: default_diag_interval(),
        }
    }

    /// An NMEA receiver on `device`, other fields at their defaults.
    pub fn nmea(device: impl Into<PathBuf>) -> Self {
        GpsConfig {
            kind: GpsKind::Nmea,
            address: None,
            device: Some(device.into()),
            ..Self::gpsd("")
        }
    }

    /// gpsd's address (the default when not given).
    pub fn address(&self) -> &str {
        self.address.as_deref().unwrap_or(DEFAULT_GPSD_ADDRESS)
    }

    /// The NMEA baud rate (the default when not given).
    pub fn baud_rate(&self) -> u32 {
        self.baud_rate.unwrap_or(DEFAULT_NMEA_BAUD)
    }

    /// What the source reads, for logs and diagnostics.
    fn input_name(&self) -> String {
        match self.kind {
            GpsKind::Gpsd => format!("gpsd {}", self.address()),
            GpsKind::Nmea => format!(
                "NMEA {}",
                self.device
                    .as_deref()
                    .unwrap_or(std::path::Path::new(""))
                    .display()
            ),
        }
    }

    /// Checks every field; errors name it as `gps.<field>`.
    pub fn validate(&self) -> Result<(), FieldError> {
        let only = |name: &str, set: bool, kind: &str| {
            if set {
                Err(FieldError::new(
                    field(name),
                    format!("only used with kind = \"{kind}\""),
                ))
            } else {
                Ok(())
            }
        };
        match self.kind {
            GpsKind::Gpsd => {
                only("device", self.device.is_some(), "nmea")?;
                only("baud_rate", self.baud_rate.is_some(), "nmea")?;
                let a = self.address();
                let port_ok = a
                    .rsplit_once(':')
                    .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
                if !port_ok {
                    return Err(FieldError::new(
                        field("address"),
                        format!("{a:?} is not host:port (e.g. \"{DEFAULT_GPSD_ADDRESS}\")"),
                    ));
                }
            }
            GpsKind::Nmea => {
                only("address", self.address.is_some(), "gpsd")?;
                match &self.device {
                    Some(d) if !d.as_os_str().is_empty() => {}
                    _ => {
                        return Err(FieldError::new(
                            field("device"),
                            "kind = \"nmea\" needs the receiver's serial device",
                        ))
                    }
                }
                let b = self.baud_rate();
                if !(300..=4_000_000).contains(&b) {
                    return Err(FieldError::new(
                        field("baud_rate"),
                        format!("{b} is not in 300..=4000000"),
                    ));
                }
            }
        }
        validate_reconnect(
            &field,
            self.reconnect_backoff_min_ms,
            self.reconnect_backoff_max_ms,
            self.error_report_interval_ms,
        )
    }
}

/// Errors that end the GPS source: only its configuration (connection errors are diagnostics).
#[derive(Debug, thiserror::Error)]
pub enum GpsError {
    #[error(transparent)]
    Config(#[from] FieldError),
}

/// The decoder of the configured kind.
enum Decoder {
    Nmea(NmeaDecoder),
    Gpsd(GpsdDecoder),
}

/// What one decoded step means to the source.
enum Item {
    Fix(Box<Fix>),
    NoFix(String),
    Checksum(u64),
    Framing(u64),
}

impl Decoder {
    /// Decodes `data` received at `host_time_ns`.
    fn feed(&mut self, mut data: &[u8], host_time_ns: i64, out: &mut Vec<Item>) {
        loop {
            match self {
                Decoder::Nmea(d) => {
                    d.set_input_time_ns(host_time_ns);
                    loop {
                        match d.poll() {
                            NmeaStep::Fix(f) => out.push(Item::Fix(f)),
                            NmeaStep::NoFix {
                                offset,
                                time_of_day_ms,
                            } => out.push(Item::NoFix(format!(
                                "no fix (RMC status V / GGA quality 0) at {:02}:{:02}:{:02} UTC, \
                                 stream byte {offset}",
                                time_of_day_ms / 3_600_000,
                                time_of_day_ms / 60_000 % 60,
                                time_of_day_ms / 1000 % 60
                            ))),
                            NmeaStep::Bad {
                                kind: BadSentence::Checksum,
                                offset,
                                ..
                            } => out.push(Item::Checksum(offset)),
                            NmeaStep::Bad { offset, .. } => out.push(Item::Framing(offset)),
                            NmeaStep::NeedData | NmeaStep::End => break,
                        }
                    }
                    if data.is_empty() {
                        return;
                    }
                    let n = d.push(data);
                    data = &data[n..];
                }
                Decoder::Gpsd(d) => {
                    loop {
                        match d.poll() {
                            GpsdStep::Fix(mut f) => {
                                f.host_time_ns = host_time_ns;
                                out.push(Item::Fix(f));
                            }
                            GpsdStep::NoFix { offset, mode } => out.push(Item::NoFix(format!(
                                "no fix (gpsd TPV mode {mode}) at stream byte {offset}"
                            ))),
                            GpsdStep::Bad { offset, .. } => out.push(Item::Framing(offset)),
                            GpsdStep::NeedData | GpsdStep::End => break,
                        }
                    }
                    if data.is_empty() {
                        return;
                    }
                    let n = d.push(data);
                    data = &data[n..];
                }
            }
        }
    }

    /// The connection was cut.
    fn reset(&mut self) {
        match self {
            Decoder::Nmea(d) => d.reset(),
            Decoder::Gpsd(d) => d.reset(),
        }
    }
}

/// State kept over reconnects.
struct Session {
    name: String,
    decoder: Decoder,
    /// The decoded items of one read (kept for its allocation).
    items: Vec<Item>,
    checksum: ErrorTally,
    framing: ErrorTally,
    /// In a no-fix period (its `NoFix` sent).
    no_fix: bool,
    fixes: u64,
}

impl Session {
    async fn forward(&mut self, items: &mut Vec<Item>, ctx: &SourceContext) -> Result<(), Stopped> {
        for item in items.drain(..) {
            match item {
                Item::Fix(f) => {
                    if self.fixes == 0 || self.no_fix {
                        tracing::info!(input = %self.name, lat_deg = f.lat_deg, lon_deg = f.lon_deg, quality = f.quality.name(), "GPS fix");
                    }
                    self.no_fix = false;
                    self.fixes += 1;
                    ctx.send(SourceEvent::Fix(f)).await?;
                }
                Item::NoFix(detail) => {
                    if !self.no_fix {
                        self.no_fix = true;
                        diag(
                            ctx,
                            DiagnosticKind::NoFix,
                            format!("{}: {detail}", self.name),
                        )
                        .await?;
                    }
                }
                Item::Checksum(offset) => self.checksum.add(offset, 0),
                Item::Framing(offset) => self.framing.add(offset, 0),
            }
        }
        Ok(())
    }
}

impl Session {
    /// `bytes` that arrived at `host_time_ns` (the context's wall clock).
    async fn bytes_at(
        &mut self,
        bytes: &[u8],
        host_time_ns: i64,
        ctx: &SourceContext,
    ) -> Result<(), Stopped> {
        let mut items = std::mem::take(&mut self.items);
        self.decoder.feed(bytes, host_time_ns, &mut items);
        let sent = self.forward(&mut items, ctx).await;
        self.items = items;
        sent
    }
}

impl StreamSession for Session {
    async fn bytes(&mut self, bytes: &[u8], ctx: &SourceContext) -> Result<(), Stopped> {
        self.bytes_at(bytes, ctx.wall_ns(), ctx).await
    }

    async fn flush_errors(&mut self, ctx: &SourceContext) -> Result<(), Stopped> {
        for (kind, tally) in [
            (DiagnosticKind::CrcError, &mut self.checksum),
            (DiagnosticKind::FramingError, &mut self.framing),
        ] {
            if let Some(d) = tally.take(kind, &self.name, ctx.mono_ns()) {
                ctx.send(SourceEvent::Diagnostic(d)).await?;
            }
        }
        Ok(())
    }

    fn errors_pending(&self) -> bool {
        self.checksum.pending() || self.framing.pending()
    }
}

/// An open input.
enum Input {
    /// Read as its bytes come (a serial receiver; gpsd where kernel stamps are unavailable).
    Stream(Box<dyn AsyncRead + Unpin + Send>),
    /// gpsd's socket, out of tokio's reactor, with `SO_TIMESTAMPNS` on: read at the bursts.
    Stamped(std::net::TcpStream),
}

async fn connect(cfg: &GpsConfig) -> std::io::Result<Input> {
    match cfg.kind {
        GpsKind::Gpsd => {
            let mut s = tokio::net::TcpStream::connect(cfg.address()).await?;
            s.write_all(WATCH_REQUEST).await?;
            if let Err(e) = enable_rx_timestamps(s.as_raw_fd()) {
                tracing::warn!(error = %e, "no kernel receive stamps on gpsd's socket: fixes stamped at reception");
                return Ok(Input::Stream(Box::new(s)));
            }
            // Leaves the reactor (and stays non-blocking): its data no longer wakes anyone.
            Ok(Input::Stamped(s.into_std()?))
        }
        GpsKind::Nmea => {
            let device = cfg.device.as_deref().unwrap_or(std::path::Path::new(""));
            let port = tokio_serial::new(device.to_string_lossy(), cfg.baud_rate())
                .open_native_async()
                .map_err(std::io::Error::other)?;
            Ok(Input::Stream(Box::new(port)))
        }
    }
}

/// `SO_TIMESTAMPNS` on `fd`: each `recvmsg` then carries the arrival time (`CLOCK_REALTIME`)
/// of the last segment it read (TCP: `tcp_recv_timestamp`).
fn enable_rx_timestamps(fd: RawFd) -> std::io::Result<()> {
    let on: libc::c_int = 1;
    // SAFETY: `on` outlives the call and its size is passed.
    let r = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            (&on as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// One non-blocking `recvmsg` into `buf`: the bytes read and the kernel's arrival stamp
/// (ns since the UNIX epoch, `CLOCK_REALTIME`) if it gave one.
fn recv_stamped(fd: RawFd, buf: &mut [u8]) -> std::io::Result<(usize, Option<i64>)> {
    // Room for one `SCM_TIMESTAMPNS` (a cmsghdr and a timespec), 8-byte aligned.
    let mut control = [0u64; 8];
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    // SAFETY: an all-zero msghdr is valid; its pointers are set to buffers that outlive the
    // call, with their lengths.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.as_mut_ptr().cast();
    msg.msg_controllen = std::mem::size_of_val(&control) as _;
    // SAFETY: `msg` describes writable buffers of the given lengths.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let mut stamp = None;
    // SAFETY: the CMSG_* macros walk the control data the kernel wrote within
    // `msg_controllen`; a `SCM_TIMESTAMPNS` payload is one timespec, read unaligned.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts: libc::timespec = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast());
                stamp = Some(ts.tv_sec * 1_000_000_000 + ts.tv_nsec);
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Ok((n as usize, stamp))
}

/// The context's wall time of a kernel arrival stamp `stamp_ns` (`CLOCK_REALTIME`): now on
/// the context's clock less the time since the arrival (never ahead of now).
fn stamp_on_clock(stamp_ns: Option<i64>, ctx: &SourceContext) -> i64 {
    let now = ctx.wall_ns();
    let Some(stamp) = stamp_ns else { return now };
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    let real_now = ts.tv_sec * 1_000_000_000 + ts.tv_nsec;
    now - real_now.saturating_sub(stamp).max(0)
}

/// Reads gpsd's stamped socket into `session` at each of the daemon's bursts (or
/// [`GPSD_READ_FALLBACK`] after the last read without one) until it fails, returns EOF or
/// the source is stopped; errors are reported as [`read_connection`] does.
async fn read_at_bursts(
    stream: std::net::TcpStream,
    session: &mut Session,
    report_every: Duration,
    ctx: &SourceContext,
) -> ConnectionEnd {
    let fd = stream.as_raw_fd();
    let mut buf = vec![0u8; 4096];
    let mut bursts = ctx.bursts.subscribe();
    let mut fallback = match Ticker::unarmed() {
        Ok(t) => t,
        Err(e) => return ConnectionEnd::Lost(format!("timerfd: {e}")),
    };
    let stopped = ctx.stopped();
    tokio::pin!(stopped);
    let mut report = ReportTimer::new(report_every);
    loop {
        // At every read: no wake-up while bursts come (one `timerfd_settime` each).
        if let Err(e) = fallback.arm(GPSD_READ_FALLBACK, Duration::ZERO) {
            return ConnectionEnd::Lost(format!("timerfd: {e}"));
        }
        report.arm_if_pending(session);
        tokio::select! {
            r = bursts.changed() => {
                if r.is_err() {
                    return ConnectionEnd::Closed;
                }
            }
            r = fallback.tick() => {
                if let Err(e) = r {
                    return ConnectionEnd::Lost(format!("timerfd: {e}"));
                }
            }
            _ = report.due(), if report.armed() => {
                if session.flush_errors(ctx).await.is_err() {
                    return ConnectionEnd::Closed;
                }
                continue;
            }
            _ = &mut stopped => return ConnectionEnd::Closed,
        }
        loop {
            let (n, stamp) = match recv_stamped(fd, &mut buf) {
                Ok((0, _)) => return ConnectionEnd::Lost("read returned 0 bytes (EOF)".into()),
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return ConnectionEnd::Lost(format!("read failed: {e}")),
            };
            let host_time_ns = stamp_on_clock(stamp, ctx);
            if session
                .bytes_at(&buf[..n], host_time_ns, ctx)
                .await
                .is_err()
            {
                return ConnectionEnd::Closed;
            }
            if n < buf.len() {
                // All there was (no `EAGAIN` read to learn it); more comes at the next burst.
                break;
            }
        }
    }
}

/// Runs the GPS source until the receiver is dropped or a shutdown is requested (then
/// `Ok(())`); see the module docs for its events. Only an invalid configuration is an error.
pub async fn run(cfg: GpsConfig, ctx: SourceContext) -> Result<(), GpsError> {
    cfg.validate()?;
    let name = cfg.input_name();
    let mut session = Session {
        name: name.clone(),
        decoder: match cfg.kind {
            GpsKind::Gpsd => Decoder::Gpsd(GpsdDecoder::new()),
            GpsKind::Nmea => Decoder::Nmea(NmeaDecoder::new()),
        },
        items: Vec::with_capacity(16),
        checksum: ErrorTally::default(),
        framing: ErrorTally::default(),
        no_fix: false,
        fixes: 0,
    };
    let report_every = Duration::from_millis(cfg.error_report_interval_ms);
    let mut backoff = Backoff::new(cfg.reconnect_backoff_min_ms, cfg.reconnect_backoff_max_ms);
    let mut lost_at_ns: Option<u64> = None;
    let mut failures: u64 = 0;
    loop {
        let connected = tokio::select! {
            _ = ctx.stopped() => return Ok(()),
            r = connect(&cfg) => r,
        };
        let input = match connected {
            Ok(i) => i,
            Err(e) => {
                failures += 1;
                let delay = backoff.next_delay();
                if failures.is_power_of_two() {
                    tracing::warn!(input = %name, error = %e, attempts = failures, retry_in_ms = delay.as_millis() as u64, "cannot connect to the GPS");
                }
                tokio::select! {
                    _ = ctx.stopped() => return Ok(()),
                    _ = tokio::time::sleep(delay) => continue,
                }
            }
        };
        backoff.reset();
        failures = 0;
        let sent = match lost_at_ns {
            None => {
                tracing::info!(input = %name, "GPS connected");
                diag(&ctx, DiagnosticKind::Connected, name.clone()).await
            }
            Some(lost) => {
                let downtime_ms = ctx.mono_ns().saturating_sub(lost) / 1_000_000;
                diag(
                    &ctx,
                    DiagnosticKind::Reconnected { downtime_ms },
                    format!("{name} back after {downtime_ms} ms"),
                )
                .await
            }
        };
        if sent.is_err() {
            return Ok(());
        }
        let end = match input {
            Input::Stream(mut input) => {
                read_connection(&mut input, &mut session, report_every, &ctx).await
            }
            Input::Stamped(stream) => {
                read_at_bursts(stream, &mut session, report_every, &ctx).await
            }
        };
        session.decoder.reset();
        if session.flush_errors(&ctx).await.is_err() {
            return Ok(());
        }
        match end {
            ConnectionEnd::Closed => return Ok(()),
            ConnectionEnd::Lost(why) => {
                lost_at_ns = Some(ctx.mono_ns());
                // A new connection starts a new no-fix period.
                session.no_fix = false;
                if diag(&ctx, DiagnosticKind::Disconnected, format!("{name}: {why}"))
                    .await
                    .is_err()
                {
                    return Ok(());
                }
            }
        }
    }
}

/// `[gps]` as a daemon source: [`run`] on its own task.
impl super::Source for GpsConfig {
    fn kind(&self) -> &'static str {
        "gps"
    }

    /// A serial receiver that is not there yet is a warning: the source waits for it.
    fn preflight(&self) -> Result<Vec<String>, super::SourceError> {
        Ok(match (&self.kind, &self.device) {
            (GpsKind::Nmea, Some(d)) if !d.exists() => vec![format!(
                "gps.device {} does not exist (yet): the GPS source will wait for it",
                d.display()
            )],
            _ => Vec::new(),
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
    use crate::sources::Tagged;
    use tokio::sync::mpsc;

    #[test]
    fn config_toml_defaults_and_fields() {
        let g: GpsConfig = toml::from_str("kind = \"gpsd\"").unwrap();
        assert_eq!(g.address(), "127.0.0.1:2947");
        g.validate().unwrap();
        let n: GpsConfig = toml::from_str("kind = \"nmea\"\ndevice = \"/dev/ttyACM0\"").unwrap();
        assert_eq!(n.baud_rate(), 9600);
        n.validate().unwrap();
        assert!(toml::from_str::<GpsConfig>("kind = \"gpsd\"\nport = 1").is_err());
        assert!(toml::from_str::<GpsConfig>("kind = \"gps\"").is_err());
        let cases: Vec<(GpsConfig, &str)> = vec![
            (GpsConfig::gpsd("localhost"), "gps.address"),
            (GpsConfig::gpsd(":2947"), "gps.address"),
            (
                GpsConfig {
                    baud_rate: Some(9600),
                    ..GpsConfig::gpsd("h:1")
                },
                "gps.baud_rate",
            ),
            (
                GpsConfig {
                    kind: GpsKind::Nmea,
                    ..GpsConfig::gpsd("h:1")
                },
                "gps.address",
            ),
            (
                GpsConfig {
                    device: None,
                    ..GpsConfig::nmea("/dev/x")
                },
                "gps.device",
            ),
            (
                GpsConfig {
                    baud_rate: Some(10),
                    ..GpsConfig::nmea("/dev/x")
                },
                "gps.baud_rate",
            ),
            (
                GpsConfig {
                    reconnect_backoff_min_ms: 0,
                    ..GpsConfig::nmea("/dev/x")
                },
                "gps.reconnect_backoff_min_ms",
            ),
            (
                GpsConfig {
                    reconnect_backoff_max_ms: 1,
                    ..GpsConfig::nmea("/dev/x")
                },
                "gps.reconnect_backoff_max_ms",
            ),
            (
                GpsConfig {
                    error_report_interval_ms: 0,
                    ..GpsConfig::nmea("/dev/x")
                },
                "gps.error_report_interval_ms",
            ),
        ];
        for (cfg, f) in cases {
            assert_eq!(cfg.validate().expect_err(f).field, f);
        }
    }

    #[tokio::test]
    async fn gpsd_stream_to_events_one_no_fix_per_period() {
        let mut session = Session {
            name: "test".into(),
            decoder: Decoder::Gpsd(GpsdDecoder::new()),
            items: Vec::new(),
            checksum: ErrorTally::default(),
            framing: ErrorTally::default(),
            no_fix: false,
            fixes: 0,
        };
        let input = concat!(
            "{\"class\":\"TPV\",\"mode\":1}\n",
            "{\"class\":\"TPV\",\"mode\":1}\n",
            "{\"class\":\"TPV\",\"mode\":2,\"lat\":1.5,\"lon\":2.5}\n",
            "garbage\n",
            "{\"class\":\"TPV\",\"mode\":0}\n",
        );
        let (tx, mut rx) = mpsc::channel(64);
        let ctx = SourceContext::system(tx);
        let mut reader: &[u8] = input.as_bytes();
        let end = read_connection(&mut reader, &mut session, Duration::from_secs(60), &ctx).await;
        assert!(matches!(end, ConnectionEnd::Lost(_)));
        session.flush_errors(&ctx).await.unwrap();
        drop(ctx);
        let mut kinds = Vec::new();
        while let Some(e) = rx.recv().await {
            kinds.push(match e.event {
                SourceEvent::Fix(f) => {
                    assert!(f.host_time_ns > 0, "stamped from the clock");
                    "fix".to_owned()
                }
                SourceEvent::Diagnostic(d) => d.kind.name().to_owned(),
                other => panic!("{other:?}"),
            });
        }
        assert_eq!(kinds, ["no_fix", "fix", "no_fix", "framing_error"]);
    }

    fn wall_now_ns() -> i64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as i64
    }

    /// gpsd read at the daemon's bursts: a fix is stamped with its arrival (as a read at once
    /// would stamp it, or earlier), however late it is read; without bursts it is read within
    /// the fallback.
    #[tokio::test]
    async fn gpsd_read_at_bursts_keeps_the_arrival_stamp() {
        use std::io::{Read, Write};
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, mut rx) = mpsc::channel(64);
        let ctx = SourceContext::system(tx);
        let bursts = ctx.bursts.clone();
        let shutdown = ctx.shutdown.clone();
        let task = tokio::spawn(run(GpsConfig::gpsd(addr.to_string()), ctx));
        let mut conn = tokio::task::spawn_blocking(move || {
            let (mut c, _) = listener.accept().unwrap();
            let mut watch = vec![0u8; WATCH_REQUEST.len()];
            c.read_exact(&mut watch).unwrap();
            c
        })
        .await
        .unwrap();
        let ev = rx.recv().await.unwrap();
        assert!(
            matches!(&ev.event, SourceEvent::Diagnostic(d) if matches!(d.kind, DiagnosticKind::Connected)),
            "{ev:?}"
        );
        let tpv = b"{\"class\":\"TPV\",\"mode\":3,\"lat\":48.1,\"lon\":11.5}\n";
        let fix = |ev: Tagged| match ev.event {
            SourceEvent::Fix(f) => f,
            other => panic!("{other:?}"),
        };
        // A burst re-arms the fallback; the fix that arrives then waits for the next burst.
        bursts.notify();
        tokio::time::sleep(Duration::from_millis(5)).await;
        let before = wall_now_ns();
        conn.write_all(tpv).unwrap();
        let after = wall_now_ns();
        tokio::time::sleep(Duration::from_millis(60)).await;
        bursts.notify();
        let f = fix(tokio::time::timeout(Duration::from_secs(2), rx.recv())
            .await
            .unwrap()
            .unwrap());
        let read_at = wall_now_ns();
        assert!(
            (before..=after + 1_000_000).contains(&f.host_time_ns),
            "stamp {} not in the write's {before}..={after}",
            f.host_time_ns
        );
        assert!(
            read_at - f.host_time_ns >= 50_000_000,
            "read late, stamped early"
        );
        // No burst: read by the fallback, stamped the same way.
        let before = wall_now_ns();
        conn.write_all(tpv).unwrap();
        let after = wall_now_ns();
        let f = fix(tokio::time::timeout(Duration::from_secs(2), rx.recv())
            .await
            .unwrap()
            .unwrap());
        assert!(
            (before..=after + 1_000_000).contains(&f.host_time_ns),
            "stamp {} not in the write's {before}..={after}",
            f.host_time_ns
        );
        // The connection's end is seen at a read: `Disconnected`.
        drop(conn);
        bursts.notify();
        let ev = tokio::time::timeout(Duration::from_secs(2), rx.recv())
            .await
            .unwrap()
            .unwrap();
        assert!(
            matches!(&ev.event, SourceEvent::Diagnostic(d) if matches!(d.kind, DiagnosticKind::Disconnected)),
            "{ev:?}"
        );
        shutdown.request();
        task.await.unwrap().unwrap();
    }
}
