//! CSV samples, sans-IO: `time_s,accel_mps2` (optionally with `ax`/`ay` columns) or one
//! acceleration column with a given sample rate, from bytes to [`Sample`]s, gap notices and
//! counted bad rows. The file I/O (and the path in messages) is `sources::csv`.
//!
//! * Header: the first record is a header if any of its fields is not a number. Recognised
//!   names (case-insensitive): time `time_s`/`t_s`/`time`; vertical `accel_mps2`/`az_mps2`/`az`/
//!   `accel`; `ax_mps2`/`ax`; `ay_mps2`/`ay`. Without a header: 1 column = acceleration,
//!   2 = `time_s,az`, 4 = `time_s,ax,ay,az` (the serial ASCII order).
//! * Without a time column the sample rate is required and `time_s = row / rate`.
//! * Optional position and speed columns (by header name only): `lat_deg` and `lon_deg`
//!   (WGS 84; both or neither per row, empty cells where there is no fix, as a 1–20 Hz GPS is
//!   exported beside 1 kHz samples) give a [`CsvItem::Fix`], `speed_mps` (vehicle speed) a
//!   [`CsvItem::Speed`], both just before the row's sample, at the data time a replay gives
//!   that sample ([`DEFAULT_START_NS`] + its time). One of lat/lon alone, a latitude outside
//!   ±90°, a longitude outside ±180°, a negative speed or a non-number is a bad row.
//! * Samples: `seq` = data-row index (0-based, bad rows keep their index, so they leave a hole),
//!   `daq_time_us = round(time_s · 10⁶)`; host times are 0 (a file has no reception time — the
//!   replay pacer fills them).
//! * Gaps: an interval `dt > 1.5 × nominal` gives a [`CsvItem::Gap`] before the sample. The
//!   nominal interval is `1 / sample_rate_hz` if given, else the median of the first 8 intervals
//!   (the decoder looks up to [`LOOKAHEAD_ROWS`] rows ahead before it yields anything).
//! * Lines end with `\n` (a `\r` before it is dropped); fields are split at `,` and trimmed of
//!   spaces and tabs; there is no quoting (the files are numbers). Empty lines and lines whose
//!   first non-blank byte is `#` are skipped without counting as rows.
//! * Bad rows (unparsable or non-finite number, wrong field count, time not increasing, a last
//!   line cut without its line end that does not parse, a line over [`BLOCK_BYTES`]) are
//!   [`CsvItem::BadRow`]s naming line, byte offset and column; decoding continues. A last line
//!   without a line end that parses in full is a row (files written by hand often lack the final
//!   newline). Header, empty-input and missing-rate errors end the decoding ([`CsvDecoder::poll`]
//!   returns them as `Err`).
//! * Every input byte is accounted for in [`CsvByteCounts`] (header, rows, bad rows, skipped).
//! * Speed: input goes into one [`BLOCK_BYTES`] buffer ([`super::lines::LineBuffer`]), lines
//!   are found with `memchr` and fields in place, numbers are parsed by `fast-float2` (the
//!   Eisel–Lemire algorithm; it accepts exactly what `str::parse::<f64>` accepts and gives the
//!   same bits — `tests/formats/csv_fast_parse.rs` checks it); nothing is allocated per line.
//!   `benches/csv_parse.rs` measures it.

use std::collections::VecDeque;

use super::lines::{Line, LineBuffer, LineStep};
use crate::event::{DiagnosticKind, Sample, TimeGapDetector, DEFAULT_START_NS};

/// Rows looked ahead to estimate the nominal interval when no sample rate is given.
pub const LOOKAHEAD_ROWS: usize = 9;
/// Buffer size; a line with its line end must fit in it.
pub const BLOCK_BYTES: usize = 1 << 20;
/// Most columns a layout has (time, ax, ay, az, lat, lon, speed).
const MAX_COLUMNS: usize = 7;

