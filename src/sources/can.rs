//! SocketCAN source and CAN signal decoding.
//!
//! The vertical acceleration is one signal of one CAN frame, defined either inline in the config
//! (`[source.can.signal]`: id, start bit, length, byte order, sign, scale, offset) or by name
//! from a DBC file (`dbc_file`, `message`, `signal = "Name"`). Both go through the same
//! extractor, [`crate::codec::signal::BitField`] (DBC bit numbering, Intel and Motorola). One frame with the
//! signal's ID gives one [`Sample`]. An optional counter signal in the same frame gives the
//! sequence number (unwrapped modulo `2^length`, gaps reported by [`GapDetector`]); without one
//! the source counts frames. An optional marker ID turns frames into [`SourceEvent::Marker`]s
//! (payload = UTF-8 label). Error frames (SocketCAN `CAN_ERR_FLAG`) are counted per class
//! (socketcan's [`ErrorCause`] classification) and reported as
//! [`DiagnosticKind::CanError`].
//!
//! Classic CAN and CAN FD (`fd = true` opens a `CAN_RAW_FD_FRAMES` socket, which receives both);
//! standard (11-bit) and extended (29-bit) identifiers. With `j1939_pgn = true` a 29-bit ID
//! matches by its J1939 parameter group number (see [`j1939_pgn_mask`]).
//!
//! DBC signals ([`crate::codec::dbc`]) may be multiplexed: a frame whose multiplexer selects other signals
//! is counted in [`CanStats::other_mux`] and is neither a sample nor a gap. Float signals
//! (`SIG_VALTYPE_`) are read as IEEE 754 numbers. A physical value outside the DBC `[min|max]`
//! is recorded and reported as a [`DiagnosticKind::OutOfRange`] diagnostic (counted in
//! [`CanStats::out_of_range`]); a NaN or infinite float is a malformed frame.
//!
//! Times: receive timestamps are the kernel's `SO_TIMESTAMPNS` (wall clock at reception),
//! mapped to the monotonic clock by the current wall − monotonic offset.
//!
//! **Bitrate.** The daemon does not configure the interface; set the bitrate before starting it:
//! `ip link set can0 type can bitrate 500000 && ip link set can0 up` (CAN FD:
//! `... bitrate 500000 dbitrate 2000000 fd on`), or with systemd-networkd, a
//! `/etc/systemd/network/80-can.network` with `[Match] Name=can0` and `[CAN] BitRate=500K`
//! (`DataBitRate=2M`, `FDMode=yes` for FD). For tests: `ip link add dev vcan0 type vcan`.
//!
//! **Disconnects.** A read error, or the interface found down (checked every
//! [`LINK_CHECK_MS`] ms through `/sys/class/net/<if>/flags`, because a raw CAN socket only
//! signals `ENETDOWN` through `EPOLLERR`, which a read waiter does not see) gives
//! [`DiagnosticKind::Disconnected`]; the source reopens with exponential backoff
//! (`backoff_initial_ms` doubling up to `backoff_max_ms`) once the interface is up, then sends
//! [`DiagnosticKind::Reconnected`] with the downtime and a [`DiagnosticKind::Gap`]: exact from
//! the counter signal when there is one, else estimated from the downtime and the mean frame
//! period seen so far (source-counted `seq` then skips the estimated number).

pub use crate::codec::dbc_syntax::DbcEncoding;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use socketcan::{CanAnyFrame, CanErrorFrame, EmbeddedFrame, ErrorCause, Frame, SocketOptions};

use super::SourceContext;
use crate::clock::Clock;
use crate::event::{Diagnostic, DiagnosticKind, GapDetector, Marker, Sample, SourceEvent};
use crate::field_error::FieldError;

use crate::codec::dbc::{DbcFile, DbcLoadError};
use crate::codec::signal::{
    BitField, ByteOrder, FrameId, MuxCondition, SignalDecoder, SignalError,
};

/// Interval of the link-state check while waiting for frames, ms.
pub const LINK_CHECK_MS: u64 = 200;

