//! The vehicle-speed source `[speed]`: one CAN signal (a wheel or vehicle speed) by name from a
//! DBC file, decoded by the CAN source's DBC path ([`crate::codec::dbc`] through
//! [`CanConfig::resolve`]), as [`SourceEvent::Speed`] in m/s with `host_time_ns` the kernel's
//! receive time on the samples' clock. It runs beside the accelerometer and never ends the run:
//! an interface that is missing or goes down gives `Disconnected`, a reopen with a doubling
//! back-off and `Reconnected { downtime_ms }`.
//!
//! [`decode_speed`] is the whole frame → speed path (pure; the tests build frames).

use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use socketcan::{CanAnyFrame, EmbeddedFrame};

use super::can::{
    frame_id_of, frame_time, interface_is_up, CanConfig, CanError, DbcEncoding, ResolvedCan,
    SignalRef, Socket, LINK_CHECK_MS,
};
use super::serial::Backoff;
use super::SourceContext;
use crate::event::{Diagnostic, DiagnosticKind, SourceEvent, Speed};
use crate::field_error::FieldError;

/// Where the speed comes from (only CAN so far).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpeedKind {
    Can,
}

/// The unit of the speed signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum SpeedUnit {
    /// km/h (most vehicle-speed signals).
    #[default]
    #[serde(rename = "km/h")]
    Kmh,
    #[serde(rename = "m/s")]
    Mps,
}

impl SpeedUnit {
    /// m/s per unit of the signal.
    pub fn mps_per_unit(self) -> f64 {
        match self {
            SpeedUnit::Kmh => 1.0 / 3.6,
            SpeedUnit::Mps => 1.0,
        }
    }
}

/// `[speed]` of the daemon configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedConfig {
    pub kind: SpeedKind,
    /// SocketCAN interface, e.g. `can0`.
    pub interface: String,
    /// DBC file defining `message`.
    pub dbc_file: PathBuf,
    /// DBC message holding `signal`.
    pub message: String,
    /// The speed signal's name.
    pub signal: String,
    /// The signal's unit: `km/h` (default) or `m/s`.
    #[serde(default)]
    pub unit: SpeedUnit,
    /// Text encoding of `dbc_file`: `cp1252` (default), `latin1` or `utf-8`.
    #[serde(default)]
    pub dbc_encoding: DbcEncoding,
    /// Open a CAN FD socket (the message is an FD frame).
    #[serde(default)]
    pub fd: bool,
    /// First reopen delay, ms.
    #[serde(default = "default_backoff_min")]
    pub reconnect_backoff_min_ms: u64,
    /// Upper bound of the doubling reopen delay, ms.
    #[serde(default = "default_backoff_max")]
    pub reconnect_backoff_max_ms: u64,
}

fn default_backoff_min() -> u64 {
    100
}
fn default_backoff_max() -> u64 {
    5000
}

impl SpeedConfig {
    /// The CAN source's config for the same signal (its DBC path resolves it).
    fn can_config(&self) -> CanConfig {
        CanConfig {
            interface: self.interface.clone(),
            fd: self.fd,
            signal: SignalRef::Dbc(self.signal.clone()),
            counter: None,
            dbc_file: Some(self.dbc_file.clone()),
            message: Some(self.message.clone()),
            dbc_encoding: self.dbc_encoding,
            j1939_pgn: false,
            // The "SI per unit" factor: m/s per unit here.
            mps2_per_unit: Some(self.unit.mps_per_unit()),
            marker_id: None,
            marker_extended: false,
            backoff_initial_ms: self.reconnect_backoff_min_ms.max(1),
            backoff_max_ms: self
                .reconnect_backoff_max_ms
                .max(self.reconnect_backoff_min_ms.max(1)),
            sample_rate_hz: 1000.0,
        }
    }

    /// Validate and resolve the signal; errors name `speed.<field>`.
    pub fn resolve(&self) -> Result<ResolvedCan, FieldError> {
        if self.reconnect_backoff_min_ms == 0 {
            return Err(FieldError::new(
                "speed.reconnect_backoff_min_ms",
                "must be at least 1 ms",
            ));
        }
        if self.reconnect_backoff_max_ms < self.reconnect_backoff_min_ms {
            return Err(FieldError::new(
                "speed.reconnect_backoff_max_ms",
                "must be >= speed.reconnect_backoff_min_ms",
            ));
        }
        let can = self.can_config();
        // The CAN source's checks, renamed to this table's fields.
        let rename = |e: FieldError| {
            let f = e.field.strip_prefix("source.can.").unwrap_or(&e.field);
            FieldError::new(
                format!("speed.{f}"),
                e.message.replace("source.can.", "speed."),
            )
        };
        can.validate().map_err(rename)?;
        can.resolve().map_err(|e| match e {
            CanError::Config(c) => rename(c),
            other => FieldError::new("speed.dbc_file", other.to_string()),
        })
    }