/// Errors of the CSV decoder: each names the 1-based line (and, for rows, the byte offset of
/// the line's start and the column). No path: the reader adds it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvDecodeError {
    #[error("line {line}: header: {message}")]
    Header { line: u64, message: String },
    #[error("line {line}, column {column} (`{name}`): {message}: {value:?}")]
    Field {
        line: u64,
        offset: u64,
        /// 1-based column number.
        column: usize,
        name: &'static str,
        value: String,
        message: &'static str,
    },
    #[error("line {line}: expected {expected} fields, found {found}")]
    FieldCount {
        line: u64,
        offset: u64,
        expected: usize,
        found: usize,
    },
    /// A last line without a line end that does not parse; `cause` is why.
    #[error("line {line}: truncated last line (no line end): {cause}")]
    TruncatedLastLine {
        line: u64,
        offset: u64,
        #[source]
        cause: Box<CsvDecodeError>,
    },
    #[error("line {line}: longer than {max} bytes")]
    LineTooLong { line: u64, offset: u64, max: usize },
    #[error("no time column: a sample rate is required")]
    MissingSampleRate,
    #[error("sample rate {rate_hz} Hz is not in 100..=10000 Hz")]
    BadSampleRate { rate_hz: f64 },
    #[error("empty file")]
    Empty,
}

impl CsvDecodeError {
    /// A bad data row (counted and skipped), as opposed to input that cannot be decoded at all.
    pub fn is_row_error(&self) -> bool {
        matches!(
            self,
            CsvDecodeError::Field { .. }
                | CsvDecodeError::FieldCount { .. }
                | CsvDecodeError::TruncatedLastLine { .. }
                | CsvDecodeError::LineTooLong { .. }
        )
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

/// Column layout (0-based field indices).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Columns {
    time: Option<usize>,
    az: usize,
    ax: Option<usize>,
    ay: Option<usize>,
    lat: Option<usize>,
    lon: Option<usize>,
    speed: Option<usize>,
    count: usize,
}

impl Columns {
    /// Any of the position/speed columns.
    fn has_extras(&self) -> bool {
        self.lat.is_some() || self.lon.is_some() || self.speed.is_some()
    }
}

fn header_columns(line: u64, names: &[String]) -> Result<Columns, CsvDecodeError> {
    let mut cols = Columns {
        time: None,
        az: usize::MAX,
        ax: None,
        ay: None,
        lat: None,
        lon: None,
        speed: None,
        count: names.len(),
    };
    let header_err = |message: String| CsvDecodeError::Header { line, message };
    for (i, name) in names.iter().enumerate() {
        let slot = match name.trim().to_ascii_lowercase().as_str() {
            "time_s" | "t_s" | "time" => &mut cols.time,
            "ax_mps2" | "ax" => &mut cols.ax,
            "ay_mps2" | "ay" => &mut cols.ay,
            "lat_deg" => &mut cols.lat,
            "lon_deg" => &mut cols.lon,
            "speed_mps" => &mut cols.speed,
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
                    "column {} `{other}`: unknown (expected time_s, accel_mps2, ax_mps2, ay_mps2, lat_deg, lon_deg, speed_mps)",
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
    if cols.lat.is_some() != cols.lon.is_some() {
        return Err(header_err("lat_deg and lon_deg go together".into()));
    }
    Ok(cols)
}

fn positional_columns(line: u64, n: usize) -> Result<Columns, CsvDecodeError> {
    let (time, ax, ay, az) = match n {
        1 => (None, None, None, 0),
        2 => (Some(0), None, None, 1),
        4 => (Some(0), Some(1), Some(2), 3),
        _ => {
            return Err(CsvDecodeError::Header {
                line,
                message: format!("{n} columns without a header (expected 1, 2 or 4)"),
            })
        }
    };
    Ok(Columns {
        time,
        az,
        ax,
        ay,
        lat: None,
        lon: None,
        speed: None,
        count: n,
    })
}

/// Input bytes by what they were (line ends included); at the end of the input the sum is
/// every byte given to the decoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CsvByteCounts {
    /// The header line (0 for a file without one).
    pub header: u64,
    /// Rows that gave a sample.
    pub rows: u64,
    /// Bad rows, over-long lines included.
    pub bad_rows: u64,
    /// Blank and comment lines.
    pub skipped: u64,
}

impl CsvByteCounts {
    /// All bytes accounted for.
    pub fn total(&self) -> u64 {
        self.header + self.rows + self.bad_rows + self.skipped
    }
}

/// What the decoder yields, in input order.
#[derive(Debug, Clone, PartialEq)]
pub enum CsvItem {
    Sample(Sample),
    /// A time gap before the next sample (whose time is `t_us`): the reader makes it a
    /// diagnostic.
    Gap {
        kind: DiagnosticKind,
        t_us: u64,
    },
    /// A bad row, counted and skipped.
    BadRow(CsvDecodeError),
    /// A position fix of the next sample's row (`lat_deg`, `lon_deg`), at `host_time_ns`.
    Fix {
        host_time_ns: i64,
        lat_deg: f64,
        lon_deg: f64,
    },
    /// A vehicle speed of the next sample's row (`speed_mps`), at `host_time_ns`.
    Speed {
        host_time_ns: i64,
        speed_mps: f64,
    },
}

/// The position/speed cells of one row (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RowExtras {
    seq: u64,
    lat_lon_deg: Option<(f64, f64)>,
    speed_mps: Option<f64>,
}

/// One step of [`CsvDecoder::poll`].
#[derive(Debug, Clone, PartialEq)]
pub enum CsvStep {
    Item(CsvItem),
    /// Write more input (or finish it).
    NeedData,
    /// All input decoded.
    End,
}

/// Row parsing state: layout, rate, row counter, last time.
#[derive(Debug)]
struct RowParser {
    cols: Columns,
    rate_hz: Option<f64>,
    next_row: u64,
    last_t_us: Option<u64>,
    /// Position/speed cells of the rows parsed and not yet yielded (GPS layouts only).
    extras: VecDeque<RowExtras>,
}

impl RowParser {
    #[inline]
    fn parse(&mut self, bytes: &[u8], l: &Line) -> Result<Sample, CsvDecodeError> {
        match self.parse_fields(bytes, l) {
            Err(e) if !l.terminated => Err(CsvDecodeError::TruncatedLastLine {
                line: l.number,
                offset: l.offset,
                cause: Box::new(e),
            }),
            r => r,
        }
    }