/// Errors of the CAN source.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    #[error(transparent)]
    Config(#[from] FieldError),
    #[error(transparent)]
    Dbc(#[from] DbcLoadError),
    #[error("cannot open CAN interface `{interface}`: {source}")]
    Open {
        interface: String,
        source: std::io::Error,
    },
}

// ---------------------------------------------------------------------------------------------
// Configuration
// ---------------------------------------------------------------------------------------------

/// `[source.can]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// SocketCAN interface, e.g. `can0`, `vcan0`.
    #[serde(default = "default_interface")]
    pub interface: String,
    /// Open a CAN FD socket (receives classic and FD frames).
    #[serde(default)]
    pub fd: bool,
    /// The acceleration signal: an inline `[source.can.signal]` table, or a signal name in
    /// `message` of `dbc_file`.
    pub signal: SignalRef,
    /// Optional sequence counter in the same frame: inline `[source.can.counter]` or a DBC name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counter: Option<CounterRef>,
    /// DBC file defining `message` (needed when `signal` is a name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dbc_file: Option<PathBuf>,
    /// DBC message name holding `signal` (and `counter`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// Text encoding of `dbc_file`: `cp1252` (default, as cantools), `latin1` or `utf-8`.
    #[serde(default)]
    pub dbc_encoding: DbcEncoding,
    /// Match the signal's 29-bit ID by J1939 PGN: priority and source address (and, for a
    /// PDU1 PGN, the destination address) are ignored.
    #[serde(default)]
    pub j1939_pgn: bool,
    /// Physical signal unit → m/s² (9.80665 for g). Default: 1 for inline signals, from the
    /// DBC unit string (`g`, `mg`, `m/s^2`) for DBC signals.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mps2_per_unit: Option<f64>,
    /// CAN ID whose frames are road-segment markers (payload: UTF-8 label).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_id: Option<u32>,
    /// `marker_id` is a 29-bit extended ID.
    #[serde(default)]
    pub marker_extended: bool,
    /// First reopen delay after a disconnect, ms (doubles per failed attempt).
    #[serde(default = "default_backoff_initial_ms")]
    pub backoff_initial_ms: u64,
    /// Longest reopen delay, ms.
    #[serde(default = "default_backoff_max_ms")]
    pub backoff_max_ms: u64,
    /// The accelerometer's sample rate (frames of the signal per second), Hz: the rate the
    /// models are discretised at in `run` (100–10000; default 1000).
    #[serde(default = "default_can_rate_hz")]
    pub sample_rate_hz: f64,
}

fn default_can_rate_hz() -> f64 {
    1000.0
}

fn default_interface() -> String {
    "can0".to_owned()
}
fn default_backoff_initial_ms() -> u64 {
    100
}
fn default_backoff_max_ms() -> u64 {
    5000
}
fn default_scale() -> f64 {
    1.0
}
fn default_order() -> ByteOrder {
    ByteOrder::LittleEndian
}

/// `[source.can.signal]` given inline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InlineSignal {
    /// CAN ID of the frame carrying the signal.
    pub id: u32,
    /// `id` is a 29-bit extended ID.
    #[serde(default)]
    pub extended: bool,
    /// DBC start bit: LSB for little endian, MSB for big endian.
    pub start_bit: u32,
    /// Length in bits, 1..=64.
    pub length: u32,
    /// `little_endian` (Intel, DBC `@1`, default) or `big_endian` (Motorola, DBC `@0`).
    #[serde(default = "default_order")]
    pub byte_order: ByteOrder,
    /// Two's-complement signed raw value.
    #[serde(default)]
    pub signed: bool,
    /// `phys = raw * scale + offset` (physical unit, then `mps2_per_unit`).
    #[serde(default = "default_scale")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
}

/// `[source.can.counter]` given inline (in the signal's frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InlineCounter {
    pub start_bit: u32,
    pub length: u32,
    #[serde(default = "default_order")]
    pub byte_order: ByteOrder,
}

/// The acceleration signal: inline table or DBC signal name.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum SignalRef {
    Inline(InlineSignal),
    Dbc(String),
}

/// The counter signal: inline table or DBC signal name.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CounterRef {
    Inline(InlineCounter),
    Dbc(String),
}

/// Deserialize "a string or a table" with the table's own error messages (an untagged enum
/// would only say "did not match any variant").
macro_rules! string_or_table {
    ($ty:ident, $inline:ident, $what:literal) => {
        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> serde::de::Visitor<'de> for V {
                    type Value = $ty;
                    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                        f.write_str($what)
                    }
                    fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<$ty, E> {
                        Ok($ty::Dbc(s.to_owned()))
                    }
                    fn visit_map<M: serde::de::MapAccess<'de>>(
                        self,
                        m: M,
                    ) -> Result<$ty, M::Error> {
                        $inline::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                            .map($ty::Inline)
                    }
                }
                d.deserialize_any(V)
            }
        }
    };
}
string_or_table!(
    SignalRef,
    InlineSignal,
    "a DBC signal name or a table {id, start_bit, length, ...}"
);
string_or_table!(
    CounterRef,
    InlineCounter,
    "a DBC signal name or a table {start_bit, length, byte_order}"
);

fn field(name: &str) -> String {
    format!("source.can.{name}")
}

