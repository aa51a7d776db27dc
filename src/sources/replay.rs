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
use crate::event::{Diagnostic, DiagnosticKind, Sample, SourceEvent};
use crate::recording::reader::ReadItem;
use crate::recording::{read_events, RecordedEvent};

/// Errors opening or reading a replayed file; they name the file (and the line / byte offset
/// where the format reader knows it).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{path}: unknown file type (expected .mcap, .csv, or a candump .log)")]
    UnknownType { path: PathBuf },
    #[error("{path}: a candump log needs a `[source.can]` signal definition to decode")]
    NoCanSignal { path: PathBuf },
    /// Opening or reading a CSV file (names the file, and the line where there is one).
    #[error(transparent)]
    Csv(#[from] super::csv::CsvError),
    /// Opening or reading a candump log (names the file, and the line where there is one).
    #[error(transparent)]
    Candump(#[from] super::candump::CandumpError),
    /// A bad CSV row or candump line with `--strict` (the source names the file and line).
    #[error("{source} (--strict: bad rows are errors)")]
    StrictBadRow {
        #[source]
        source: RowError,
    },
    #[error(
        "{path}: too few timestamped samples to measure the sample rate (give --sample-rate-hz)"
    )]
    TooFewTimestamps { path: PathBuf },
    /// The median interval of the file's first time stamps gives a rate springride does not
    /// evaluate; `hint` names a likely wrong unit.
    #[error(
        "{path}: the time stamps give a sample rate of {rate_hz} Hz (median interval \
         {interval_s} s), outside the 100–10000 Hz springride evaluates{hint}"
    )]
    RateOutOfRange {
        path: PathBuf,
        rate_hz: f64,
        interval_s: f64,
        hint: &'static str,
    },
    /// A given sample rate that the file's time stamps contradict (without
    /// `--force-sample-rate`).
    #[error(
        "{path}: the given sample rate {given_hz} Hz (--sample-rate-hz / sample_rate_hz) \
         contradicts the file's time stamps, {measured_hz} Hz ({apart_percent:.1} % apart); \
         leave the rate out to use the file's, or add --force-sample-rate"
    )]
    RateContradiction {
        path: PathBuf,
        given_hz: f64,
        measured_hz: f64,
        apart_percent: f64,
    },
    /// Reading an MCAP recording (the error names the file and byte offset), with the way
    /// out: `recover`, or reading without `--strict`.
    #[error(
        "{source}; `springride recover {} FIXED.mcap` saves every readable message (without \
         --strict, analyze evaluates the readable part and flags it)",
        path.display()
    )]
    Mcap {
        path: PathBuf,
        #[source]
        source: crate::recording::RecordError,
    },
}

/// A bad CSV row or candump line (the reader's own typed error).
#[derive(Debug, thiserror::Error)]
pub enum RowError {
    #[error(transparent)]
    Csv(super::csv::CsvError),
    #[error(transparent)]
    Candump(super::candump::CandumpError),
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
    /// A bad CSV row or candump line is an error instead of being counted and skipped.
    pub strict: bool,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            sample_rate_hz: None,
            can: None,
            clock: SystemClock::shared(),
            strict: false,
        }
    }
}

/// How many bad rows are described one by one (the rest are only counted).
pub const BAD_ROWS_DESCRIBED: usize = 5;

/// The bad rows / lines of one text input: the total, and the first few with line and reason.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BadRows {
    pub count: u64,
    /// Up to [`BAD_ROWS_DESCRIBED`] messages, each naming the file, line and reason.
    pub first: Vec<String>,
}

impl BadRows {
    fn note(&mut self, message: String) {
        self.count += 1;
        if self.first.len() < BAD_ROWS_DESCRIBED {
            self.first.push(message);
        }
    }

    /// One warning line: the total and the first few.
    pub fn summary(&self, path: &Path) -> Option<String> {
        (self.count > 0).then(|| {
            let more = self.count - self.first.len() as u64;
            format!(
                "{}: {} bad row(s) skipped{}: {}{}",
                path.display(),
                self.count,
                if self.count > 1 { ", first" } else { "" },
                self.first.join("; "),
                if more > 0 {
                    format!("; and {more} more")
                } else {
                    String::new()
                }
            )
        })
    }
}

/// The format reader behind an [`EventIter`] (statically dispatched: `analyze` pulls millions
/// of events).
enum Inner {
    Mcap(crate::recording::EventReader),
    Csv(super::csv::CsvReader),
    Candump(super::candump::CandumpReader),
}

