//! Crash-safe, rotating MCAP recorder for springride recordings.
//!
//! Layout of every file (MCAP spec <https://mcap.dev/spec>, written with the `mcap` crate):
//! one metadata record `springride` (the caller's map plus `vehicle` and `software_version`),
//! then compressed chunks ([`ChunkCompression`], lz4 by default) holding four channels:
//!
//! | topic          | encoding | schema                         | one message per |
//! |----------------|----------|--------------------------------|-----------------|
//! | [`TOPIC_ACCEL`] | protobuf | `springride.AccelSample`      | sample          |
//! | [`TOPIC_DIAGNOSTICS`] | protobuf | `springride.Diagnostic` | diagnostic      |
//! | [`TOPIC_MARKERS`] | protobuf | `springride.SegmentMarker`  | segment marker  |
//! | [`TOPIC_RESULTS`] | json   | `springride.SegmentResult` (jsonschema) | result |
//!
//! Sample `log_time` = host wall clock (ns), `publish_time` = DAQ time (ns) when the device
//! sends one, else the host time. Markers and diagnostics carry the log time of the latest
//! sample (wall clock before the first sample), results the time the caller gives.
//!
//! Crash safety: the crate closes a chunk only when it exceeds the chunk size or on
//! `flush()`, so [`Recorder::tick`] flushes every `flush_interval_s` (closing the chunk and
//! writing it to the OS) and calls `fdatasync` at most every `sync_interval_s`. After a
//! `kill -9` every message up to the last flush is readable with [`read_events`]; after a
//! power loss, every message up to the last sync.
//!
//! [`read_events`]: super::read::read_events

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use prost::Message as _;
use serde::{Deserialize, Serialize};

use super::schema::{
    self, AccelSamplePb, DiagnosticPb, SegmentMarkerPb, DIAGNOSTIC_SCHEMA, MARKER_SCHEMA,
    SAMPLE_SCHEMA,
};
use crate::clock::{SharedClock, SystemClock};
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, Marker, SourceEvent};
use crate::field_error::FieldError;

/// Topic of the raw acceleration channel.
pub const TOPIC_ACCEL: &str = "/accel/raw";
/// Topic of the diagnostics channel.
pub const TOPIC_DIAGNOSTICS: &str = "/diagnostics";
/// Topic of the segment markers channel.
pub const TOPIC_MARKERS: &str = "/markers";
/// Topic of the per-segment results channel (JSON text).
pub const TOPIC_RESULTS: &str = "/results";
/// Schema name of the results channel.
pub const RESULT_SCHEMA: &str = "springride.SegmentResult";
/// Name of the metadata record repeated at the start of every file.
pub const METADATA_NAME: &str = "springride";

/// Errors of the recorder, reader, `inspect` and `recover`. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: I/O error: {source}", path.display())]
    Io { path: PathBuf, source: io::Error },
    #[error("{}: MCAP error: {source}", path.display())]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("{}: not an MCAP file (bad magic at byte 0)", path.display())]
    NotMcap { path: PathBuf },
    #[error(
        "{}: readable up to byte offset {valid_end} of {file_len}, then: {reason}",
        path.display()
    )]
    Truncated {
        path: PathBuf,
        valid_end: u64,
        file_len: u64,
        reason: String,
    },
    #[error("recorder config: {0}")]
    Config(#[from] FieldError),
    #[error("recorder thread: {0}")]
    Task(String),
}

