//! Reading springride MCAP files back: events for replay/`analyze`, and a record walker that
//! finds where a (possibly truncated) file stops being readable.
//!
//! Truncated files (after `kill -9` or power loss) have no summary or footer; they are read
//! linearly with `mcap::io::MessageReader` and `skip_end_magic` (crate-notes), which yields
//! every message of every complete chunk and then one error. The walker ([`scan_records`])
//! follows the record framing of the MCAP spec (magic, then `opcode u8 | length u64 LE | body`)
//! to report the byte offset where the last complete record ends.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::Metadata;
use mcap::sans_io::LinearReaderOptions;
use prost::Message as _;

use super::mcap::{
    diagnostic_from_pb, RecordError, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_MARKERS, TOPIC_RESULTS,
};
use super::schema::{AccelSamplePb, DiagnosticPb, SegmentMarkerPb};
use crate::sample::Sample;
use crate::source::{Marker, SourceEvent};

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

/// Open a linear message reader that tolerates a missing summary / end magic.
pub fn open_messages(path: &Path) -> Result<mcap::io::MessageReader<BufReader<File>>, RecordError> {
    let mut file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let mut magic = [0u8; 8];
    let n = read_up_to(&mut file, &mut magic).map_err(|e| RecordError::io(path, e))?;
    if n < 8 || &magic != MCAP_MAGIC {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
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

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Accel,
    Diagnostic,
    Marker,
    Result,
    Unknown,
}

/// Iterator over the events of a recording (see [`read_events`]).
pub struct EventReader {
    path: PathBuf,
    inner: mcap::io::MessageReader<BufReader<File>>,
    kinds: HashMap<u16, Kind>,
    skipped: u64,
    done: bool,
}

impl EventReader {
    /// Messages that could not be decoded or were on unknown topics (counted, skipped).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    fn decode(&mut self, msg: &mcap::Message<'_>) -> Option<RecordedEvent> {
        let id = msg.channel.id;
        let kind = *self
            .kinds
            .entry(id)
            .or_insert_with(|| match msg.channel.topic.as_str() {
                TOPIC_ACCEL => Kind::Accel,
                TOPIC_DIAGNOSTICS => Kind::Diagnostic,
                TOPIC_MARKERS => Kind::Marker,
                TOPIC_RESULTS => Kind::Result,
                _ => Kind::Unknown,
            });
        let data: &[u8] = &msg.data;
        match kind {
            Kind::Accel => {
                let pb = AccelSamplePb::decode(data).ok()?;
                Some(RecordedEvent::Source(SourceEvent::Sample(Sample {
                    seq: pb.seq,
                    daq_time_us: pb.daq_time_us,
                    host_time_ns: pb.host_time_ns,
                    mono_time_ns: pb.mono_time_ns,
                    az_mps2: pb.az_mps2,
                    ax_mps2: pb.ax_mps2,
                    ay_mps2: pb.ay_mps2,
                })))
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
                time_ns: msg.log_time.min(i64::MAX as u64) as i64,
                json: String::from_utf8(data.to_vec()).ok()?,
            }),
            Kind::Unknown => None,
        }
    }
}

impl Iterator for EventReader {
    type Item = Result<RecordedEvent, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            match self.inner.next() {
                None => self.done = true,
                Some(Ok(msg)) => match self.decode(&msg) {
                    Some(ev) => return Some(Ok(ev)),
                    None => {
                        self.skipped += 1;
                        tracing::debug!(topic = %msg.channel.topic, "skipped undecodable message");
                    }
                },
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(truncation_error(&self.path, e.to_string())));
                }
            }
        }
        None
    }
}

/// Events of a recording in file order: samples, markers, diagnostics and results.
///
/// Reads complete and truncated files alike; on a truncated file the last item is
/// `Err(RecordError::Truncated { valid_end, .. })` naming where the readable part ends.
/// Memory is bounded by one chunk.
pub fn read_events(path: &Path) -> Result<EventReader, RecordError> {
    Ok(EventReader {
        path: path.to_path_buf(),
        inner: open_messages(path)?,
        kinds: HashMap::new(),
        skipped: 0,
        done: false,
    })
}
