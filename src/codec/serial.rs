//! Serial wire protocol: binary frames and ASCII lines (the normative description, with a
//! worked hex example, is `docs/protocol.md`).
//!
//! Binary frame (all integers little-endian):
//!
//! ```text
//! 0xA5 0x5A | type u8 | len u8 | payload[len] | crc u16
//! ```
//!
//! * `type` [`FRAME_SAMPLE`] (0x01): `seq u32, t_us u64, format u8, axes...` where `format`
//!   bit 0 = ax present, bit 1 = ay, bit 2 = az (mandatory), bit 3 = values are `f32` m/s²
//!   (else `i16` counts times the configured scale, m/s² per LSB); bits 4–7 are zero.
//!   Axes follow in the order ax, ay, az (only those present).
//! * `type` [`FRAME_MARKER`] (0x02): `t_us u64, label` (UTF-8, 0–247 bytes).
//! * `crc`: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0; the `crc`
//!   crate's `CRC_16_IBM_3740`) over `type`, `len` and the payload.
//!
//! ASCII line mode: `t_us,az` or `t_us,ax,ay,az` (m/s², decimal) per `\n`-terminated line,
//! `#marker,<t_us>,<label>` for a marker, other `#` lines are comments.
//!
//! Both decoders are pure, synchronous and incremental with a bounded buffer; they resynchronise
//! after garbage, count every skipped byte, and never panic on any input.

use crate::event::{Marker, Sample};

/// First sync byte of a binary frame.
pub const SYNC0: u8 = 0xA5;
/// Second sync byte of a binary frame.
pub const SYNC1: u8 = 0x5A;
/// Frame type: one accelerometer sample.
pub const FRAME_SAMPLE: u8 = 0x01;
/// Frame type: a road-segment marker.
pub const FRAME_MARKER: u8 = 0x02;
/// Sample `format` bit: ax present.
pub const FMT_AX: u8 = 0x01;
/// Sample `format` bit: ay present.
pub const FMT_AY: u8 = 0x02;
/// Sample `format` bit: az present (mandatory).
pub const FMT_AZ: u8 = 0x04;
/// Sample `format` bit: axis values are `f32` m/s² (else `i16` counts).
pub const FMT_F32: u8 = 0x08;
/// Bytes before the payload: sync (2), type, len.
pub const HEADER_LEN: usize = 4;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 2;
/// Largest payload (`len` is a u8).
pub const MAX_PAYLOAD: usize = 255;
/// Largest frame on the wire.
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
/// Sample payload bytes before the axis values: seq (4), t_us (8), format (1).
pub const SAMPLE_FIXED_LEN: usize = 13;
/// Marker payload bytes before the label: t_us (8).
pub const MARKER_FIXED_LEN: usize = 8;
/// Longest marker label, bytes.
pub const MAX_LABEL: usize = MAX_PAYLOAD - MARKER_FIXED_LEN;
/// Longest ASCII line accepted (without the newline); longer lines are skipped as framing errors.
pub const MAX_LINE: usize = 256;
/// Standard gravity, m/s² (ISO 80000-3), used for the default int16 scale.
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
/// Default int16 scale: ±16 g full scale over ±32768 counts, m/s² per LSB.
pub const DEFAULT_INT16_SCALE_MPS2_PER_LSB: f64 = 16.0 * STANDARD_GRAVITY_MPS2 / 32768.0;

/// CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740): poly 0x1021, init 0xFFFF, check("123456789") = 0x29B1.
pub const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// Size of the binary decoder's internal buffer (bounded, independent of stream length).
const BIN_BUF_CAP: usize = 4 * MAX_FRAME;

/// One thing decoded from the byte stream, in stream order.
///
/// Samples carry the device's sequence number (u32 on the wire, extended across wrap-around to
/// u64) and DAQ time; host times are 0 here and are filled by the source at reception.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Sample(Sample),
    Marker(Marker),
    /// A frame with valid sync and header whose CRC did not match; `offset` is its stream byte offset.
    CrcError {
        offset: u64,
    },
    /// A run of bytes that formed no frame / line (garbage, bad header, bad payload, bad line).
    FramingError {
        offset: u64,
        skipped_bytes: u64,
        reason: &'static str,
    },
}