/// The events of one recorded file. A bad CSV row or candump line becomes a
/// [`DiagnosticKind::BadRow`] event (counted in [`EventIter::bad_rows`]) unless the options are
/// strict, when it is an error.
pub struct EventIter {
    path: PathBuf,
    inner: Inner,
    strict: bool,
    bad_rows: BadRows,
    clock: SharedClock,
}

impl EventIter {
    /// The events of an MCAP recording read by `reader` (a file, or any byte stream: see
    /// [`crate::recording::read_events_from`]); `path` names it in errors.
    pub fn from_mcap(
        path: impl Into<PathBuf>,
        reader: crate::recording::EventReader,
        opts: &ReplayOptions,
    ) -> EventIter {
        EventIter {
            path: path.into(),
            inner: Inner::Mcap(reader.strict(opts.strict)),
            strict: opts.strict,
            bad_rows: BadRows::default(),
            clock: opts.clock.clone(),
        }
    }

    /// The file (or stream name) the events come from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// An MCAP's top-level metadata records read so far (all of them at the end); none for
    /// other formats.
    pub fn mcap_metadata(&self) -> &[mcap::records::Metadata] {
        match &self.inner {
            Inner::Mcap(r) => r.metadata(),
            _ => &[],
        }
    }

    /// The bad rows seen so far.
    pub fn bad_rows(&self) -> &BadRows {
        &self.bad_rows
    }

    /// A row error: counted and turned into a diagnostic, or (strict) an error.
    fn bad_row(&mut self, e: RowError) -> Result<SourceEvent, ReplayError> {
        if self.strict {
            return Err(ReplayError::StrictBadRow { source: e });
        }
        let message = e.to_string();
        let ev = SourceEvent::Diagnostic(Diagnostic {
            mono_time_ns: self.clock.mono_ns(),
            kind: DiagnosticKind::BadRow,
            detail: message.clone(),
        });
        self.bad_rows.note(message);
        Ok(ev)
    }
}

impl Iterator for EventIter {
    type Item = Result<SourceEvent, ReplayError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.inner {
            // Results stored in an MCAP are skipped (they are outputs, not inputs).
            Inner::Mcap(reader) => loop {
                match reader.next()? {
                    Ok(RecordedEvent::Source(ev)) => return Some(Ok(ev)),
                    Ok(RecordedEvent::Result { .. }) => continue,
                    Err(source) => {
                        return Some(Err(ReplayError::Mcap {
                            path: self.path.clone(),
                            source,
                        }))
                    }
                }
            },
            Inner::Csv(reader) => match reader.next()? {
                Ok(ev) => Some(Ok(ev)),
                Err(e) if e.is_row_error() => Some(self.bad_row(RowError::Csv(e))),
                Err(e) => Some(Err(e.into())),
            },
            Inner::Candump(reader) => match reader.next()? {
                Ok(ev) => Some(Ok(ev)),
                Err(e) if e.is_row_error() => Some(self.bad_row(RowError::Candump(e))),
                Err(e) => Some(Err(e.into())),
            },
        }
    }
}

impl EventIter {
    /// Call `f` on every event, in file order, stopping at the first error: what `for ev in
    /// self` does, faster for MCAP (see [`crate::recording::EventReader::for_each_event`]).
    /// Returns the bad rows that were skipped.
    pub fn for_each_event(mut self, f: impl FnMut(&SourceEvent)) -> Result<BadRows, ReplayError> {
        self.drain(f)
    }

    /// [`Self::for_each_event`] without consuming the iterator (its metadata and bad rows stay
    /// readable afterwards).
    pub fn drain(&mut self, mut f: impl FnMut(&SourceEvent)) -> Result<BadRows, ReplayError> {
        if let Inner::Mcap(reader) = &mut self.inner {
            let path = &self.path;
            reader
                .for_each_event(|ev| {
                    if let RecordedEvent::Source(ev) = ev {
                        f(ev);
                    }
                })
                .map_err(|source| ReplayError::Mcap {
                    path: path.to_path_buf(),
                    source,
                })?;
            return Ok(BadRows::default());
        }
        for ev in self.by_ref() {
            f(&ev?);
        }
        Ok(self.bad_rows.clone())
    }
}