    /// Checks every field (the DBC defines `message` and `signal`); errors name the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.resolve().map(|_| ())
    }
}

/// The speed in `frame`, if it is the signal's message (and its multiplexer selects the
/// signal): `physical · m/s per unit`; `None` for other frames, short payloads and non-finite
/// values.
pub fn decode_speed(can: &ResolvedCan, frame: &CanAnyFrame, host_time_ns: i64) -> Option<Speed> {
    let (id, data) = match frame {
        CanAnyFrame::Normal(f) => (frame_id_of(f), f.data()),
        CanAnyFrame::Fd(f) => (frame_id_of(f), f.data()),
        _ => return None,
    };
    if !can.is_signal_frame(id) {
        return None;
    }
    for c in &can.selector {
        if c.selects(data) != Some(true) {
            return None;
        }
    }
    let speed_mps = can.signal.decode(data).filter(|v| v.is_finite())?;
    Some(Speed {
        host_time_ns,
        speed_mps,
    })
}

fn diag(ctx: &SourceContext, kind: DiagnosticKind, detail: String) -> SourceEvent {
    SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns: ctx.mono_ns(),
        kind,
        detail,
    })
}

/// Runs the speed source until the receiver is dropped or a shutdown is requested (`Ok`);
/// only an invalid configuration is an error.
pub async fn run(cfg: SpeedConfig, ctx: SourceContext) -> Result<(), FieldError> {
    let can = cfg.resolve()?;
    let interface = cfg.interface.clone();
    let mut backoff = Backoff::new(cfg.reconnect_backoff_min_ms, cfg.reconnect_backoff_max_ms);
    let mut lost_at_ns: Option<u64> = None;
    let mut failures: u64 = 0;
    loop {
        let sock = match Socket::open(&interface, cfg.fd) {
            Ok(s) if interface_is_up(&interface) != Some(false) => s,
            r => {
                failures += 1;
                let delay = backoff.next_delay();
                if failures.is_power_of_two() {
                    let why = r.err().map_or("down".to_owned(), |e| e.to_string());
                    tracing::warn!(interface, error = %why, attempts = failures, "cannot open the speed CAN interface");
                }
                tokio::select! {
                    _ = ctx.stopped() => return Ok(()),
                    _ = tokio::time::sleep(delay) => continue,
                }
            }
        };
        backoff.reset();
        failures = 0;
        let ev = match lost_at_ns {
            None => diag(
                &ctx,
                DiagnosticKind::Connected,
                format!("speed on CAN {interface}"),
            ),
            Some(lost) => {
                let downtime_ms = ctx.mono_ns().saturating_sub(lost) / 1_000_000;
                diag(
                    &ctx,
                    DiagnosticKind::Reconnected { downtime_ms },
                    format!("speed on CAN {interface} back after {downtime_ms} ms"),
                )
            }
        };
        if ctx.send(ev).await.is_err() {
            return Ok(());
        }
        let mut link_check = tokio::time::interval(Duration::from_millis(LINK_CHECK_MS));
        link_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let why = loop {
            tokio::select! {
                _ = ctx.stopped() => return Ok(()),
                r = sock.read() => match r {
                    Ok((frame, ts)) => {
                        let t = frame_time(ts, ctx.clock.as_ref());
                        if let Some(s) = decode_speed(&can, &frame, t.host_time_ns) {
                            if ctx.send(SourceEvent::Speed(s)).await.is_err() {
                                return Ok(());
                            }
                        }
                    }
                    Err(e) => break format!("read error on {interface}: {e}"),
                },
                _ = link_check.tick() => {
                    if interface_is_up(&interface) == Some(false) {
                        break format!("interface {interface} is down");
                    }
                }
            }
        };
        drop(sock);
        lost_at_ns = Some(ctx.mono_ns());
        tracing::warn!(interface, reason = %why, "speed CAN interface lost");
        if ctx
            .send(diag(&ctx, DiagnosticKind::Disconnected, why))
            .await
            .is_err()
        {
            return Ok(());
        }
    }
}