    /// The fast path: the row is exactly `number,number,…` (no blanks, the layout's field
    /// count), every number finite and the time valid. `None` sends the row to
    /// [`RowParser::parse_fields`], which finds the same verdict the general way (and names the
    /// error). Same values: `fast_float2::parse` is `parse_partial` consuming the whole field,
    /// and a field here is exactly the bytes the partial parse consumed before the `,` or the
    /// line end.
    #[inline]
    fn parse_fast(&mut self, bytes: &[u8]) -> Option<Sample> {
        if self.cols.has_extras() {
            return None;
        }
        let count = self.cols.count;
        let mut v = [0.0f64; MAX_COLUMNS];
        let mut pos = 0;
        for (k, slot) in v.iter_mut().enumerate().take(count) {
            let (x, n) = fast_float2::parse_partial::<f64, _>(&bytes[pos..]).ok()?;
            if !x.is_finite() {
                return None;
            }
            *slot = x;
            pos += n;
            if k + 1 < count {
                if bytes.get(pos) != Some(&b',') {
                    return None;
                }
                pos += 1;
            }
        }
        if pos != bytes.len() {
            return None;
        }
        let seq = self.next_row;
        let t_us = match self.cols.time {
            Some(i) => {
                let t_us = (v[i] * 1e6).round();
                if t_us < 0.0 || t_us >= u64::MAX as f64 {
                    return None;
                }
                let t_us = t_us as u64;
                if self.last_t_us.is_some_and(|last| t_us <= last) {
                    return None;
                }
                t_us
            }
            None => (seq as f64 * 1e6 / self.rate_hz.unwrap_or(1000.0)).round() as u64,
        };
        self.next_row += 1;
        self.last_t_us = Some(t_us);
        Some(Sample {
            seq,
            daq_time_us: Some(t_us),
            host_time_ns: 0,
            mono_time_ns: 0,
            az_mps2: v[self.cols.az],
            ax_mps2: self.cols.ax.map(|i| v[i]),
            ay_mps2: self.cols.ay.map(|i| v[i]),
        })
    }

