//! Reading springride MCAP files back: events for replay/`analyze`, and a record walker that
//! finds where a (possibly truncated) file stops being readable.
//!
//! Truncated files (after `kill -9` or power loss) have no summary or footer; [`read_events`]
//! reads them linearly and yields every message of every complete chunk, then one error
//! (`inspect` and `recover` use `mcap::io::MessageReader` with `skip_end_magic`, which
//! behaves alike, crate-notes). The walker ([`scan_records`])
//! follows the record framing of the MCAP spec (magic, then `opcode u8 | length u64 LE | body`)
//! to report the byte offset where the last complete record ends.

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::read::ChannelAccumulator;
use mcap::records::{op, ChunkHeader, Metadata, Record};
use mcap::sans_io::LinearReaderOptions;
use mcap::{McapError, McapResult};
use prost::Message as _;

use super::schema::{AccelSamplePb, DiagnosticPb, SegmentMarkerPb};
use super::writer::{
    diagnostic_from_pb, RecordError, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_LOG,
    TOPIC_MARKERS, TOPIC_METRICS, TOPIC_RESULTS,
};
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, Marker, SourceEvent};
use crate::proto::field::accel_sample;

/// MCAP magic, at both ends of a complete file.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_METADATA: u8 = 0x0C;

/// One event read back from a recording.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordedEvent {
    /// A sample, marker or diagnostic, as the source gave it to the recorder.
    Source(SourceEvent),
    /// A per-segment result: its log time (ns) and JSON text.
    Result { time_ns: i64, json: String },
}

/// What the record walker found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanInfo {
    pub file_len: u64,
    /// Byte offset where the last complete record ends (= `file_len` for a complete file).
    pub valid_end: u64,
    /// Footer and closing magic present.
    pub complete: bool,
    /// Complete top-level records.
    pub records: u64,
    /// Why the walk stopped before a footer, if it did.
    pub stop_reason: Option<String>,
    /// Top-level metadata records, in file order.
    pub metadata: Vec<Metadata>,
    /// The footer, when the file has one.
    pub footer: Option<mcap::records::Footer>,
}

fn valid_opcode(op: u8) -> bool {
    (0x01..=0x10).contains(&op) || op >= 0x80
}

/// Walk the top-level records of an MCAP file without decompressing chunks.
pub fn scan_records(path: &Path) -> Result<ScanInfo, RecordError> {
    let io_err = |e| RecordError::io(path, e);
    let file = File::open(path).map_err(io_err)?;
    let file_len = file.metadata().map_err(io_err)?.len();
    let mut r = BufReader::with_capacity(64 * 1024, file);
    let mut magic = [0u8; 8];
    if file_len < 8 {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    r.read_exact(&mut magic).map_err(io_err)?;
    if &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut info = ScanInfo {
        file_len,
        valid_end: 8,
        ..Default::default()
    };
    let mut pos = 8u64;
    loop {
        if pos == file_len {
            info.stop_reason = Some(format!("file ends at byte {pos} without a footer"));
            break;
        }
        if file_len - pos < 9 {
            info.stop_reason = Some(format!("partial record header at byte {pos}"));
            break;
        }
        let mut head = [0u8; 9];
        r.read_exact(&mut head).map_err(io_err)?;
        let op = head[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(len_bytes);
        if !valid_opcode(op) {
            info.stop_reason = Some(format!("invalid opcode {op:#04x} at byte {pos}"));
            break;
        }
        let body_start = pos + 9;
        if len > file_len - body_start {
            info.stop_reason = Some(format!(
                "record (opcode {op:#04x}) at byte {pos} claims {len} bytes, past the end"
            ));
            break;
        }
        let end = body_start + len;
        if op == OP_METADATA {
            let mut body = vec![0u8; len as usize];
            r.read_exact(&mut body).map_err(io_err)?;
            match mcap::parse_record(op, &body) {
                Ok(mcap::records::Record::Metadata(m)) => info.metadata.push(m),
                _ => {
                    info.stop_reason = Some(format!("unparsable metadata record at byte {pos}"));
                    break;
                }
            }
        } else {
            r.seek_relative(len as i64).map_err(io_err)?;
        }
        info.records += 1;
        info.valid_end = end;
        pos = end;
        if op == OP_FOOTER {
            if len == 20 {
                let mut b = [0u8; 20];
                r.seek_relative(-20).map_err(io_err)?;
                r.read_exact(&mut b).map_err(io_err)?;
                let u = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
                info.footer = Some(mcap::records::Footer {
                    summary_start: u(0),
                    summary_offset_start: u(8),
                    summary_crc: u32::from_le_bytes(b[16..20].try_into().expect("4 bytes")),
                });
            }
            if file_len - pos >= 8 {
                r.read_exact(&mut magic).map_err(io_err)?;
                if &magic == MCAP_MAGIC {
                    info.complete = true;
                    info.valid_end = pos + 8;
                    info.stop_reason = None;
                    break;
                }
            }
            info.stop_reason = Some(format!("footer at byte {pos} without closing magic"));
            break;
        }
    }
    Ok(info)
}

/// Open `path` and check the MCAP magic; the file is left positioned after it.
fn open_past_magic(path: &Path) -> Result<File, RecordError> {
    let mut file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let mut magic = [0u8; 8];
    let n = read_up_to(&mut file, &mut magic).map_err(|e| RecordError::io(path, e))?;
    if n < 8 || &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(file)
}

/// Read a whole file with the event reader (not strict) and return what it could not read.
pub fn scan_damage(path: &Path) -> Result<Vec<ReadDamage>, RecordError> {
    let mut r = read_events(path)?;
    r.for_each_event(|_| {})?;
    Ok(r.damage().to_vec())
}

/// A reader over a file that leaves out damaged byte ranges (whole chunk records, or the
/// unreadable bytes before the next chunk) and ends where a truncated file stops being
/// readable: what is left is a well-framed MCAP stream for `mcap::io::MessageReader`.
pub struct SkipDamage<R> {
    inner: R,
    pos: u64,
    /// Sorted, disjoint `[start, end)` ranges to leave out.
    skips: Vec<(u64, u64)>,
    end: u64,
}

impl<R: Read + Seek> SkipDamage<R> {
    /// Leave out what `damage` names.
    pub fn new(inner: R, damage: &[ReadDamage]) -> Self {
        let mut skips = Vec::new();
        let mut end = u64::MAX;
        for d in damage {
            match d {
                ReadDamage::CorruptChunk { offset, len, .. } => skips.push((*offset, offset + len)),
                ReadDamage::Truncated { valid_end, .. } => end = end.min(*valid_end),
            }
        }
        skips.sort_unstable();
        SkipDamage {
            inner,
            pos: 0,
            skips,
            end,
        }
    }
}

impl<R: Read + Seek> Read for SkipDamage<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            if self.pos >= self.end || buf.is_empty() {
                return Ok(0);
            }
            if let Some(&(s, e)) = self.skips.first() {
                if self.pos >= s {
                    self.skips.remove(0);
                    if e > self.pos {
                        self.pos = e;
                        self.inner.seek(SeekFrom::Start(e))?;
                    }
                    continue;
                }
            }
            let limit = self
                .skips
                .first()
                .map_or(self.end, |&(s, _)| s.min(self.end));
            let n = (limit - self.pos).min(buf.len() as u64) as usize;
            let got = self.inner.read(&mut buf[..n])?;
            self.pos += got as u64;
            return Ok(got);
        }
    }
}

/// A linear message reader over the readable part of a file (see [`SkipDamage`]).
pub fn open_messages_skipping(
    path: &Path,
    damage: &[ReadDamage],
) -> Result<mcap::io::MessageReader<BufReader<SkipDamage<File>>>, RecordError> {
    let mut file = open_past_magic(path)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| RecordError::io(path, e))?;
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(256 * 1024, SkipDamage::new(file, damage)),
        LinearReaderOptions::default().with_skip_end_magic(true),
    ))
}