/// Running counts of a decoder. Invariant after `finish`: every input byte is either in an
/// accepted frame/line or counted in `bytes_skipped` (comments and blank lines count as accepted).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames (binary) or lines (ASCII) accepted: samples + markers.
    pub frames_ok: u64,
    pub samples: u64,
    pub markers: u64,
    pub crc_errors: u64,
    pub framing_errors: u64,
    pub bytes_skipped: u64,
    pub bytes_in: u64,
}

/// Axis values of a sample frame to encode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisValues {
    /// Counts; the receiver multiplies by its configured scale (m/s² per LSB).
    I16 {
        ax: Option<i16>,
        ay: Option<i16>,
        az: i16,
    },
    /// m/s² as IEEE-754 single precision.
    F32 {
        ax: Option<f32>,
        ay: Option<f32>,
        az: f32,
    },
}

fn push_frame(out: &mut Vec<u8>, frame_type: u8, payload: &[u8]) {
    debug_assert!(payload.len() <= MAX_PAYLOAD);
    out.reserve(HEADER_LEN + payload.len() + CRC_LEN);
    out.push(SYNC0);
    out.push(SYNC1);
    let start = out.len();
    out.push(frame_type);
    out.push(payload.len() as u8);
    out.extend_from_slice(payload);
    let crc = CRC16.checksum(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// Appends one binary SAMPLE frame to `out` (for simulators, tests and benchmarks).
pub fn encode_sample_into(out: &mut Vec<u8>, seq: u32, t_us: u64, axes: AxisValues) {
    let mut p = [0u8; SAMPLE_FIXED_LEN + 12];
    p[0..4].copy_from_slice(&seq.to_le_bytes());
    p[4..12].copy_from_slice(&t_us.to_le_bytes());
    let mut n = SAMPLE_FIXED_LEN;
    let mut fmt = FMT_AZ;
    match axes {
        AxisValues::I16 { ax, ay, az } => {
            for (bit, v) in [(FMT_AX, ax), (FMT_AY, ay), (FMT_AZ, Some(az))] {
                if let Some(v) = v {
                    fmt |= bit;
                    p[n..n + 2].copy_from_slice(&v.to_le_bytes());
                    n += 2;
                }
            }
        }
        AxisValues::F32 { ax, ay, az } => {
            fmt |= FMT_F32;
            for (bit, v) in [(FMT_AX, ax), (FMT_AY, ay), (FMT_AZ, Some(az))] {
                if let Some(v) = v {
                    fmt |= bit;
                    p[n..n + 4].copy_from_slice(&v.to_le_bytes());
                    n += 4;
                }
            }
        }
    }
    p[12] = fmt;
    push_frame(out, FRAME_SAMPLE, &p[..n]);
}

/// One binary SAMPLE frame.
pub fn encode_sample(seq: u32, t_us: u64, axes: AxisValues) -> Vec<u8> {
    let mut v = Vec::with_capacity(32);
    encode_sample_into(&mut v, seq, t_us, axes);
    v
}

/// One binary MARKER frame; a label longer than [`MAX_LABEL`] bytes is cut at a char boundary.
pub fn encode_marker(t_us: u64, label: &str) -> Vec<u8> {
    let mut end = label.len().min(MAX_LABEL);
    while !label.is_char_boundary(end) {
        end -= 1;
    }
    let mut p = Vec::with_capacity(MARKER_FIXED_LEN + end);
    p.extend_from_slice(&t_us.to_le_bytes());
    p.extend_from_slice(&label.as_bytes()[..end]);
    let mut v = Vec::with_capacity(HEADER_LEN + p.len() + CRC_LEN);
    push_frame(&mut v, FRAME_MARKER, &p);
    v
}

/// One ASCII sample line (`t_us,az\n` or `t_us,ax,ay,az\n`; ax/ay only if both are given).
pub fn encode_ascii_sample(t_us: u64, ax: Option<f64>, ay: Option<f64>, az: f64) -> String {
    match (ax, ay) {
        (Some(x), Some(y)) => format!("{t_us},{x},{y},{az}\n"),
        _ => format!("{t_us},{az}\n"),
    }
}

/// One ASCII marker line (`#marker,<t_us>,<label>\n`); newlines in the label become spaces.
pub fn encode_ascii_marker(t_us: u64, label: &str) -> String {
    let label: String = label
        .chars()
        .map(|c| if c == '\n' || c == '\r' { ' ' } else { c })
        .collect();
    format!("#marker,{t_us},{label}\n")
}

/// Extends the wire's u32 sequence number to u64 across wrap-around
/// (a drop of more than 2³¹ is a wrap; a smaller drop is a device restart and is passed through).
#[derive(Debug, Clone, Default)]
struct SeqExtender {
    last: Option<u32>,
    epoch: u64,
}

impl SeqExtender {
    fn extend(&mut self, seq: u32) -> u64 {
        if let Some(last) = self.last {
            if seq < last && last - seq > (1 << 31) {
                self.epoch += 1;
            }
        }
        self.last = Some(seq);
        (self.epoch << 32) | u64::from(seq)
    }
}

/// A contiguous run of skipped bytes, reported as one framing error when it ends.
#[derive(Debug, Clone, Copy)]
struct SkipRun {
    offset: u64,
    len: u64,
    had_crc_error: bool,
}

/// Incremental decoder of binary frames.
///
/// Resync rule: bytes are skipped up to the next `0xA5`; a candidate whose header is invalid
/// (unknown type, impossible length) or whose CRC fails is abandoned after its first byte only, so
/// a real frame starting inside a false or corrupted one is still found. A run of skipped bytes
/// between accepted frames is one framing error, unless it contained a CRC-failed candidate (then
/// it is reported as the CRC error(s) only). The buffer never exceeds `4 × MAX_FRAME` bytes.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    int16_scale_mps2_per_lsb: f64,
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    buf_offset: u64,
    run: Option<SkipRun>,
    seq: SeqExtender,
    stats: DecoderStats,
}

impl FrameDecoder {
    /// A decoder converting i16 axis counts with `int16_scale_mps2_per_lsb` (m/s² per LSB).
    pub fn new(int16_scale_mps2_per_lsb: f64) -> Self {
        FrameDecoder {
            int16_scale_mps2_per_lsb,
            buf: Vec::with_capacity(BIN_BUF_CAP),
            buf_offset: 0,
            run: None,
            seq: SeqExtender::default(),
            stats: DecoderStats::default(),
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Bytes currently held waiting for the rest of a frame (always `< 4 × MAX_FRAME`).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Feeds bytes; calls `sink` for every frame or error completed by them, in stream order.
    pub fn push_bytes(&mut self, mut bytes: &[u8], sink: &mut impl FnMut(Decoded)) {
        self.stats.bytes_in += bytes.len() as u64;
        while !bytes.is_empty() {
            let n = bytes.len().min(BIN_BUF_CAP - self.buf.len());
            self.buf.extend_from_slice(&bytes[..n]);
            bytes = &bytes[n..];
            self.parse(false, sink);
        }
    }

    /// End of stream (or of a connection): whatever is buffered can no longer complete, so it is
    /// re-scanned for frames and the rest counted as skipped. The decoder can then be reused;
    /// sequence-number extension state is kept.
    pub fn finish(&mut self, sink: &mut impl FnMut(Decoded)) {
        self.parse(true, sink);
        self.end_run(sink);
    }

    fn skip(&mut self, at: usize, n: usize) {
        self.stats.bytes_skipped += n as u64;
        let offset = self.buf_offset + at as u64;
        match &mut self.run {
            Some(run) => run.len += n as u64,
            None => {
                self.run = Some(SkipRun {
                    offset,
                    len: n as u64,
                    had_crc_error: false,
                })
            }
        }
    }

    fn end_run(&mut self, sink: &mut impl FnMut(Decoded)) {
        if let Some(run) = self.run.take() {
            if !run.had_crc_error {
                self.stats.framing_errors += 1;
                sink(Decoded::FramingError {
                    offset: run.offset,
                    skipped_bytes: run.len,
                    reason: "no valid frame",
                });
            }
        }
    }

    fn header_plausible(frame_type: u8, len: usize) -> bool {
        match frame_type {
            FRAME_SAMPLE => matches!(len, 15 | 17 | 19 | 21 | 25),
            FRAME_MARKER => len >= MARKER_FIXED_LEN,
            _ => false,
        }
    }

    fn parse(&mut self, at_end: bool, sink: &mut impl FnMut(Decoded)) {
        let mut i = 0usize;
        loop {
            let rest = &self.buf[i..];
            if rest.is_empty() {
                break;
            }
            if rest[0] != SYNC0 || (rest.len() >= 2 && rest[1] != SYNC1) {
                let n = rest[1..]
                    .iter()
                    .position(|&b| b == SYNC0)
                    .map_or(rest.len(), |p| p + 1);
                self.skip(i, n);
                i += n;
                continue;
            }
            let incomplete = if rest.len() < HEADER_LEN {
                true
            } else {
                let (frame_type, len) = (rest[2], rest[3] as usize);
                if !Self::header_plausible(frame_type, len) {
                    self.skip(i, 1);
                    i += 1;
                    continue;
                }
                let total = HEADER_LEN + len + CRC_LEN;
                if rest.len() < total {
                    true
                } else {
                    let body = &rest[2..HEADER_LEN + len];
                    let crc_rx = u16::from_le_bytes([rest[total - 2], rest[total - 1]]);
                    if CRC16.checksum(body) != crc_rx {
                        self.stats.crc_errors += 1;
                        sink(Decoded::CrcError {
                            offset: self.buf_offset + i as u64,
                        });
                        self.skip(i, 1);
                        if let Some(run) = &mut self.run {
                            run.had_crc_error = true;
                        }
                        i += 1;
                        continue;
                    }
                    let payload = &rest[HEADER_LEN..HEADER_LEN + len];
                    let decoded = Self::decode_payload(
                        &mut self.seq,
                        self.int16_scale_mps2_per_lsb,
                        frame_type,
                        payload,
                    );
                    match decoded {
                        Some(d) => {
                            self.end_run(sink);
                            self.stats.frames_ok += 1;
                            match &d {
                                Decoded::Sample(_) => self.stats.samples += 1,
                                Decoded::Marker(_) => self.stats.markers += 1,
                                _ => {}
                            }
                            sink(d);
                        }
                        None => {
                            // CRC fine but content invalid: the whole frame is one framing error.
                            self.end_run(sink);
                            self.skip(i, total);
                            if let Some(run) = self.run.take() {
                                self.stats.framing_errors += 1;
                                sink(Decoded::FramingError {
                                    offset: run.offset,
                                    skipped_bytes: run.len,
                                    reason: "invalid payload",
                                });
                            }
                        }
                    }
                    i += total;
                    continue;
                }
            };
            if incomplete {
                if at_end {
                    self.skip(i, 1);
                    i += 1;
                    continue;
                }
                break;
            }
        }
        self.buf.drain(..i);
        self.buf_offset += i as u64;
    }

    /// Payload → sample/marker, or `None` when the content is invalid (bad format bits, length
    /// not matching the format, non-finite f32).
    fn decode_payload(
        seq_ext: &mut SeqExtender,
        scale: f64,
        frame_type: u8,
        p: &[u8],
    ) -> Option<Decoded> {
        match frame_type {
            FRAME_SAMPLE => {
                let seq32 = u32::from_le_bytes(p.get(0..4)?.try_into().ok()?);
                let t_us = u64::from_le_bytes(p.get(4..12)?.try_into().ok()?);
                let fmt = *p.get(12)?;
                if fmt & 0xF0 != 0 || fmt & FMT_AZ == 0 {
                    return None;
                }
                let width = if fmt & FMT_F32 != 0 { 4 } else { 2 };
                let n_axes = (fmt & 0x07).count_ones() as usize;
                if p.len() != SAMPLE_FIXED_LEN + n_axes * width {
                    return None;
                }
                let mut vals = p[SAMPLE_FIXED_LEN..].chunks_exact(width).map(|c| {
                    if width == 4 {
                        f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    } else {
                        f64::from(i16::from_le_bytes([c[0], c[1]])) * scale
                    }
                });
                let ax = if fmt & FMT_AX != 0 { vals.next() } else { None };
                let ay = if fmt & FMT_AY != 0 { vals.next() } else { None };
                let az = vals.next()?;
                if !az.is_finite()
                    || ax.is_some_and(|v| !v.is_finite())
                    || ay.is_some_and(|v| !v.is_finite())
                {
                    return None;
                }
                let seq = seq_ext.extend(seq32);
                Some(Decoded::Sample(Sample {
                    seq,
                    daq_time_us: Some(t_us),
                    host_time_ns: 0,
                    mono_time_ns: 0,
                    az_mps2: az,
                    ax_mps2: ax,
                    ay_mps2: ay,
                }))
            }
            FRAME_MARKER => {
                let t_us = u64::from_le_bytes(p.get(0..8)?.try_into().ok()?);
                let label = String::from_utf8_lossy(&p[MARKER_FIXED_LEN..]).into_owned();
                Some(Decoded::Marker(Marker {
                    time_s: t_us as f64 * 1e-6,
                    label,
                }))
            }
            _ => None,
        }
    }
}

/// Incremental decoder of the ASCII line mode.
///
/// A line is accepted if it is blank, a `#` comment, `#marker,<t_us>,<label>`, `t_us,az` or
/// `t_us,ax,ay,az` (`t_us` a non-negative integer, accelerations finite decimals in m/s²,
/// surrounding spaces and a trailing `\r` allowed). Anything else is one framing error covering
/// the line; a line longer than [`MAX_LINE`] is skipped up to its newline. Garbage therefore
/// costs at most the line it lands in. ASCII lines carry no sequence number: samples are numbered
/// 0, 1, 2, ... in arrival order (gaps are found from `t_us`, see [`crate::event::TimeGapDetector`]).
#[derive(Debug, Clone)]
pub struct LineDecoder {
    line: Vec<u8>,
    line_offset: u64,
    overflow: bool,
    overflow_len: u64,
    next_seq: u64,
    stats: DecoderStats,
}

impl Default for LineDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl LineDecoder {
    pub fn new() -> Self {
        LineDecoder {
            line: Vec::with_capacity(MAX_LINE),
            line_offset: 0,
            overflow: false,
            overflow_len: 0,
            next_seq: 0,
            stats: DecoderStats::default(),
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Feeds bytes; calls `sink` for every line completed by them.
    pub fn push_bytes(&mut self, bytes: &[u8], sink: &mut impl FnMut(Decoded)) {
        let mut offset = self.stats.bytes_in;
        self.stats.bytes_in += bytes.len() as u64;
        let mut rest = bytes;
        while !rest.is_empty() {
            if self.line.is_empty() && !self.overflow {
                self.line_offset = offset;
            }
            match rest.iter().position(|&b| b == b'\n') {
                Some(nl) => {
                    self.append(&rest[..nl]);
                    self.end_line(sink);
                    offset += nl as u64 + 1;
                    rest = &rest[nl + 1..];
                }
                None => {
                    self.append(rest);
                    break;
                }
            }
        }
    }

    /// End of stream / connection: a partial last line is counted as skipped (it may be cut short).
    pub fn finish(&mut self, sink: &mut impl FnMut(Decoded)) {
        if self.overflow {
            self.end_overflow(0, sink);
        } else if !self.line.is_empty() {
            self.fail(0, "incomplete line", sink);
        }
    }

    fn append(&mut self, bytes: &[u8]) {
        if self.overflow {
            self.overflow_len += bytes.len() as u64;
        } else if self.line.len() + bytes.len() > MAX_LINE {
            self.overflow_len = (self.line.len() + bytes.len()) as u64;
            self.line.clear();
            self.overflow = true;
        } else {
            self.line.extend_from_slice(bytes);
        }
    }

    /// The current line (plus `extra` newline bytes) is one framing error.
    fn fail(&mut self, extra: u64, reason: &'static str, sink: &mut impl FnMut(Decoded)) {
        let skipped = self.line.len() as u64 + extra;
        self.stats.bytes_skipped += skipped;
        self.stats.framing_errors += 1;
        sink(Decoded::FramingError {
            offset: self.line_offset,
            skipped_bytes: skipped,
            reason,
        });
        self.line.clear();
    }

    fn end_overflow(&mut self, extra: u64, sink: &mut impl FnMut(Decoded)) {
        let skipped = self.overflow_len + extra;
        self.stats.bytes_skipped += skipped;
        self.stats.framing_errors += 1;
        sink(Decoded::FramingError {
            offset: self.line_offset,
            skipped_bytes: skipped,
            reason: "line too long",
        });
        self.overflow = false;
        self.overflow_len = 0;
    }

    fn end_line(&mut self, sink: &mut impl FnMut(Decoded)) {
        if self.overflow {
            self.end_overflow(1, sink);
            return;
        }
        match parse_line(&self.line) {
            Ok(LineContent::Nothing) => {}
            Ok(LineContent::Sample { t_us, ax, ay, az }) => {
                let seq = self.next_seq;
                self.next_seq += 1;
                self.stats.frames_ok += 1;
                self.stats.samples += 1;
                sink(Decoded::Sample(Sample {
                    seq,
                    daq_time_us: Some(t_us),
                    host_time_ns: 0,
                    mono_time_ns: 0,
                    az_mps2: az,
                    ax_mps2: ax,
                    ay_mps2: ay,
                }));
            }
            Ok(LineContent::Marker { t_us, label }) => {
                self.stats.frames_ok += 1;
                self.stats.markers += 1;
                sink(Decoded::Marker(Marker {
                    time_s: t_us as f64 * 1e-6,
                    label,
                }));
            }
            Err(reason) => {
                // The newline belongs to the failed line.
                self.fail(1, reason, sink);
                return;
            }
        }
        self.line.clear();
    }
}

enum LineContent {
    Nothing,
    Sample {
        t_us: u64,
        ax: Option<f64>,
        ay: Option<f64>,
        az: f64,
    },
    Marker {
        t_us: u64,
        label: String,
    },
}

fn parse_accel(s: &str) -> Result<f64, &'static str> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("non-finite acceleration"),
        Err(_) => Err("bad acceleration"),
    }
}

fn parse_t_us(s: &str) -> Result<u64, &'static str> {
    s.trim().parse::<u64>().map_err(|_| "bad t_us")
}

fn parse_line(raw: &[u8]) -> Result<LineContent, &'static str> {
    let text = std::str::from_utf8(raw).map_err(|_| "not UTF-8")?;
    let text = text.strip_suffix('\r').unwrap_or(text).trim();
    if text.is_empty() {
        return Ok(LineContent::Nothing);
    }
    if let Some(rest) = text.strip_prefix("#marker,") {
        let (t, label) = rest.split_once(',').unwrap_or((rest, ""));
        return Ok(LineContent::Marker {
            t_us: parse_t_us(t)?,
            label: label.to_string(),
        });
    }
    if text.starts_with('#') {
        return Ok(LineContent::Nothing);
    }
    let mut fields = text.split(',');
    let mut f = [""; 4];
    let mut n = 0;
    for field in fields.by_ref() {
        if n == 4 {
            return Err("too many fields");
        }
        f[n] = field;
        n += 1;
    }
    match n {
        2 => Ok(LineContent::Sample {
            t_us: parse_t_us(f[0])?,
            ax: None,
            ay: None,
            az: parse_accel(f[1])?,
        }),
        4 => Ok(LineContent::Sample {
            t_us: parse_t_us(f[0])?,
            ax: Some(parse_accel(f[1])?),
            ay: Some(parse_accel(f[2])?),
            az: parse_accel(f[3])?,
        }),
        _ => Err("expected t_us,az or t_us,ax,ay,az"),
    }
}

/// Either wire decoder, chosen by the configured mode.
#[derive(Debug, Clone)]
pub enum WireDecoder {
    Binary(FrameDecoder),
    Ascii(LineDecoder),
}

impl WireDecoder {
    pub fn push_bytes(&mut self, bytes: &[u8], sink: &mut impl FnMut(Decoded)) {
        match self {
            WireDecoder::Binary(d) => d.push_bytes(bytes, sink),
            WireDecoder::Ascii(d) => d.push_bytes(bytes, sink),
        }
    }

    pub fn finish(&mut self, sink: &mut impl FnMut(Decoded)) {
        match self {
            WireDecoder::Binary(d) => d.finish(sink),
            WireDecoder::Ascii(d) => d.finish(sink),
        }
    }

    pub fn stats(&self) -> DecoderStats {
        match self {
            WireDecoder::Binary(d) => d.stats(),
            WireDecoder::Ascii(d) => d.stats(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all_bin(bytes: &[u8]) -> (Vec<Decoded>, DecoderStats) {
        let mut d = FrameDecoder::new(DEFAULT_INT16_SCALE_MPS2_PER_LSB);
        let mut out = Vec::new();
        d.push_bytes(bytes, &mut |x| out.push(x));
        d.finish(&mut |x| out.push(x));
        (out, d.stats())
    }

    #[test]
    fn crc_is_ccitt_false_check_value() {
        // The catalogue check value of CRC-16/CCITT-FALSE over "123456789" is 0x29B1.
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn sample_roundtrip_i16_and_f32() {
        let mut bytes = encode_sample(
            7,
            1234,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: -2048,
            },
        );
        bytes.extend(encode_sample(
            8,
            2234,
            AxisValues::F32 {
                ax: Some(1.5),
                ay: Some(-0.25),
                az: 9.75,
            },
        ));
        let (out, st) = decode_all_bin(&bytes);
        assert_eq!(out.len(), 2);
        match &out[0] {
            Decoded::Sample(s) => {
                assert_eq!((s.seq, s.daq_time_us), (7, Some(1234)));
                assert!((s.az_mps2 + 2048.0 * DEFAULT_INT16_SCALE_MPS2_PER_LSB).abs() < 1e-12);
                assert!(
                    (s.az_mps2 + STANDARD_GRAVITY_MPS2).abs() < 1e-9,
                    "2048 counts = -1 g"
                );
                assert_eq!((s.ax_mps2, s.ay_mps2), (None, None));
            }
            d => panic!("{d:?}"),
        }
        match &out[1] {
            Decoded::Sample(s) => {
                assert_eq!(s.seq, 8);
                assert_eq!(
                    (s.ax_mps2, s.ay_mps2, s.az_mps2),
                    (Some(1.5), Some(-0.25), 9.75)
                );
            }
            d => panic!("{d:?}"),
        }
        assert_eq!(st.frames_ok, 2);
        assert_eq!(st.bytes_skipped, 0);
        assert_eq!(st.bytes_in, bytes.len() as u64);
    }

    #[test]
    fn byte_by_byte_equals_all_at_once() {
        let mut bytes = Vec::new();
        for i in 0..50u32 {
            encode_sample_into(
                &mut bytes,
                i,
                u64::from(i) * 1000,
                AxisValues::I16 {
                    ax: Some(1),
                    ay: Some(2),
                    az: i as i16,
                },
            );
            if i % 7 == 0 {
                bytes.extend_from_slice(&[0xA5, 0x00, 0x13, 0xA5, 0x5A, 0x01]);
            }
        }
        bytes.extend(encode_marker(99, "gravel"));
        let (all, st_all) = decode_all_bin(&bytes);
        let mut d = FrameDecoder::new(DEFAULT_INT16_SCALE_MPS2_PER_LSB);
        let mut one = Vec::new();
        for b in &bytes {
            d.push_bytes(std::slice::from_ref(b), &mut |x| one.push(x));
            assert!(d.buffered() < 4 * MAX_FRAME);
        }
        d.finish(&mut |x| one.push(x));
        assert_eq!(all, one);
        assert_eq!(st_all, d.stats());
        assert_eq!(st_all.samples, 50);
        assert_eq!(st_all.markers, 1);
        // 8 garbage runs of 6 bytes (i = 0, 7, ..., 49).
        assert_eq!(st_all.framing_errors, 8);
        assert_eq!(st_all.bytes_skipped, 48);
    }

    #[test]
    fn corrupted_frame_is_one_crc_error_and_neighbours_survive() {
        let a = encode_sample(
            1,
            10,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: 1,
            },
        );
        let mut b = encode_sample(
            2,
            20,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: 2,
            },
        );
        let c = encode_sample(
            3,
            30,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: 3,
            },
        );
        b[8] ^= 0x40;
        let bytes = [a, b.clone(), c].concat();
        let (out, st) = decode_all_bin(&bytes);
        let seqs: Vec<u64> = out
            .iter()
            .filter_map(|d| match d {
                Decoded::Sample(s) => Some(s.seq),
                _ => None,
            })
            .collect();
        assert_eq!(seqs, vec![1, 3]);
        assert_eq!(st.crc_errors, 1);
        assert_eq!(st.framing_errors, 0);
        assert_eq!(st.bytes_skipped, b.len() as u64);
        assert!(out.contains(&Decoded::CrcError { offset: 21 }));
    }

    #[test]
    fn valid_crc_bad_format_is_framing_error() {
        // format without the az bit, CRC computed correctly.
        let mut p = vec![0u8; 15];
        p[12] = FMT_AX;
        let mut bytes = Vec::new();
        push_frame(&mut bytes, FRAME_SAMPLE, &p);
        let (out, st) = decode_all_bin(&bytes);
        assert_eq!(st.framing_errors, 1);
        assert_eq!(st.frames_ok, 0);
        assert_eq!(
            out,
            vec![Decoded::FramingError {
                offset: 0,
                skipped_bytes: 21,
                reason: "invalid payload"
            }]
        );
    }

    #[test]
    fn seq_extends_across_u32_wrap() {
        let mut bytes = Vec::new();
        for s in [u32::MAX - 1, u32::MAX, 0, 1] {
            encode_sample_into(
                &mut bytes,
                s,
                0,
                AxisValues::I16 {
                    ax: None,
                    ay: None,
                    az: 0,
                },
            );
        }
        let (out, _) = decode_all_bin(&bytes);
        let seqs: Vec<u64> = out
            .iter()
            .filter_map(|d| match d {
                Decoded::Sample(s) => Some(s.seq),
                _ => None,
            })
            .collect();
        let base = u64::from(u32::MAX);
        assert_eq!(seqs, vec![base - 1, base, base + 1, base + 2]);
    }

    #[test]
    fn marker_label_truncated_on_char_boundary() {
        let long = "é".repeat(200); // 400 bytes
        let f = encode_marker(5, &long);
        assert_eq!(f.len(), HEADER_LEN + MARKER_FIXED_LEN + 246 + CRC_LEN);
        let (out, _) = decode_all_bin(&f);
        match &out[0] {
            Decoded::Marker(m) => {
                assert_eq!(m.label, "é".repeat(123));
                assert!((m.time_s - 5e-6).abs() < 1e-18);
            }
            d => panic!("{d:?}"),
        }
    }

    #[test]
    fn ascii_lines_samples_markers_errors() {
        let text = b"1000,9.81\r\n2000,0.1,-0.2,9.7\n#comment\n\ngarbage\n#marker,2500,speed bump, left\n3000,nan\n4000,1e400\n5000,1,2,3,4\n6000,1.0\n";
        let mut d = LineDecoder::new();
        let mut out = Vec::new();
        // Feed in uneven chunks to exercise line assembly.
        for chunk in text.chunks(5) {
            d.push_bytes(chunk, &mut |x| out.push(x));
        }
        d.finish(&mut |x| out.push(x));
        let st = d.stats();
        assert_eq!(st.samples, 3);
        assert_eq!(st.markers, 1);
        assert_eq!(st.framing_errors, 4, "{out:?}");
        let skipped =
            "garbage\n".len() + "3000,nan\n".len() + "4000,1e400\n".len() + "5000,1,2,3,4\n".len();
        assert_eq!(st.bytes_skipped, skipped as u64);
        let samples: Vec<&Sample> = out
            .iter()
            .filter_map(|x| match x {
                Decoded::Sample(s) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(samples[0].seq, 0);
        assert_eq!(samples[0].daq_time_us, Some(1000));
        assert_eq!(samples[0].az_mps2, 9.81);
        assert_eq!(
            (samples[1].ax_mps2, samples[1].ay_mps2, samples[1].az_mps2),
            (Some(0.1), Some(-0.2), 9.7)
        );
        assert_eq!((samples[2].seq, samples[2].daq_time_us), (2, Some(6000)));
        assert!(out.contains(&Decoded::Marker(Marker {
            time_s: 2500e-6,
            label: "speed bump, left".into()
        })));
        assert!(out.contains(&Decoded::FramingError {
            offset: 39,
            skipped_bytes: 8,
            reason: "expected t_us,az or t_us,ax,ay,az"
        }));
    }

    #[test]
    fn ascii_overlong_line_skipped_to_newline() {
        let mut bytes = vec![b'7'; MAX_LINE + 100];
        bytes.extend_from_slice(b"\n1,2\n");
        let mut d = LineDecoder::new();
        let mut out = Vec::new();
        d.push_bytes(&bytes, &mut |x| out.push(x));
        d.finish(&mut |x| out.push(x));
        let st = d.stats();
        assert_eq!(st.framing_errors, 1);
        assert_eq!(st.samples, 1);
        assert_eq!(st.bytes_skipped, MAX_LINE as u64 + 101);
    }
}