    #[inline]
    fn parse_fields(&mut self, bytes: &[u8], l: &Line) -> Result<Sample, CsvDecodeError> {
        if let Some(s) = self.parse_fast(bytes) {
            return Ok(s);
        }
        let (line, offset) = (l.number, l.offset);
        let seq = self.next_row;
        self.next_row += 1;
        let mut fields: [&[u8]; MAX_COLUMNS] = [&[]; MAX_COLUMNS];
        let n = split_fields(bytes, &mut fields);
        if n != self.cols.count {
            return Err(CsvDecodeError::FieldCount {
                line,
                offset,
                expected: self.cols.count,
                found: n,
            });
        }
        let err = |idx: usize, name: &'static str, message: &'static str| CsvDecodeError::Field {
            line,
            offset,
            column: idx + 1,
            name,
            value: String::from_utf8_lossy(fields[idx]).into_owned(),
            message,
        };
        let field = |idx: usize, name: &'static str| -> Result<f64, CsvDecodeError> {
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
            // Checked when the layout is set: without a time column there is a sample rate.
            None => (seq as f64 * 1e6 / self.rate_hz.unwrap_or(1000.0)).round() as u64,
        };
        let az = field(self.cols.az, "accel_mps2")?;
        let ax = self.cols.ax.map(|i| field(i, "ax_mps2")).transpose()?;
        let ay = self.cols.ay.map(|i| field(i, "ay_mps2")).transpose()?;
        if self.cols.has_extras() {
            // Empty = no value; otherwise a finite number in range.
            let cell = |idx: Option<usize>, name: &'static str, ok: fn(f64) -> bool| {
                let Some(i) = idx else { return Ok(None) };
                if fields[i].is_empty() {
                    return Ok(None);
                }
                let v = field(i, name)?;
                if ok(v) {
                    Ok(Some(v))
                } else {
                    Err(err(i, name, "out of range"))
                }
            };
            let lat = cell(self.cols.lat, "lat_deg", |v| (-90.0..=90.0).contains(&v))?;
            let lon = cell(self.cols.lon, "lon_deg", |v| (-180.0..=180.0).contains(&v))?;
            let speed_mps = cell(self.cols.speed, "speed_mps", |v| v >= 0.0)?;
            let lat_lon_deg = match (lat, lon, self.cols.lat, self.cols.lon) {
                (Some(a), Some(o), _, _) => Some((a, o)),
                (None, None, _, _) => None,
                (Some(_), None, _, Some(i)) => {
                    return Err(err(i, "lon_deg", "latitude without longitude"))
                }
                (None, Some(_), Some(i), _) => {
                    return Err(err(i, "lat_deg", "longitude without latitude"))
                }
                _ => None,
            };
            if lat_lon_deg.is_some() || speed_mps.is_some() {
                self.extras.push_back(RowExtras {
                    seq,
                    lat_lon_deg,
                    speed_mps,
                });
            }
        }
        self.last_t_us = Some(t_us);
        Ok(Sample {
            seq,
            daq_time_us: Some(t_us),
            host_time_ns: 0,
            mono_time_ns: 0,
            az_mps2: az,
            ax_mps2: ax,
            ay_mps2: ay,
        })
    }
}

/// Where the decoder is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Looking for the first line that is not blank or a comment.
    Start,
    /// Layout known, collecting rows to estimate the nominal interval.
    Lookahead,
    /// Yielding.
    Stream,
    /// A fatal error was returned.
    Failed,
}

/// The sans-IO CSV decoder; see the module docs. Feed it with [`CsvDecoder::space`] +
/// [`CsvDecoder::commit`] (or [`CsvDecoder::push`]), end with [`CsvDecoder::finish`], and take
/// items with [`CsvDecoder::poll`] until [`CsvStep::End`].
#[derive(Debug)]
pub struct CsvDecoder {
    lines: LineBuffer,
    rate_hz: Option<f64>,
    phase: Phase,
    parser: RowParser,
    gaps: Option<TimeGapDetector>,
    ahead: VecDeque<Result<Sample, CsvDecodeError>>,
    /// A sample held back behind its gap notice.
    pending: Option<Sample>,
    /// A sample held back behind its row's fix and speed (in `queued`).
    after_extras: Option<Sample>,
    /// Fix and speed items to yield before `after_extras`.
    queued: VecDeque<CsvItem>,
    counts: CsvByteCounts,
}