/// `[speed]` as a daemon source: [`run`] on its own task.
impl super::Source for SpeedConfig {
    fn kind(&self) -> &'static str {
        "speed"
    }

    fn build(&self, ctx: SourceContext) -> super::SourceTask {
        let cfg = self.clone();
        Box::pin(async move { run(cfg, ctx).await.map_err(Into::into) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::{CanFrame, ExtendedId, StandardId};

    const DBC: &str = r#"VERSION ""

BO_ 1280 Wheels: 8 ABS
 SG_ VehicleSpeed : 0|16@1+ (0.01,0) [0|655.35] "km/h" Vector__XXX
 SG_ WheelFL : 16|16@1+ (0.01,0) [0|655.35] "km/h" Vector__XXX

BO_ 2566844926 Mux: 8 ECU
 SG_ Sel M : 0|8@1+ (1,0) [0|255] "" Vector__XXX
 SG_ Spd m3 : 8|16@1+ (0.1,0) [0|6553.5] "m/s" Vector__XXX
"#;

    fn config(dir: &std::path::Path, message: &str, signal: &str, unit: SpeedUnit) -> SpeedConfig {
        let path = dir.join("car.dbc");
        std::fs::write(&path, DBC).unwrap();
        SpeedConfig {
            kind: SpeedKind::Can,
            interface: "can0".into(),
            dbc_file: path,
            message: message.into(),
            signal: signal.into(),
            unit,
            dbc_encoding: DbcEncoding::default(),
            fd: false,
            reconnect_backoff_min_ms: default_backoff_min(),
            reconnect_backoff_max_ms: default_backoff_max(),
        }
    }

    fn frame(id: u32, extended: bool, data: &[u8]) -> CanAnyFrame {
        let f = if extended {
            CanFrame::new(ExtendedId::new(id).unwrap(), data)
        } else {
            CanFrame::new(StandardId::new(id as u16).unwrap(), data)
        };
        CanAnyFrame::from(f.unwrap())
    }

    #[test]
    fn frames_decode_to_mps() {
        let dir = tempfile::tempdir().unwrap();
        let can = config(dir.path(), "Wheels", "VehicleSpeed", SpeedUnit::Kmh)
            .resolve()
            .unwrap();
        // 0x2328 = 9000 × 0.01 = 90 km/h = 25 m/s.
        let s = decode_speed(
            &can,
            &frame(1280, false, &[0x28, 0x23, 0, 0, 0, 0, 0, 0]),
            7,
        )
        .expect("the signal's frame");
        assert_eq!(s.host_time_ns, 7);
        assert!((s.speed_mps - 25.0).abs() < 1e-12, "{}", s.speed_mps);
        assert_eq!(decode_speed(&can, &frame(1281, false, &[0; 8]), 7), None);
        assert_eq!(
            decode_speed(&can, &frame(1280, false, &[0x28]), 7),
            None,
            "short payload"
        );
        // A multiplexed signal in m/s: only frames whose selector is 3.
        let can = config(dir.path(), "Mux", "Spd", SpeedUnit::Mps)
            .resolve()
            .unwrap();
        let id = 2566844926 & 0x1FFF_FFFF;
        let s = decode_speed(&can, &frame(id, true, &[3, 0xFA, 0, 0, 0, 0, 0, 0]), 1).unwrap();
        assert!((s.speed_mps - 25.0).abs() < 1e-12);
        assert_eq!(
            decode_speed(&can, &frame(id, true, &[4, 0xFA, 0, 0, 0, 0, 0, 0]), 1),
            None
        );
    }

    #[test]
    fn validation_names_the_speed_field() {
        let dir = tempfile::tempdir().unwrap();
        let e = config(dir.path(), "Wheels", "Nope", SpeedUnit::Kmh)
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "speed.signal", "{e}");
        let e = config(dir.path(), "Gone", "VehicleSpeed", SpeedUnit::Kmh)
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "speed.message", "{e}");
        let mut c = config(dir.path(), "Wheels", "VehicleSpeed", SpeedUnit::Kmh);
        c.dbc_file = dir.path().join("missing.dbc");
        assert_eq!(c.validate().unwrap_err().field, "speed.dbc_file");
        let mut c = config(dir.path(), "Wheels", "VehicleSpeed", SpeedUnit::Kmh);
        c.interface = String::new();
        assert_eq!(c.validate().unwrap_err().field, "speed.interface");
        let t: SpeedConfig = toml::from_str(
            "kind = \"can\"\ninterface = \"can0\"\ndbc_file = \"x.dbc\"\nmessage = \"M\"\n\
             signal = \"S\"\nunit = \"m/s\"",
        )
        .unwrap();
        assert_eq!(t.unit, SpeedUnit::Mps);
        assert!(toml::from_str::<SpeedConfig>(
            "kind = \"can\"\ninterface = \"can0\"\ndbc_file = \"x.dbc\"\nmessage = \"M\"\n\
             signal = \"S\"\nunit = \"mph\""
        )
        .is_err());
    }
}
