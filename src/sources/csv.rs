//! CSV replay: `time_s,accel_mps2` (optionally with `ax`/`ay` columns) or one acceleration
//! column with a given sample rate, as a synchronous iterator of [`SourceEvent`]s.
//!
//! * Header: the first record is a header if any of its fields is not a number. Recognised
//!   names (case-insensitive): time `time_s`/`t_s`/`time`; vertical `accel_mps2`/`az_mps2`/`az`/
//!   `accel`; `ax_mps2`/`ax`; `ay_mps2`/`ay`. Without a header: 1 column = acceleration,
//!   2 = `time_s,az`, 4 = `time_s,ax,ay,az` (the serial ASCII order).
//! * Without a time column the sample rate is required and `time_s = row / rate`.
//! * Samples: `seq` = data-row index (0-based, bad rows keep their index, so they leave a hole),
//!   `daq_time_us = round(time_s · 10⁶)`; host times are 0 (a file has no reception time — the
//!   replay pacer fills them).
//! * Gaps: an interval `dt > 1.5 × nominal` gives a `Gap` diagnostic before the sample. The nominal
//!   interval is `1 / sample_rate_hz` if given, else the median of the first 8 intervals.
//! * Lines end with `\n` (a `\r` before it is dropped); fields are split at `,` and trimmed of
//!   spaces and tabs; there is no quoting (the files are numbers). Empty lines and lines whose
//!   first non-blank byte is `#` are skipped without counting as rows.
//! * Bad rows (unparsable or non-finite number, wrong field count, time not increasing, a last
//!   line cut without its line end that does not parse, a line over 1 MiB) are yielded as
//!   `Err(CsvError)` naming file, line and column ([`CsvError::is_row_error`]), and skipped;
//!   iteration continues. A last line without a line end that parses in full is a row (files
//!   written by hand often lack the final newline). An I/O error ends the iteration.
//! * Speed: the file is read in 1 MiB blocks, lines and fields are found in place and numbers
//!   parsed by `fast-float2` (the Eisel–Lemire algorithm; it accepts exactly what
//!   `str::parse::<f64>` accepts and gives the same bits — `tests/csv_fast_parse.rs` checks it);
//!   nothing is allocated per line.
//! * Memory is bounded: one 1 MiB block, and at most 9 rows looked ahead.

use std::collections::VecDeque;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::clock::{SharedClock, SystemClock};
use crate::event::Sample;
use crate::event::{Diagnostic, SourceEvent, TimeGapDetector};

/// Rows looked ahead to estimate the nominal interval when no sample rate is given.
const LOOKAHEAD_ROWS: usize = 9;
/// Read block size; also the longest line accepted.
const BLOCK_BYTES: usize = 1 << 20;
/// Most columns a layout has (time, ax, ay, az).
const MAX_COLUMNS: usize = 4;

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

/// Parse one trimmed field as `str::parse::<f64>` would (same accepted syntax, same bits).
#[inline]
pub fn parse_f64(field: &[u8]) -> Option<f64> {
    fast_float2::parse::<f64, _>(field).ok()
}

