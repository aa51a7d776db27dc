//! CSV replay: the file I/O around [`crate::codec::csv::CsvDecoder`] (which holds the
//! accepted layouts, the bad-row rules and the gap rule), as a synchronous iterator of
//! [`SourceEvent`]s.
//!
//! The file is read in [`BLOCK_BYTES`] blocks straight into the decoder's buffer. Bad rows are
//! yielded as `Err(CsvError)` naming file, line and column ([`CsvError::is_row_error`]), and
//! skipped; iteration continues. An I/O error ends the iteration. Gaps become
//! [`DiagnosticKind::Gap`](crate::event::DiagnosticKind::Gap) diagnostics stamped with the
//! reader's clock and naming the file.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::clock::{SharedClock, SystemClock};
pub use crate::codec::csv::{parse_f64, CsvByteCounts, BLOCK_BYTES};
use crate::codec::csv::{CsvDecodeError, CsvDecoder, CsvItem, CsvStep};
use crate::event::{Diagnostic, SourceEvent};

/// Errors of the CSV reader; each names the file and, for data, the line and column.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("{path}: cannot open: {source}")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line}: read error: {source}")]
    Read {
        path: PathBuf,
        line: u64,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line}: header: {message}")]
    Header {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{path}: line {line}, column {column} (`{name}`): {message}: {value:?}")]
    Field {
        path: PathBuf,
        line: u64,
        /// 1-based column number.
        column: usize,
        name: &'static str,
        value: String,
        message: &'static str,
    },
    #[error("{path}: line {line}: expected {expected} fields, found {found}")]
    FieldCount {
        path: PathBuf,
        line: u64,
        expected: usize,
        found: usize,
    },
    #[error("{path}: line {line}: truncated last line (no line end): {detail}")]
    TruncatedLastLine {
        path: PathBuf,
        line: u64,
        detail: String,
    },
    #[error("{path}: line {line}: longer than {max} bytes")]
    LineTooLong {
        path: PathBuf,
        line: u64,
        max: usize,
    },
    #[error("{path}: no time column: a sample rate is required")]
    MissingSampleRate { path: PathBuf },
    #[error("{path}: sample rate {rate_hz} Hz is not in 100..=10000 Hz")]
    BadSampleRate { path: PathBuf, rate_hz: f64 },
    #[error("{path}: empty file")]
    Empty { path: PathBuf },
}

impl CsvError {
    /// A bad data row (counted and skipped), as opposed to a file that cannot be read at all.
    pub fn is_row_error(&self) -> bool {
        matches!(
            self,
            CsvError::Field { .. }
                | CsvError::FieldCount { .. }
                | CsvError::TruncatedLastLine { .. }
                | CsvError::LineTooLong { .. }
        )
    }

    /// The 1-based line of a row error.
    pub fn line(&self) -> Option<u64> {
        match self {
            CsvError::Field { line, .. }
            | CsvError::FieldCount { line, .. }
            | CsvError::TruncatedLastLine { line, .. }
            | CsvError::LineTooLong { line, .. }
            | CsvError::Read { line, .. }
            | CsvError::Header { line, .. } => Some(*line),
            _ => None,
        }
    }
}

impl CsvError {
    /// The decoder's error, naming `path`.
    pub fn at(path: &Path, e: CsvDecodeError) -> CsvError {
        let path = path.to_path_buf();
        match e {
            CsvDecodeError::Header { line, message } => CsvError::Header {
                path,
                line,
                message,
            },
            CsvDecodeError::Field {
                line,
                column,
                name,
                value,
                message,
                ..
            } => CsvError::Field {
                path,
                line,
                column,
                name,
                value,
                message,
            },
            CsvDecodeError::FieldCount {
                line,
                expected,
                found,
                ..
            } => CsvError::FieldCount {
                path,
                line,
                expected,
                found,
            },
            CsvDecodeError::TruncatedLastLine { line, cause, .. } => {
                let detail = CsvError::at(&path, *cause).to_string();
                CsvError::TruncatedLastLine { path, line, detail }
            }
            CsvDecodeError::LineTooLong { line, max, .. } => {
                CsvError::LineTooLong { path, line, max }
            }
            CsvDecodeError::MissingSampleRate => CsvError::MissingSampleRate { path },
            CsvDecodeError::BadSampleRate { rate_hz } => CsvError::BadSampleRate { path, rate_hz },
            CsvDecodeError::Empty => CsvError::Empty { path },
        }
    }
}