impl RecordError {
    pub(crate) fn io(path: &Path, source: io::Error) -> Self {
        RecordError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn mcap(path: &Path, source: mcap::McapError) -> Self {
        RecordError::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Compression of the MCAP chunks.
///
/// One hour at 1 kHz (`benches/read_file.rs`): lz4 ~44 B/sample on disk, zstd ~36 B/sample
/// (16 of them the uncompressed message index); zstd decompression alone takes ~150 ms per
/// hour, more than the reader's whole budget, lz4 ~2.5x less.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChunkCompression {
    #[default]
    Lz4,
    Zstd,
}

impl ChunkCompression {
    pub(crate) fn mcap(self) -> Compression {
        match self {
            ChunkCompression::Lz4 => Compression::Lz4,
            ChunkCompression::Zstd => Compression::Zstd,
        }
    }
}

/// `[recorder]` section of the configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderConfig {
    /// Directory the files go to (created if missing).
    pub output_dir: PathBuf,
    /// Vehicle name: first part of every file name; letters, digits, `-`, `_`, `.` only.
    pub vehicle: String,
    /// Close the chunk and hand it to the OS this often (bounds the loss on `kill -9`).
    pub flush_interval_s: f64,
    /// `fdatasync` at most this often after a flush (bounds the loss on power failure);
    /// 0 = after every flush.
    pub sync_interval_s: f64,
    /// Rotate when the file reaches this size (checked every 256 messages and at every flush,
    /// so a file overshoots by at most that much data).
    pub max_file_bytes: u64,
    /// Rotate when the file spans this much log time (sample host time).
    pub max_file_duration_s: f64,
    /// Uncompressed chunk size target.
    pub chunk_size_bytes: u64,
    /// Chunk compression: `lz4` (default; reads ~2.5x faster) or `zstd` (~20% smaller files).
    pub compression: ChunkCompression,
    /// Stop writing when the free space of `output_dir` falls below this.
    pub min_free_bytes: u64,
    /// Resume only when free space is back above `min_free_bytes + resume_margin_bytes`.
    pub resume_margin_bytes: u64,
    /// Capacity of the bounded queue in front of [`super::RecorderTask`], in events.
    pub queue_capacity: usize,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            output_dir: PathBuf::from("./recordings"),
            vehicle: "vehicle".to_string(),
            flush_interval_s: 1.0,
            sync_interval_s: 5.0,
            max_file_bytes: 1 << 30,
            max_file_duration_s: 3600.0,
            chunk_size_bytes: 4 << 20,
            compression: ChunkCompression::default(),
            min_free_bytes: 256 << 20,
            resume_margin_bytes: 64 << 20,
            queue_capacity: 65_536,
        }
    }
}

impl RecorderConfig {
    /// Check every field; errors name `recorder.<field>`.
    pub fn validate(&self) -> Result<(), FieldError> {
        let err = |f: &str, m: String| Err(FieldError::new(format!("recorder.{f}"), m));
        if self.output_dir.as_os_str().is_empty() {
            return err("output_dir", "must not be empty".into());
        }
        if self.vehicle.is_empty()
            || !self
                .vehicle
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        {
            return err(
                "vehicle",
                format!(
                    "{:?}: must be non-empty and use only letters, digits, '-', '_', '.'",
                    self.vehicle
                ),
            );
        }
        if !(self.flush_interval_s.is_finite()
            && self.flush_interval_s > 0.0
            && self.flush_interval_s <= 60.0)
        {
            return err(
                "flush_interval_s",
                format!("{} must be in (0, 60] s", self.flush_interval_s),
            );
        }
        if !(self.sync_interval_s.is_finite()
            && self.sync_interval_s >= 0.0
            && self.sync_interval_s <= 3600.0)
        {
            return err(
                "sync_interval_s",
                format!("{} must be in [0, 3600] s", self.sync_interval_s),
            );
        }
        if self.max_file_bytes < 16 * 1024 {
            return err(
                "max_file_bytes",
                format!("{} must be at least 16384", self.max_file_bytes),
            );
        }
        if !(self.max_file_duration_s.is_finite() && self.max_file_duration_s > 0.0) {
            return err(
                "max_file_duration_s",
                format!(
                    "{} must be a positive number of s",
                    self.max_file_duration_s
                ),
            );
        }
        if !(1024..=(256 << 20)).contains(&self.chunk_size_bytes) {
            return err(
                "chunk_size_bytes",
                format!("{} must be in [1024, 256 MiB]", self.chunk_size_bytes),
            );
        }
        if !(1..=10_000_000).contains(&self.queue_capacity) {
            return err(
                "queue_capacity",
                format!("{} must be in [1, 10_000_000]", self.queue_capacity),
            );
        }
        Ok(())
    }
}

/// Free bytes available to an unprivileged writer at a path. Injectable for tests.
pub type FreeSpaceProbe = Arc<dyn Fn(&Path) -> io::Result<u64> + Send + Sync>;