fn check_id(id: u32, extended: bool, name: &str) -> Result<(), FieldError> {
    let max = if extended { 0x1FFF_FFFF } else { 0x7FF };
    if id > max {
        return Err(FieldError::new(
            field(name),
            format!(
                "CAN ID {id:#X} exceeds the {} maximum {max:#X}",
                if extended { "29-bit" } else { "11-bit" }
            ),
        ));
    }
    Ok(())
}

impl CanConfig {
    /// A config for an inline signal on `interface`, other fields at their defaults.
    pub fn inline(interface: &str, signal: InlineSignal) -> Self {
        CanConfig {
            interface: interface.to_owned(),
            fd: false,
            signal: SignalRef::Inline(signal),
            counter: None,
            dbc_file: None,
            message: None,
            dbc_encoding: DbcEncoding::default(),
            j1939_pgn: false,
            mps2_per_unit: None,
            marker_id: None,
            marker_extended: false,
            backoff_initial_ms: default_backoff_initial_ms(),
            backoff_max_ms: default_backoff_max_ms(),
            sample_rate_hz: default_can_rate_hz(),
        }
    }

    /// Check every field (and, with a DBC, that the file defines the named message and
    /// signals); errors name `source.can.<field>`.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.resolve().map(|_| ()).map_err(|e| match e {
            CanError::Config(c) => c,
            CanError::Dbc(d) => {
                let f = match &d {
                    DbcLoadError::Io { .. } | DbcLoadError::Parse { .. } => "dbc_file",
                    DbcLoadError::Encoding { .. } => "dbc_encoding",
                    DbcLoadError::NoMessage { .. } | DbcLoadError::Message { .. } => "message",
                    DbcLoadError::UnknownUnit { .. } => "mps2_per_unit",
                    DbcLoadError::NoSignal { signal, .. }
                    | DbcLoadError::Signal { signal, .. }
                    | DbcLoadError::Unsupported { signal, .. } => {
                        if matches!(&self.counter, Some(CounterRef::Dbc(c)) if c == signal) {
                            "counter"
                        } else {
                            "signal"
                        }
                    }
                };
                FieldError::new(field(f), d.to_string())
            }
            CanError::Open { .. } => FieldError::new(field("interface"), e.to_string()),
        })
    }

    /// Validate and build the signal decoders.
    pub fn resolve(&self) -> Result<ResolvedCan, CanError> {
        if self.interface.is_empty() || self.interface.len() > 15 {
            return Err(FieldError::new(
                field("interface"),
                "interface name must be 1..=15 characters",
            )
            .into());
        }
        if !(100.0..=10_000.0).contains(&self.sample_rate_hz) {
            return Err(FieldError::new(
                field("sample_rate_hz"),
                format!("must be 100–10000 Hz, got {}", self.sample_rate_hz),
            )
            .into());
        }
        if self.backoff_initial_ms == 0 {
            return Err(FieldError::new(field("backoff_initial_ms"), "must be > 0").into());
        }
        if self.backoff_max_ms < self.backoff_initial_ms {
            return Err(FieldError::new(
                field("backoff_max_ms"),
                "must be >= source.can.backoff_initial_ms",
            )
            .into());
        }
        if let Some(f) = self.mps2_per_unit {
            if !f.is_finite() || f <= 0.0 {
                return Err(FieldError::new(
                    field("mps2_per_unit"),
                    format!("must be finite and > 0, got {f}"),
                )
                .into());
            }
        }
        let max_bytes = if self.fd {
            crate::codec::signal::CANFD_MAX_LEN
        } else {
            crate::codec::signal::CAN_MAX_LEN
        };
        let sig_err = |name: &str, e: SignalError| FieldError::new(field(name), e.to_string());
        let (signal, selector, dbc) = match &self.signal {
            SignalRef::Inline(s) => {
                for (name, set) in [
                    ("dbc_file", self.dbc_file.is_some()),
                    ("message", self.message.is_some()),
                ] {
                    if set {
                        return Err(FieldError::new(
                            field(name),
                            "only used with a DBC signal name (`signal = \"Name\"`)",
                        )
                        .into());
                    }
                }
                check_id(s.id, s.extended, "signal.id")?;
                let bf = BitField::new(s.start_bit, s.length, s.byte_order, s.signed, max_bytes)
                    .map_err(|e| sig_err("signal", e))?;
                let dec = SignalDecoder::new(
                    FrameId {
                        id: s.id,
                        extended: s.extended,
                    },
                    bf,
                    s.scale,
                    s.offset,
                    self.mps2_per_unit.unwrap_or(1.0),
                )
                .map_err(|e| sig_err("signal", e))?;
                (dec, Vec::new(), None)
            }
            SignalRef::Dbc(name) => {
                let path = self.dbc_file.as_ref().ok_or_else(|| {
                    FieldError::new(field("dbc_file"), "required when `signal` is a DBC name")
                })?;
                let message = self.message.as_deref().ok_or_else(|| {
                    FieldError::new(field("message"), "required when `signal` is a DBC name")
                })?;
                let dbc = DbcFile::open(path, self.dbc_encoding)?;
                let s = dbc.signal(message, name, self.mps2_per_unit)?;
                // Once per load: the configured message has none (it would be refused).
                for (other, bad) in dbc.skipped_signals() {
                    tracing::warn!(
                        dbc_file = %path.display(),
                        line = bad.line,
                        message = other,
                        "DBC line {} of message `{other}` skipped (not the configured message, \
                         whose signals decode): {}: `{}`",
                        bad.line,
                        bad.error.message,
                        bad.text
                    );
                }
                if s.size as usize > max_bytes {
                    return Err(FieldError::new(
                        field("fd"),
                        format!("DBC message `{message}` is {} bytes: set fd = true", s.size),
                    )
                    .into());
                }
                if s.fd_format && !self.fd {
                    return Err(FieldError::new(
                        field("fd"),
                        format!("DBC message `{message}` is a CAN FD frame (VFrameFormat): set fd = true"),
                    )
                    .into());
                }
                (s.decoder, s.selector, Some((dbc, message)))
            }
        };
        if self.j1939_pgn && !signal.frame_id.extended {
            return Err(FieldError::new(
                field("j1939_pgn"),
                format!(
                    "J1939 PGN matching needs a 29-bit ID; the signal's ID {} is standard",
                    signal.frame_id
                ),
            )
            .into());
        }
        if let (true, Some((dbc, message))) = (self.j1939_pgn, &dbc) {
            if let Some((other, id)) = dbc
                .other_frame_ids(message)
                .into_iter()
                .find(|(_, id)| j1939_match(signal.frame_id, *id))
            {
                return Err(FieldError::new(
                    field("j1939_pgn"),
                    format!(
                        "DBC message `{other}` ({id}) has the same J1939 PGN as `{message}`: \
                         its frames would be decoded as `{message}`"
                    ),
                )
                .into());
            }
        }
        let counter = match (&self.counter, &dbc) {
            (None, _) => None,
            (Some(CounterRef::Inline(c)), _) => Some(
                BitField::new(c.start_bit, c.length, c.byte_order, false, max_bytes)
                    .map_err(|e| sig_err("counter", e))?,
            ),
            (Some(CounterRef::Dbc(name)), Some((dbc, message))) => {
                let (id, bf, counter_selector) = dbc.raw_field(message, name)?;
                if id != signal.frame_id {
                    return Err(FieldError::new(
                        field("counter"),
                        "counter must be in the signal's message",
                    )
                    .into());
                }
                if counter_selector != selector {
                    let sel = |c: &[MuxCondition]| {
                        if c.is_empty() {
                            "every frame".to_owned()
                        } else {
                            c.iter()
                                .map(|m| format!("{} in {:?}", m.multiplexer, m.ranges))
                                .collect::<Vec<_>>()
                                .join(" and ")
                        }
                    };
                    return Err(FieldError::new(
                        field("counter"),
                        format!(
                            "DBC message `{message}`: counter `{name}` is in {} but the signal in {}: \
                             a counter step could not be told from a frame of another multiplexer value \
                             (drop the counter: the source then counts the signal's frames)",
                            sel(&counter_selector),
                            sel(&selector)
                        ),
                    )
                    .into());
                }
                Some(bf)
            }
            (Some(CounterRef::Dbc(_)), None) => {
                return Err(FieldError::new(
                    field("counter"),
                    "a counter name needs a DBC signal; give an inline table instead",
                )
                .into())
            }
        };
        let marker = match self.marker_id {
            None => None,
            Some(id) => {
                check_id(id, self.marker_extended, "marker_id")?;
                let m = FrameId {
                    id,
                    extended: self.marker_extended,
                };
                if m == signal.frame_id || (self.j1939_pgn && j1939_match(signal.frame_id, m)) {
                    return Err(FieldError::new(
                        field("marker_id"),
                        "must differ from the signal's CAN ID",
                    )
                    .into());
                }
                Some(m)
            }
        };
        Ok(ResolvedCan {
            signal,
            selector,
            j1939_pgn: self.j1939_pgn,
            counter,
            marker,
        })
    }
}