/// Open a linear message reader that tolerates a missing summary / end magic.
pub fn open_messages(path: &Path) -> Result<mcap::io::MessageReader<BufReader<File>>, RecordError> {
    let mut file = open_past_magic(path)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| RecordError::io(path, e))?;
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(256 * 1024, file),
        // A chunk's (de)compressed length is input: without a limit a flipped length field
        // makes the mcap crate allocate it (30 GB seen by tests/fuzz_parsers.rs) and abort.
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(MAX_CHUNK as usize),
    ))
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The error a linear read stopped with, turned into [`RecordError::Truncated`] with the
/// byte offset of the last complete record.
pub(crate) fn truncation_error(path: &Path, reason: String) -> RecordError {
    match scan_records(path) {
        Ok(s) => RecordError::Truncated {
            path: path.to_path_buf(),
            valid_end: s.valid_end,
            file_len: s.file_len,
            reason: match s.stop_reason {
                Some(w) => format!("{reason} ({w})"),
                None => reason,
            },
        },
        Err(e) => e,
    }
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Kind {
    /// No channel record with this id seen yet.
    Undefined,
    Accel,
    Diagnostic,
    Marker,
    Result,
    /// Channels derived from the events for Foxglove (`/log`, `/events`, `/live/metrics`):
    /// not events, not counted as skipped.
    Derived,
    Unknown,
}

impl Kind {
    fn of_topic(topic: &str) -> Kind {
        match topic {
            TOPIC_ACCEL => Kind::Accel,
            TOPIC_DIAGNOSTICS => Kind::Diagnostic,
            TOPIC_MARKERS => Kind::Marker,
            TOPIC_RESULTS => Kind::Result,
            TOPIC_LOG | TOPIC_EVENTS | TOPIC_METRICS => Kind::Derived,
            _ => Kind::Unknown,
        }
    }
}

/// Read buffer for record headers and small top-level records; chunk bodies are read past it
/// straight into [`EventReader::record`].
const READ_BUF: usize = 16 * 1024;
/// Largest chunk (uncompressed) the reader accepts.
const MAX_CHUNK: u64 = 1 << 30;
/// Message record header: channel id u16, sequence u32, log time u64, publish time u64.
const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

/// Iterator over the events of a recording (see [`read_events`]).
///
/// Walks the records by the MCAP framing (not with the crate's `LinearReader`: with
/// `emit_chunks` it panics on the `!0` length of a chunk the writer had not finished, as a
/// `kill -9` leaves it), reads each chunk record straight into one reused buffer (records it
/// does not need, like message indexes, are seeked past), decompresses it whole into another,
/// checks its CRC, and walks the records inside. Samples are decoded by [`decode_sample`].
pub struct EventReader {
    path: PathBuf,
    /// Positioned at file offset `offset`, the start of the next top-level record.
    file: BufReader<Input>,
    offset: u64,
    /// File length as last seen (re-read when a skipped record seems to run past it).
    file_len: u64,
    /// Body of the current top-level record (reused; only `..len` of it is meaningful).
    record: Vec<u8>,
    /// Records of the current chunk (decompressed), and the offset of the next one.
    chunk: Vec<u8>,
    pos: usize,
    /// File offset of the current chunk record (for errors).
    chunk_offset: u64,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
    /// The LZ4 frame context, reused from chunk to chunk.
    lz4: Option<Lz4Dctx>,
    /// Schema/channel bookkeeping, with the same checks as `mcap::MessageStream`.
    channels: ChannelAccumulator<'static>,
    /// Channel id -> kind.
    kinds: Vec<Kind>,
    skipped: u64,
    done: bool,
    /// Damage is an error (the first one ends the reading) instead of a diagnostic event.
    strict: bool,
    /// What could not be read so far.
    damage: Vec<ReadDamage>,
    /// A diagnostic event about damage, to yield next.
    queued: Option<RecordedEvent>,
    /// Log time range of the chunk being read (from its header).
    chunk_times: (u64, u64),
    /// Length of the current chunk record, header included.
    record_len: u64,
    /// Last message end time of a good chunk (for the range lost in unreadable bytes).
    last_good_end_ns: u64,
    /// Top-level metadata records read so far, in file order.
    metadata: Vec<Metadata>,
}

/// What an [`EventReader`] reads: a file (its length re-read when a record seems to run past
/// it, as a file being recorded grows), a seekable stream of fixed length, or a plain stream
/// read once front to back (skipped records are read and dropped; damage past which the
/// reader would have to search ends the reading as a truncation).
enum Input {
    File(File),
    Seekable {
        inner: Box<dyn ReadSeek + Send>,
        len: u64,
    },
    Stream(Box<dyn Read + Send>),
}

/// `Read + Seek`, as one trait object.
trait ReadSeek: Read + Seek {}
impl<T: Read + Seek> ReadSeek for T {}

impl Read for Input {
    #[inline]
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Input::File(f) => f.read(buf),
            Input::Seekable { inner, .. } => inner.read(buf),
            Input::Stream(r) => r.read(buf),
        }
    }
}

impl Seek for Input {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match self {
            Input::File(f) => f.seek(pos),
            Input::Seekable { inner, .. } => inner.seek(pos),
            Input::Stream(_) => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the stream cannot seek",
            )),
        }
    }
}

impl Input {
    /// The length of the input as of now (a file's is re-read: it may be growing), if known.
    fn len(&self) -> io::Result<Option<u64>> {
        Ok(match self {
            Input::File(f) => Some(f.metadata()?.len()),
            Input::Seekable { len, .. } => Some(*len),
            Input::Stream(_) => None,
        })
    }

    fn is_stream(&self) -> bool {
        matches!(self, Input::Stream(_))
    }
}

/// Something a reader could not read in a file.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ReadDamage {
    /// The file ends inside a record (or without a footer): readable up to `valid_end`.
    Truncated {
        valid_end: u64,
        file_len: u64,
        reason: String,
    },
    /// A chunk (or unreadable bytes) at `offset`, `len` bytes long, skipped; its messages,
    /// log time `start_ns..=end_ns`, are lost.
    CorruptChunk {
        offset: u64,
        len: u64,
        start_ns: u64,
        end_ns: u64,
        reason: String,
    },
}

impl std::fmt::Display for ReadDamage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadDamage::Truncated {
                valid_end,
                file_len,
                reason,
            } => write!(
                f,
                "truncated: readable up to byte {valid_end} of {file_len} ({reason})"
            ),
            ReadDamage::CorruptChunk {
                offset,
                len,
                start_ns,
                end_ns,
                reason,
            } => write!(
                f,
                "{len} bytes at byte {offset} skipped ({reason}): messages with log time {start_ns}..={end_ns} ns lost"
            ),
        }
    }
}

/// A message on channel `kind`, or `None` if it is not an event (unknown topic, bad payload).
fn decode_event(
    kind: Kind,
    log_time: u64,
    publish_time: u64,
    data: &[u8],
) -> Option<RecordedEvent> {
    match kind {
        Kind::Accel => {
            let s = decode_sample_in(data, log_time, publish_time)
                .or_else(|| decode_sample_prost_in(data, log_time, publish_time))?;
            Some(RecordedEvent::Source(SourceEvent::Sample(s)))
        }
        Kind::Diagnostic => {
            let d = diagnostic_from_pb(DiagnosticPb::decode(data).ok()?)?;
            Some(RecordedEvent::Source(SourceEvent::Diagnostic(d)))
        }
        Kind::Marker => {
            let pb = SegmentMarkerPb::decode(data).ok()?;
            Some(RecordedEvent::Source(SourceEvent::Marker(Marker {
                time_s: pb.time_s,
                label: pb.label,
            })))
        }
        Kind::Result => Some(RecordedEvent::Result {
            time_ns: log_time.min(i64::MAX as u64) as i64,
            json: String::from_utf8(data.to_vec()).ok()?,
        }),
        Kind::Derived | Kind::Unknown | Kind::Undefined => None,
    }
}

#[cfg(test)]
fn decode_sample_prost(data: &[u8]) -> Option<Sample> {
    decode_sample_prost_in(data, 0, 0)
}

/// prost's decoding of a sample, its times completed from the message header
/// ([`super::schema::sample_from_lean`]).
pub(super) fn decode_sample_prost_in(
    data: &[u8],
    log_time: u64,
    publish_time: u64,
) -> Option<Sample> {
    let pb = AccelSamplePb::decode(data).ok()?;
    let mut s = Sample {
        seq: pb.seq,
        daq_time_us: pb.daq_time_us,
        host_time_ns: pb.host_time_ns.unwrap_or(0),
        mono_time_ns: pb.mono_time_ns,
        az_mps2: pb.az_mps2,
        ax_mps2: pb.ax_mps2,
        ay_mps2: pb.ay_mps2,
    };
    super::schema::sample_from_lean(
        &mut s,
        pb.host_time_ns.is_none(),
        pb.daq_time_in_publish_time == Some(true),
        log_time,
        publish_time,
    );
    Some(s)
}

#[inline(always)]
fn varint(b: &[u8], i: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    let mut shift = 0u32;
    loop {
        let byte = *b.get(*i)?;
        *i += 1;
        if shift == 63 && byte > 1 {
            return None;
        }
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Some(v);
        }
        shift += 7;
        if shift > 63 {
            return None;
        }
    }
}

#[inline(always)]
fn fixed64(b: &[u8], i: &mut usize) -> Option<f64> {
    let v: [u8; 8] = b.get(*i..*i + 8)?.try_into().ok()?;
    *i += 8;
    Some(f64::from_le_bytes(v))
}

/// Wire type of varint fields (protobuf encoding spec, "Message Structure").
const WIRE_VARINT: u32 = 0;
/// Wire type of 64-bit fields.
const WIRE_I64: u32 = 1;

/// A field's one-byte key `field_number << 3 | wire_type`.
const fn key(field: u32, wire: u32) -> u8 {
    assert!(field < 16, "a one-byte key needs a field number below 16");
    ((field << 3) | wire) as u8
}

// Keys of `springride.AccelSample`, from the field numbers generated from the `.proto`.
const KEY_SEQ: u8 = key(accel_sample::SEQ, WIRE_VARINT);
const KEY_DAQ_TIME_US: u8 = key(accel_sample::DAQ_TIME_US, WIRE_VARINT);
const KEY_HOST_TIME_NS: u8 = key(accel_sample::HOST_TIME_NS, WIRE_VARINT);
const KEY_MONO_TIME_NS: u8 = key(accel_sample::MONO_TIME_NS, WIRE_VARINT);
const KEY_AZ_MPS2: u8 = key(accel_sample::AZ_MPS2, WIRE_I64);
const KEY_AX_MPS2: u8 = key(accel_sample::AX_MPS2, WIRE_I64);
const KEY_AY_MPS2: u8 = key(accel_sample::AY_MPS2, WIRE_I64);
const KEY_DAQ_IN_PUBLISH: u8 = key(accel_sample::DAQ_TIME_IN_PUBLISH_TIME, WIRE_VARINT);

/// Hand decoder of `springride.AccelSample` (what prost's generated code does for the fields
/// the recorder writes, without allocating). `None` on anything else (unknown field, bad
/// varint, truncation): the caller then falls back to prost, which is authoritative.
pub fn decode_sample(b: &[u8]) -> Option<Sample> {
    decode_sample_in(b, 0, 0)
}