/// Free space of the filesystem holding `path` for non-root users: `statvfs` `f_bavail * f_frsize`.
pub fn statvfs_free_bytes(path: &Path) -> io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    // SAFETY: statvfs is plain old data; libc fills it from a valid NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    #[allow(clippy::unnecessary_cast)]
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}

/// Counters of a [`Recorder`], readable any time.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RecorderStats {
    pub samples_written: u64,
    pub markers_written: u64,
    pub diagnostics_written: u64,
    pub results_written: u64,
    /// Samples accepted but not written (disk floor or write failure).
    pub samples_not_written: u64,
    /// Markers, diagnostics and results accepted but not written.
    pub events_not_written: u64,
    /// Queue drops reported to the recorder (written as `QueueDrop` diagnostics).
    pub queue_drops: u64,
    /// I/O errors while writing (each abandons the current file; a new one is opened later).
    pub write_errors: u64,
    pub files_opened: u64,
    pub flushes: u64,
    pub syncs: u64,
    /// Writing is paused because free space fell below `min_free_bytes`.
    pub disk_floor_active: bool,
    /// Last free-space reading, bytes.
    pub last_free_bytes: Option<u64>,
    /// The file being written.
    pub current_file: Option<PathBuf>,
}

type McapWriter = mcap::Writer<BufWriter<File>>;

struct Channels {
    accel: u16,
    diagnostics: u16,
    markers: u16,
    results: u16,
}

struct OpenFile {
    writer: McapWriter,
    /// A dup of the file descriptor, for `fdatasync` and `fstat`.
    sync_handle: File,
    path: PathBuf,
    ch: Channels,
    start_log_time: Option<u64>,
    sequence: u32,
    dirty: bool,
    since_size_check: u32,
}

/// The synchronous recorder: call `write_*` from one thread, `tick` on a timer, `finish` at the end.
pub struct Recorder {
    cfg: RecorderConfig,
    metadata: BTreeMap<String, String>,
    probe: FreeSpaceProbe,
    /// Host time for file names, diagnostics and untimed messages.
    clock: SharedClock,
    file: Option<OpenFile>,
    next_index: u32,
    files: Vec<PathBuf>,
    flush_every: Duration,
    sync_every: Duration,
    last_flush: Instant,
    last_sync: Instant,
    last_disk_check: Instant,
    last_log_time: Option<u64>,
    /// Samples not written during the current pause (disk floor or failure).
    paused_samples: u64,
    buf: Vec<u8>,
    stats: RecorderStats,
}

fn clamp_ns(t: i64) -> u64 {
    t.max(0) as u64
}

/// `<vehicle>_<YYYYMMDDTHHMMSSZ>_<nnn>.mcap` for a start time in ns since the UNIX epoch.
pub fn file_name(vehicle: &str, start_ns: u64, index: u32) -> String {
    let secs = (start_ns / 1_000_000_000) as i64;
    let stamp = chrono::DateTime::from_timestamp(secs, 0)
        .map(|d| d.format("%Y%m%dT%H%M%SZ").to_string())
        .unwrap_or_else(|| "19700101T000000Z".to_string());
    format!("{vehicle}_{stamp}_{index:03}.mcap")
}

impl Recorder {
    /// Validate the config, check free space and open the first file (named from the wall clock).
    pub fn create(
        cfg: &RecorderConfig,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        Self::create_with_probe(cfg, metadata, Arc::new(statvfs_free_bytes))
    }

    /// [`Recorder::create`] with an injected free-space probe (tests, simulations).
    pub fn create_with_probe(
        cfg: &RecorderConfig,
        metadata: &BTreeMap<String, String>,
        probe: FreeSpaceProbe,
    ) -> Result<Self, RecordError> {
        Self::create_with(cfg, metadata, probe, SystemClock::shared())
    }