/// Bits of a 29-bit ID that make up its J1939 parameter group number (SAE J1939-21 §5.1.2,
/// ID = priority(3) | EDP | DP | PF(8) | PS(8) | SA(8)): EDP, DP and PF, plus PS when PF ≥ 240
/// (PDU2: PS is the group extension). For PDU1 (PF < 240) PS is a destination address and not
/// part of the PGN. Priority and source address are never part of it.
pub fn j1939_pgn_mask(id: u32) -> u32 {
    let pf = (id >> 16) & 0xFF;
    if pf >= 240 {
        0x03FF_FF00
    } else {
        0x03FF_0000
    }
}

/// Do two extended IDs carry the same J1939 PGN?
pub fn j1939_match(want: FrameId, got: FrameId) -> bool {
    want.extended
        && got.extended
        && (want.id & j1939_pgn_mask(want.id)) == (got.id & j1939_pgn_mask(want.id))
}

/// The decoders a validated [`CanConfig`] resolves to.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedCan {
    pub signal: SignalDecoder,
    /// Multiplexer conditions selecting the signal (DBC); empty for a plain signal.
    pub selector: Vec<MuxCondition>,
    /// Match the signal's frame by J1939 PGN rather than by exact ID.
    pub j1939_pgn: bool,
    pub counter: Option<BitField>,
    pub marker: Option<FrameId>,
}