/// Trim spaces and tabs (and a stray `\r`) at both ends.
#[inline]
fn trim(mut b: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = b {
        if matches!(first, b' ' | b'\t' | b'\r') {
            b = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = b {
        if matches!(last, b' ' | b'\t' | b'\r') {
            b = rest;
        } else {
            break;
        }
    }
    b
}

/// A line to skip without counting it as a row: blank, or a `#` comment.
#[inline]
fn is_blank_or_comment(line: &[u8]) -> bool {
    // Fast path: a data row starts with a digit or sign.
    if line
        .first()
        .is_some_and(|b| b.is_ascii_digit() || *b == b'-')
    {
        return false;
    }
    match trim(line).first() {
        None => true,
        Some(b) => *b == b'#',
    }
}

/// Split `line` at commas into trimmed fields; returns the number of fields (which may exceed
/// `MAX_COLUMNS`: only the first ones are stored). A plain byte loop: fields are a few bytes,
/// shorter than a `memchr` call pays off for.
#[inline]
fn split_fields<'a>(line: &'a [u8], out: &mut [&'a [u8]; MAX_COLUMNS]) -> usize {
    let mut n = 0;
    let mut start = 0;
    for (i, &b) in line.iter().enumerate() {
        if b == b',' {
            if n < MAX_COLUMNS {
                out[n] = trim(&line[start..i]);
            }
            n += 1;
            start = i + 1;
        }
    }
    if n < MAX_COLUMNS {
        out[n] = trim(&line[start..]);
    }
    n + 1
}

/// One line of the file, as a byte range of the block buffer.
#[derive(Debug, Clone, Copy)]
struct LineRef {
    /// 1-based line number.
    line: u64,
    start: usize,
    end: usize,
    /// Ended by `\n` (false for a last line cut short).
    terminated: bool,
    /// Longer than the block: its bytes were dropped.
    too_long: bool,
}

/// Block-buffered line splitter over a file.
struct Lines {
    file: File,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    line: u64,
    /// Dropping the rest of an over-long line.
    skipping: bool,
}

impl Lines {
    fn new(file: File) -> Self {
        Lines {
            file,
            buf: vec![0; BLOCK_BYTES],
            start: 0,
            end: 0,
            eof: false,
            line: 0,
            skipping: false,
        }
    }

    fn bytes(&self, l: &LineRef) -> &[u8] {
        &self.buf[l.start..l.end]
    }

    fn next_line(&mut self) -> std::io::Result<Option<LineRef>> {
        loop {
            if let Some(i) = memchr::memchr(b'\n', &self.buf[self.start..self.end]) {
                let start = self.start;
                let mut end = start + i;
                self.start = end + 1;
                if self.skipping {
                    self.skipping = false;
                    continue;
                }
                if end > start && self.buf[end - 1] == b'\r' {
                    end -= 1;
                }
                self.line += 1;
                return Ok(Some(LineRef {
                    line: self.line,
                    start,
                    end,
                    terminated: true,
                    too_long: false,
                }));
            }
            if self.eof {
                if self.start < self.end && !self.skipping {
                    let start = self.start;
                    self.start = self.end;
                    self.line += 1;
                    return Ok(Some(LineRef {
                        line: self.line,
                        start,
                        end: self.end,
                        terminated: false,
                        too_long: false,
                    }));
                }
                self.start = self.end;
                return Ok(None);
            }
            if self.skipping {
                self.start = 0;
                self.end = 0;
            } else if self.start == 0 && self.end == self.buf.len() {
                // A whole block without a line end: report it, drop the rest of the line.
                self.skipping = true;
                self.start = 0;
                self.end = 0;
                self.line += 1;
                return Ok(Some(LineRef {
                    line: self.line,
                    start: 0,
                    end: 0,
                    terminated: true,
                    too_long: true,
                }));
            } else {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            let n = loop {
                match self.file.read(&mut self.buf[self.end..]) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(e),
                }
            };
            if n == 0 {
                self.eof = true;
            } else {
                self.end += n;
            }
        }
    }
}

/// Column layout of the file (0-based field indices).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Columns {
    time: Option<usize>,
    az: usize,
    ax: Option<usize>,
    ay: Option<usize>,
    count: usize,
}

/// One parsed data row.
#[derive(Debug, Clone, Copy)]
struct Row {
    seq: u64,
    t_us: u64,
    az: f64,
    ax: Option<f64>,
    ay: Option<f64>,
}

/// Row parsing state: layout, rate, row counter, last time.
#[derive(Debug)]
struct RowParser {
    path: PathBuf,
    cols: Columns,
    rate_hz: Option<f64>,
    next_row: u64,
    last_t_us: Option<u64>,
}

/// Synchronous CSV replay reader; see the module docs for the accepted layouts.
pub struct CsvReader {
    lines: Lines,
    parser: RowParser,
    gaps: Option<TimeGapDetector>,
    ahead: VecDeque<Result<Row, CsvError>>,
    pending: VecDeque<Result<SourceEvent, CsvError>>,
    done: bool,
    /// Stamps the reader's gap diagnostics with host time.
    clock: SharedClock,
}

impl std::fmt::Debug for CsvReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvReader")
            .field("path", &self.parser.path)
            .field("cols", &self.parser.cols)
            .field("rate_hz", &self.parser.rate_hz)
            .field("next_row", &self.parser.next_row)
            .finish_non_exhaustive()
    }
}

fn header_columns(path: &Path, line: u64, names: &[String]) -> Result<Columns, CsvError> {
    let mut cols = Columns {
        time: None,
        az: usize::MAX,
        ax: None,
        ay: None,
        count: names.len(),
    };
    let header_err = |message: String| CsvError::Header {
        path: path.to_path_buf(),
        line,
        message,
    };
    for (i, name) in names.iter().enumerate() {
        let slot = match name.trim().to_ascii_lowercase().as_str() {
            "time_s" | "t_s" | "time" => &mut cols.time,
            "ax_mps2" | "ax" => &mut cols.ax,
            "ay_mps2" | "ay" => &mut cols.ay,
            "accel_mps2" | "az_mps2" | "az" | "accel" => {
                if cols.az != usize::MAX {
                    return Err(header_err(format!(
                        "column {} `{name}`: duplicate acceleration column",
                        i + 1
                    )));
                }
                cols.az = i;
                continue;
            }
            other => {
                return Err(header_err(format!(
                    "column {} `{other}`: unknown (expected time_s, accel_mps2, ax_mps2, ay_mps2)",
                    i + 1
                )))
            }
        };
        if slot.is_some() {
            return Err(header_err(format!(
                "column {} `{name}`: duplicate column",
                i + 1
            )));
        }
        *slot = Some(i);
    }
    if cols.az == usize::MAX {
        return Err(header_err("no acceleration column (accel_mps2)".into()));
    }
    Ok(cols)
}