    /// [`Recorder::create`] with an injected free-space probe and clock.
    pub fn create_with(
        cfg: &RecorderConfig,
        metadata: &BTreeMap<String, String>,
        probe: FreeSpaceProbe,
        clock: SharedClock,
    ) -> Result<Self, RecordError> {
        cfg.validate()?;
        fs::create_dir_all(&cfg.output_dir).map_err(|e| RecordError::io(&cfg.output_dir, e))?;
        let mut md = metadata.clone();
        md.entry("vehicle".into())
            .or_insert_with(|| cfg.vehicle.clone());
        md.entry("software_version".into())
            .or_insert_with(|| format!("springride {}", env!("CARGO_PKG_VERSION")));
        let now = Instant::now();
        let mut rec = Recorder {
            flush_every: Duration::from_secs_f64(cfg.flush_interval_s),
            sync_every: Duration::from_secs_f64(cfg.sync_interval_s),
            cfg: cfg.clone(),
            metadata: md,
            probe,
            clock,
            file: None,
            next_index: 0,
            files: Vec::new(),
            last_flush: now,
            last_sync: now,
            last_disk_check: now,
            last_log_time: None,
            paused_samples: 0,
            buf: Vec::with_capacity(128),
            stats: RecorderStats::default(),
        };
        match (rec.probe)(&rec.cfg.output_dir) {
            Ok(free) if free < rec.cfg.min_free_bytes => {
                // No file yet to hold a diagnostic: log it; `check_disk` resumes later.
                tracing::error!(
                    free_bytes = free,
                    min_free_bytes = rec.cfg.min_free_bytes,
                    "free disk space below floor at start: recording paused"
                );
                rec.stats.disk_floor_active = true;
                rec.stats.last_free_bytes = Some(free);
            }
            Ok(free) => rec.stats.last_free_bytes = Some(free),
            Err(e) => tracing::warn!(error = %e, "free-space probe failed"),
        }
        if !rec.stats.disk_floor_active {
            // The first file must open: a bad directory is a configuration error.
            let f = rec.open_file(clamp_ns(rec.clock.wall_ns()))?;
            rec.file = Some(f);
        }
        Ok(rec)
    }

    /// Counters so far.
    pub fn stats(&self) -> RecorderStats {
        let mut s = self.stats.clone();
        s.current_file = self.file.as_ref().map(|f| f.path.clone());
        s
    }