impl ResolvedCan {
    /// Is a frame with `id` the signal's message?
    pub fn is_signal_frame(&self, id: FrameId) -> bool {
        id == self.signal.frame_id || (self.j1939_pgn && j1939_match(self.signal.frame_id, id))
    }
}

// ---------------------------------------------------------------------------------------------
// Decoding frames into events (sync, shared by the live source and candump replay)
// ---------------------------------------------------------------------------------------------

/// Counts kept by a [`CanDecoder`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CanStats {
    /// Frames seen (all kinds).
    pub frames: u64,
    pub samples: u64,
    pub markers: u64,
    /// Signal or marker frames too short for the signal (wrong DLC), or whose float signal is
    /// NaN or infinite: skipped.
    pub malformed: u64,
    /// Frames of the signal's message whose multiplexer selects other signals: skipped, not a
    /// gap.
    pub other_mux: u64,
    /// Samples whose physical value is outside the DBC `[min|max]` (recorded, and reported).
    pub out_of_range: u64,
    /// Data frames with other IDs, and remote frames.
    pub ignored: u64,
    pub error_frames: u64,
    /// Error causes by class name (see [`error_class`]).
    pub errors_by_class: BTreeMap<String, u64>,
    /// Gaps reported and samples missing in them.
    pub gaps: u64,
    pub missing: u64,
}

/// When a frame was received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTime {
    pub host_time_ns: i64,
    pub mono_time_ns: u64,
    /// Device/log time (candump log timestamps); `None` for live SocketCAN.
    pub daq_time_us: Option<u64>,
}

/// Turns CAN frames into [`SourceEvent`]s: samples, markers, error and framing diagnostics,
/// gaps. Bounded state (a few counters).
#[derive(Debug, Clone)]
pub struct CanDecoder {
    cfg: ResolvedCan,
    next_seq: u64,
    counter_last_raw: Option<u64>,
    gaps: GapDetector,
    /// First and last sample mono time and count, for the mean frame period.
    first_mono_ns: Option<u64>,
    last_mono_ns: u64,
    stats: CanStats,
}

/// Stable class name of an error cause (`bus-off`, `controller`, `protocol`, ...).
pub fn error_class(cause: &ErrorCause) -> &'static str {
    match cause {
        ErrorCause::TransmitTimeout => "tx-timeout",
        ErrorCause::LostArbitration(_) => "lost-arbitration",
        ErrorCause::Controller(_) => "controller",
        ErrorCause::Protocol { .. } => "protocol",
        ErrorCause::Transceiver { .. } => "transceiver",
        ErrorCause::NoAck => "no-ack",
        ErrorCause::BusOff => "bus-off",
        ErrorCause::BusError => "bus-error",
        ErrorCause::Restarted => "restarted",
        ErrorCause::Counters { .. } => "counters",
        ErrorCause::DecodingFailure(_) => "decoding-failure",
        _ => "unknown",
    }
}

fn marker_label(data: &[u8]) -> String {
    let end = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    match std::str::from_utf8(&data[..end]) {
        Ok(s) => s.trim().to_owned(),
        Err(_) => data.iter().map(|b| format!("{b:02X}")).collect(),
    }
}

pub(crate) fn frame_id_of<F: Frame>(f: &F) -> FrameId {
    FrameId {
        id: f.raw_id(),
        extended: f.is_extended(),
    }
}