fn positional_columns(path: &Path, line: u64, n: usize) -> Result<Columns, CsvError> {
    match n {
        1 => Ok(Columns {
            time: None,
            az: 0,
            ax: None,
            ay: None,
            count: 1,
        }),
        2 => Ok(Columns {
            time: Some(0),
            az: 1,
            ax: None,
            ay: None,
            count: 2,
        }),
        4 => Ok(Columns {
            time: Some(0),
            ax: Some(1),
            ay: Some(2),
            az: 3,
            count: 4,
        }),
        _ => Err(CsvError::Header {
            path: path.to_path_buf(),
            line,
            message: format!("{n} columns without a header (expected 1, 2 or 4)"),
        }),
    }
}

impl CsvReader {
    /// Opens `path`; `sample_rate_hz` is required when the file has no time column and, when
    /// given, sets the nominal interval for gap detection (100–10 000 Hz).
    pub fn open(
        path: impl AsRef<Path>,
        sample_rate_hz: Option<f64>,
    ) -> Result<CsvReader, CsvError> {
        let path = path.as_ref().to_path_buf();
        if let Some(r) = sample_rate_hz {
            if !(100.0..=10_000.0).contains(&r) {
                return Err(CsvError::BadSampleRate { path, rate_hz: r });
            }
        }
        let file = File::open(&path).map_err(|source| CsvError::Open {
            path: path.clone(),
            source,
        })?;
        let mut lines = Lines::new(file);
        let first = loop {
            let l = match lines.next_line() {
                Ok(Some(l)) => l,
                Ok(None) => return Err(CsvError::Empty { path }),
                Err(source) => {
                    let line = lines.line + 1;
                    return Err(CsvError::Read { path, line, source });
                }
            };
            if l.too_long {
                return Err(CsvError::Header {
                    path,
                    line: l.line,
                    message: format!("first line longer than {BLOCK_BYTES} bytes"),
                });
            }
            if !is_blank_or_comment(lines.bytes(&l)) {
                break l;
            }
        };
        let bytes = lines.bytes(&first);
        let names: Vec<String> = bytes
            .split(|b| *b == b',')
            .map(|f| String::from_utf8_lossy(trim(f)).into_owned())
            .collect();
        let has_header = bytes
            .split(|b| *b == b',')
            .any(|f| parse_f64(trim(f)).is_none());
        let cols = if has_header {
            header_columns(&path, first.line, &names)?
        } else {
            positional_columns(&path, first.line, names.len())?
        };
        if cols.time.is_none() && sample_rate_hz.is_none() {
            return Err(CsvError::MissingSampleRate { path });
        }
        let mut parser = RowParser {
            path,
            cols,
            rate_hz: sample_rate_hz,
            next_row: 0,
            last_t_us: None,
        };
        let mut ahead = VecDeque::new();
        if !has_header {
            ahead.push_back(parser.parse(lines.bytes(&first), &first));
        }
        let mut reader = CsvReader {
            lines,
            parser,
            gaps: sample_rate_hz.map(|r| TimeGapDetector::new(1e6 / r)),
            ahead,
            pending: VecDeque::new(),
            done: false,
            clock: SystemClock::shared(),
        };
        if reader.gaps.is_none() {
            reader.fill_lookahead();
        }
        Ok(reader)
    }

    /// Stamps gap diagnostics with `clock` instead of the system clock.
    pub fn with_clock(mut self, clock: SharedClock) -> Self {
        self.clock = clock;
        self
    }

    /// Nominal sample interval used for gap detection, s (`None` until known).
    pub fn nominal_dt_s(&self) -> Option<f64> {
        self.gaps.as_ref().map(|g| g.nominal_dt_us() * 1e-6)
    }

    /// Rows read so far (good and bad; blank and comment lines are not rows).
    pub fn rows(&self) -> u64 {
        self.parser.next_row
    }

    fn fill_lookahead(&mut self) {
        while self.ahead.len() < LOOKAHEAD_ROWS {
            match self.next_row_result() {
                Some(r) => self.ahead.push_back(r),
                None => break,
            }
        }
        let times: Vec<u64> = self
            .ahead
            .iter()
            .filter_map(|r| r.as_ref().ok().map(|r| r.t_us))
            .collect();
        let mut dts: Vec<u64> = times
            .windows(2)
            .filter(|w| w[1] > w[0])
            .map(|w| w[1] - w[0])
            .collect();
        dts.sort_unstable();
        if let Some(&median) = dts.get(dts.len() / 2) {
            self.gaps = Some(TimeGapDetector::new(median as f64));
        }
    }