    /// Files created so far (including the open one).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    fn open_file(&mut self, start_ns: u64) -> Result<OpenFile, RecordError> {
        let (path, file) = loop {
            let name = file_name(&self.cfg.vehicle, start_ns, self.next_index);
            self.next_index += 1;
            let path = self.cfg.output_dir.join(name);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => break (path, f),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(RecordError::io(&path, e)),
            }
        };
        self.init_file(path, file)
    }

    /// Header, metadata, schemas and channels on a freshly created file.
    fn init_file(&mut self, path: PathBuf, file: File) -> Result<OpenFile, RecordError> {
        let sync_handle = file.try_clone().map_err(|e| RecordError::io(&path, e))?;
        let opts = WriteOptions::new()
            .compression(Some(self.cfg.compression.mcap()))
            .compression_threads(0)
            .chunk_size(Some(self.cfg.chunk_size_bytes))
            .profile("")
            .library(format!("springride {}", env!("CARGO_PKG_VERSION")));
        let m = |e| RecordError::mcap(&path, e);
        let mut writer = opts
            .create(BufWriter::with_capacity(64 * 1024, file))
            .map_err(m)?;
        writer
            .write_metadata(&Metadata {
                name: METADATA_NAME.to_string(),
                metadata: self.metadata.clone(),
            })
            .map_err(m)?;
        let pb = schema::schema_bytes();
        let none = BTreeMap::new();
        let s_sample = writer
            .add_schema(SAMPLE_SCHEMA, "protobuf", &pb)
            .map_err(m)?;
        let s_diag = writer
            .add_schema(DIAGNOSTIC_SCHEMA, "protobuf", &pb)
            .map_err(m)?;
        let s_marker = writer
            .add_schema(MARKER_SCHEMA, "protobuf", &pb)
            .map_err(m)?;
        let s_result = writer
            .add_schema(
                RESULT_SCHEMA,
                "jsonschema",
                br#"{"type":"object","title":"springride per-segment result"}"#,
            )
            .map_err(m)?;
        let ch = Channels {
            accel: writer
                .add_channel(s_sample, TOPIC_ACCEL, "protobuf", &none)
                .map_err(m)?,
            diagnostics: writer
                .add_channel(s_diag, TOPIC_DIAGNOSTICS, "protobuf", &none)
                .map_err(m)?,
            markers: writer
                .add_channel(s_marker, TOPIC_MARKERS, "protobuf", &none)
                .map_err(m)?,
            results: writer
                .add_channel(s_result, TOPIC_RESULTS, "json", &none)
                .map_err(m)?,
        };
        // Make the header, metadata and channels durable at once: an empty file is still valid.
        writer.flush().map_err(m)?;
        tracing::info!(path = %path.display(), "recording to new file");
        self.files.push(path.clone());
        self.stats.files_opened += 1;
        Ok(OpenFile {
            writer,
            sync_handle,
            path,
            ch,
            start_log_time: None,
            sequence: 0,
            dirty: false,
            since_size_check: 0,
        })
    }

    /// Finalise a file: summary, indexes, footer, then `fsync`.
    fn close_file(f: OpenFile) -> Result<PathBuf, RecordError> {
        let OpenFile {
            mut writer,
            sync_handle,
            path,
            ..
        } = f;
        writer.finish().map_err(|e| RecordError::mcap(&path, e))?;
        let mut buf = writer.into_inner();
        io::Write::flush(&mut buf).map_err(|e| RecordError::io(&path, e))?;
        sync_handle
            .sync_all()
            .map_err(|e| RecordError::io(&path, e))?;
        tracing::info!(path = %path.display(), "recording file finalised");
        Ok(path)
    }

    /// A write failed: log, count, drop the file as it is (readable up to its last flush);
    /// a new file is opened at the next free-space check.
    fn abandon_file(&mut self, err: RecordError) {
        self.stats.write_errors += 1;
        tracing::error!(error = %err, "recording write failed; file abandoned, will retry");
        if let Some(f) = self.file.take() {
            // `into_inner` skips the summary (it would fail the same way); the file keeps
            // every chunk up to the last successful flush.
            drop(f.writer.into_inner());
        }
    }

    fn check_disk(&mut self) {
        self.last_disk_check = Instant::now();
        let free = match (self.probe)(&self.cfg.output_dir) {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!(error = %e, dir = %self.cfg.output_dir.display(), "free-space probe failed");
                return;
            }
        };
        self.stats.last_free_bytes = Some(free);
        if !self.stats.disk_floor_active && free < self.cfg.min_free_bytes {
            tracing::error!(
                free_bytes = free,
                min_free_bytes = self.cfg.min_free_bytes,
                "free disk space below floor: recording paused"
            );
            // Record why the recording stops, then close the chunk so it is on disk.
            let d = Diagnostic {
                mono_time_ns: self.clock.mono_ns(),
                kind: DiagnosticKind::DiskFloor { free_bytes: free },
                detail: format!(
                    "free {free} B < min_free_bytes {} B in {}: recording paused",
                    self.cfg.min_free_bytes,
                    self.cfg.output_dir.display()
                ),
            };
            self.write_diagnostic_now(&d);
            self.flush_now(true);
            self.stats.disk_floor_active = true;
            self.paused_samples = 0;
        } else if self.stats.disk_floor_active
            && free
                >= self
                    .cfg
                    .min_free_bytes
                    .saturating_add(self.cfg.resume_margin_bytes)
        {
            self.stats.disk_floor_active = false;
            tracing::warn!(
                free_bytes = free,
                not_written = self.paused_samples,
                "free disk space back: recording resumed"
            );
            self.resume(free, "disk space back");
        } else if !self.stats.disk_floor_active && self.file.is_none() {
            self.resume(free, "retry after write failure");
        }
    }

    fn resume(&mut self, free: u64, why: &str) {
        if self.file.is_none() {
            let start = self
                .last_log_time
                .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()));
            match self.open_file(start) {
                Ok(f) => self.file = Some(f),
                Err(e) => {
                    self.stats.write_errors += 1;
                    tracing::error!(error = %e, "cannot open a new recording file");
                    return;
                }
            }
        }
        let d = Diagnostic {
            mono_time_ns: self.clock.mono_ns(),
            kind: DiagnosticKind::Other,
            detail: format!(
                "recording resumed ({why}, free {free} B): {} samples not written",
                self.paused_samples
            ),
        };
        self.write_diagnostic_now(&d);
        self.paused_samples = 0;
    }

    fn writable(&self) -> bool {
        self.file.is_some() && !self.stats.disk_floor_active
    }

    fn flush_now(&mut self, force_sync: bool) {
        self.last_flush = Instant::now();
        let Some(f) = self.file.as_mut() else { return };
        if let Err(e) = f.writer.flush() {
            let e = RecordError::mcap(&f.path, e);
            self.abandon_file(e);
            return;
        }
        f.dirty = false;
        self.stats.flushes += 1;
        if force_sync || self.last_flush.duration_since(self.last_sync) >= self.sync_every {
            self.last_sync = self.last_flush;
            if let Err(e) = f.sync_handle.sync_data() {
                let e = RecordError::io(&f.path, e);
                self.abandon_file(e);
                return;
            }
            self.stats.syncs += 1;
        }
        self.check_size();
    }

    fn check_size(&mut self) {
        let Some(f) = self.file.as_mut() else { return };
        f.since_size_check = 0;
        let len = match f.sync_handle.metadata() {
            Ok(m) => m.len(),
            Err(_) => return,
        };
        if len >= self.cfg.max_file_bytes {
            let start = self
                .last_log_time
                .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()));
            self.rotate(start);
        }
    }

    fn rotate(&mut self, start_ns: u64) {
        if let Some(f) = self.file.take() {
            if let Err(e) = Self::close_file(f) {
                self.stats.write_errors += 1;
                tracing::error!(error = %e, "finalising recording file failed");
            }
        }
        match self.open_file(start_ns) {
            Ok(f) => self.file = Some(f),
            Err(e) => {
                self.stats.write_errors += 1;
                tracing::error!(error = %e, "cannot open the next recording file; will retry");
            }
        }
    }

    /// Timer duty, also run at every `write_*`: free-space check and flush every
    /// `flush_interval_s` (with `fdatasync` every `sync_interval_s`), size rotation.
    pub fn tick(&mut self) -> Result<(), RecordError> {
        let now = Instant::now();
        if now.duration_since(self.last_disk_check) >= self.flush_every {
            self.check_disk();
        }
        if now.duration_since(self.last_flush) >= self.flush_every {
            if self.file.as_ref().is_some_and(|f| f.dirty) {
                self.flush_now(false);
            } else {
                self.last_flush = now;
            }
        }
        Ok(())
    }

    /// Before writing a message at `log_time`: timer duty, rotation by duration.
    fn before_write(&mut self, log_time: u64) {
        let _ = self.tick();
        let max_ns = self.cfg.max_file_duration_s * 1e9;
        let rotate = self.writable()
            && self.file.as_ref().is_some_and(|f| {
                f.start_log_time
                    .is_some_and(|s| log_time.saturating_sub(s) as f64 >= max_ns)
            });
        if rotate {
            self.rotate(log_time);
        }
    }

    fn put(&mut self, channel: fn(&Channels) -> u16, log_time: u64, publish_time: u64) -> bool {
        let Some(f) = self.file.as_mut() else {
            return false;
        };
        let header = MessageHeader {
            channel_id: channel(&f.ch),
            sequence: f.sequence,
            log_time,
            publish_time,
        };
        if let Err(e) = f.writer.write_to_known_channel(&header, &self.buf) {
            let e = RecordError::mcap(&f.path, e);
            self.abandon_file(e);
            return false;
        }
        f.sequence = f.sequence.wrapping_add(1);
        f.dirty = true;
        f.start_log_time.get_or_insert(log_time);
        f.since_size_check += 1;
        if f.since_size_check >= 256 {
            self.check_size();
        }
        true
    }

    fn other_log_time(&self) -> u64 {
        self.last_log_time
            .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()))
    }

    /// Write one event. Never fails on disk trouble: samples not written are counted in
    /// [`RecorderStats::samples_not_written`].
    pub fn write_event(&mut self, ev: &SourceEvent) -> Result<(), RecordError> {
        match ev {
            SourceEvent::Sample(s) => self.write_sample(s),
            SourceEvent::Marker(m) => self.write_marker(m),
            SourceEvent::Diagnostic(d) => {
                let t = self.other_log_time();
                self.before_write(t);
                if !self.write_diagnostic_now(d) {
                    self.stats.events_not_written += 1;
                }
            }
        }
        Ok(())
    }

    fn write_sample(&mut self, s: &Sample) {
        let log_time = clamp_ns(s.host_time_ns);
        self.before_write(log_time);
        self.last_log_time = Some(log_time);
        if !self.writable() {
            self.stats.samples_not_written += 1;
            self.paused_samples += 1;
            return;
        }
        let publish_time = s
            .daq_time_us
            .map(|us| us.saturating_mul(1000))
            .unwrap_or(log_time);
        let pb = AccelSamplePb::from(s);
        self.buf.clear();
        // Encoding into a Vec cannot fail (it grows).
        let _ = pb.encode(&mut self.buf);
        if self.put(|c| c.accel, log_time, publish_time) {
            self.stats.samples_written += 1;
        } else {
            self.stats.samples_not_written += 1;
            self.paused_samples += 1;
        }
    }

    fn write_marker(&mut self, m: &Marker) {
        let t = self.other_log_time();
        self.before_write(t);
        if !self.writable() {
            self.stats.events_not_written += 1;
            return;
        }
        let pb = SegmentMarkerPb {
            time_s: m.time_s,
            label: m.label.clone(),
        };
        self.buf.clear();
        let _ = pb.encode(&mut self.buf);
        if self.put(|c| c.markers, t, t) {
            self.stats.markers_written += 1;
        } else {
            self.stats.events_not_written += 1;
        }
    }

    /// Write a diagnostic without timer duty (used inside the duty itself). Writes even in
    /// the disk-floor state (the `DiskFloor` diagnostic itself), never when no file is open.
    fn write_diagnostic_now(&mut self, d: &Diagnostic) -> bool {
        if self.stats.disk_floor_active {
            return false;
        }
        let t = self.other_log_time();
        let pb = diagnostic_to_pb(d);
        self.buf.clear();
        let _ = pb.encode(&mut self.buf);
        let ok = self.put(|c| c.diagnostics, t, t);
        if ok {
            self.stats.diagnostics_written += 1;
        }
        ok
    }

    /// Record that `count` events were dropped by a full queue in front of the recorder
    /// (written as a `QueueDrop` diagnostic).
    pub fn note_queue_drops(&mut self, count: u64, detail: &str) -> Result<(), RecordError> {
        if count == 0 {
            return Ok(());
        }
        self.stats.queue_drops += count;
        let d = Diagnostic {
            mono_time_ns: self.clock.mono_ns(),
            kind: DiagnosticKind::QueueDrop { count },
            detail: detail.to_string(),
        };
        self.write_event(&SourceEvent::Diagnostic(d))
    }

    /// Write one per-segment result (JSON text) at `time_ns` (wall clock, ns).
    pub fn write_result(&mut self, time_ns: i64, json: &str) -> Result<(), RecordError> {
        let t = clamp_ns(time_ns);
        self.before_write(t);
        if !self.writable() {
            self.stats.events_not_written += 1;
            return Ok(());
        }
        self.buf.clear();
        self.buf.extend_from_slice(json.as_bytes());
        if self.put(|c| c.results, t, t) {
            self.stats.results_written += 1;
        } else {
            self.stats.events_not_written += 1;
        }
        Ok(())
    }

    /// Finalise the open file (summary, indexes, `fsync`) and return every file written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, RecordError> {
        if let Some(f) = self.file.take() {
            Self::close_file(f)?;
        }
        tracing::info!(stats = ?self.stats, "recorder finished");
        Ok(std::mem::take(&mut self.files))
    }
}