impl CanDecoder {
    pub fn new(cfg: ResolvedCan) -> Self {
        CanDecoder {
            cfg,
            next_seq: 0,
            counter_last_raw: None,
            gaps: GapDetector::new(),
            first_mono_ns: None,
            last_mono_ns: 0,
            stats: CanStats::default(),
        }
    }

    /// Validate `cfg` and build its decoder.
    pub fn from_config(cfg: &CanConfig) -> Result<Self, CanError> {
        Ok(Self::new(cfg.resolve()?))
    }

    pub fn stats(&self) -> &CanStats {
        &self.stats
    }

    pub fn config(&self) -> &ResolvedCan {
        &self.cfg
    }

    /// Decode one frame, appending the resulting events to `out`.
    pub fn decode(&mut self, frame: &CanAnyFrame, t: FrameTime, out: &mut Vec<SourceEvent>) {
        self.stats.frames += 1;
        let (id, data) = match frame {
            CanAnyFrame::Normal(f) => (frame_id_of(f), f.data()),
            CanAnyFrame::Fd(f) => (frame_id_of(f), f.data()),
            CanAnyFrame::Remote(_) => {
                self.stats.ignored += 1;
                return;
            }
            CanAnyFrame::Error(e) => {
                self.error_frame(e, t, out);
                return;
            }
        };
        if self.cfg.is_signal_frame(id) {
            self.signal_frame(id, data, t, out);
        } else if Some(id) == self.cfg.marker {
            self.stats.markers += 1;
            out.push(SourceEvent::Marker(Marker {
                time_s: match t.daq_time_us {
                    Some(us) => us as f64 * 1e-6,
                    None => t.mono_time_ns as f64 * 1e-9,
                },
                label: marker_label(data),
            }));
        } else {
            self.stats.ignored += 1;
        }
    }

