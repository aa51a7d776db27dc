//! candump `-l` log replay: the file I/O around [`crate::codec::candump::CandumpDecoder`]
//! (which parses the lines), decoding the frames with the same [`CanDecoder`] as the live
//! source, as a synchronous iterator of [`SourceEvent`]s.
//!
//! `daq_time_us` is the log timestamp (µs since the epoch, as candump writes it),
//! `host_time_ns` the same instant in ns, `mono_time_ns` the time since the log's first record.
//!
//! A line that does not parse is yielded as `Err(CandumpError::Parse { path, line, .. })` and
//! iteration continues with the next line (count and skip); an I/O error ends the iteration.

use std::collections::VecDeque;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use socketcan::dump::ParseError;

use super::can::{CanConfig, CanDecoder, CanError, CanStats, FrameTime};
pub use crate::codec::candump::CandumpByteCounts;
use crate::codec::candump::{CandumpDecoder, CandumpStep};
use crate::event::SourceEvent;

/// Errors of candump replay; each names the file (and line).
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    #[error("cannot open candump log {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("candump log {path}: {source}")]
    Config { path: PathBuf, source: CanError },
    #[error("candump log {path}, line {line}: {source}")]
    Parse {
        path: PathBuf,
        line: u64,
        source: ParseError,
    },
    #[error("candump log {path}, line {line}: read error: {source}")]
    Io {
        path: PathBuf,
        line: u64,
        source: std::io::Error,
    },
}

impl CandumpError {
    /// A bad line (counted and skipped), as opposed to a log that cannot be read at all.
    pub fn is_row_error(&self) -> bool {
        matches!(self, CandumpError::Parse { .. })
    }
}

/// Replays a candump log through a [`CanDecoder`].
pub struct CandumpReader {
    path: PathBuf,
    file: File,
    lines: CandumpDecoder,
    decoder: CanDecoder,
    first_t_us: Option<u64>,
    pending: VecDeque<SourceEvent>,
    scratch: Vec<SourceEvent>,
    done: bool,
}

impl CandumpReader {
    /// Open `path`, decoding with the signal of `cfg` (its `interface` is not used: every
    /// line's frames are decoded whatever interface name they carry).
    pub fn open(path: impl AsRef<Path>, cfg: &CanConfig) -> Result<Self, CandumpError> {
        let path = path.as_ref();
        let decoder = CanDecoder::from_config(cfg).map_err(|source| CandumpError::Config {
            path: path.to_owned(),
            source,
        })?;
        Self::with_decoder(path, decoder)
    }

    /// Open `path` with an already built decoder.
    pub fn with_decoder(path: impl AsRef<Path>, decoder: CanDecoder) -> Result<Self, CandumpError> {
        let path = path.as_ref().to_owned();
        let file = File::open(&path).map_err(|source| CandumpError::Open {
            path: path.clone(),
            source,
        })?;
        Ok(CandumpReader {
            path,
            file,
            lines: CandumpDecoder::new(),
            decoder,
            first_t_us: None,
            pending: VecDeque::new(),
            scratch: Vec::new(),
            done: false,
        })
    }

    /// Decoder counts (frames, samples, error classes, malformed frames, gaps).
    pub fn stats(&self) -> &CanStats {
        self.decoder.stats()
    }

    /// Lines that did not parse.
    pub fn malformed_lines(&self) -> u64 {
        self.lines.bad_lines()
    }

    /// The log's bytes read so far, by what they were.
    pub fn byte_counts(&self) -> CandumpByteCounts {
        self.lines.byte_counts()
    }

    /// Reads the next block into the line decoder (or tells it the file ended).
    fn fill(&mut self) -> Result<(), CandumpError> {
        let n = loop {
            match self.file.read(self.lines.space()) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(CandumpError::Io {
                        path: self.path.clone(),
                        line: self.lines.lines() + 1,
                        source,
                    })
                }
            }
        };
        if n == 0 {
            self.lines.finish();
        } else {
            self.lines.commit(n);
        }
        Ok(())
    }
}

impl Iterator for CandumpReader {
    type Item = Result<SourceEvent, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(ev) = self.pending.pop_front() {
                return Some(Ok(ev));
            }
            if self.done {
                return None;
            }
            let rec = match self.lines.poll() {
                CandumpStep::Record(rec) => rec,
                CandumpStep::BadLine(e) => {
                    return Some(Err(CandumpError::Parse {
                        path: self.path.clone(),
                        line: e.line,
                        source: e.source,
                    }))
                }
                CandumpStep::NeedData => {
                    if let Err(e) = self.fill() {
                        self.done = true;
                        return Some(Err(e));
                    }
                    continue;
                }
                CandumpStep::End => {
                    self.done = true;
                    return None;
                }
            };
            let first = *self.first_t_us.get_or_insert(rec.t_us);
            let t = FrameTime {
                host_time_ns: i64::try_from(rec.t_us.saturating_mul(1000)).unwrap_or(i64::MAX),
                mono_time_ns: rec.t_us.saturating_sub(first).saturating_mul(1000),
                daq_time_us: Some(rec.t_us),
            };
            self.decoder.decode(&rec.frame, t, &mut self.scratch);
            self.pending.extend(self.scratch.drain(..));
        }
    }
}
