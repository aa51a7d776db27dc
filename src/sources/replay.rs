//! Replay of recorded files — springride MCAP, CSV, candump `-l` logs — as synchronous event
//! iterators (for `analyze`, as fast as possible), and an async pacer for `run` that replays at
//! the recorded pace times a speed factor, or as fast as possible (speed 0: every sample, in
//! order, deterministic — for CI).

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

use super::can::CanConfig;
use super::SourceContext;
use crate::clock::{SharedClock, SystemClock};
use crate::event::SourceEvent;
use crate::recording::{read_events, RecordedEvent};

/// Errors opening or reading a replayed file; they name the file (and the line / byte offset
/// where the format reader knows it).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{path}: unknown file type (expected .mcap, .csv, or a candump .log)")]
    UnknownType { path: PathBuf },
    #[error("{path}: a candump log needs a `[source.can]` signal definition to decode")]
    NoCanSignal { path: PathBuf },
    #[error("{path}: {message}")]
    Read { path: PathBuf, message: String },
}

/// The kinds of file replay understands, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    Mcap,
    Csv,
    Candump,
}

impl FileKind {
    /// Classify by extension: `.mcap`, `.csv`, `.log`/`.candump`.
    pub fn of(path: &Path) -> Option<FileKind> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("mcap") => Some(FileKind::Mcap),
            Some("csv") => Some(FileKind::Csv),
            Some("log") | Some("candump") => Some(FileKind::Candump),
            _ => None,
        }
    }
}

/// `[source.replay]`: recorded files (MCAP, CSV, candump `-l` logs) replayed in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    pub files: Vec<PathBuf>,
    /// Pace relative to the recording (1 = as recorded; 0 = as fast as possible, every sample).
    pub speed: f64,
    /// Sample rate for one-column CSV files.
    pub sample_rate_hz: Option<f64>,
}

/// Options for opening replayed files.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Sample rate for one-column CSV files.
    pub sample_rate_hz: Option<f64>,
    /// CAN signal definition for candump logs.
    pub can: Option<CanConfig>,
    /// The clock that stamps the readers' own diagnostics (a CSV gap) with host time.
    pub clock: SharedClock,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            sample_rate_hz: None,
            can: None,
            clock: SystemClock::shared(),
        }
    }
}

/// The events of one recorded file (statically dispatched: `analyze` pulls millions of them).
pub enum EventIter {
    Mcap {
        path: PathBuf,
        reader: crate::recording::EventReader,
    },
    Csv {
        path: PathBuf,
        reader: super::csv::CsvReader,
    },
    Candump {
        path: PathBuf,
        reader: super::candump::CandumpReader,
    },
}

fn read_error(path: &Path, e: &dyn std::fmt::Display) -> ReplayError {
    ReplayError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl Iterator for EventIter {
    type Item = Result<SourceEvent, ReplayError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        match self {
            // Results stored in an MCAP are skipped (they are outputs, not inputs).
            EventIter::Mcap { path, reader } => loop {
                match reader.next()? {
                    Ok(RecordedEvent::Source(ev)) => return Some(Ok(ev)),
                    Ok(RecordedEvent::Result { .. }) => continue,
                    Err(e) => return Some(Err(read_error(path, &e))),
                }
            },
            EventIter::Csv { path, reader } => {
                Some(reader.next()?.map_err(|e| read_error(path, &e)))
            }
            EventIter::Candump { path, reader } => {
                Some(reader.next()?.map_err(|e| read_error(path, &e)))
            }
        }
    }
}

impl EventIter {
    /// The file (or stream name) the events come from.
    pub fn path(&self) -> &Path {
        match self {
            EventIter::Mcap { path, .. }
            | EventIter::Csv { path, .. }
            | EventIter::Candump { path, .. } => path,
        }
    }

    /// Call `f` on every event, in file order, stopping at the first error: what `for ev in
    /// self` does, faster for MCAP (see [`crate::recording::EventReader::for_each_event`]).
    pub fn for_each_event(self, mut f: impl FnMut(&SourceEvent)) -> Result<(), ReplayError> {
        match self {
            EventIter::Mcap { path, mut reader } => reader
                .for_each_event(|ev| {
                    if let RecordedEvent::Source(ev) = ev {
                        f(ev);
                    }
                })
                .map_err(|e| read_error(&path, &e)),
            other => {
                for ev in other {
                    f(&ev?);
                }
                Ok(())
            }
        }
    }
}

/// Open one recorded file as an event iterator. Results stored in an MCAP are skipped (they are
/// outputs, not inputs).
pub fn open_file(path: &Path, opts: &ReplayOptions) -> Result<EventIter, ReplayError> {
    let kind = FileKind::of(path).ok_or_else(|| ReplayError::UnknownType {
        path: path.to_path_buf(),
    })?;
    let p = path.to_path_buf();
    match kind {
        FileKind::Mcap => {
            let reader = read_events(path).map_err(|e| read_error(path, &e))?;
            Ok(EventIter::Mcap { path: p, reader })
        }
        FileKind::Csv => {
            let reader = super::csv::CsvReader::open(path, opts.sample_rate_hz)
                .map_err(|e| read_error(path, &e))?
                .with_clock(opts.clock.clone());
            Ok(EventIter::Csv { path: p, reader })
        }
        FileKind::Candump => {
            let can = opts.can.as_ref().ok_or_else(|| ReplayError::NoCanSignal {
                path: path.to_path_buf(),
            })?;
            let reader =
                super::candump::CandumpReader::open(path, can).map_err(|e| read_error(path, &e))?;
            Ok(EventIter::Candump { path: p, reader })
        }
    }
}