impl CsvDecoder {
    /// A decoder; `sample_rate_hz` is required when the input has no time column and, when
    /// given, sets the nominal interval for gap detection (100–10 000 Hz).
    pub fn new(sample_rate_hz: Option<f64>) -> Result<Self, CsvDecodeError> {
        if let Some(r) = sample_rate_hz {
            if !(100.0..=10_000.0).contains(&r) {
                return Err(CsvDecodeError::BadSampleRate { rate_hz: r });
            }
        }
        Ok(CsvDecoder {
            lines: LineBuffer::new(BLOCK_BYTES),
            rate_hz: sample_rate_hz,
            phase: Phase::Start,
            parser: RowParser {
                cols: Columns {
                    time: None,
                    az: 0,
                    ax: None,
                    ay: None,
                    lat: None,
                    lon: None,
                    speed: None,
                    count: 1,
                },
                rate_hz: sample_rate_hz,
                next_row: 0,
                last_t_us: None,
                extras: VecDeque::new(),
            },
            gaps: sample_rate_hz.map(|r| TimeGapDetector::new(1e6 / r)),
            ahead: VecDeque::new(),
            pending: None,
            after_extras: None,
            queued: VecDeque::new(),
            counts: CsvByteCounts::default(),
        })
    }

    /// Free room to write input into.
    pub fn space(&mut self) -> &mut [u8] {
        self.lines.space()
    }

    /// `n` bytes were written to the front of [`CsvDecoder::space`].
    pub fn commit(&mut self, n: usize) {
        self.lines.commit(n);
    }

    /// Copies as much of `data` as fits; returns the number of bytes taken.
    pub fn push(&mut self, data: &[u8]) -> usize {
        self.lines.push(data)
    }

    /// The input has ended.
    pub fn finish(&mut self) {
        self.lines.finish();
    }

    /// Lines taken so far (blank and comment lines included).
    pub fn lines(&self) -> u64 {
        self.lines.lines()
    }

    /// Rows read so far (good and bad; blank and comment lines are not rows).
    pub fn rows(&self) -> u64 {
        self.parser.next_row
    }

    /// Nominal sample interval used for gap detection, s (`None` until known).
    pub fn nominal_dt_s(&self) -> Option<f64> {
        self.gaps.as_ref().map(|g| g.nominal_dt_us() * 1e-6)
    }

    /// Input bytes given so far.
    pub fn bytes_in(&self) -> u64 {
        self.lines.bytes_in()
    }

    /// Input bytes by what they were; over-long lines' dropped bytes count as bad rows.
    pub fn byte_counts(&self) -> CsvByteCounts {
        CsvByteCounts {
            bad_rows: self.counts.bad_rows + self.lines.bytes_dropped(),
            ..self.counts
        }
    }

    /// Is the layout known and the nominal interval decided (the first item can be yielded)?
    pub fn is_ready(&self) -> bool {
        self.phase == Phase::Stream
    }

    /// Decodes until [`CsvDecoder::is_ready`]: `Ok(false)` while more input is needed, `Ok(true)`
    /// once ready (or after a fatal error was returned); `Err` for a header, empty input or
    /// missing sample rate.
    pub fn prepare(&mut self) -> Result<bool, CsvDecodeError> {
        loop {
            match self.phase {
                Phase::Start => {
                    if !self.start()? {
                        return Ok(false);
                    }
                }
                Phase::Lookahead => {
                    while self.ahead.len() < LOOKAHEAD_ROWS {
                        match self.next_row() {
                            Ok(r) => self.ahead.push_back(r),
                            Err(CsvStep::NeedData) => return Ok(false),
                            Err(_) => break,
                        }
                    }
                    self.estimate_interval();
                    self.phase = Phase::Stream;
                }
                Phase::Stream | Phase::Failed => return Ok(true),
            }
        }
    }