/// [`decode_sample`] of a message with header times `log_time` and `publish_time`, which
/// complete a lean sample: an absent `host_time_ns` is the log time, `daq_time_in_publish_time`
/// puts the DAQ time at `publish_time / 1000` ([`super::schema::lean_sample_pb`]).
#[inline(always)]
pub fn decode_sample_in(b: &[u8], log_time: u64, publish_time: u64) -> Option<Sample> {
    let mut daq_in_publish_time = false;
    let mut s = Sample {
        seq: 0,
        daq_time_us: None,
        // Absent (lean recordings): the log time.
        host_time_ns: log_time.min(i64::MAX as u64) as i64,
        mono_time_ns: 0,
        az_mps2: 0.0,
        ax_mps2: None,
        ay_mps2: None,
    };
    let mut i = 0;
    // Fast path: the fields in field-number order, each at most once, as prost (and so the
    // recorder) writes them — one predictable compare per field instead of the key dispatch
    // (an indirect jump per field). It makes exactly the assignments the loop below makes for
    // the same bytes; the loop then goes on from where it stopped (anything else: another
    // order, a repeated or unknown field), so the result is the loop's from the start.
    if b.get(i) == Some(&KEY_SEQ) {
        i += 1;
        s.seq = varint(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_DAQ_TIME_US) {
        i += 1;
        s.daq_time_us = Some(varint(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_HOST_TIME_NS) {
        i += 1;
        s.host_time_ns = varint(b, &mut i)? as i64;
    }
    if b.get(i) == Some(&KEY_MONO_TIME_NS) {
        i += 1;
        s.mono_time_ns = varint(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_AZ_MPS2) {
        i += 1;
        s.az_mps2 = fixed64(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_AX_MPS2) {
        i += 1;
        s.ax_mps2 = Some(fixed64(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_AY_MPS2) {
        i += 1;
        s.ay_mps2 = Some(fixed64(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_DAQ_IN_PUBLISH) {
        i += 1;
        daq_in_publish_time = varint(b, &mut i)? != 0;
    }
    while i < b.len() {
        let key = b[i];
        i += 1;
        match key {
            KEY_SEQ => s.seq = varint(b, &mut i)?,
            KEY_DAQ_TIME_US => s.daq_time_us = Some(varint(b, &mut i)?),
            KEY_HOST_TIME_NS => s.host_time_ns = varint(b, &mut i)? as i64,
            KEY_MONO_TIME_NS => s.mono_time_ns = varint(b, &mut i)?,
            KEY_AZ_MPS2 => s.az_mps2 = fixed64(b, &mut i)?,
            KEY_AX_MPS2 => s.ax_mps2 = Some(fixed64(b, &mut i)?),
            KEY_AY_MPS2 => s.ay_mps2 = Some(fixed64(b, &mut i)?),
            KEY_DAQ_IN_PUBLISH => daq_in_publish_time = varint(b, &mut i)? != 0,
            _ => return None,
        }
    }
    if daq_in_publish_time && s.daq_time_us.is_none() {
        s.daq_time_us = Some(publish_time / 1000);
    }
    Some(s)
}

/// An LZ4 frame decompression context (`LZ4F_dctx` of liblz4's frame API, through `lz4-sys`),
/// reused from chunk to chunk so that its block buffers are allocated once.
struct Lz4Dctx(lz4::liblz4::LZ4FDecompressionContext);

impl Lz4Dctx {
    fn new() -> std::io::Result<Self> {
        let mut ctx = lz4::liblz4::LZ4FDecompressionContext(std::ptr::null_mut());
        // SAFETY: FFI call with a valid out-pointer; the context is freed in `drop`.
        lz4::liblz4::check_error(unsafe {
            lz4::liblz4::LZ4F_createDecompressionContext(&mut ctx, lz4::liblz4::LZ4F_VERSION)
        })?;
        Ok(Lz4Dctx(ctx))
    }
}

impl Drop for Lz4Dctx {
    fn drop(&mut self) {
        // SAFETY: the context was created by `LZ4F_createDecompressionContext`, freed once.
        unsafe { lz4::liblz4::LZ4F_freeDecompressionContext(self.0) };
    }
}

impl std::fmt::Debug for Lz4Dctx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Lz4Dctx")
    }
}

/// [`lz4_frame_decompress_in`] with a fresh context.
#[cfg(test)]
fn lz4_frame_decompress(src: &[u8], size: usize, out: &mut Vec<u8>) -> McapResult<()> {
    lz4_frame_decompress_in(&mut None, src, size, out)
}

/// Decode the one LZ4 frame (LZ4 frame format, `lz4_Frame_format.md`) that is a chunk's
/// compressed data into `out`, expecting `size` bytes, through liblz4's frame API
/// (`LZ4F_decompress`) straight into `out` (no intermediate buffer, no zero-filling).
/// Bytes after the frame's end mark, a frame cut short and output beyond `size` are all
/// errors: a chunk holds exactly one frame. A content or block checksum in the frame is
/// verified; springride's writer leaves them out (the chunk CRC32 covers the same bytes), so
/// its own files decode without the xxHash pass. `ctx` is created on first use and dropped
/// after an error (a context is only reusable after a frame it decoded completely).
fn lz4_frame_decompress_in(
    ctx: &mut Option<Lz4Dctx>,
    src: &[u8],
    size: usize,
    out: &mut Vec<u8>,
) -> McapResult<()> {
    let lz4_err = |e: std::io::Error| McapError::DecompressionError(format!("lz4: {e}"));
    let incomplete = || {
        McapError::DecompressionError(format!(
            "lz4: frame incomplete or longer than the chunk's {size} bytes"
        ))
    };
    out.clear();
    // One byte more than expected tells "longer than the chunk" from "exactly `size`".
    let cap = size + 1;
    out.reserve(cap);
    if ctx.is_none() {
        *ctx = Some(Lz4Dctx::new().map_err(lz4_err)?);
    }
    let dctx = ctx.as_ref().expect("just created").0;
    let (mut src_pos, mut dst_pos) = (0usize, 0usize);
    let complete = loop {
        let mut src_size = src.len() - src_pos;
        let mut dst_size = cap - dst_pos;
        // SAFETY: `dst` has `cap - dst_pos` writable bytes from `dst_pos` (reserved above),
        // `src` has `src.len() - src_pos` readable bytes from `src_pos`; liblz4 writes at most
        // `dst_size` and reads at most `src_size` bytes and reports the counts done.
        let r = unsafe {
            lz4::liblz4::LZ4F_decompress(
                dctx,
                out.as_mut_ptr().add(dst_pos),
                &mut dst_size,
                src.as_ptr().add(src_pos),
                &mut src_size,
                std::ptr::null(),
            )
        };
        let r = match lz4::liblz4::check_error(r) {
            Ok(r) => r,
            Err(e) => {
                *ctx = None;
                return Err(lz4_err(e));
            }
        };
        src_pos += src_size;
        dst_pos += dst_size;
        if r == 0 {
            break true;
        }
        if src_size == 0 && dst_size == 0 {
            break false;
        }
    };
    // SAFETY: liblz4 initialised the first `dst_pos <= cap` bytes.
    unsafe { out.set_len(dst_pos) };
    if !complete {
        *ctx = None;
        return Err(incomplete());
    }
    if out.len() > size || src_pos != src.len() {
        return Err(incomplete());
    }
    Ok(())
}

/// Decompress (or copy) a chunk's records into `out`, checking size and CRC.
fn load_chunk(
    header: &ChunkHeader,
    data: &[u8],
    out: &mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
    lz4: &mut Option<Lz4Dctx>,
) -> McapResult<()> {
    let size = header.uncompressed_size;
    if size > MAX_CHUNK {
        return Err(McapError::ChunkTooLarge(size));
    }
    let size = size as usize;
    out.clear();
    match header.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            if zstd.is_none() {
                *zstd = Some(zstd::bulk::Decompressor::new()?);
            }
            let d = zstd.as_mut().expect("just created");
            out.reserve(size);
            d.decompress_to_buffer(data, out)
                .map_err(|e| McapError::DecompressionError(e.to_string()))?;
        }
        "lz4" => lz4_frame_decompress_in(lz4, data, size, out)?,
        other => return Err(McapError::UnsupportedCompression(other.to_string())),
    }
    if out.len() != size {
        return Err(McapError::DecompressionError(format!(
            "chunk decompressed to {} bytes, header says {size}",
            out.len()
        )));
    }
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(out);
        if calculated != header.uncompressed_crc {
            return Err(McapError::BadChunkCrc {
                saved: header.uncompressed_crc,
                calculated,
            });
        }
    }
    Ok(())
}

/// What a record did to the reader.
enum Step {
    Event(RecordedEvent),
    /// A message that is not an event (counted as skipped).
    Skipped,
    Nothing,
}

impl EventReader {
    /// Messages that could not be decoded or were on unknown topics (counted, skipped).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// What could not be read so far (truncation, skipped chunks), in file order.
    pub fn damage(&self) -> &[ReadDamage] {
        &self.damage
    }

    /// Make any damage an error that ends the reading (`--strict`), as it was before
    /// damaged files were read past.
    pub fn strict(mut self, strict: bool) -> Self {
        self.strict = strict;
        self
    }

    /// Record damage: warn, keep it, and queue a diagnostic event for the evaluator.
    fn damaged(&mut self, d: ReadDamage) {
        tracing::warn!(file = %self.path.display(), "{d}");
        let kind = match &d {
            ReadDamage::Truncated {
                valid_end,
                file_len,
                ..
            } => DiagnosticKind::Truncated {
                valid_end: *valid_end,
                file_len: *file_len,
            },
            ReadDamage::CorruptChunk {
                offset,
                start_ns,
                end_ns,
                ..
            } => DiagnosticKind::CorruptChunk {
                offset: *offset,
                start_ns: *start_ns,
                end_ns: *end_ns,
            },
        };
        self.queued = Some(RecordedEvent::Source(SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns: 0,
            kind,
            detail: format!("{}: {d}", self.path.display()),
        })));
        self.damage.push(d);
    }

    /// A chunk that is all there but does not decode: skip it (or, strict, fail).
    fn bad_chunk(&mut self, e: McapError, len: u64) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        self.chunk.clear();
        self.pos = 0;
        let (start_ns, end_ns) = self.chunk_times;
        let d = ReadDamage::CorruptChunk {
            offset: self.chunk_offset,
            len,
            start_ns,
            end_ns,
            reason: format!("chunk at byte {}: {e}", self.chunk_offset),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// The file ends early (or the framing is broken past repair): stop, reporting where.
    fn truncated(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        self.stop();
        // A plain stream's length is unknown: the bytes read up to the cut.
        let file_len = self.input_len().unwrap_or(self.offset);
        let d = ReadDamage::Truncated {
            valid_end: self.offset,
            file_len,
            reason: e.to_string(),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// Bytes at `self.offset` do not frame a record (a damaged record header): look for the
    /// next chunk (or the data end) and go on from there, reporting the bytes in between.
    fn resync(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        if self.strict {
            return self.fail(e);
        }
        if self.file.get_ref().is_stream() {
            // No way back to search for the next chunk: the rest is lost, as after a cut.
            return self.truncated(e);
        }
        let from = self.offset;
        let len = match self.file.get_ref().len() {
            Ok(len) => len.unwrap_or(0),
            Err(io) => return self.io_fail(io),
        };
        let found = match find_next_record(self.file.get_mut(), len, from + 1) {
            Ok(f) => f,
            Err(io) => return self.io_fail(io),
        };
        let Some((at, next_start_ns)) = found else {
            return self.truncated(e);
        };
        if let Err(io) = self.file.seek(SeekFrom::Start(at)) {
            return self.io_fail(io);
        }
        self.offset = at;
        self.chunk.clear();
        self.pos = 0;
        let d = ReadDamage::CorruptChunk {
            offset: from,
            len: at - from,
            start_ns: self.last_good_end_ns,
            end_ns: next_start_ns.unwrap_or(u64::MAX),
            reason: format!("unreadable record at byte {from}: {e}"),
        };
        self.damaged(d);
        self.queued.take().map(Ok)
    }

    /// A schema, channel or message record (top level or inside a chunk).
    #[inline(always)]
    fn record(
        channels: &mut ChannelAccumulator<'static>,
        kinds: &mut Vec<Kind>,
        op: u8,
        body: &[u8],
    ) -> McapResult<Step> {
        match op {
            op::MESSAGE => {
                let Some((h, data)) = body.split_first_chunk::<MESSAGE_HEADER>() else {
                    return Err(McapError::UnexpectedEoc);
                };
                let id = u16::from_le_bytes([h[0], h[1]]);
                let kind = kinds.get(id as usize).copied().unwrap_or(Kind::Undefined);
                let log_time = u64::from_le_bytes(h[6..14].try_into().expect("8 bytes"));
                if kind == Kind::Undefined {
                    let seq = u32::from_le_bytes(h[2..6].try_into().expect("4 bytes"));
                    return Err(McapError::UnknownChannel(seq, id));
                }
                let publish_time = u64::from_le_bytes(h[14..22].try_into().expect("8 bytes"));
                Ok(match decode_event(kind, log_time, publish_time, data) {
                    Some(ev) => Step::Event(ev),
                    None if kind == Kind::Derived => Step::Nothing,
                    None => {
                        if kind != Kind::Unknown {
                            tracing::debug!(channel = id, "skipped undecodable message");
                        }
                        Step::Skipped
                    }
                })
            }
            op::SCHEMA => {
                if let Record::Schema { header, data } = mcap::parse_record(op, body)? {
                    channels.add_schema_from_slice(header, &data)?;
                }
                Ok(Step::Nothing)
            }
            op::CHANNEL => {
                if let Record::Channel(c) = mcap::parse_record(op, body)? {
                    let (id, kind) = (c.id as usize, Kind::of_topic(&c.topic));
                    channels.add_channel(c)?;
                    if kinds.len() <= id {
                        kinds.resize(id + 1, Kind::Undefined);
                    }
                    kinds[id] = kind;
                }
                Ok(Step::Nothing)
            }
            _ => Ok(Step::Nothing),
        }
    }

    /// Skip the `len`-byte body of the record whose header was just read, checking that the
    /// file holds it (as reading it would); `false` if it does not.
    fn skip_body(&mut self, len: u64) -> io::Result<bool> {
        if self.file.get_ref().is_stream() {
            // No seeking: read the body and drop it.
            let n = io::copy(&mut (&mut self.file).take(len), &mut io::sink())?;
            return Ok(n == len);
        }
        let end = self.offset + 9 + len;
        if end > self.file_len {
            // The file may have grown since we looked.
            self.file_len = self.file.get_ref().len()?.unwrap_or(u64::MAX);
            if end > self.file_len {
                return Ok(false);
            }
        }
        self.file.seek_relative(len as i64)?;
        Ok(true)
    }

    /// The input's length as of now (`None` for a plain stream, or if it cannot be had).
    fn input_len(&self) -> Option<u64> {
        self.file.get_ref().len().ok().flatten()
    }

    /// Top-level metadata records read so far (all of them once the reader is at the end).
    pub fn metadata(&self) -> &[Metadata] {
        &self.metadata
    }

    /// Stop for good (nothing is yielded after an error, not even the rest of a chunk).
    fn stop(&mut self) {
        self.done = true;
        self.chunk.clear();
    }

    fn io_fail(&mut self, e: io::Error) -> Option<Result<RecordedEvent, RecordError>> {
        self.stop();
        Some(Err(RecordError::io(&self.path, e)))
    }

    fn fail(&mut self, e: McapError) -> Option<Result<RecordedEvent, RecordError>> {
        self.stop();
        let err = match e {
            // A chunk that is all there but does not decode: name the chunk.
            McapError::BadChunkCrc { .. }
            | McapError::DecompressionError(_)
            | McapError::UnsupportedCompression(_)
            | McapError::ChunkTooLarge(_) => {
                let file_len = self.input_len().unwrap_or(self.offset);
                RecordError::Truncated {
                    path: self.path.clone(),
                    valid_end: self.chunk_offset,
                    file_len,
                    reason: format!("chunk at byte {}: {e}", self.chunk_offset),
                }
            }
            e if matches!(self.file.get_ref(), Input::File(_)) => {
                truncation_error(&self.path, e.to_string())
            }
            // A stream cannot be walked again: the last complete record ends where the
            // failed one starts (`offset` only moves past complete records).
            e => RecordError::Truncated {
                path: self.path.clone(),
                valid_end: self.offset,
                file_len: self.input_len().unwrap_or(self.offset),
                reason: e.to_string(),
            },
        };
        Some(Err(err))
    }
}

impl Iterator for EventReader {
    type Item = Result<RecordedEvent, RecordError>;

    /// Inlined into the caller's loop: the common case, the next record of the current chunk
    /// being a sample, then costs no call and no copy of the event.
    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        match self.next_sample() {
            Some(s) => Some(Ok(RecordedEvent::Source(SourceEvent::Sample(s)))),
            None => self.next_other(),
        }
    }
}

impl EventReader {
    /// Call `f` on every event, in file order, and return the first error (after which there
    /// are no events). What iterating does, faster: samples are decoded in a tight loop over
    /// each chunk and handed to `f` by reference, not moved through `Option<Result<..>>`.
    pub fn for_each_event(&mut self, mut f: impl FnMut(&RecordedEvent)) -> Result<(), RecordError> {
        loop {
            while let Some(s) = self.next_sample() {
                f(&RecordedEvent::Source(SourceEvent::Sample(s)));
            }
            match self.next_other() {
                Some(Ok(ev)) => f(&ev),
                Some(Err(e)) => return Err(e),
                None => return Ok(()),
            }
        }
    }

    /// The next record of the current chunk if it is a decodable sample message.
    #[inline(always)]
    fn next_sample(&mut self) -> Option<Sample> {
        let rest = self.chunk.get(self.pos..)?;
        let (&[op::MESSAGE], r) = rest.split_first_chunk::<1>()? else {
            return None;
        };
        let (len, r) = r.split_first_chunk::<8>()?;
        let len = u64::from_le_bytes(*len);
        if len < MESSAGE_HEADER as u64 || len > r.len() as u64 {
            return None;
        }
        let id = u16::from_le_bytes([r[0], r[1]]) as usize;
        if self.kinds.get(id) != Some(&Kind::Accel) {
            return None;
        }
        let log_time = u64::from_le_bytes(r[6..14].try_into().expect("8 bytes"));
        let publish_time = u64::from_le_bytes(r[14..22].try_into().expect("8 bytes"));
        let s = decode_sample_in(&r[MESSAGE_HEADER..len as usize], log_time, publish_time)?;
        self.pos += 9 + len as usize;
        Some(s)
    }

    /// Everything but the fast path of [`Self::next_sample`]: other records of the chunk, the
    /// next top-level record, errors and the end.
    #[inline(never)]
    fn next_other(&mut self) -> Option<Result<RecordedEvent, RecordError>> {
        if let Some(ev) = self.queued.take() {
            return Some(Ok(ev));
        }
        'outer: while !self.done {
            // Records inside the current chunk.
            while self.pos < self.chunk.len() {
                if let Some(s) = self.next_sample() {
                    return Some(Ok(RecordedEvent::Source(SourceEvent::Sample(s))));
                }
                let rest = &self.chunk[self.pos..];
                let Some((&[op], rest)) = rest.split_first_chunk::<1>() else {
                    unreachable!("pos < len")
                };
                let Some((len, rest)) = rest.split_first_chunk::<8>() else {
                    let n = self.record_len;
                    return self.bad_chunk(McapError::UnexpectedEoc, n);
                };
                let len = u64::from_le_bytes(*len);
                if len > rest.len() as u64 {
                    let n = self.record_len;
                    return self.bad_chunk(McapError::UnexpectedEoc, n);
                }
                let body = &rest[..len as usize];
                self.pos += 9 + len as usize;
                match Self::record(&mut self.channels, &mut self.kinds, op, body) {
                    Ok(Step::Event(ev)) => return Some(Ok(ev)),
                    Ok(Step::Skipped) => self.skipped += 1,
                    Ok(Step::Nothing) => {}
                    Err(e) => {
                        let n = self.record_len;
                        return self.bad_chunk(e, n);
                    }
                }
            }
            if !self.chunk.is_empty() {
                self.last_good_end_ns = self.chunk_times.1;
                self.chunk.clear();
                self.pos = 0;
            }
            // The next top-level record: header, then (for the records we use) the body.
            let mut head = [0u8; 9];
            match read_up_to(&mut self.file, &mut head) {
                Ok(9) => {}
                // EOF between records, before the data end: every record is there, but the
                // file was cut (a recording that was never closed).
                Ok(0) => return self.truncated(McapError::UnexpectedEof),
                Ok(_) => return self.truncated(McapError::UnexpectedEof),
                Err(e) => return self.io_fail(e),
            }
            let opcode = head[0];
            let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            if !valid_opcode(opcode) {
                return self.resync(McapError::UnexpectedEoc);
            }
            if len > MAX_CHUNK {
                return self.resync(McapError::RecordTooLarge { opcode, len });
            }
            let at = self.offset;
            if !matches!(
                opcode,
                op::CHUNK | op::SCHEMA | op::CHANNEL | op::MESSAGE | OP_METADATA
            ) {
                match self.skip_body(len) {
                    Ok(true) => {}
                    Ok(false) => {
                        // Past the end: a cut file, or a damaged length followed by more.
                        return self.resync(McapError::UnexpectedEof);
                    }
                    Err(e) => return self.io_fail(e),
                }
                self.offset += 9 + len;
                // Like `MessageReader` with `skip_end_magic`: stop at data end (or a footer).
                if matches!(opcode, op::DATA_END | op::FOOTER) {
                    self.done = true;
                }
                continue 'outer;
            }
            let len = len as usize;
            if self.record.len() < len {
                self.record.resize(len, 0);
            }
            if self.offset + 9 + len as u64 > self.file_len {
                self.file_len = match self.file.get_ref().len() {
                    Ok(len) => len.unwrap_or(u64::MAX),
                    Err(e) => return self.io_fail(e),
                };
                if self.offset + 9 + len as u64 > self.file_len {
                    if let Err(e) = self.file.seek(SeekFrom::Start(self.offset)) {
                        return self.io_fail(e);
                    }
                    return self.resync(McapError::UnexpectedEof);
                }
            }
            match self.file.read_exact(&mut self.record[..len]) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                    return self.truncated(McapError::UnexpectedEof)
                }
                Err(e) => return self.io_fail(e),
            }
            self.offset += 9 + len as u64;
            let body = &self.record[..len];
            let step = match opcode {
                op::CHUNK => {
                    self.chunk_offset = at;
                    self.record_len = 9 + len as u64;
                    let r = match mcap::parse_record(opcode, body) {
                        Ok(Record::Chunk { header, data }) => {
                            self.chunk_times = (header.message_start_time, header.message_end_time);
                            load_chunk(
                                &header,
                                &data,
                                &mut self.chunk,
                                &mut self.zstd,
                                &mut self.lz4,
                            )
                        }
                        Ok(_) => Ok(()),
                        Err(e) => {
                            self.chunk_times = chunk_times_of(body);
                            Err(e)
                        }
                    };
                    self.pos = 0;
                    if let Err(e) = r {
                        let n = self.record_len;
                        return self.bad_chunk(e, n);
                    }
                    continue 'outer;
                }
                // Kept for the caller (an unparsable one is skipped, as `scan_records` does).
                OP_METADATA => {
                    if let Ok(Record::Metadata(m)) = mcap::parse_record(opcode, body) {
                        self.metadata.push(m);
                    }
                    Ok(Step::Nothing)
                }
                _ => Self::record(&mut self.channels, &mut self.kinds, opcode, body),
            };
            match step {
                Ok(Step::Event(ev)) => return Some(Ok(ev)),
                Ok(Step::Skipped) => self.skipped += 1,
                Ok(Step::Nothing) => {}
                Err(e) => return self.fail(e),
            }
        }
        self.queued.take().map(Ok)
    }
}

/// Events of a recording in file order: samples, markers, diagnostics and results.
///
/// Reads complete and truncated files alike; on a truncated file the last item is
/// `Err(RecordError::Truncated { valid_end, .. })` naming where the readable part ends.
/// Memory is bounded by one chunk (compressed and decompressed).
pub fn read_events(path: &Path) -> Result<EventReader, RecordError> {
    let file = open_past_magic(path)?;
    let file_len = file.metadata().map_err(|e| RecordError::io(path, e))?.len();
    Ok(EventReader::new(
        path.to_path_buf(),
        Input::File(file),
        file_len,
    ))
}

/// [`read_events`] on any byte stream, read once front to back (an object-store response, a
/// pipe): records the reader does not need are read and dropped. A damaged record header
/// ends the reading as a truncation (a file is searched for the next chunk; a stream cannot
/// go back). `name` stands for the stream in errors; a truncation's `file_len` is the number
/// of bytes read up to the cut.
pub fn read_events_from(
    reader: impl Read + Send + 'static,
    name: impl Into<PathBuf>,
) -> Result<EventReader, RecordError> {
    let name = name.into();
    let mut input = Input::Stream(Box::new(reader));
    check_magic(&mut input, &name)?;
    Ok(EventReader::new(name, input, u64::MAX))
}

/// [`read_events`] on a seekable stream of fixed length (in-memory bytes, a ranged object
/// reader): as a file, records the reader does not need are seeked past and damage is read
/// past. Reads from the stream's current position.
pub fn read_events_from_seekable(
    mut reader: impl Read + Seek + Send + 'static,
    name: impl Into<PathBuf>,
) -> Result<EventReader, RecordError> {
    let name = name.into();
    let io_err = |e| RecordError::io(&name, e);
    let start = reader.stream_position().map_err(io_err)?;
    let end = reader.seek(SeekFrom::End(0)).map_err(io_err)?;
    reader.seek(SeekFrom::Start(start)).map_err(io_err)?;
    let len = end.saturating_sub(start);
    let mut input = Input::Seekable {
        inner: Box::new(SeekFrom0 {
            inner: reader,
            start,
        }),
        len,
    };
    check_magic(&mut input, &name)?;
    Ok(EventReader::new(name, input, len))
}

/// A seekable stream whose offsets count from `start` (where the recording begins).
struct SeekFrom0<R> {
    inner: R,
    start: u64,
}

impl<R: Read> Read for SeekFrom0<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.inner.read(buf)
    }
}

