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
//! * Bad rows (unparsable or non-finite number, missing field, time not increasing) are yielded
//!   as `Err(CsvError)` naming file, line and column, and skipped; iteration continues.
//! * Memory is bounded: at most 9 rows are looked ahead.

use std::collections::VecDeque;
use std::fs::File;
use std::path::{Path, PathBuf};

use crate::clock::{SharedClock, SystemClock};
use crate::event::Sample;
use crate::event::{Diagnostic, SourceEvent, TimeGapDetector};

/// Rows looked ahead to estimate the nominal interval when no sample rate is given.
const LOOKAHEAD_ROWS: usize = 9;

/// Errors of the CSV reader; each names the file and, for data, the line and column.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("{path}: cannot open: {source}")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: line {line}: cannot read CSV: {source}")]
    Read {
        path: PathBuf,
        line: u64,
        #[source]
        source: csv::Error,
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
    #[error("{path}: no time column: a sample rate is required")]
    MissingSampleRate { path: PathBuf },
    #[error("{path}: sample rate {rate_hz} Hz is not in 100..=10000 Hz")]
    BadSampleRate { path: PathBuf, rate_hz: f64 },
    #[error("{path}: empty file")]
    Empty { path: PathBuf },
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

/// Synchronous CSV replay reader; see the module docs for the accepted layouts.
pub struct CsvReader {
    path: PathBuf,
    records: csv::StringRecordsIntoIter<File>,
    cols: Columns,
    rate_hz: Option<f64>,
    next_row: u64,
    last_t_us: Option<u64>,
    gaps: Option<TimeGapDetector>,
    ahead: VecDeque<Result<Row, CsvError>>,
    pending: VecDeque<Result<SourceEvent, CsvError>>,
    /// Stamps the reader's gap diagnostics with host time.
    clock: SharedClock,
}

impl std::fmt::Debug for CsvReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvReader")
            .field("path", &self.path)
            .field("cols", &self.cols)
            .field("rate_hz", &self.rate_hz)
            .field("next_row", &self.next_row)
            .finish_non_exhaustive()
    }
}

fn is_number(s: &str) -> bool {
    s.trim().parse::<f64>().is_ok()
}

fn header_columns(path: &Path, line: u64, rec: &csv::StringRecord) -> Result<Columns, CsvError> {
    let mut cols = Columns {
        time: None,
        az: usize::MAX,
        ax: None,
        ay: None,
        count: rec.len(),
    };
    let header_err = |message: String| CsvError::Header {
        path: path.to_path_buf(),
        line,
        message,
    };
    for (i, name) in rec.iter().enumerate() {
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
        let mut records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(file)
            .into_records();
        let mut ahead = VecDeque::new();
        let first = loop {
            match records.next() {
                None => return Err(CsvError::Empty { path }),
                Some(Err(source)) => {
                    let line = source.position().map_or(0, |p| p.line());
                    return Err(CsvError::Read { path, line, source });
                }
                Some(Ok(rec)) if rec.iter().all(|f| f.is_empty()) => continue,
                Some(Ok(rec)) => break rec,
            }
        };
        let line = first.position().map_or(1, |p| p.line());
        let has_header = first.iter().any(|f| !is_number(f));
        let cols = if has_header {
            header_columns(&path, line, &first)?
        } else {
            positional_columns(&path, line, first.len())?
        };
        if cols.time.is_none() && sample_rate_hz.is_none() {
            return Err(CsvError::MissingSampleRate { path });
        }
        let mut reader = CsvReader {
            path,
            records,
            cols,
            rate_hz: sample_rate_hz,
            next_row: 0,
            last_t_us: None,
            gaps: sample_rate_hz.map(|r| TimeGapDetector::new(1e6 / r)),
            ahead: VecDeque::new(),
            pending: VecDeque::new(),
            clock: SystemClock::shared(),
        };
        if !has_header {
            ahead.push_back(reader.parse_row(&first));
        }
        reader.ahead = ahead;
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

    fn next_row_result(&mut self) -> Option<Result<Row, CsvError>> {
        loop {
            match self.records.next()? {
                Err(source) => {
                    let line = source.position().map_or(0, |p| p.line());
                    return Some(Err(CsvError::Read {
                        path: self.path.clone(),
                        line,
                        source,
                    }));
                }
                Ok(rec) if rec.iter().all(|f| f.is_empty()) => continue,
                Ok(rec) => return Some(self.parse_row(&rec)),
            }
        }
    }

    fn parse_row(&mut self, rec: &csv::StringRecord) -> Result<Row, CsvError> {
        let seq = self.next_row;
        self.next_row += 1;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != self.cols.count {
            return Err(CsvError::FieldCount {
                path: self.path.clone(),
                line,
                expected: self.cols.count,
                found: rec.len(),
            });
        }
        let field = |idx: usize, name: &'static str| -> Result<f64, CsvError> {
            let raw = rec.get(idx).unwrap_or("");
            let err = |message| CsvError::Field {
                path: self.path.clone(),
                line,
                column: idx + 1,
                name,
                value: raw.to_string(),
                message,
            };
            match raw.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(err("not finite")),
                Err(_) => Err(err("not a number")),
            }
        };
        let t_us = match self.cols.time {
            Some(i) => {
                let t = field(i, "time_s")?;
                let t_us = (t * 1e6).round();
                if t_us < 0.0 || t_us >= u64::MAX as f64 {
                    return Err(CsvError::Field {
                        path: self.path.clone(),
                        line,
                        column: i + 1,
                        name: "time_s",
                        value: rec.get(i).unwrap_or("").to_string(),
                        message: "negative or out of range",
                    });
                }
                let t_us = t_us as u64;
                if self.last_t_us.is_some_and(|last| t_us <= last) {
                    return Err(CsvError::Field {
                        path: self.path.clone(),
                        line,
                        column: i + 1,
                        name: "time_s",
                        value: rec.get(i).unwrap_or("").to_string(),
                        message: "time does not increase",
                    });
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
                    self.path.display(),
                    row.t_us as f64 * 1e-6
                ),
            })));
        }
        Some(Ok(sample))
    }
}