    /// Finds the first line and sets the layout: `Ok(false)` while more input is needed.
    fn start(&mut self) -> Result<bool, CsvDecodeError> {
        let l = loop {
            match self.lines.next_line() {
                LineStep::Line(l) => {
                    if is_blank_or_comment(self.lines.bytes(&l)) {
                        self.counts.skipped += l.consumed();
                        continue;
                    }
                    break l;
                }
                LineStep::TooLong { number, .. } => {
                    self.phase = Phase::Failed;
                    return Err(CsvDecodeError::Header {
                        line: number,
                        message: format!("first line longer than {BLOCK_BYTES} bytes"),
                    });
                }
                LineStep::NeedData => return Ok(false),
                LineStep::End => {
                    self.phase = Phase::Failed;
                    return Err(CsvDecodeError::Empty);
                }
            }
        };
        let bytes = self.lines.bytes(&l);
        let has_header = bytes
            .split(|b| *b == b',')
            .any(|f| parse_f64(trim(f)).is_none());
        let cols = if has_header {
            let names: Vec<String> = bytes
                .split(|b| *b == b',')
                .map(|f| String::from_utf8_lossy(trim(f)).into_owned())
                .collect();
            header_columns(l.number, &names)
        } else {
            positional_columns(l.number, bytes.split(|b| *b == b',').count())
        };
        let cols = cols.inspect_err(|_| self.phase = Phase::Failed)?;
        if cols.time.is_none() && self.rate_hz.is_none() {
            self.phase = Phase::Failed;
            return Err(CsvDecodeError::MissingSampleRate);
        }
        self.parser.cols = cols;
        if has_header {
            self.counts.header += l.consumed();
        } else {
            let r = self.parse_line(&l);
            self.ahead.push_back(r);
        }
        self.phase = if self.gaps.is_some() {
            Phase::Stream
        } else {
            Phase::Lookahead
        };
        Ok(true)
    }