impl<R: Seek> Seek for SeekFrom0<R> {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let pos = match pos {
            SeekFrom::Start(n) => SeekFrom::Start(n + self.start),
            other => other,
        };
        Ok(self.inner.seek(pos)?.saturating_sub(self.start))
    }
}

fn check_magic(input: &mut Input, name: &Path) -> Result<(), RecordError> {
    let mut magic = [0u8; 8];
    let n = read_up_to(input, &mut magic).map_err(|e| RecordError::io(name, e))?;
    if n < 8 || &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: name.to_path_buf(),
        });
    }
    Ok(())
}

impl EventReader {
    /// A reader positioned just past the magic of `input` (`file_len` bytes long, if known).
    fn new(path: PathBuf, input: Input, file_len: u64) -> EventReader {
        EventReader {
            path,
            file: BufReader::with_capacity(READ_BUF, input),
            offset: 8,
            file_len,
            record: Vec::new(),
            chunk: Vec::new(),
            pos: 0,
            chunk_offset: 8,
            zstd: None,
            lz4: None,
            channels: ChannelAccumulator::default(),
            kinds: Vec::new(),
            skipped: 0,
            done: false,
            strict: false,
            damage: Vec::new(),
            queued: None,
            chunk_times: (0, 0),
            last_good_end_ns: 0,
            record_len: 0,
            metadata: Vec::new(),
        }
    }
}