/// Synchronous CSV replay reader; see [`crate::codec::csv`] for the accepted layouts.
pub struct CsvReader {
    path: PathBuf,
    file: File,
    decoder: CsvDecoder,
    done: bool,
    /// Stamps the reader's gap diagnostics with host time.
    clock: SharedClock,
}

impl std::fmt::Debug for CsvReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvReader")
            .field("path", &self.path)
            .field("decoder", &self.decoder)
            .finish_non_exhaustive()
    }
}

impl CsvReader {
    /// Opens `path`; `sample_rate_hz` is required when the file has no time column and, when
    /// given, sets the nominal interval for gap detection (100–10 000 Hz). Reads the header
    /// (and, without a rate, the rows that set the nominal interval).
    pub fn open(
        path: impl AsRef<Path>,
        sample_rate_hz: Option<f64>,
    ) -> Result<CsvReader, CsvError> {
        let path = path.as_ref().to_path_buf();
        let decoder = CsvDecoder::new(sample_rate_hz).map_err(|e| CsvError::at(&path, e))?;
        let file = File::open(&path).map_err(|source| CsvError::Open {
            path: path.clone(),
            source,
        })?;
        let mut reader = CsvReader {
            path,
            file,
            decoder,
            done: false,
            clock: SystemClock::shared(),
        };
        while !reader
            .decoder
            .prepare()
            .map_err(|e| CsvError::at(&reader.path, e))?
        {
            reader.fill()?;
        }
        Ok(reader)
    }

    /// Reads the next block into the decoder (or tells it the file ended).
    fn fill(&mut self) -> Result<(), CsvError> {
        let n = loop {
            match self.file.read(self.decoder.space()) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(CsvError::Read {
                        path: self.path.clone(),
                        line: self.decoder.lines() + 1,
                        source,
                    })
                }
            }
        };
        if n == 0 {
            self.decoder.finish();
        } else {
            self.decoder.commit(n);
        }
        Ok(())
    }

    /// Stamps gap diagnostics with `clock` instead of the system clock.
    pub fn with_clock(mut self, clock: SharedClock) -> Self {
        self.clock = clock;
        self
    }

    /// Nominal sample interval used for gap detection, s (`None` until known).
    pub fn nominal_dt_s(&self) -> Option<f64> {
        self.decoder.nominal_dt_s()
    }

    /// Rows read so far (good and bad; blank and comment lines are not rows).
    pub fn rows(&self) -> u64 {
        self.decoder.rows()
    }

    /// The file's bytes read so far, by what they were.
    pub fn byte_counts(&self) -> CsvByteCounts {
        self.decoder.byte_counts()
    }
}

impl Iterator for CsvReader {
    type Item = Result<SourceEvent, CsvError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let step = match self.decoder.poll() {
                Ok(step) => step,
                Err(e) => {
                    self.done = true;
                    return Some(Err(CsvError::at(&self.path, e)));
                }
            };
            match step {
                CsvStep::Item(CsvItem::Sample(s)) => return Some(Ok(SourceEvent::Sample(s))),
                CsvStep::Item(CsvItem::BadRow(e)) => return Some(Err(CsvError::at(&self.path, e))),
                CsvStep::Item(CsvItem::Fix {
                    host_time_ns,
                    lat_deg,
                    lon_deg,
                }) => {
                    return Some(Ok(SourceEvent::Fix(Box::new(crate::event::Fix::position(
                        host_time_ns,
                        lat_deg,
                        lon_deg,
                    )))))
                }
                CsvStep::Item(CsvItem::Speed {
                    host_time_ns,
                    speed_mps,
                }) => {
                    return Some(Ok(SourceEvent::Speed(crate::event::Speed {
                        host_time_ns,
                        speed_mps,
                    })))
                }
                CsvStep::Item(CsvItem::Gap { kind, t_us }) => {
                    return Some(Ok(SourceEvent::Diagnostic(Diagnostic {
                        mono_time_ns: self.clock.mono_ns(),
                        kind,
                        detail: format!(
                            "{}: time gap before t = {:.6} s",
                            self.path.display(),
                            t_us as f64 * 1e-6
                        ),
                    })))
                }
                CsvStep::NeedData => {
                    if let Err(e) = self.fill() {
                        self.done = true;
                        return Some(Err(e));
                    }
                }
                CsvStep::End => {
                    self.done = true;
                    return None;
                }
            }
        }
    }
}
