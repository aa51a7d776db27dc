//! Damage in a recording: what a reader could not read ([`ReadDamage`]: a truncation, a
//! skipped chunk), [`scan_damage`] to list it, and [`SkipDamage`], a reader that leaves the
//! damaged bytes out so that the `mcap` crate can read the rest (`inspect`, `recover`).

use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::sans_io::LinearReaderOptions;

use super::error::RecordError;
use super::input::open_past_magic;
use super::reader::read_events;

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

/// A linear message reader over the readable part of a file (see [`SkipDamage`]), ending at
/// `data_end` when given (the summary after it has no messages: a cut one is no loss).
pub fn open_messages_skipping(
    path: &Path,
    damage: &[ReadDamage],
    data_end: Option<u64>,
) -> Result<mcap::io::MessageReader<BufReader<SkipDamage<File>>>, RecordError> {
    let mut file = open_past_magic(path)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| RecordError::io(path, e))?;
    let mut skip = SkipDamage::new(file, damage);
    if let Some(end) = data_end {
        skip.end = skip.end.min(end);
    }
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(256 * 1024, skip),
        LinearReaderOptions::default().with_skip_end_magic(true),
    ))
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