/// Message start and end time of a chunk record body whose header may be damaged.
fn chunk_times_of(body: &[u8]) -> (u64, u64) {
    let u = |i: usize| {
        body.get(i..i + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .unwrap_or(0)
    };
    (u(0), u(8))
}

/// From byte `from`, the offset of the next plausible chunk record (opcode, a length that
/// fits the file, a known compression and a compressed size that matches the length) or the
/// data end, and that chunk's message start time. Reads in 64 KiB windows.
fn find_next_record(
    file: &mut (impl Read + Seek),
    file_len: u64,
    from: u64,
) -> io::Result<Option<(u64, Option<u64>)>> {
    const WIN: usize = 64 * 1024;
    const HEAD: usize = 9 + 8 + 8 + 8 + 4 + 4 + 4 + 8; // a chunk header with "zstd"
    let mut buf = vec![0u8; WIN + HEAD];
    let mut base = from;
    while base < file_len {
        file.seek(SeekFrom::Start(base))?;
        let n = read_up_to(file, &mut buf)?;
        let b = &buf[..n];
        let scan_to = if n == buf.len() { WIN } else { n };
        for i in 0..scan_to {
            let at = base + i as u64;
            let Some(h) = b.get(i..) else { break };
            let u64_at = |k: usize| {
                h.get(k..k + 8)
                    .map(|x| u64::from_le_bytes(x.try_into().expect("8 bytes")))
            };
            match h[0] {
                op::CHUNK => {
                    let Some(len) = u64_at(1) else { continue };
                    if !(40..=MAX_CHUNK).contains(&len) || at + 9 + len > file_len {
                        continue;
                    }
                    let Some(c) = h
                        .get(9 + 28..9 + 32)
                        .map(|x| u32::from_le_bytes(x.try_into().expect("4 bytes")) as usize)
                    else {
                        continue;
                    };
                    let name_ok = match h.get(9 + 32..9 + 32 + c) {
                        Some(name) => matches!(name, b"" | b"lz4" | b"zstd"),
                        None => false,
                    };
                    if !name_ok {
                        continue;
                    }
                    if u64_at(9 + 32 + c) == Some(len - 40 - c as u64) {
                        return Ok(Some((at, u64_at(9))));
                    }
                }
                op::DATA_END
                    if u64_at(1) == Some(4)
                        && h.get(13)
                            .is_some_and(|&o| matches!(o, 0x02..=0x0E) && o != op::CHUNK) =>
                {
                    return Ok(Some((at, None)));
                }
                _ => {}
            }
        }
        base += WIN as u64;
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::collections::HashMap;
    use std::io::BufWriter;

    use mcap::records::MessageHeader;
    use mcap::{Compression, WriteOptions};
    use proptest::prelude::*;

    use super::*;
    use crate::event::{Diagnostic, DiagnosticKind};
    use crate::recording::live_file::Lz4Checksums;
    use crate::recording::schema::schema_bytes;
    use crate::recording::writer::{diagnostic_to_pb, ChunkCompression, Recorder, RecorderConfig};

    /// The reader before the fast path: `mcap::io::MessageReader` and prost. The oracle.
    fn reference_events(path: &Path) -> Vec<Result<RecordedEvent, RecordError>> {
        let mut kinds: HashMap<u16, Kind> = HashMap::new();
        let mut out = Vec::new();
        for item in open_messages(path).expect("open") {
            match item {
                Ok(msg) => {
                    let kind = *kinds
                        .entry(msg.channel.id)
                        .or_insert_with(|| Kind::of_topic(&msg.channel.topic));
                    let ev = match kind {
                        Kind::Accel => {
                            decode_sample_prost_in(&msg.data, msg.log_time, msg.publish_time)
                                .map(|s| RecordedEvent::Source(SourceEvent::Sample(s)))
                        }
                        k => decode_event(k, msg.log_time, msg.publish_time, &msg.data),
                    };
                    out.extend(ev.map(Ok));
                }
                Err(e) => {
                    out.push(Err(truncation_error(path, e.to_string())));
                    break;
                }
            }
        }
        out
    }

    /// Events, with errors reduced to where they say the file stops being readable.
    fn comparable(
        items: Vec<Result<RecordedEvent, RecordError>>,
    ) -> Vec<Result<RecordedEvent, String>> {
        items
            .into_iter()
            .map(|i| {
                i.map_err(|e| match e {
                    RecordError::Truncated {
                        valid_end,
                        file_len,
                        ..
                    } => format!("truncated at {valid_end} of {file_len}"),
                    e => e.to_string(),
                })
            })
            .collect()
    }

    /// The fast reader's items, checked to be the same through `for_each_event` as through
    /// the iterator.
    /// Strict, as the reference stops at the first damage; a file cut exactly between two
    /// records is an error for the fast reader only (the reference ends there quietly), so
    /// that error is left out of the comparison.
    fn fast_events(path: &Path) -> Vec<Result<RecordedEvent, String>> {
        let mut items = comparable(read_events(path).expect("open").strict(true).collect());
        let at_boundary = |items: &[Result<RecordedEvent, String>]| {
            items.last().is_some_and(|l| {
                l.as_ref().is_err_and(|e| {
                    let len = std::fs::metadata(path).unwrap().len();
                    e == &format!("truncated at {len} of {len}")
                })
            })
        };
        if at_boundary(&items) {
            items.pop();
        }
        let mut each = Vec::new();
        let end = read_events(path)
            .expect("open")
            .strict(true)
            .for_each_event(|ev| each.push(Ok(ev.clone())));
        each.extend(end.err().map(Err));
        let mut each = comparable(each);
        if at_boundary(&each) {
            each.pop();
        }
        assert_eq!(each, items, "{}: for_each_event", path.display());
        items
    }

    fn assert_same_as_reference(path: &Path) -> usize {
        let fast = fast_events(path);
        let mut slow = comparable(reference_events(path));
        // A cut that leaves only a record's opcode and length (no byte of its body): the fast
        // reader reports the truncation, the `mcap` crate's reader stops there without an
        // error. Every event is the same; the fast reader is the stricter.
        if fast.len() == slow.len() + 1 && slow.last().is_none_or(|e| e.is_ok()) {
            if let Some(Err(e)) = fast.last() {
                let at: u64 = e
                    .strip_prefix("truncated at ")
                    .and_then(|r| r.split(' ').next())
                    .and_then(|n| n.parse().ok())
                    .expect("a truncation error");
                let len = std::fs::metadata(path).unwrap().len();
                assert!(
                    len - at <= 9,
                    "{}: events differ beyond a bare record header (cut at {len}, valid to {at})",
                    path.display()
                );
                slow.push(fast.last().unwrap().clone());
            }
        }
        assert_eq!(fast.len(), slow.len(), "{}", path.display());
        for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
            assert_eq!(a, b, "{} item {i}", path.display());
        }
        fast.len()
    }

    fn sample(i: u64) -> Sample {
        Sample {
            seq: i,
            daq_time_us: (i % 5 != 0).then_some(i * 1000),
            host_time_ns: 1_797_120_000_000_000_000 + i as i64 * 1_000_000 - 5_000,
            mono_time_ns: 5_000_000_000 + i * 1_000_000,
            az_mps2: if i == 3 { -0.0 } else { i as f64 * 0.001 - 2.5 },
            ax_mps2: (i % 3 == 0).then_some(0.25 * i as f64),
            ay_mps2: (i % 4 == 0).then_some(-1e-300),
        }
    }

    /// A recorder file with samples, markers, diagnostics and results, small chunks.
    fn recorder_file(dir: &Path, compression: ChunkCompression) -> PathBuf {
        let cfg = RecorderConfig {
            compression,
            output_dir: dir.to_path_buf(),
            vehicle: "eq".into(),
            min_free_bytes: 0,
            resume_margin_bytes: 0,
            chunk_size_bytes: 4096,
            ..RecorderConfig::default()
        };
        let mut rec = Recorder::create(&cfg, &BTreeMap::new()).unwrap();
        for i in 0..3000 {
            rec.write_event(&SourceEvent::Sample(sample(i))).unwrap();
            if i % 500 == 7 {
                let m = Marker {
                    time_s: i as f64 * 1e-3,
                    label: format!("segment {i}"),
                };
                rec.write_event(&SourceEvent::Marker(m)).unwrap();
            }
            if i % 700 == 11 {
                let d = Diagnostic {
                    mono_time_ns: i,
                    kind: DiagnosticKind::Gap {
                        after_seq: i,
                        missing: 3,
                    },
                    detail: "gap".into(),
                };
                rec.write_event(&SourceEvent::Diagnostic(d)).unwrap();
                rec.write_result(i as i64, &format!("{{\"segment\":{i}}}"))
                    .unwrap();
            }
        }
        let files = rec.finish().unwrap();
        assert_eq!(files.len(), 1);
        files[0].clone()
    }

    /// A file written with the crate directly: one compression, chunked or not, an unknown
    /// topic and an undecodable sample.
    fn crate_file(path: &Path, compression: Option<Compression>, chunks: bool) {
        let f = File::create(path).unwrap();
        let mut w = WriteOptions::new()
            .compression(compression)
            .use_chunks(chunks)
            .chunk_size(Some(3000))
            .create(BufWriter::new(f))
            .unwrap();
        let pb = schema_bytes();
        let none = BTreeMap::new();
        let s = w
            .add_schema("springride.AccelSample", "protobuf", &pb)
            .unwrap();
        let d = w
            .add_schema("springride.Diagnostic", "protobuf", &pb)
            .unwrap();
        let accel = w.add_channel(s, TOPIC_ACCEL, "protobuf", &none).unwrap();
        let other = w.add_channel(0, "/other", "raw", &none).unwrap();
        let diag = w
            .add_channel(d, TOPIC_DIAGNOSTICS, "protobuf", &none)
            .unwrap();
        let res = w.add_channel(0, TOPIC_RESULTS, "json", &none).unwrap();
        let put = |w: &mut mcap::Writer<BufWriter<File>>, ch: u16, seq: u32, data: &[u8]| {
            let h = MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: seq as u64 * 7,
                publish_time: 0,
            };
            w.write_to_known_channel(&h, data).unwrap();
        };
        for i in 0..1000u32 {
            let smp = sample(i as u64);
            let pb = AccelSamplePb::from(&smp);
            put(&mut w, accel, i, &pb.encode_to_vec());
            if i % 100 == 0 {
                put(&mut w, other, i, b"opaque");
                put(&mut w, accel, i, &[0xff, 0xff]); // not a sample: skipped
                put(&mut w, res, i, b"{\"ok\":true}");
                let dg = Diagnostic {
                    mono_time_ns: i as u64,
                    kind: DiagnosticKind::CanError {
                        class: "bus-off".into(),
                    },
                    detail: String::new(),
                };
                put(&mut w, diag, i, &diagnostic_to_pb(&dg).encode_to_vec());
                // Unknown diagnostic kind: skipped.
                let mut bad = diagnostic_to_pb(&dg);
                bad.kind = "nope".into();
                put(&mut w, diag, i, &bad.encode_to_vec());
            }
        }
        w.finish().unwrap();
    }

    /// Cut the file at many places. Both readers report the same offset; the fast reader
    /// yields exactly the messages of complete chunks (the reference may also yield leading
    /// records of a cut chunk when they can be decoded, e.g. of an uncompressed chunk).
    /// The items of `bytes` (named `name`) through the stream readers: a plain `Read` that
    /// returns at most 7 bytes per call (as a network body may), and a `Read + Seek` that
    /// starts after a prefix it must not count.
    fn stream_items(
        bytes: &[u8],
        name: &Path,
        strict: bool,
    ) -> [Vec<Result<RecordedEvent, String>>; 2] {
        struct Dribble(std::io::Cursor<Vec<u8>>);
        impl Read for Dribble {
            fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
                let n = buf.len().min(7);
                self.0.read(&mut buf[..n])
            }
        }
        let plain = read_events_from(Dribble(std::io::Cursor::new(bytes.to_vec())), name);
        let mut prefixed = b"junk".to_vec();
        prefixed.extend_from_slice(bytes);
        let mut cursor = std::io::Cursor::new(prefixed);
        cursor.set_position(4);
        let seek = read_events_from_seekable(cursor, name);
        [plain, seek].map(|r| match r {
            Ok(r) => comparable(r.strict(strict).collect()),
            Err(e) => comparable(vec![Err(e)]),
        })
    }

    /// Items with what only a length-knowing reader can say (a truncation's file length)
    /// left out.
    fn without_len(items: &[Result<RecordedEvent, String>]) -> Vec<Result<RecordedEvent, String>> {
        items
            .iter()
            .map(|i| match i {
                Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d))) => {
                    let mut d = d.clone();
                    if let DiagnosticKind::Truncated { file_len, .. } = &mut d.kind {
                        *file_len = 0;
                        d.detail = d.detail.split(" of ").next().unwrap_or("").to_string();
                    }
                    Ok(RecordedEvent::Source(SourceEvent::Diagnostic(d)))
                }
                Ok(e) => Ok(e.clone()),
                Err(m) => Err(m.split(" of ").next().unwrap_or("").to_string()),
            })
            .collect()
    }

    #[test]
    fn stream_readers_give_the_file_readers_items() {
        let dir = tempfile::tempdir().unwrap();
        let path = recorder_file(dir.path(), ChunkCompression::Zstd);
        let bytes = std::fs::read(&path).unwrap();
        let file_md = {
            let mut r = read_events(&path).unwrap();
            r.by_ref().for_each(drop);
            r.metadata().to_vec()
        };
        assert!(
            file_md.iter().any(|m| m.name == "springride"),
            "metadata kept"
        );
        let mut r = read_events_from(std::io::Cursor::new(bytes.clone()), "s.mcap").unwrap();
        r.by_ref().for_each(drop);
        assert_eq!(r.metadata(), &file_md[..]);
        let cut = dir.path().join("cut.mcap");
        // Cut anywhere: the same events, damage and errors (a plain stream cannot know the
        // length it was cut from).
        let cuts = (9..bytes.len())
            .step_by(bytes.len() / 23)
            .chain([bytes.len() - 1, bytes.len()]);
        for n in cuts {
            std::fs::write(&cut, &bytes[..n]).unwrap();
            for strict in [false, true] {
                let want = comparable(read_events(&cut).unwrap().strict(strict).collect());
                let [plain, seek] = stream_items(&bytes[..n], &cut, strict);
                assert_eq!(seek, want, "seekable, cut at {n}, strict {strict}");
                assert_eq!(
                    without_len(&plain),
                    without_len(&want),
                    "plain, cut at {n}, strict {strict}"
                );
            }
        }
        // A flipped byte: the seekable stream reads past it as the file reader does; so does
        // a plain stream unless the reader had to search for the next record (it cannot go
        // back), when it ends there as at a cut, with the same events up to it. (A damaged
        // schema or channel record stops every reader; only a file can name its valid end by
        // walking it again, so there the events before the error are compared.)
        let ok_prefix = |items: &[Result<RecordedEvent, String>]| -> Vec<RecordedEvent> {
            items.iter().map_while(|i| i.clone().ok()).collect()
        };
        for at in (8..bytes.len()).step_by(bytes.len() / 17) {
            let mut bad = bytes.clone();
            bad[at] ^= 0x5a;
            std::fs::write(&cut, &bad).unwrap();
            let mut file = read_events(&cut).unwrap();
            let want = comparable(file.by_ref().collect());
            let [plain, seek] = stream_items(&bad, &cut, false);
            let stopped = want.iter().any(|i| i.is_err());
            if stopped {
                assert_eq!(
                    ok_prefix(&seek),
                    ok_prefix(&want),
                    "seekable, byte {at} flipped"
                );
                assert!(
                    seek.last().is_some_and(|l| l.is_err()),
                    "seekable, byte {at}"
                );
            } else {
                assert_eq!(seek, want, "seekable, byte {at} flipped");
            }
            let resynced = file.damage().iter().any(|d| {
                matches!(d, ReadDamage::CorruptChunk { reason, .. } if reason.starts_with("unreadable record"))
            });
            if !resynced && !stopped {
                assert_eq!(plain, want, "plain, byte {at} flipped");
                continue;
            }
            let samples = |items: &[Result<RecordedEvent, String>]| -> Vec<RecordedEvent> {
                items
                    .iter()
                    .filter_map(|i| match i {
                        Ok(e @ RecordedEvent::Source(SourceEvent::Sample(_))) => Some(e.clone()),
                        _ => None,
                    })
                    .collect()
            };
            let (p, w) = (samples(&plain), samples(&want));
            assert!(
                p.len() <= w.len() && w[..p.len()] == p[..],
                "plain, byte {at} flipped"
            );
        }
        let e = read_events_from(&b"not an mcap file"[..], "x.mcap")
            .err()
            .unwrap();
        assert!(matches!(e, RecordError::NotMcap { .. }), "{e}");
    }

    fn check_truncations(path: &Path, dir: &Path, step: usize, exact: bool) {
        let full = std::fs::read(path).unwrap();
        let cut = dir.join("cut.mcap");
        let mut cuts: Vec<usize> = (8..full.len()).step_by(step).collect();
        cuts.extend([full.len() - 1, full.len() - 8, full.len() / 2]);
        for n in cuts {
            std::fs::write(&cut, &full[..n]).unwrap();
            if exact {
                assert_same_as_reference(&cut);
                continue;
            }
            let mut fast = fast_events(&cut);
            let mut slow = comparable(reference_events(&cut));
            let err = |v: &mut Vec<Result<RecordedEvent, String>>| {
                v.last()
                    .is_some_and(|e| e.is_err())
                    .then(|| v.pop())
                    .flatten()
            };
            assert_eq!(err(&mut fast), err(&mut slow), "cut at {n}");
            assert!(
                fast.len() <= slow.len() && slow[..fast.len()] == fast[..],
                "cut at {n}"
            );
        }
    }

    /// One LZ4 frame of `data` at the default level, with both xxHash checksums or neither.
    fn lz4_frame(data: &[u8], checksum: bool) -> Vec<u8> {
        let checksums = Lz4Checksums {
            block: checksum,
            content: checksum,
        };
        crate::recording::live_file::lz4_frame(data, 0, checksums, Vec::new()).unwrap()
    }

    #[test]
    fn lz4_chunk_is_exactly_one_whole_frame() {
        // Linked blocks: 300 kB of varied bytes span several 64 KiB blocks.
        let data: Vec<u8> = (0..300_000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 ^ (i / 7) as u8)
            .collect();
        let mut out = Vec::new();
        for checksum in [true, false] {
            let frame = lz4_frame(&data, checksum);
            lz4_frame_decompress(&frame, data.len(), &mut out).unwrap();
            assert!(out == data, "checksum {checksum}");
            let msg = |r: McapResult<()>| match r {
                Err(McapError::DecompressionError(m)) => m,
                other => panic!("{other:?}"),
            };
            // Cut short anywhere: an error, never a short chunk.
            for cut in [4, 7, 100, frame.len() / 2, frame.len() - 1] {
                let r = lz4_frame_decompress(&frame[..cut], data.len(), &mut out);
                let m = msg(r);
                assert!(m.starts_with("lz4: "), "cut {cut}: {m}");
            }
            // Bytes after the end mark.
            let mut longer = frame.clone();
            longer.extend_from_slice(&[0, 1, 2]);
            let r = lz4_frame_decompress(&longer, data.len(), &mut out);
            let m = msg(r);
            assert!(
                m.contains("frame incomplete or longer than the chunk"),
                "{m}"
            );
            // More output than the header's size.
            let r = lz4_frame_decompress(&frame, data.len() - 1, &mut out);
            let m = msg(r);
            assert!(m.contains("longer than the chunk's 299999 bytes"), "{m}");
        }
        // A flipped byte in the content is caught by the frame's content checksum.
        let mut bad = lz4_frame(&data, true);
        let n = bad.len();
        bad[n - 2] ^= 0x40;
        assert!(lz4_frame_decompress(&bad, data.len(), &mut out).is_err());
    }

    #[test]
    fn fast_reader_matches_message_reader_on_recorder_file() {
        for c in [ChunkCompression::Lz4, ChunkCompression::Zstd] {
            let dir = tempfile::tempdir().unwrap();
            let path = recorder_file(dir.path(), c);
            let bytes = std::fs::read(&path).unwrap();
            let name = format!("{c:?}").to_lowercase();
            assert!(
                bytes.windows(name.len()).any(|w| w == name.as_bytes()),
                "{name} chunks"
            );
            let n = assert_same_as_reference(&path);
            let evs: Vec<_> = read_events(&path).unwrap().map(Result::unwrap).collect();
            assert_eq!(evs.len(), n);
            let count = |f: fn(&RecordedEvent) -> bool| evs.iter().filter(|e| f(e)).count();
            assert_eq!(
                count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Sample(_)))),
                3000
            );
            assert_eq!(
                count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Marker(_)))),
                6
            );
            assert_eq!(
                count(|e| matches!(e, RecordedEvent::Source(SourceEvent::Diagnostic(_)))),
                5
            );
            assert_eq!(count(|e| matches!(e, RecordedEvent::Result { .. })), 5);
            check_truncations(&path, dir.path(), 997, true);
        }
    }

    #[test]
    fn fast_reader_matches_message_reader_on_every_chunk_layout() {
        let dir = tempfile::tempdir().unwrap();
        for (name, comp, chunks) in [
            ("zstd", Some(Compression::Zstd), true),
            ("lz4", Some(Compression::Lz4), true),
            ("none", None, true),
            ("unchunked", None, false),
        ] {
            let path = dir.path().join(format!("{name}.mcap"));
            crate_file(&path, comp, chunks);
            let mut r = read_events(&path).unwrap();
            let n = r.by_ref().map(Result::unwrap).count();
            assert_eq!(n, 1000 + 10 * 2, "{name}");
            assert_eq!(
                r.skipped(),
                10 * 3,
                "{name}: unknown topic, bad sample, bad diagnostic"
            );
            assert_same_as_reference(&path);
            check_truncations(&path, dir.path(), 1499, name == "zstd");
        }
    }

    #[test]
    fn corrupt_chunk_is_an_error_naming_the_chunk() {
        let dir = tempfile::tempdir().unwrap();
        let path = recorder_file(dir.path(), ChunkCompression::default());
        let mut bytes = std::fs::read(&path).unwrap();
        // Flip a byte in the middle of the first chunk's compressed data.
        let first_chunk = (8..bytes.len())
            .scan(8usize, |pos, _| {
                let p = *pos;
                let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
                *pos = p + 9 + len;
                Some((p, bytes[p]))
            })
            .find(|&(_, op)| op == op::CHUNK)
            .unwrap()
            .0;
        bytes[first_chunk + 200] ^= 0x55;
        std::fs::write(&path, &bytes).unwrap();
        let items: Vec<_> = read_events(&path).unwrap().strict(true).collect();
        assert!(items[..items.len() - 1].iter().all(Result::is_ok));
        match items.last().unwrap() {
            Err(RecordError::Truncated {
                valid_end, reason, ..
            }) => {
                assert_eq!(*valid_end, first_chunk as u64, "{reason}");
                assert!(
                    reason.contains(&format!("chunk at byte {first_chunk}")),
                    "{reason}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    /// Not strict: the corrupt chunk is skipped with a `corrupt_chunk` diagnostic naming its
    /// offset, and every other sample is read (the file was written with 4 KiB chunks).
    #[test]
    fn corrupt_chunk_is_skipped_and_reading_goes_on() {
        let dir = tempfile::tempdir().unwrap();
        let path = recorder_file(dir.path(), ChunkCompression::default());
        let good: Vec<u64> = read_events(&path)
            .unwrap()
            .filter_map(|e| match e.unwrap() {
                RecordedEvent::Source(SourceEvent::Sample(s)) => Some(s.seq),
                _ => None,
            })
            .collect();
        let mut bytes = std::fs::read(&path).unwrap();
        let mut chunks = Vec::new();
        let mut p = 8;
        while p + 9 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
            if bytes[p] == op::CHUNK {
                chunks.push((p, len));
            }
            if bytes[p] == op::DATA_END {
                break;
            }
            p += 9 + len;
        }
        let (at, len) = chunks[2];
        bytes[at + 9 + len - 20] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let mut r = read_events(&path).unwrap();
        let mut seqs = Vec::new();
        let mut diags = Vec::new();
        for e in r.by_ref() {
            match e.unwrap() {
                RecordedEvent::Source(SourceEvent::Sample(s)) => seqs.push(s.seq),
                RecordedEvent::Source(SourceEvent::Diagnostic(d)) => diags.push(d.kind),
                _ => {}
            }
        }
        let lost: Vec<u64> = good.iter().copied().filter(|s| !seqs.contains(s)).collect();
        assert!(!lost.is_empty() && lost.len() < 200, "{} lost", lost.len());
        // The lost samples are one contiguous run: exactly that chunk's.
        assert_eq!(lost.last().unwrap() - lost[0] + 1, lost.len() as u64);
        assert!(
            diags.iter().any(
                |k| matches!(k, DiagnosticKind::CorruptChunk { offset, .. } if *offset == at as u64)
            ),
            "{diags:?}"
        );
        assert_eq!(r.damage().len(), 1, "{:?}", r.damage());
    }

    fn bits(s: &Sample) -> (u64, Option<u64>, i64, u64, u64, Option<u64>, Option<u64>) {
        (
            s.seq,
            s.daq_time_us,
            s.host_time_ns,
            s.mono_time_ns,
            s.az_mps2.to_bits(),
            s.ax_mps2.map(f64::to_bits),
            s.ay_mps2.map(f64::to_bits),
        )
    }

    proptest! {
        /// Every sample prost encodes decodes bit for bit by hand.
        #[test]
        fn hand_decoder_matches_prost(
            seq in any::<u64>(), daq in any::<Option<u64>>(), host in any::<i64>(),
            mono in any::<u64>(), az in any::<u64>(), ax in any::<Option<u64>>(),
            ay in any::<Option<u64>>(),
        ) {
            let s = Sample {
                seq, daq_time_us: daq, host_time_ns: host, mono_time_ns: mono,
                az_mps2: f64::from_bits(az), ax_mps2: ax.map(f64::from_bits),
                ay_mps2: ay.map(f64::from_bits),
            };
            let bytes = AccelSamplePb::from(&s).encode_to_vec();
            let hand = decode_sample(&bytes).expect("hand decoder takes what prost writes");
            prop_assert_eq!(bits(&hand), bits(&s));
            prop_assert_eq!(bits(&hand), bits(&decode_sample_prost(&bytes).unwrap()));
        }

        /// On arbitrary bytes the hand decoder either agrees with prost or declines.
        #[test]
        fn hand_decoder_never_disagrees_with_prost(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            if let Some(hand) = decode_sample(&bytes) {
                let pb = decode_sample_prost(&bytes);
                prop_assert!(pb.is_some(), "prost rejects what the hand decoder took");
                prop_assert_eq!(bits(&hand), bits(&pb.unwrap()));
            }
        }
    }

    /// Fields out of field-number order, repeated (the last counts) or after the in-order run
    /// decode as prost does (the straight-line fast path hands over to the key loop).
    #[test]
    fn hand_decoder_out_of_order_and_repeated_fields() {
        let s = Sample {
            seq: 300,
            daq_time_us: Some(7),
            host_time_ns: -5,
            mono_time_ns: 1 << 40,
            az_mps2: 1.5,
            ax_mps2: Some(-2.0),
            ay_mps2: None,
        };
        let varint_field = |key: u8, v: u64| {
            let mut f = vec![key];
            prost::encoding::encode_varint(v, &mut f);
            f
        };
        let double_field = |key: u8, v: f64| [&[key][..], &v.to_le_bytes()].concat();
        let fields = [
            varint_field(KEY_SEQ, s.seq),
            varint_field(KEY_DAQ_TIME_US, 7),
            varint_field(KEY_HOST_TIME_NS, s.host_time_ns as u64),
            varint_field(KEY_MONO_TIME_NS, s.mono_time_ns),
            double_field(KEY_AZ_MPS2, s.az_mps2),
            double_field(KEY_AX_MPS2, -2.0),
        ];
        // Reversed; then in order with `seq` again at the end.
        let reversed: Vec<u8> = fields.iter().rev().flatten().copied().collect();
        let mut repeated: Vec<u8> = fields.iter().flatten().copied().collect();
        repeated.extend(varint_field(KEY_SEQ, 9));
        for bytes in [reversed, repeated] {
            let hand = decode_sample(&bytes).expect("known fields");
            let pb = decode_sample_prost(&bytes).expect("prost decodes it");
            assert_eq!(bits(&hand), bits(&pb));
        }
        let hand = decode_sample(&fields.concat()).unwrap();
        assert_eq!(bits(&hand), bits(&s));
    }

    /// Keys the recorder writes, and overlong/ten-byte varints, decode as prost does.
    #[test]
    fn hand_decoder_edge_cases() {
        let max = [
            0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01,
        ];
        assert_eq!(decode_sample(&max).unwrap().seq, u64::MAX);
        assert_eq!(decode_sample_prost(&max).unwrap().seq, u64::MAX);
        let overflow = [
            0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x02,
        ];
        assert!(decode_sample(&overflow).is_none());
        assert!(decode_sample(&[0x29, 0, 0]).is_none(), "truncated double");
        assert!(
            decode_sample(&[0x48, 1]).is_none(),
            "unknown field: prost decides"
        );
        assert_eq!(
            bits(&decode_sample(&[]).unwrap()),
            bits(&decode_sample_prost(&[]).unwrap())
        );
    }
}