pub(crate) fn diagnostic_to_pb(d: &Diagnostic) -> DiagnosticPb {
    let mut pb = DiagnosticPb {
        mono_time_ns: d.mono_time_ns,
        kind: d.kind.name().to_string(),
        detail: d.detail.clone(),
        ..Default::default()
    };
    match &d.kind {
        DiagnosticKind::Gap { after_seq, missing } => {
            pb.after_seq = Some(*after_seq);
            pb.missing = Some(*missing);
        }
        DiagnosticKind::Reconnected { downtime_ms } => pb.downtime_ms = Some(*downtime_ms),
        DiagnosticKind::CanError { class } => pb.class = Some(class.clone()),
        DiagnosticKind::QueueDrop { count } => pb.count = Some(*count),
        DiagnosticKind::DiskFloor { free_bytes } => pb.free_bytes = Some(*free_bytes),
        DiagnosticKind::CrcError
        | DiagnosticKind::FramingError
        | DiagnosticKind::Connected
        | DiagnosticKind::Disconnected
        | DiagnosticKind::Other => {}
    }
    pb
}

/// Inverse of [`diagnostic_to_pb`]; `None` for an unknown kind name.
pub(crate) fn diagnostic_from_pb(pb: DiagnosticPb) -> Option<Diagnostic> {
    let kind = match pb.kind.as_str() {
        "gap" => DiagnosticKind::Gap {
            after_seq: pb.after_seq.unwrap_or(0),
            missing: pb.missing.unwrap_or(0),
        },
        "crc_error" => DiagnosticKind::CrcError,
        "framing_error" => DiagnosticKind::FramingError,
        "connected" => DiagnosticKind::Connected,
        "disconnected" => DiagnosticKind::Disconnected,
        "reconnected" => DiagnosticKind::Reconnected {
            downtime_ms: pb.downtime_ms.unwrap_or(0),
        },
        "can_error" => DiagnosticKind::CanError {
            class: pb.class.unwrap_or_default(),
        },
        "queue_drop" => DiagnosticKind::QueueDrop {
            count: pb.count.unwrap_or(0),
        },
        "disk_floor" => DiagnosticKind::DiskFloor {
            free_bytes: pb.free_bytes.unwrap_or(0),
        },
        "other" => DiagnosticKind::Other,
        _ => return None,
    };
    Some(Diagnostic {
        mono_time_ns: pb.mono_time_ns,
        kind,
        detail: pb.detail,
    })
}

