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
    diagnostic_from_pb, RecordError, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_MARKERS, TOPIC_RESULTS,
};
use crate::event::Sample;
use crate::event::{Marker, SourceEvent};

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

/// Open a linear message reader that tolerates a missing summary / end magic.
pub fn open_messages(path: &Path) -> Result<mcap::io::MessageReader<BufReader<File>>, RecordError> {
    let mut file = open_past_magic(path)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| RecordError::io(path, e))?;
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(256 * 1024, file),
        LinearReaderOptions::default().with_skip_end_magic(true),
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
    Unknown,
}

impl Kind {
    fn of_topic(topic: &str) -> Kind {
        match topic {
            TOPIC_ACCEL => Kind::Accel,
            TOPIC_DIAGNOSTICS => Kind::Diagnostic,
            TOPIC_MARKERS => Kind::Marker,
            TOPIC_RESULTS => Kind::Result,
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
    /// Schema/channel bookkeeping, with the same checks as `mcap::MessageStream`.
    channels: ChannelAccumulator<'static>,
    /// Channel id -> kind.
    kinds: Vec<Kind>,
    skipped: u64,
    done: bool,
    /// Top-level metadata records read so far, in file order.
    metadata: Vec<Metadata>,
}

/// What an [`EventReader`] reads: a file (its length re-read when a record seems to run past
/// it, as a file being recorded grows), a seekable stream of fixed length, or a plain stream
/// (skipped records are read and dropped; a record running past its end is a truncation).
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
    /// The length of the input, if it has one (a file's as of now).
    fn len(&self) -> Option<u64> {
        match self {
            Input::File(f) => f.metadata().ok().map(|m| m.len()),
            Input::Seekable { len, .. } => Some(*len),
            Input::Stream(_) => None,
        }
    }
}

/// A message on channel `kind`, or `None` if it is not an event (unknown topic, bad payload).
fn decode_event(kind: Kind, log_time: u64, data: &[u8]) -> Option<RecordedEvent> {
    match kind {
        Kind::Accel => {
            let s = decode_sample(data).or_else(|| decode_sample_prost(data))?;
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
        Kind::Unknown | Kind::Undefined => None,
    }
}

fn decode_sample_prost(data: &[u8]) -> Option<Sample> {
    let pb = AccelSamplePb::decode(data).ok()?;
    Some(Sample {
        seq: pb.seq,
        daq_time_us: pb.daq_time_us,
        host_time_ns: pb.host_time_ns,
        mono_time_ns: pb.mono_time_ns,
        az_mps2: pb.az_mps2,
        ax_mps2: pb.ax_mps2,
        ay_mps2: pb.ay_mps2,
    })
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

/// Hand decoder of `springride.AccelSample` (what prost's derive does for the fields the
/// recorder writes, without allocating). `None` on anything else (unknown field, bad
/// varint, truncation): the caller then falls back to prost, which is authoritative.
#[inline(always)]
pub fn decode_sample(b: &[u8]) -> Option<Sample> {
    let mut s = Sample {
        seq: 0,
        daq_time_us: None,
        host_time_ns: 0,
        mono_time_ns: 0,
        az_mps2: 0.0,
        ax_mps2: None,
        ay_mps2: None,
    };
    let mut i = 0;
    while i < b.len() {
        let key = b[i];
        i += 1;
        match key {
            0x08 => s.seq = varint(b, &mut i)?,
            0x10 => s.daq_time_us = Some(varint(b, &mut i)?),
            0x18 => s.host_time_ns = varint(b, &mut i)? as i64,
            0x20 => s.mono_time_ns = varint(b, &mut i)?,
            0x29 => s.az_mps2 = fixed64(b, &mut i)?,
            0x31 => s.ax_mps2 = Some(fixed64(b, &mut i)?),
            0x39 => s.ay_mps2 = Some(fixed64(b, &mut i)?),
            _ => return None,
        }
    }
    Some(s)
}

/// Decode one LZ4 frame of `size` bytes into `out` straight from liblz4 (the `lz4` crate's
/// `Decoder` copies through its own buffer). The frame's xxHash content checksum is skipped:
/// the chunk CRC32 covers the same bytes, cheaper.
fn lz4_frame_decompress(src: &[u8], size: usize, out: &mut Vec<u8>) -> McapResult<()> {
    use lz4::liblz4::{
        LZ4FDecompressOptions, LZ4FDecompressionContext, LZ4F_createDecompressionContext,
        LZ4F_decompress, LZ4F_freeDecompressionContext, LZ4F_getErrorName, LZ4F_isError,
        LZ4F_VERSION,
    };
    let err = |code: usize| {
        // SAFETY: liblz4 returns a static NUL-terminated string for any code.
        let name = unsafe { std::ffi::CStr::from_ptr(LZ4F_getErrorName(code)) };
        McapError::DecompressionError(format!("lz4: {}", name.to_string_lossy()))
    };
    out.clear();
    out.reserve(size);
    // `reserved[0]` is `skipChecksums` in the bundled liblz4 1.10 `LZ4F_decompressOptions_t`.
    let opts = LZ4FDecompressOptions {
        stable_dst: 1,
        reserved: [1, 0, 0],
    };
    let mut ctx = LZ4FDecompressionContext(std::ptr::null_mut());
    // SAFETY: the context is created, used on valid in/out slices, and freed in this block.
    let (code, written, read) = unsafe {
        let code = LZ4F_createDecompressionContext(&mut ctx, LZ4F_VERSION);
        if LZ4F_isError(code) != 0 {
            return Err(err(code));
        }
        let (mut dn, mut sn) = (size, src.len());
        let code = LZ4F_decompress(
            ctx,
            out.spare_capacity_mut().as_mut_ptr().cast::<u8>(),
            &mut dn,
            src.as_ptr(),
            &mut sn,
            &opts,
        );
        LZ4F_freeDecompressionContext(ctx);
        (code, dn, sn)
    };
    // SAFETY: pure function of the code.
    if unsafe { LZ4F_isError(code) } != 0 {
        return Err(err(code));
    }
    // `code` = 0 once the frame is complete; more input expected otherwise.
    if code != 0 || read != src.len() {
        return Err(McapError::DecompressionError(format!(
            "lz4: frame incomplete or longer than the chunk's {size} bytes"
        )));
    }
    // SAFETY: liblz4 wrote `written` <= `size` <= capacity bytes.
    unsafe { out.set_len(written) };
    Ok(())
}

/// Decompress (or copy) a chunk's records into `out`, checking size and CRC.
fn load_chunk(
    header: &ChunkHeader,
    data: &[u8],
    out: &mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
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
        "lz4" => lz4_frame_decompress(data, size, out)?,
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
                Ok(match decode_event(kind, log_time, data) {
                    Some(ev) => Step::Event(ev),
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
        let end = self.offset + 9 + len;
        if let Input::Stream(_) = self.file.get_ref() {
            // No seeking: read the body and drop it.
            let n = io::copy(&mut (&mut self.file).take(len), &mut io::sink())?;
            return Ok(n == len);
        }
        if end > self.file_len {
            // The file may have grown since we looked.
            if let Input::File(f) = self.file.get_ref() {
                self.file_len = f.metadata()?.len();
            }
            if end > self.file_len {
                return Ok(false);
            }
        }
        self.file.seek_relative(len as i64)?;
        Ok(true)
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
                let file_len = self.file.get_ref().len().unwrap_or(self.offset);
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
                file_len: self.file.get_ref().len().unwrap_or(self.offset),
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
        let s = decode_sample(&r[MESSAGE_HEADER..len as usize])?;
        self.pos += 9 + len as usize;
        Some(s)
    }

    /// Everything but the fast path of [`Self::next_sample`]: other records of the chunk, the
    /// next top-level record, errors and the end.
    #[inline(never)]
    fn next_other(&mut self) -> Option<Result<RecordedEvent, RecordError>> {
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
                    return self.fail(McapError::UnexpectedEoc);
                };
                let len = u64::from_le_bytes(*len);
                if len > rest.len() as u64 {
                    return self.fail(McapError::UnexpectedEoc);
                }
                let body = &rest[..len as usize];
                self.pos += 9 + len as usize;
                match Self::record(&mut self.channels, &mut self.kinds, op, body) {
                    Ok(Step::Event(ev)) => return Some(Ok(ev)),
                    Ok(Step::Skipped) => self.skipped += 1,
                    Ok(Step::Nothing) => {}
                    Err(e) => return self.fail(e),
                }
            }
            // The next top-level record: header, then (for the records we use) the body.
            let mut head = [0u8; 9];
            match read_up_to(&mut self.file, &mut head) {
                Ok(9) => {}
                // EOF between records: the end (like `skip_end_magic`).
                Ok(0) => {
                    self.done = true;
                    continue 'outer;
                }
                Ok(_) => return self.fail(McapError::UnexpectedEof),
                Err(e) => return self.io_fail(e),
            }
            let opcode = head[0];
            let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            if len > MAX_CHUNK {
                return self.fail(McapError::RecordTooLarge { opcode, len });
            }
            let at = self.offset;
            if !matches!(
                opcode,
                op::CHUNK | op::SCHEMA | op::CHANNEL | op::MESSAGE | OP_METADATA
            ) {
                match self.skip_body(len) {
                    Ok(true) => {}
                    Ok(false) => return self.fail(McapError::UnexpectedEof),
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
            match self.file.read_exact(&mut self.record[..len]) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                    return self.fail(McapError::UnexpectedEof)
                }
                Err(e) => return self.io_fail(e),
            }
            self.offset += 9 + len as u64;
            let body = &self.record[..len];
            let step = match opcode {
                op::CHUNK => {
                    self.chunk_offset = at;
                    let r = match mcap::parse_record(opcode, body) {
                        Ok(Record::Chunk { header, data }) => {
                            load_chunk(&header, &data, &mut self.chunk, &mut self.zstd)
                        }
                        Ok(_) => Ok(()),
                        Err(e) => Err(e),
                    };
                    self.pos = 0;
                    if let Err(e) = r {
                        return self.fail(e);
                    }
                    continue 'outer;
                }
                // Kept for the caller (an unparsable one is skipped, as before).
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
        None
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
/// pipe): records the reader does not need are read and dropped. `name` stands for the
/// stream in errors; a truncation's `file_len` is the number of bytes read.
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
/// reader): records the reader does not need are seeked past, and a record that claims to run
/// past the end is found without reading it. Reads from the stream's current position.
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
        inner: Box::new(reader),
        len,
    };
    check_magic(&mut input, &name)?;
    Ok(EventReader::new(name, input, len))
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
            channels: ChannelAccumulator::default(),
            kinds: Vec::new(),
            skipped: 0,
            done: false,
            metadata: Vec::new(),
        }
    }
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
                        Kind::Accel => decode_sample_prost(&msg.data)
                            .map(|s| RecordedEvent::Source(SourceEvent::Sample(s))),
                        k => decode_event(k, msg.log_time, &msg.data),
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
    fn fast_events(path: &Path) -> Vec<Result<RecordedEvent, String>> {
        let items = comparable(read_events(path).expect("open").collect());
        let mut each = Vec::new();
        let end = read_events(path)
            .expect("open")
            .for_each_event(|ev| each.push(Ok(ev.clone())));
        each.extend(end.err().map(Err));
        assert_eq!(
            comparable(each),
            items,
            "{}: for_each_event",
            path.display()
        );
        items
    }

    fn assert_same_as_reference(path: &Path) -> usize {
        let fast = fast_events(path);
        let slow = comparable(reference_events(path));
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

    /// Events of `bytes` through the stream readers: a plain `Read` (dribbled in small reads)
    /// and a `Read + Seek` (in memory).
    fn stream_events(bytes: &[u8]) -> [Vec<Result<RecordedEvent, String>>; 2] {
        /// A reader that returns at most 7 bytes per call, as a network stream may.
        struct Dribble(std::io::Cursor<Vec<u8>>);
        impl Read for Dribble {
            fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
                let n = buf.len().min(7);
                self.0.read(&mut buf[..n])
            }
        }
        let plain = read_events_from(Dribble(std::io::Cursor::new(bytes.to_vec())), "s.mcap");
        let seek = read_events_from_seekable(std::io::Cursor::new(bytes.to_vec()), "s.mcap");
        [plain, seek].map(|r| match r {
            Ok(r) => comparable(r.collect()),
            Err(e) => comparable(vec![Err(e)]),
        })
    }

    #[test]
    fn stream_readers_give_the_file_readers_events_and_truncation_offsets() {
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
        for n in [
            bytes.len(),
            bytes.len() - 1,
            bytes.len() * 2 / 3,
            bytes.len() / 3,
            9,
        ] {
            let cut = dir.path().join("cut.mcap");
            std::fs::write(&cut, &bytes[..n]).unwrap();
            let want = comparable(read_events(&cut).unwrap().collect());
            let [plain, seek] = stream_events(&bytes[..n]);
            assert_eq!(seek, want, "seekable, cut at {n}");
            // A plain stream does not know the length: a truncation names the bytes read.
            let same_but_len =
                |a: &[Result<RecordedEvent, String>]| -> Vec<Result<RecordedEvent, String>> {
                    a.iter()
                        .map(|e| {
                            e.clone()
                                .map_err(|m| m.split(" of ").next().unwrap_or("").to_string())
                        })
                        .collect()
                };
            assert_eq!(
                same_but_len(&plain),
                same_but_len(&want),
                "stream, cut at {n}"
            );
        }
        let mut r = read_events_from(std::io::Cursor::new(bytes.clone()), "s.mcap").unwrap();
        r.by_ref().for_each(drop);
        assert_eq!(r.metadata(), &file_md[..]);
        let e = read_events_from(&b"not an mcap file"[..], "x.mcap")
            .err()
            .unwrap();
        assert!(matches!(e, RecordError::NotMcap { .. }), "{e}");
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
        let items: Vec<_> = read_events(&path).unwrap().collect();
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