    /// Median of the looked-ahead rows' intervals, the nominal one.
    fn estimate_interval(&mut self) {
        let times: Vec<u64> = self
            .ahead
            .iter()
            .filter_map(|r| r.as_ref().ok().and_then(|s| s.daq_time_us))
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

    /// Parses a line known to be a row, counting its bytes.
    #[inline]
    fn parse_line(&mut self, l: &Line) -> Result<Sample, CsvDecodeError> {
        let mut bytes = self.lines.bytes(l);
        if l.terminated {
            if let [rest @ .., b'\r'] = bytes {
                bytes = rest;
            }
        }
        let r = self.parser.parse(bytes, l);
        match r {
            Ok(_) => self.counts.rows += l.consumed(),
            Err(_) => self.counts.bad_rows += l.consumed(),
        }
        r
    }

    /// The next row, or the step (`NeedData`, `End`) that stands in the way.
    #[inline]
    fn next_row(&mut self) -> Result<Result<Sample, CsvDecodeError>, CsvStep> {
        loop {
            match self.lines.next_line() {
                LineStep::Line(l) => {
                    if is_blank_or_comment(self.lines.bytes(&l)) {
                        self.counts.skipped += l.consumed();
                        continue;
                    }
                    return Ok(self.parse_line(&l));
                }
                LineStep::TooLong { number, offset } => {
                    self.parser.next_row += 1;
                    return Ok(Err(CsvDecodeError::LineTooLong {
                        line: number,
                        offset,
                        max: BLOCK_BYTES,
                    }));
                }
                LineStep::NeedData => return Err(CsvStep::NeedData),
                LineStep::End => return Err(CsvStep::End),
            }
        }
    }

    /// Queue the fix and speed of `sample`'s row (at the data time a replay gives the sample:
    /// [`DEFAULT_START_NS`] + its time) before it; the first of them.
    #[cold]
    fn extras_before(&mut self, sample: Sample) -> CsvItem {
        let x = self
            .parser
            .extras
            .pop_front()
            .expect("checked by the caller");
        let host_time_ns = DEFAULT_START_NS + (sample.time_s() * 1e9).round() as i64;
        if let Some((lat_deg, lon_deg)) = x.lat_lon_deg {
            self.queued.push_back(CsvItem::Fix {
                host_time_ns,
                lat_deg,
                lon_deg,
            });
        }
        if let Some(speed_mps) = x.speed_mps {
            self.queued.push_back(CsvItem::Speed {
                host_time_ns,
                speed_mps,
            });
        }
        self.after_extras = Some(sample);
        self.queued.pop_front().expect("a fix or a speed")
    }

    /// The next item, or what is needed to go on. `Err` only for a fatal error (header, empty
    /// input, missing sample rate), after which the decoder ends.
    #[inline]
    pub fn poll(&mut self) -> Result<CsvStep, CsvDecodeError> {
        if self.phase != Phase::Stream {
            if !self.prepare()? {
                return Ok(CsvStep::NeedData);
            }
            if self.phase == Phase::Failed {
                return Ok(CsvStep::End);
            }
        }
        if let Some(s) = self.pending.take() {
            return Ok(CsvStep::Item(CsvItem::Sample(s)));
        }
        if let Some(item) = self.queued.pop_front() {
            return Ok(CsvStep::Item(item));
        }
        let sample = match self.after_extras.take() {
            Some(s) => s,
            None => {
                let row = match self.ahead.pop_front() {
                    Some(r) => r,
                    None => match self.next_row() {
                        Ok(r) => r,
                        Err(step) => return Ok(step),
                    },
                };
                match row {
                    Ok(s) => s,
                    Err(e) => return Ok(CsvStep::Item(CsvItem::BadRow(e))),
                }
            }
        };
        if self
            .parser
            .extras
            .front()
            .is_some_and(|x| x.seq == sample.seq)
        {
            return Ok(CsvStep::Item(self.extras_before(sample)));
        }
        let t_us = sample.daq_time_us.unwrap_or_default();
        if let Some(kind) = self.gaps.as_mut().and_then(|g| g.check(sample.seq, t_us)) {
            self.pending = Some(sample);
            return Ok(CsvStep::Item(CsvItem::Gap { kind, t_us }));
        }
        Ok(CsvStep::Item(CsvItem::Sample(sample)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decode `input` fed in `chunk`-byte pieces.
    fn decode(input: &[u8], rate: Option<f64>, chunk: usize) -> (Vec<CsvItem>, CsvDecoder) {
        let mut d = CsvDecoder::new(rate).unwrap();
        let mut fed = 0;
        let mut out = Vec::new();
        loop {
            match d.poll().unwrap() {
                CsvStep::Item(i) => out.push(i),
                CsvStep::NeedData if fed == input.len() => d.finish(),
                CsvStep::NeedData => fed += d.push(&input[fed..(fed + chunk).min(input.len())]),
                CsvStep::End => break,
            }
        }
        (out, d)
    }

    #[test]
    fn rows_gaps_bad_rows_and_every_byte_counted() {
        let input =
            b"# c\ntime_s,accel_mps2\n0.000,1\n0.001,2\n\n0.002,x\n0.003,3\n0.010,4\n0.011,5";
        for chunk in [1, 5, 1000] {
            let (items, d) = decode(input, None, chunk);
            let kinds: Vec<String> = items
                .iter()
                .map(|i| match i {
                    CsvItem::Sample(s) => format!("s{}@{}", s.seq, s.daq_time_us.unwrap()),
                    CsvItem::Gap { t_us, .. } => format!("gap@{t_us}"),
                    CsvItem::BadRow(e) => format!("bad: {e}"),
                    CsvItem::Fix { .. } | CsvItem::Speed { .. } => "extra".into(),
                })
                .collect();
            assert_eq!(
                kinds,
                [
                    "s0@0",
                    "s1@1000",
                    "bad: line 6, column 2 (`accel_mps2`): not a number: \"x\"",
                    "s3@3000",
                    "gap@10000",
                    "s4@10000",
                    "s5@11000"
                ],
                "chunk {chunk}"
            );
            let c = d.byte_counts();
            assert_eq!((c.header, c.skipped, c.bad_rows), (18, 5, 8));
            assert_eq!(c.total(), input.len() as u64);
            // intervals 1, 2, 7, 1 ms: the median (upper middle) is 2 ms.
            assert_eq!(d.nominal_dt_s(), Some(2e-3));
        }
    }

    #[test]
    fn fatal_errors() {
        let fatal = |input: &[u8], rate| {
            let mut d = CsvDecoder::new(rate).unwrap();
            d.push(input);
            d.finish();
            let e = d.poll().unwrap_err();
            assert_eq!(d.poll(), Ok(CsvStep::End));
            e
        };
        assert_eq!(fatal(b"\n# only\n", None), CsvDecodeError::Empty);
        assert_eq!(fatal(b"1.5\n2\n", None), CsvDecodeError::MissingSampleRate);
        assert!(matches!(
            fatal(b"time_s,bogus\n", None),
            CsvDecodeError::Header { line: 1, .. }
        ));
        assert!(matches!(
            fatal(b"1,2,3\n", Some(1000.0)),
            CsvDecodeError::Header { line: 1, .. }
        ));
        assert_eq!(
            CsvDecoder::new(Some(50.0)).unwrap_err(),
            CsvDecodeError::BadSampleRate { rate_hz: 50.0 }
        );
    }

    #[test]
    fn truncated_last_line_names_its_cause() {
        let (items, d) = decode(b"t_s,az\n0,1\n0.001,", None, 4);
        match &items[1] {
            CsvItem::BadRow(
                e @ CsvDecodeError::TruncatedLastLine {
                    line: 3,
                    offset: 11,
                    cause,
                },
            ) => {
                assert!(matches!(**cause, CsvDecodeError::Field { column: 2, .. }));
                assert!(e.is_row_error());
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(d.byte_counts().total(), 17);
    }

    /// Sparse GPS and speed columns: a fix (and a speed) just before its row's sample, at the
    /// data time a replay gives the sample; bad cells are bad rows naming line and column;
    /// rows without them are plain samples.
    #[test]
    fn sparse_gps_and_speed_columns_give_fixes_and_speeds_before_their_rows() {
        let input = b"time_s,accel_mps2,lat_deg,lon_deg,speed_mps\n\
0.000,1,52.25,10.52,8.5\n\
0.001,2,,,\n\
0.002,3,,,8.25\n\
0.003,4,52.5,,\n\
0.004,5,91,10,\n\
0.005,6,x,10,\n\
0.006,7,,,-1\n\
0.007,8,-52.125,-10.0625,\n";
        for chunk in [1, 7, 1000] {
            let (items, _) = decode(input, Some(1000.0), chunk);
            let kinds: Vec<String> = items
                .iter()
                .map(|i| match i {
                    CsvItem::Sample(s) => format!("s{}", s.seq),
                    CsvItem::Gap { t_us, .. } => format!("gap@{t_us}"),
                    CsvItem::BadRow(e) => format!("bad: {e}"),
                    CsvItem::Fix {
                        host_time_ns,
                        lat_deg,
                        lon_deg,
                    } => format!(
                        "fix {lat_deg:?},{lon_deg:?}@{}",
                        host_time_ns - DEFAULT_START_NS
                    ),
                    CsvItem::Speed {
                        host_time_ns,
                        speed_mps,
                    } => format!("speed {speed_mps:?}@{}", host_time_ns - DEFAULT_START_NS),
                })
                .collect();
            assert_eq!(
                kinds,
                [
                    "fix 52.25,10.52@0",
                    "speed 8.5@0",
                    "s0",
                    "s1",
                    "speed 8.25@2000000",
                    "s2",
                    "bad: line 5, column 4 (`lon_deg`): latitude without longitude: \"\"",
                    "bad: line 6, column 3 (`lat_deg`): out of range: \"91\"",
                    "bad: line 7, column 3 (`lat_deg`): not a number: \"x\"",
                    "bad: line 8, column 5 (`speed_mps`): out of range: \"-1\"",
                    "fix -52.125,-10.0625@7000000",
                    "gap@7000",
                    "s7",
                ],
                "chunk {chunk}"
            );
        }
        // lat_deg without lon_deg in the header is refused.
        let mut d = CsvDecoder::new(Some(1000.0)).unwrap();
        d.push(b"time_s,accel_mps2,lat_deg\n0,1,52\n");
        d.finish();
        assert!(d.poll().unwrap_err().to_string().contains("go together"));
    }
}