    #[inline]
    fn next_row_result(&mut self) -> Option<Result<Row, CsvError>> {
        if self.done {
            return None;
        }
        loop {
            let l = match self.lines.next_line() {
                Ok(Some(l)) => l,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(source) => {
                    self.done = true;
                    return Some(Err(CsvError::Read {
                        path: self.parser.path.clone(),
                        line: self.lines.line + 1,
                        source,
                    }));
                }
            };
            if l.too_long {
                self.parser.next_row += 1;
                return Some(Err(CsvError::LineTooLong {
                    path: self.parser.path.clone(),
                    line: l.line,
                    max: BLOCK_BYTES,
                }));
            }
            let bytes = self.lines.bytes(&l);
            if is_blank_or_comment(bytes) {
                continue;
            }
            return Some(self.parser.parse(bytes, &l));
        }
    }
}

impl RowParser {
    #[inline]
    fn parse(&mut self, bytes: &[u8], l: &LineRef) -> Result<Row, CsvError> {
        let r = self.parse_fields(bytes, l.line);
        match r {
            Err(e) if !l.terminated => Err(CsvError::TruncatedLastLine {
                path: self.path.clone(),
                line: l.line,
                detail: e.to_string(),
            }),
            r => r,
        }
    }

    #[inline]
    fn parse_fields(&mut self, bytes: &[u8], line: u64) -> Result<Row, CsvError> {
        let seq = self.next_row;
        self.next_row += 1;
        let mut fields: [&[u8]; MAX_COLUMNS] = [&[]; MAX_COLUMNS];
        let n = split_fields(bytes, &mut fields);
        if n != self.cols.count {
            return Err(CsvError::FieldCount {
                path: self.path.clone(),
                line,
                expected: self.cols.count,
                found: n,
            });
        }
        let path = &self.path;
        let err = |idx: usize, name: &'static str, message: &'static str| CsvError::Field {
            path: path.clone(),
            line,
            column: idx + 1,
            name,
            value: String::from_utf8_lossy(fields[idx]).into_owned(),
            message,
        };
        let field = |idx: usize, name: &'static str| -> Result<f64, CsvError> {
            match parse_f64(fields[idx]) {
                Some(v) if v.is_finite() => Ok(v),
                Some(_) => Err(err(idx, name, "not finite")),
                None => Err(err(idx, name, "not a number")),
            }
        };
        let t_us = match self.cols.time {
            Some(i) => {
                let t = field(i, "time_s")?;
                let t_us = (t * 1e6).round();
                if t_us < 0.0 || t_us >= u64::MAX as f64 {
                    return Err(err(i, "time_s", "negative or out of range"));
                }
                let t_us = t_us as u64;
                if self.last_t_us.is_some_and(|last| t_us <= last) {
                    return Err(err(i, "time_s", "time does not increase"));
                }
                t_us
            }
            // Validated in `open`: a file without a time column has a sample rate.
            None => (seq as f64 * 1e6 / self.rate_hz.unwrap_or(1000.0)).round() as u64,
        };
        let az = field(self.cols.az, "accel_mps2")?;
        let ax = self.cols.ax.map(|i| field(i, "ax_mps2")).transpose()?;
        let ay = self.cols.ay.map(|i| field(i, "ay_mps2")).transpose()?;
        self.last_t_us = Some(t_us);
        Ok(Row {
            seq,
            t_us,
            az,
            ax,
            ay,
        })
    }
}

impl Iterator for CsvReader {
    type Item = Result<SourceEvent, CsvError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if let Some(ev) = self.pending.pop_front() {
            return Some(ev);
        }
        let row = match self.ahead.pop_front() {
            Some(r) => r,
            None => self.next_row_result()?,
        };
        let row = match row {
            Ok(row) => row,
            Err(e) => return Some(Err(e)),
        };
        let sample = SourceEvent::Sample(Sample {
            seq: row.seq,
            daq_time_us: Some(row.t_us),
            host_time_ns: 0,
            mono_time_ns: 0,
            az_mps2: row.az,
            ax_mps2: row.ax,
            ay_mps2: row.ay,
        });
        if let Some(kind) = self.gaps.as_mut().and_then(|g| g.check(row.seq, row.t_us)) {
            self.pending.push_back(Ok(sample));
            return Some(Ok(SourceEvent::Diagnostic(Diagnostic {
                mono_time_ns: self.clock.mono_ns(),
                kind,
                detail: format!(
                    "{}: time gap before t = {:.6} s",
                    self.parser.path.display(),
                    row.t_us as f64 * 1e-6
                ),
            })));
        }
        Some(Ok(sample))
    }
}