/// A piece of a replayed file's events, in file order ([`EventIter::drain_runs`]).
#[derive(Debug, Clone, Copy)]
pub enum Replayed<'a> {
    /// Consecutive samples (at least one; MCAP only, from one chunk).
    Samples(&'a [Sample]),
    /// Any one event (a sample too).
    Event(&'a SourceEvent),
}

impl EventIter {
    /// [`Self::drain`] with an MCAP's samples in runs
    /// ([`crate::recording::EventReader::for_each_run`]); the other formats' events come one
    /// at a time. The events, in order, are those of [`Self::drain`].
    pub fn drain_runs(&mut self, mut f: impl FnMut(Replayed<'_>)) -> Result<BadRows, ReplayError> {
        if let Inner::Mcap(reader) = &mut self.inner {
            let path = &self.path;
            reader
                .for_each_run(|item| match item {
                    ReadItem::Samples(run) => f(Replayed::Samples(run)),
                    ReadItem::Event(RecordedEvent::Source(ev)) => f(Replayed::Event(ev)),
                    ReadItem::Event(RecordedEvent::Result { .. }) => {}
                })
                .map_err(|source| ReplayError::Mcap {
                    path: path.to_path_buf(),
                    source,
                })?;
            return Ok(BadRows::default());
        }
        self.drain(|ev| f(Replayed::Event(ev)))
    }
}

/// A replayed file whose sample rate was measured from its first [`SAMPLES_FOR_RATE`]
/// samples' times, read ahead and held ([`MeasuredInput::open`]): the evaluation then starts
/// with them and goes on from where the measuring stopped, so the file is read (and its
/// first chunk decompressed) once.
pub struct MeasuredInput {
    /// The events read to measure the rate, in order.
    head: Vec<SourceEvent>,
    /// The error that ended the measuring early (with a given rate, only a warning then): the
    /// evaluation stops at it after `head`, as a second reading of the file would.
    head_error: Option<ReplayError>,
    rest: EventIter,
}

impl MeasuredInput {
    /// Open `path` and measure its rate: what [`resolve_sample_rate_hz`] gives, with the file
    /// held for its evaluation.
    pub fn open(
        path: &Path,
        opts: &ReplayOptions,
        given: Option<f64>,
        force: bool,
    ) -> Result<(f64, MeasuredInput), ReplayError> {
        Self::measure(open_file(path, opts)?, given, force)
    }

    /// Read `events` up to the [`SAMPLES_FOR_RATE`]th sample and take the rate from the
    /// samples' times, as [`resolve_sample_rate_hz`] does: `given` must agree unless `force`;
    /// an error before that many samples is the error without a given rate, and with one a
    /// warning (evaluation stops at the error after the events before it).
    pub fn measure(
        mut events: EventIter,
        given: Option<f64>,
        force: bool,
    ) -> Result<(f64, MeasuredInput), ReplayError> {
        let mut head = Vec::new();
        let mut times = Vec::with_capacity(SAMPLES_FOR_RATE);
        let mut head_error = None;
        while times.len() < SAMPLES_FOR_RATE {
            match events.next() {
                None => break,
                Some(Ok(ev)) => {
                    if let SourceEvent::Sample(s) = &ev {
                        times.push(s.time_s());
                    }
                    head.push(ev);
                }
                Some(Err(e)) => {
                    head_error = Some(e);
                    break;
                }
            }
        }
        let fs = match (head_error.as_ref(), given) {
            (Some(_), None) => return Err(head_error.take().expect("matched Some")),
            (Some(e), Some(given)) => {
                tracing::warn!("{e}; evaluating at the given {given} Hz");
                given
            }
            (None, _) => reconcile_sample_rate_hz(
                &events.path,
                sample_rate_from_times(&events.path, &times),
                given,
                force,
            )?,
        };
        Ok((
            fs,
            MeasuredInput {
                head,
                head_error,
                rest: events,
            },
        ))
    }

    /// The file's events (its metadata and bad rows so far).
    pub fn events(&self) -> &EventIter {
        &self.rest
    }

    /// Every event, in file order, to `f` (the held ones first), stopping at the first error:
    /// [`EventIter::drain_runs`] of the file from its start.
    pub fn drain_runs(&mut self, mut f: impl FnMut(Replayed<'_>)) -> Result<BadRows, ReplayError> {
        for ev in self.head.drain(..) {
            f(Replayed::Event(&ev));
        }
        if let Some(e) = self.head_error.take() {
            return Err(e);
        }
        self.rest.drain_runs(f)
    }

    /// [`Self::drain_runs`] with every event one at a time ([`EventIter::drain`]).
    pub fn drain(&mut self, mut f: impl FnMut(&SourceEvent)) -> Result<BadRows, ReplayError> {
        for ev in self.head.drain(..) {
            f(&ev);
        }
        if let Some(e) = self.head_error.take() {
            return Err(e);
        }
        self.rest.drain(f)
    }
}

/// Open one recorded file as an event iterator. Results stored in an MCAP are skipped (they are
/// outputs, not inputs).
pub fn open_file(path: &Path, opts: &ReplayOptions) -> Result<EventIter, ReplayError> {
    let kind = FileKind::of(path).ok_or_else(|| ReplayError::UnknownType {
        path: path.to_path_buf(),
    })?;
    let inner = match kind {
        FileKind::Mcap => Inner::Mcap(
            read_events(path)
                .map_err(|source| ReplayError::Mcap {
                    path: path.to_path_buf(),
                    source,
                })?
                .strict(opts.strict),
        ),
        FileKind::Csv => Inner::Csv(
            super::csv::CsvReader::open(path, opts.sample_rate_hz)?.with_clock(opts.clock.clone()),
        ),
        FileKind::Candump => {
            let can = opts.can.as_ref().ok_or_else(|| ReplayError::NoCanSignal {
                path: path.to_path_buf(),
            })?;
            Inner::Candump(super::candump::CandumpReader::open(path, can)?)
        }
    };
    Ok(EventIter {
        path: path.to_path_buf(),
        inner,
        strict: opts.strict,
        bad_rows: BadRows::default(),
        clock: opts.clock.clone(),
    })
}

/// Estimate the sample rate of a file from the median interval of its first samples' times
/// ([`MeasuredInput::open`] without a given rate, the events it read dropped).
pub fn estimate_sample_rate_hz(path: &Path, opts: &ReplayOptions) -> Result<f64, ReplayError> {
    MeasuredInput::open(path, opts, None, false).map(|(fs, _)| fs)
}

/// How many samples from the start of a file [`estimate_sample_rate_hz`] looks at.
pub const SAMPLES_FOR_RATE: usize = 2048;

/// The sample rate from the median positive interval of the first samples' times (s) of
/// `path`, snapped to an integer rate within 0.1 %; an error without two distinct times or
/// outside 100–10000 Hz.
pub fn sample_rate_from_times(path: &Path, times: &[f64]) -> Result<f64, ReplayError> {
    let mut dts: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if dts.is_empty() {
        return Err(ReplayError::TooFewTimestamps {
            path: path.to_path_buf(),
        });
    }
    dts.sort_by(|a, b| a.total_cmp(b));
    let dt = dts[dts.len() / 2];
    let fs = 1.0 / dt;
    if !(100.0..=10_000.0).contains(&fs) {
        let hint = if (100.0..=10_000.0).contains(&(fs * 1e3)) {
            "; the time column looks like milliseconds: give time_s in seconds"
        } else if (100.0..=10_000.0).contains(&(fs * 1e6)) {
            "; the time column looks like microseconds: give time_s in seconds"
        } else if (100.0..=10_000.0).contains(&(fs * 1e-3)) {
            "; the time column looks like kiloseconds or a wrong scale: give time_s in seconds"
        } else {
            ""
        };
        return Err(ReplayError::RateOutOfRange {
            path: path.to_path_buf(),
            rate_hz: fs,
            interval_s: dt,
            hint,
        });
    }
    // Snap to an integer rate when the clock is that close (DAQ µs timestamps are quantised).
    let snapped = fs.round();
    Ok(if (fs - snapped).abs() / snapped < 1e-3 {
        snapped
    } else {
        fs
    })
}

/// Largest relative difference between a given sample rate and a file's time stamps.
pub const RATE_TOLERANCE: f64 = 0.01;

/// The sample rate to evaluate `path` at: the file's (from its time stamps), or `given` (the
/// option / config), which must agree with the file within [`RATE_TOLERANCE`] unless `force`
/// (then a warning). A one-column CSV has no time stamps: `given` is its rate.
pub fn resolve_sample_rate_hz(
    path: &Path,
    opts: &ReplayOptions,
    given: Option<f64>,
    force: bool,
) -> Result<f64, ReplayError> {
    reconcile_sample_rate_hz(path, estimate_sample_rate_hz(path, opts), given, force)
}

/// [`resolve_sample_rate_hz`] with the rate already `measured` from the file's time stamps
/// (a stream read once: the caller measured it from the first events it holds).
pub fn reconcile_sample_rate_hz(
    path: &Path,
    measured: Result<f64, ReplayError>,
    given: Option<f64>,
    force: bool,
) -> Result<f64, ReplayError> {
    let Some(given) = given else {
        return measured;
    };
    let measured = match measured {
        Ok(m) => m,
        // Too few time stamps to measure: nothing contradicts the given rate.
        Err(e) => {
            tracing::warn!("{e}; evaluating at the given {given} Hz");
            return Ok(given);
        }
    };
    let diff = (given - measured).abs() / measured;
    if diff <= RATE_TOLERANCE {
        return Ok(given);
    }
    if force {
        tracing::warn!(
            file = %path.display(),
            "the given sample rate {given} Hz (--sample-rate-hz / sample_rate_hz) contradicts \
             the file's time stamps, {measured} Hz ({:.1} % apart); evaluating at {given} Hz \
             as forced",
            diff * 100.0
        );
        Ok(given)
    } else {
        Err(ReplayError::RateContradiction {
            path: path.to_path_buf(),
            given_hz: given,
            measured_hz: measured,
            apart_percent: diff * 100.0,
        })
    }
}

/// Replay files into `tx`, at `speed` × recorded pace (0 = as fast as possible, waiting for
/// the receiver so no event is dropped). Each sample keeps the recording's data time
/// (`host_time_ns`, hence its `log_time` when re-recorded) at any speed — a file with no clock
/// of its own (`host_time_ns` 0: CSV) gets [`crate::event::DEFAULT_START_NS`] + its sample
/// time; the host monotonic time is restamped to now from `ctx`'s clock (the replay's own
/// pace). DAQ times and sequence numbers are kept. Returns when all files are replayed, the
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
    // Pacing is measured on the context's clock; tokio only sleeps the time that is left.
    let start_ns = ctx.mono_ns();
    let mut replayed_s = 0.0;
    for path in files {
        // Reading is synchronous and fast; batch it through a small blocking channel.
        let (btx, mut brx) = mpsc::channel::<Result<SourceEvent, ReplayError>>(1024);
        let p = path.clone();
        let o = opts.clone();
        let reader = tokio::task::spawn_blocking(move || {
            let mut it = match open_file(&p, &o) {
                Ok(it) => it,
                Err(e) => {
                    let _ = btx.blocking_send(Err(e));
                    return;
                }
            };
            for ev in it.by_ref() {
                if btx.blocking_send(ev).is_err() {
                    return;
                }
            }
            if let Some(s) = it.bad_rows().summary(&p) {
                tracing::warn!("{s}");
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
                    let due_ns = start_ns + ((replayed_s / speed).max(0.0) * 1e9) as u64;
                    let ahead_ns = due_ns.saturating_sub(ctx.mono_ns());
                    if ahead_ns > 5_000_000 {
                        tokio::select! {
                            _ = tokio::time::sleep(Duration::from_nanos(ahead_ns)) => {}
                            _ = ctx.stopped() => return Ok(()),
                        }
                    }
                }
                if s.host_time_ns <= 0 {
                    s.host_time_ns = crate::event::DEFAULT_START_NS + (t * 1e9).round() as i64;
                }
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

impl ReplayConfig {
    /// Checks every field; errors name it as `source.replay.<field>`.
    pub fn validate(&self) -> Result<(), crate::field_error::FieldError> {
        use crate::field_error::FieldError;
        if self.files.is_empty() {
            return Err(FieldError::new(
                "source.replay.files",
                "needs at least one file",
            ));
        }
        super::check_speed("source.replay.speed", self.speed)
    }
}

/// A replay as a daemon source: the files of `[source.replay]` with the options that open
/// them (the CSV rate, the candump signal).
#[derive(Debug, Clone)]
pub struct ReplaySource {
    pub files: Vec<PathBuf>,
    pub speed: f64,
    pub opts: ReplayOptions,
}

/// A replayed file that does not open or whose header does not parse.
#[derive(Debug, thiserror::Error)]
#[error("source.replay.files: {source}")]
pub struct ReplayPreflightError {
    #[source]
    pub source: ReplayError,
}

impl super::Source for ReplaySource {
    fn kind(&self) -> &'static str {
        "replay"
    }

    fn lossless(&self) -> bool {
        self.speed == 0.0
    }

    /// Every file opens and its header parses.
    fn preflight(&self) -> Result<Vec<String>, super::SourceError> {
        for f in &self.files {
            open_file(f, &self.opts).map_err(|source| ReplayPreflightError { source })?;
        }
        Ok(Vec::new())
    }

    fn build(&self, ctx: SourceContext) -> super::SourceTask {
        let (files, speed) = (self.files.clone(), self.speed);
        let opts = ReplayOptions {
            clock: ctx.clock.clone(),
            ..self.opts.clone()
        };
        Box::pin(async move { run(files, opts, speed, ctx).await.map_err(Into::into) })
    }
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