    fn error_frame(&mut self, e: &CanErrorFrame, t: FrameTime, out: &mut Vec<SourceEvent>) {
        self.stats.error_frames += 1;
        for cause in e.into_error().causes() {
            let class = error_class(cause);
            *self
                .stats
                .errors_by_class
                .entry(class.to_owned())
                .or_default() += 1;
            out.push(SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: t.mono_time_ns,
                kind: DiagnosticKind::CanError {
                    class: class.to_owned(),
                },
                detail: cause.to_string(),
            }));
        }
    }

    fn signal_frame(&mut self, id: FrameId, data: &[u8], t: FrameTime, out: &mut Vec<SourceEvent>) {
        let mut selected = Some(true);
        for c in &self.cfg.selector {
            match c.selects(data) {
                Some(true) => {}
                other => {
                    selected = other;
                    break;
                }
            }
        }
        if selected == Some(false) {
            self.stats.other_mux += 1;
            return;
        }
        let value = match selected {
            Some(_) => self.cfg.signal.physical(data),
            None => None,
        };
        let counter = self.cfg.counter.map(|c| (c, c.extract_bits(data)));
        let (phys, counter_raw) = match (value, counter) {
            (Some(v), None) => (v, None),
            (Some(v), Some((_, Some(raw)))) => (v, Some(raw)),
            _ => {
                self.stats.malformed += 1;
                let need = self
                    .cfg
                    .signal
                    .field()
                    .min_len()
                    .max(self.cfg.counter.map_or(0, |c| c.min_len()))
                    .max(
                        self.cfg
                            .selector
                            .iter()
                            .map(|c| c.field.min_len())
                            .max()
                            .unwrap_or(0),
                    );
                out.push(SourceEvent::Diagnostic(Diagnostic {
                    mono_time_ns: t.mono_time_ns,
                    kind: DiagnosticKind::FramingError,
                    detail: format!(
                        "CAN frame {id} has {} data bytes, the signal needs {need}",
                        data.len()
                    ),
                }));
                return;
            }
        };
        if !phys.is_finite() {
            self.stats.malformed += 1;
            out.push(SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: t.mono_time_ns,
                kind: DiagnosticKind::FramingError,
                detail: format!("CAN frame {id}: the float signal is {phys}, skipped"),
            }));
            return;
        }
        let az = self.cfg.signal.to_si(phys);
        let seq = match (counter_raw, self.cfg.counter) {
            (Some(raw), Some(c)) => {
                let seq = match self.counter_last_raw {
                    None => raw,
                    Some(last) => {
                        let modulus_mask = if c.length() == 64 {
                            u64::MAX
                        } else {
                            (1u64 << c.length()) - 1
                        };
                        self.next_seq - 1 + (raw.wrapping_sub(last) & modulus_mask)
                    }
                };
                self.counter_last_raw = Some(raw);
                seq
            }
            _ => self.next_seq,
        };
        self.next_seq = seq.saturating_add(1);
        if let Some(DiagnosticKind::Gap { after_seq, missing }) = self.gaps.check(seq) {
            self.push_gap(after_seq, missing, t.mono_time_ns, "counter signal", out);
        }
        if self.cfg.signal.out_of_range(phys) {
            self.stats.out_of_range += 1;
            let (min, max) = self.cfg.signal.range().unwrap_or_default();
            out.push(SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: t.mono_time_ns,
                kind: DiagnosticKind::OutOfRange,
                detail: format!(
                    "CAN frame {id}, seq {seq}: signal value {phys} outside the DBC range [{min}|{max}] (recorded)"
                ),
            }));
        }
        self.first_mono_ns.get_or_insert(t.mono_time_ns);
        self.last_mono_ns = t.mono_time_ns;
        self.stats.samples += 1;
        out.push(SourceEvent::Sample(Sample {
            seq,
            daq_time_us: t.daq_time_us,
            host_time_ns: t.host_time_ns,
            mono_time_ns: t.mono_time_ns,
            az_mps2: az,
            ax_mps2: None,
            ay_mps2: None,
        }));
    }

    fn push_gap(
        &mut self,
        after_seq: u64,
        missing: u64,
        mono_time_ns: u64,
        how: &str,
        out: &mut Vec<SourceEvent>,
    ) {
        self.stats.gaps += 1;
        self.stats.missing += missing;
        out.push(SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns,
            kind: DiagnosticKind::Gap { after_seq, missing },
            detail: format!("{missing} CAN frames missing after seq {after_seq} ({how})"),
        }));
    }

    /// Mean period between signal frames so far, ns (`None` before two samples).
    pub fn mean_frame_period_ns(&self) -> Option<f64> {
        let first = self.first_mono_ns?;
        let n = self.stats.samples;
        if n >= 2 && self.last_mono_ns > first {
            Some((self.last_mono_ns - first) as f64 / (n - 1) as f64)
        } else {
            None
        }
    }

    /// After a reconnect without a counter signal: record a gap of `downtime / mean period`
    /// frames and skip that many source-counted sequence numbers. With a counter signal the
    /// next frame's counter gives the exact gap, so nothing is done here.
    pub fn note_downtime(
        &mut self,
        downtime_ns: u64,
        mono_time_ns: u64,
        out: &mut Vec<SourceEvent>,
    ) {
        if self.cfg.counter.is_some() {
            return;
        }
        let (Some(period), Some(last)) = (self.mean_frame_period_ns(), self.gaps.last_seq()) else {
            return;
        };
        let missing = (downtime_ns as f64 / period).round() as u64;
        if missing == 0 {
            return;
        }
        self.next_seq = self.next_seq.saturating_add(missing);
        self.gaps.check(self.next_seq - 1);
        self.push_gap(
            last,
            missing,
            mono_time_ns,
            &format!(
                "estimated from {} ms down at a {:.3} ms frame period",
                downtime_ns / 1_000_000,
                period * 1e-6
            ),
            out,
        );
    }
}

// ---------------------------------------------------------------------------------------------
// The live SocketCAN source (async shell)
// ---------------------------------------------------------------------------------------------

/// A raw CAN socket, classic or FD (shared with the speed source).
pub(crate) enum Socket {
    Classic(socketcan::tokio::CanSocket),
    Fd(socketcan::tokio::CanFdSocket),
}

impl Socket {
    pub(crate) fn open(interface: &str, fd: bool) -> std::io::Result<Self> {
        let s = if fd {
            let s = socketcan::tokio::CanFdSocket::open(interface)?;
            s.set_recv_timestamp(true)?;
            s.set_error_filter_accept_all()?;
            Socket::Fd(s)
        } else {
            let s = socketcan::tokio::CanSocket::open(interface)?;
            s.set_recv_timestamp(true)?;
            s.set_error_filter_accept_all()?;
            Socket::Classic(s)
        };
        Ok(s)
    }

    pub(crate) async fn read(&self) -> std::io::Result<(CanAnyFrame, SystemTime)> {
        match self {
            Socket::Classic(s) => {
                let (f, t) = s.read_frame_with_timestamp().await?;
                Ok((CanAnyFrame::from(f), t))
            }
            Socket::Fd(s) => s.read_frame_with_timestamp().await,
        }
    }
}

