//! MCAP record framing (spec: magic, then `opcode u8 | length u64 LE | body`): the opcodes and
//! sizes the readers share, the top-level record walker ([`scan_records`]) that finds where a
//! (possibly truncated) file stops being readable, and the search for the next plausible
//! chunk after damage. No decompression here (that is the `chunk` module).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{op, Metadata};

use super::error::RecordError;
use super::input::read_up_to;

/// MCAP magic, at both ends of a complete file.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
pub(super) const OP_FOOTER: u8 = 0x02;
pub(super) const OP_METADATA: u8 = 0x0C;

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
    /// Byte offset just past the data end record (where the summary section starts), when
    /// the walk got there: every message of the file is before it.
    pub data_end: Option<u64>,
}

/// Footer record (opcode, length 20, body) and closing magic: a complete file's last bytes.
pub(super) const FOOTER_TAIL: usize = 9 + 20 + 8;

/// The footer in a file's last [`FOOTER_TAIL`] bytes, if they are a footer record and the
/// closing magic (a file cut anywhere before its end has none).
pub(super) fn footer_of_tail(tail: &[u8; FOOTER_TAIL]) -> Option<mcap::records::Footer> {
    let u = |i: usize| u64::from_le_bytes(tail[i..i + 8].try_into().expect("8 bytes"));
    (tail[0] == OP_FOOTER && u(1) == 20 && &tail[29..] == MCAP_MAGIC).then(|| {
        mcap::records::Footer {
            summary_start: u(9),
            summary_offset_start: u(17),
            summary_crc: u32::from_le_bytes(tail[25..29].try_into().expect("4 bytes")),
        }
    })
}

pub(super) fn valid_opcode(op: u8) -> bool {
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
        if op == op::DATA_END {
            info.data_end = Some(end);
        }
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

/// Largest chunk (uncompressed) the reader accepts.
pub(super) const MAX_CHUNK: u64 = 1 << 30;
/// Message record header: channel id u16, sequence u32, log time u64, publish time u64.
pub(super) const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

/// Message start and end time of a chunk record body whose header may be damaged.
pub(super) fn chunk_times_of(body: &[u8]) -> (u64, u64) {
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
pub(super) fn find_next_record(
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