/// Write samples to one finished MCAP file at `path` (for `synth`): no rotation, no disk
/// floor, one chunk per `4 MiB`, default compression. Returns the number of samples written.
pub fn write_samples(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    samples: impl IntoIterator<Item = Sample>,
) -> Result<u64, RecordError> {
    write_samples_with(path, metadata, samples, ChunkCompression::default())
}

/// [`write_samples`] with a given chunk compression.
pub fn write_samples_with(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    samples: impl IntoIterator<Item = Sample>,
    compression: ChunkCompression,
) -> Result<u64, RecordError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&dir).map_err(|e| RecordError::io(&dir, e))?;
    let file = File::create(path).map_err(|e| RecordError::io(path, e))?;
    let cfg = RecorderConfig {
        output_dir: dir,
        max_file_bytes: u64::MAX,
        max_file_duration_s: f64::MAX,
        compression,
        ..RecorderConfig::default()
    };
    let mut md = metadata.clone();
    md.entry("software_version".into())
        .or_insert_with(|| format!("springride {}", env!("CARGO_PKG_VERSION")));
    let mut rec = Recorder {
        flush_every: Duration::from_secs(3600),
        sync_every: Duration::from_secs(3600),
        cfg,
        metadata: md,
        probe: Arc::new(|_| Ok(u64::MAX)),
        clock: SystemClock::shared(),
        file: None,
        next_index: 0,
        files: Vec::new(),
        last_flush: Instant::now(),
        last_sync: Instant::now(),
        last_disk_check: Instant::now(),
        last_log_time: None,
        paused_samples: 0,
        buf: Vec::with_capacity(128),
        stats: RecorderStats::default(),
    };
    let opened = rec.init_file(path.to_path_buf(), file)?;
    rec.file = Some(opened);
    for s in samples {
        rec.write_sample(&s);
        if rec.stats.write_errors > 0 {
            return Err(RecordError::Task(format!(
                "{}: write failed after {} samples",
                path.display(),
                rec.stats.samples_written
            )));
        }
    }
    let n = rec.stats.samples_written;
    if let Some(f) = rec.file.take() {
        Recorder::close_file(f)?;
    }
    Ok(n)
}