/// Is `interface` administratively up? Reads `/sys/class/net/<if>/flags` (`IFF_UP`); `None`
/// when sysfs does not tell (then the socket's own errors decide).
pub fn interface_is_up(interface: &str) -> Option<bool> {
    let text = std::fs::read_to_string(format!("/sys/class/net/{interface}/flags")).ok()?;
    let flags = u32::from_str_radix(text.trim().trim_start_matches("0x"), 16).ok()?;
    Some(flags & libc::IFF_UP as u32 != 0)
}

pub(crate) fn frame_time(ts: SystemTime, clock: &dyn Clock) -> FrameTime {
    let host_time_ns = ts
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or_else(|_| clock.wall_ns());
    let mono_now = clock.mono_ns();
    let age_ns = (clock.wall_ns() - host_time_ns).clamp(0, mono_now as i64) as u64;
    FrameTime {
        host_time_ns,
        mono_time_ns: mono_now - age_ns,
        daq_time_us: None,
    }
}

fn diag(mono_time_ns: u64, kind: DiagnosticKind, detail: String) -> SourceEvent {
    SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns,
        kind,
        detail,
    })
}

/// Run the SocketCAN source until the receiver is dropped or a shutdown is requested (then
/// `Ok`); host times come from `ctx.clock`. Fails only when the config is invalid or the
/// interface cannot be opened the first time.
pub async fn run(cfg: CanConfig, ctx: SourceContext) -> Result<(), CanError> {
    let mut decoder = CanDecoder::from_config(&cfg)?;
    let interface = cfg.interface.clone();
    let mut sock = Socket::open(&interface, cfg.fd).map_err(|source| CanError::Open {
        interface: interface.clone(),
        source,
    })?;
    tracing::info!(interface, fd = cfg.fd, "CAN source connected");
    if ctx
        .send(diag(
            ctx.mono_ns(),
            DiagnosticKind::Connected,
            format!("CAN interface {interface}"),
        ))
        .await
        .is_err()
    {
        return Ok(());
    }
    let mut out = Vec::with_capacity(8);
    let mut link_check = tokio::time::interval(Duration::from_millis(LINK_CHECK_MS));
    link_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let failure = tokio::select! {
            _ = ctx.stopped() => return Ok(()),
            r = sock.read() => match r {
                Ok((frame, ts)) => {
                    decoder.decode(&frame, frame_time(ts, ctx.clock.as_ref()), &mut out);
                    for ev in out.drain(..) {
                        if ctx.send(ev).await.is_err() {
                            return Ok(());
                        }
                    }
                    None
                }
                Err(e) => Some(format!("read error on {interface}: {e}")),
            },
            _ = link_check.tick() => match interface_is_up(&interface) {
                Some(false) => Some(format!("interface {interface} is down")),
                _ => None,
            },
        };
        let Some(why) = failure else { continue };
        // Disconnected: drop the socket, reopen with backoff once the link is up.
        let down_at = ctx.mono_ns();
        tracing::warn!(interface, reason = %why, "CAN source disconnected");
        if ctx
            .send(diag(ctx.mono_ns(), DiagnosticKind::Disconnected, why))
            .await
            .is_err()
        {
            return Ok(());
        }
        drop(sock);
        let mut delay_ms = cfg.backoff_initial_ms;
        sock = loop {
            tokio::select! {
                _ = ctx.stopped() => return Ok(()),
                _ = tokio::time::sleep(Duration::from_millis(delay_ms)) => {}
            }
            if interface_is_up(&interface) != Some(false) {
                match Socket::open(&interface, cfg.fd) {
                    Ok(s) => break s,
                    Err(e) => tracing::debug!(interface, error = %e, "CAN reopen failed"),
                }
            }
            delay_ms = (delay_ms * 2).min(cfg.backoff_max_ms);
        };
        let now = ctx.mono_ns();
        let downtime_ns = now.saturating_sub(down_at);
        tracing::info!(
            interface,
            downtime_ms = downtime_ns / 1_000_000,
            "CAN source reconnected"
        );
        out.push(diag(
            now,
            DiagnosticKind::Reconnected {
                downtime_ms: downtime_ns / 1_000_000,
            },
            format!("CAN interface {interface}"),
        ));
        decoder.note_downtime(downtime_ns, now, &mut out);
        for ev in out.drain(..) {
            if ctx.send(ev).await.is_err() {
                return Ok(());
            }
        }
    }
}
/// `[source.can]` as a daemon source: [`run`] on its own task.
impl super::Source for CanConfig {
    fn kind(&self) -> &'static str {
        "can"
    }

    fn sample_rate_hz(&self) -> Option<f64> {
        Some(self.sample_rate_hz)
    }

    fn build(&self, ctx: SourceContext) -> super::SourceTask {
        let cfg = self.clone();
        Box::pin(async move { run(cfg, ctx).await.map_err(Into::into) })
    }
}