/// How many samples from the start of a file [`estimate_sample_rate_hz`] looks at.
pub const SAMPLES_FOR_RATE: usize = 2048;

/// Estimate the sample rate of a file from the median interval of its first samples' times.
pub fn estimate_sample_rate_hz(path: &Path, opts: &ReplayOptions) -> Result<f64, ReplayError> {
    let mut times = Vec::with_capacity(SAMPLES_FOR_RATE);
    for ev in open_file(path, opts)? {
        if let SourceEvent::Sample(s) = ev? {
            times.push(s.time_s());
            if times.len() == SAMPLES_FOR_RATE {
                break;
            }
        }
    }
    sample_rate_from_times(&times).ok_or_else(|| ReplayError::Read {
        path: path.to_path_buf(),
        message: "too few timestamped samples to measure the sample rate (give --sample-rate-hz)"
            .into(),
    })
}

/// The sample rate from the median positive interval of sample times (s), snapped to an
/// integer rate within 0.1 %; `None` without two distinct times.
pub fn sample_rate_from_times(times: &[f64]) -> Option<f64> {
    let mut dts: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if dts.is_empty() {
        return None;
    }
    dts.sort_by(|a, b| a.total_cmp(b));
    let fs = 1.0 / dts[dts.len() / 2];
    // Snap to an integer rate when the clock is that close (DAQ µs timestamps are quantised).
    let snapped = fs.round();
    Some(if (fs - snapped).abs() / snapped < 1e-3 {
        snapped
    } else {
        fs
    })
}

/// Replay files into `tx`, at `speed` × recorded pace (0 = as fast as possible, waiting for
/// the receiver so no event is dropped). Host times are restamped to now; DAQ times and sequence
/// numbers are kept (host times from `ctx.clock`). Returns when all files are replayed, the
/// receiver is gone or a shutdown is requested.
pub async fn run(
    files: Vec<PathBuf>,
    opts: ReplayOptions,
    speed: f64,
    ctx: SourceContext,
) -> Result<(), ReplayError> {
    let opened = SourceEvent::Diagnostic(crate::event::Diagnostic {
        mono_time_ns: ctx.mono_ns(),
        kind: crate::event::DiagnosticKind::Connected,
        detail: format!("replaying {} file(s) at speed {speed}", files.len()),
    });
    if ctx.send(opened).await.is_err() {
        return Ok(());
    }
    let start = tokio::time::Instant::now();
    let mut replayed_s = 0.0;
    for path in files {
        // Reading is synchronous and fast; batch it through a small blocking channel.
        let (btx, mut brx) = mpsc::channel::<Result<SourceEvent, ReplayError>>(1024);
        let p = path.clone();
        let o = opts.clone();
        let reader = tokio::task::spawn_blocking(move || {
            let it = match open_file(&p, &o) {
                Ok(it) => it,
                Err(e) => {
                    let _ = btx.blocking_send(Err(e));
                    return;
                }
            };
            for ev in it {
                if btx.blocking_send(ev).is_err() {
                    return;
                }
            }
        });
        let mut t_first: Option<f64> = None;
        let base_s = replayed_s;
        while let Some(ev) = brx.recv().await {
            let mut ev = ev?;
            if let SourceEvent::Sample(s) = &mut ev {
                let t = s.time_s();
                let t0 = *t_first.get_or_insert(t);
                replayed_s = base_s + (t - t0);
                if speed > 0.0 {
                    // Sleep only when ≥ 5 ms ahead: events go out in small batches, so
                    // pacing costs ~200 wake-ups/s, not one per sample.
                    let due = start + Duration::from_secs_f64((replayed_s / speed).max(0.0));
                    if due > tokio::time::Instant::now() + Duration::from_millis(5) {
                        tokio::select! {
                            _ = tokio::time::sleep_until(due) => {}
                            _ = ctx.stopped() => return Ok(()),
                        }
                    }
                }
                s.host_time_ns = ctx.wall_ns();
                s.mono_time_ns = ctx.mono_ns();
            }
            if ctx.send(ev).await.is_err() {
                return Ok(());
            }
        }
        let _ = reader.await;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_by_extension() {
        assert_eq!(FileKind::of(Path::new("a.MCAP")), Some(FileKind::Mcap));
        assert_eq!(FileKind::of(Path::new("a.csv")), Some(FileKind::Csv));
        assert_eq!(
            FileKind::of(Path::new("candump-2026.log")),
            Some(FileKind::Candump)
        );
        assert_eq!(FileKind::of(Path::new("a.bin")), None);
        let e = open_file(Path::new("x.bin"), &ReplayOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("x.bin"), "{e}");
    }
}
