//! Crash-safe, rotating MCAP recorder for springride recordings.
//!
//! Layout of every file (MCAP spec <https://mcap.dev/spec>, written with the `mcap` crate):
//! one metadata record `springride` (the caller's map plus `vehicle` and `software_version`),
//! then compressed chunks ([`ChunkCompression`]: zstd by default for recordings, lz4 for `synth`)
//! holding these channels:
//!
//! | topic          | encoding | schema                         | one message per |
//! |----------------|----------|--------------------------------|-----------------|
//! | [`TOPIC_ACCEL`] | protobuf | `springride.AccelSample`      | sample          |
//! | [`TOPIC_DIAGNOSTICS`] | protobuf | `springride.Diagnostic` | diagnostic      |
//! | [`TOPIC_MARKERS`] | protobuf | `springride.SegmentMarker`  | segment marker  |
//! | [`TOPIC_RESULTS`] | json   | `springride.SegmentResult` (jsonschema) | result |
//! | [`TOPIC_LOG`]  | protobuf | `foxglove.Log` (well-known)    | diagnostic      |
//! | [`TOPIC_EVENTS`] | protobuf | `foxglove.Event` (well-known) | segment marker |
//! | [`TOPIC_NOTES`] | protobuf | `foxglove.Log` (well-known) | operator's note (`ctl note`) |
//! | [`TOPIC_METRICS`] | json  | `springride.LiveMetrics` (jsonschema) | metrics snapshot |
//! | [`TOPIC_GPS`]  | protobuf | `foxglove.LocationFix` (well-known) | position fix |
//! | [`TOPIC_GPS_STATUS`] | protobuf | `springride.GpsStatus` | position fix (quality, HDOP, ...) |
//! | [`TOPIC_SPEED`] | protobuf | `springride.VehicleSpeed`    | vehicle-speed reading |
//!
//! Times (Foxglove's timeline is `log_time`): a sample's `log_time` is its data time,
//! `host_time_ns` — the host wall clock at reception for live sources, the synthetic start
//! epoch plus the sample time for `synth`, the recording's own data time for replays — and
//! `publish_time` the DAQ time (ns) when the device sends one, else the same. Lean recordings
//! ([`RecorderConfig::lean_samples`], the default) do not repeat these two in the payload
//! ([`schema::lean_sample_pb`]) and write MCAP `sequence` 0. Markers and
//! diagnostics carry the log time of the latest sample; those that arrive before the first
//! sample are held (up to 2 s, 256 events) and written, in order, at the first sample's time,
//! so `log_time` never goes back (held longer, they are written at the wall clock). Fixes and
//! speeds are logged at their own data time (`host_time_ns`, the samples' clock), or at the
//! latest sample's when that is later (an early or late arrival: the log time never goes back;
//! the payload then carries the data time), and go through the same early-event rule; a fix's
//! `/gps/status` is written just before its `/gps`, with the same log time. Results and metrics carry the data time the caller gives.
//!
//! Crash safety: the crate closes a chunk only when it exceeds the chunk size or on
//! `flush()`, so [`Recorder::tick`] flushes every `flush_interval_s` (closing the chunk and
//! writing it to the OS) and calls `fdatasync` at the last flush before `sync_interval_s` has
//! passed since the previous one (so a power cut loses at most `sync_interval_s` of data). After a
//! `kill -9` every message up to the last flush is readable with [`read_events`]; after a
//! power loss, every message up to the last sync.
//!
//! File names ([`file_name`]): `<vehicle>_<UTC stamp>_<index>.mcap`, the stamp the data time
//! (`log_time`) of the file's first sample, the index counting the recording's files, so the
//! names sort in data order (snapshot files, [`super::snapshot_file_name`], and the daemon's
//! results file take the same clock). A file is created (and made durable) before data
//! arrives, under the time at hand, and renamed at its first sample (see
//! `Recorder::name_from_first_sample`).
//!
//! Time: every timer (flush, sync, free-space check, back-off after a write error, how long
//! early events are held) reads the recorder's [`crate::clock::Clock`] (`mono_ns`), never
//! `Instant::now()`; rotation by duration uses the messages' log time. Driven by a
//! [`crate::clock::ManualClock`], the recorder is deterministic (see the tests).
//!
//! [`read_events`]: super::reader::read_events

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use mcap::records::{MessageHeader, Metadata};
use mcap::Compression;
use prost::Message as _;
use serde::{Deserialize, Serialize};

use super::annotation::Annotation;
use super::error::RecordError;
use super::live_file::{spill_file_in, FileSink, FlushError, LiveCompression, LiveMcapWriter};
use super::schema::{
    self, diagnostic_to_pb, AccelSamplePb, SegmentMarkerPb, DIAGNOSTIC_SCHEMA, GPS_STATUS_SCHEMA,
    MARKER_SCHEMA, METADATA_NAME, RESULT_SCHEMA, SAMPLE_SCHEMA, SPEED_SCHEMA, TOPIC_ACCEL,
    TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_GPS, TOPIC_GPS_STATUS, TOPIC_LOG, TOPIC_MARKERS,
    TOPIC_METRICS, TOPIC_NOTES, TOPIC_RESULTS, TOPIC_SPEED,
};
use super::snapshot::{RecorderMode, SnapshotRequest, SnapshotRing};
use crate::clock::{SharedClock, SystemClock};
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, Fix, Marker, SourceEvent, Speed};
use crate::field_error::FieldError;

/// Events held before the first sample, at most (see the module doc).
const EARLY_MAX_EVENTS: usize = 256;
/// How long events are held before the first sample, at most.
const EARLY_MAX_AGE: Duration = Duration::from_secs(2);

/// Compression of the MCAP chunks. `Lz4` is the type's default (`synth` files, the analyze
/// benchmark input); [`RecorderConfig`] defaults to `Zstd` (live recordings: size matters more
/// than replay speed there, README "File size").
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

    /// The live writer's setting.
    pub(crate) fn live(self) -> LiveCompression {
        match self {
            ChunkCompression::Lz4 => LiveCompression::Lz4 { level: 0 },
            ChunkCompression::Zstd => LiveCompression::Zstd { level: 3 },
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
    /// Close the chunk and hand it to the OS this often (bounds the loss on `kill -9`; the
    /// writer thread sleeps until the next flush is due).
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
    /// Chunk compression: `zstd` (default for recordings: ~30 % smaller than lz4) or `lz4`
    /// (reads ~2.5x faster; `synth` files use it).
    pub compression: ChunkCompression,
    /// Lean samples: leave out of each `/accel/raw` payload what the MCAP message header
    /// already carries — `host_time_ns` (= `log_time`) and the DAQ time (= `publish_time`, with
    /// `daq_time_in_publish_time`) — and write MCAP `sequence` 0 ("not set"; the payload has
    /// the sample's own `seq`). Saves ~11 B per sample with zstd; springride restores the
    /// times exactly, schema-only readers (Foxglove, Python) see them in the message header.
    /// `false` writes every field in the payload, as older versions did.
    pub lean_samples: bool,
    /// Write a message index after each chunk (16 B per message, uncompressed). `false`
    /// saves about 16 B per sample, but `@mcap/core`'s `McapIndexedReader` (Foxglove) then
    /// cannot read the messages (it needs them); the Python reader, `@mcap/core`'s stream
    /// reader and springride itself do not.
    pub message_indexes: bool,
    /// Stop writing when the free space of `output_dir` falls below this.
    pub min_free_bytes: u64,
    /// Resume only when free space is back above `min_free_bytes + resume_margin_bytes`.
    pub resume_margin_bytes: u64,
    /// Capacity of the bounded queue in front of [`super::RecorderTask`], in events.
    pub queue_capacity: usize,
    /// `continuous` (default: every message to the rotating files, snapshots beside them) or
    /// `snapshot` (only the ring of the last `snapshot_buffer_s` is kept; files are written
    /// only for a snapshot: a trigger's firing or a request).
    pub mode: RecorderMode,
    /// Where snapshot files go (created if missing); default `<output_dir>/snapshots`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_dir: Option<PathBuf>,
    /// The snapshot ring's span of log time, s (the most a snapshot can reach back; ~20 B per
    /// sample, 60 s at 1 kHz ≈ 1.2 MB); 0 in `continuous` mode: no ring (then no trigger
    /// may have a pre-time and a requested snapshot starts at the request).
    pub snapshot_buffer_s: f64,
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
            compression: ChunkCompression::Zstd,
            lean_samples: true,
            message_indexes: true,
            min_free_bytes: 256 << 20,
            resume_margin_bytes: 64 << 20,
            queue_capacity: 65_536,
            mode: RecorderMode::Continuous,
            snapshot_dir: None,
            snapshot_buffer_s: 60.0,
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
        let ring_ok = self.snapshot_buffer_s.is_finite()
            && self.snapshot_buffer_s <= 3600.0
            && match self.mode {
                RecorderMode::Continuous => self.snapshot_buffer_s >= 0.0,
                RecorderMode::Snapshot => self.snapshot_buffer_s > 0.0,
            };
        if !ring_ok {
            return err(
                "snapshot_buffer_s",
                format!(
                    "{} must be in (0, 3600] s ([0, 3600] with mode = \"continuous\")",
                    self.snapshot_buffer_s
                ),
            );
        }
        if self
            .snapshot_dir
            .as_ref()
            .is_some_and(|d| d.as_os_str().is_empty())
        {
            return err("snapshot_dir", "must not be empty".into());
        }
        Ok(())
    }

    /// Where snapshot files go: `snapshot_dir`, else `<output_dir>/snapshots`.
    pub fn snapshot_dir(&self) -> PathBuf {
        self.snapshot_dir
            .clone()
            .unwrap_or_else(|| self.output_dir.join("snapshots"))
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
    /// Snapshot files finalised, in order.
    pub snapshot_files: Vec<PathBuf>,
    /// Heap bytes of the snapshot ring ([`SnapshotRing::memory_bytes`]).
    pub snapshot_ring_bytes: u64,
}

/// Wraps each new recording file before the recorder writes to it (tests inject write errors
/// here; production uses the file itself).
pub type SinkWrapper = Arc<dyn Fn(File) -> Box<dyn FileSink> + Send + Sync>;

/// The production [`SinkWrapper`]: the file itself.
pub fn plain_sink() -> SinkWrapper {
    Arc::new(|f: File| Box::new(f) as Box<dyn FileSink>)
}

type McapWriter = LiveMcapWriter<Box<dyn FileSink>>;

/// Called on the recorder's thread with the path of every recording or snapshot file that was
/// finalised (the uploader's feed); it must not block (`try_send`).
pub type FinalisedHook = Arc<dyn Fn(&Path) + Send + Sync>;

/// Longest wait between two attempts after a write error.
const MAX_BACKOFF: Duration = Duration::from_secs(30);

#[derive(Debug, PartialEq)]
struct Channels {
    accel: u16,
    diagnostics: u16,
    markers: u16,
    results: u16,
    log: u16,
    events: u16,
    metrics: u16,
    gps: u16,
    gps_status: u16,
    speed: u16,
    notes: u16,
}

/// The channel ids every file has (they are added in this order in [`new_mcap_writer`]): the
/// ring keeps a message's id, and a snapshot file writes it unchanged.
const CHANNELS: Channels = Channels {
    accel: 0,
    diagnostics: 1,
    markers: 2,
    results: 3,
    log: 4,
    events: 5,
    metrics: 6,
    gps: 7,
    gps_status: 8,
    speed: 9,
    notes: 10,
};

/// A snapshot file being written (see [`super::snapshot`]).
struct OpenSnapshot {
    id: u64,
    path: PathBuf,
    writer: McapWriter,
    start_ns: u64,
    end_ns: Option<u64>,
    sequence: u32,
}

struct OpenFile {
    writer: McapWriter,
    path: PathBuf,
    ch: Channels,
    start_log_time: Option<u64>,
    /// The index in the recorder's own file name ([`file_name`]), which is renamed to the
    /// data time of its first sample; `None` for a file the caller named (`synth`).
    index: Option<u32>,
    /// Its first sample has been written (and the file named by its time).
    named: bool,
    sequence: u32,
    dirty: bool,
    since_size_check: u32,
}

/// The synchronous recorder: call `write_*` from one thread, `tick` on a timer, `finish` at the end.
pub struct Recorder {
    cfg: RecorderConfig,
    metadata: BTreeMap<String, String>,
    probe: FreeSpaceProbe,
    /// Host time for file names, diagnostics and untimed messages, and the one time source
    /// of every timer decision (flush, sync, free-space check, back-off, early events):
    /// [`Recorder::tick`] with a [`crate::clock::ManualClock`] flushes exactly when it says.
    clock: SharedClock,
    wrap_sink: SinkWrapper,
    file: Option<OpenFile>,
    /// After a write error: no writing before this monotonic clock reading, ns (samples are
    /// counted as lost).
    retry_at: Option<u64>,
    /// The timer duty is not run before each write ([`Recorder::defer_ticks`]).
    ticks_deferred: bool,
    backoff: Duration,
    /// Samples lost since the last write error (reported when writing works again).
    lost_since_error: u64,
    next_index: u32,
    files: Vec<PathBuf>,
    flush_every: Duration,
    sync_every: Duration,
    /// Monotonic clock readings (ns, [`crate::clock::Clock::mono_ns`]) of the last flush,
    /// sync and free-space check: every timer decision compares the clock with these.
    last_flush: u64,
    last_sync: u64,
    last_disk_check: u64,
    last_log_time: Option<u64>,
    /// Samples not written during the current pause (disk floor or failure).
    paused_samples: u64,
    buf: Vec<u8>,
    stats: RecorderStats,
    /// Markers and diagnostics that arrived before the first sample (see the module doc).
    /// Each with the monotonic clock reading (ns) it arrived at.
    early: Vec<(u64, SourceEvent)>,
    /// The last `snapshot_buffer_s` of written messages (none if 0).
    ring: Option<SnapshotRing>,
    /// Snapshot files being written.
    snapshots: Vec<OpenSnapshot>,
    /// Told of every finalised file ([`Recorder::on_finalised`]).
    finalised: Option<FinalisedHook>,
}

fn clamp_ns(t: i64) -> u64 {
    t.max(0) as u64
}

/// Time from monotonic clock reading `since` to `now` (both ns; zero if the clock reads earlier).
fn elapsed(now: u64, since: u64) -> Duration {
    Duration::from_nanos(now.saturating_sub(since))
}

/// `rename(from, to)` that fails with `AlreadyExists` instead of replacing `to`
/// (`renameat2(RENAME_NOREPLACE)`, Linux ≥ 3.15 on ext4, xfs, btrfs, tmpfs).
fn rename_no_replace(from: &Path, to: &Path) -> io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes())
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))
    };
    let (from, to) = (c(from)?, c(to)?);
    // SAFETY: two valid NUL-terminated paths, relative to the working directory.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            from.as_ptr(),
            libc::AT_FDCWD,
            to.as_ptr(),
            libc::RENAME_NOREPLACE,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// `<vehicle>_<YYYYMMDDTHHMMSSZ>_<nnn>.mcap` for a start time in ns since the UNIX epoch.
pub fn file_name(vehicle: &str, start_ns: u64, index: u32) -> String {
    let secs = (start_ns / 1_000_000_000) as i64;
    let stamp = chrono::DateTime::from_timestamp(secs, 0)
        .map(|d| d.format("%Y%m%dT%H%M%SZ").to_string())
        .unwrap_or_else(|| "19700101T000000Z".to_string());
    format!("{vehicle}_{stamp}_{index:03}.mcap")
}

/// One message into a snapshot file (its chunk flushed at the recording's chunk size).
fn write_to_snapshot(
    snap: &mut OpenSnapshot,
    cfg: &RecorderConfig,
    channel: u16,
    log_time: u64,
    publish_time: u64,
    payload: &[u8],
) {
    let header = MessageHeader {
        channel_id: channel,
        sequence: if cfg.lean_samples { 0 } else { snap.sequence },
        log_time,
        publish_time,
    };
    snap.writer.write_message(&header, payload);
    snap.sequence = snap.sequence.wrapping_add(1);
    if snap.writer.open_chunk_bytes() as u64 >= cfg.chunk_size_bytes {
        if let Err(e) = snap.writer.flush() {
            tracing::error!(path = %snap.path.display(), error = %e.source, "snapshot write failed");
        }
    }
}

/// Create `path`, or `<stem>-2.mcap`, `-3`, … when it exists (never replacing a file).
fn create_unique(path: &Path) -> Result<(PathBuf, File), RecordError> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut candidate = path.to_path_buf();
    for n in 2.. {
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&candidate)
        {
            Ok(f) => return Ok((candidate, f)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < 10_000 => {
                candidate = path.with_file_name(format!("{stem}-{n}.{ext}"));
            }
            Err(e) => return Err(RecordError::io(&candidate, e)),
        }
    }
    unreachable!("the loop returns")
}

/// A new file's writer with the recording's layout: header, the `springride` metadata
/// record, every schema and channel (ids as [`CHANNELS`]), not yet flushed.
fn new_mcap_writer(
    sink: Box<dyn FileSink>,
    path: &Path,
    metadata: &BTreeMap<String, String>,
    cfg: &RecorderConfig,
) -> Result<(McapWriter, Channels), RecordError> {
    let library = format!("springride {}", env!("CARGO_PKG_VERSION"));
    let io_err = |e| RecordError::io(path, e);
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let spill = spill_file_in(&dir).map_err(|e| RecordError::io(&dir, e))?;
    let mut writer = LiveMcapWriter::create(
        sink,
        spill,
        &library,
        cfg.compression.live(),
        cfg.message_indexes,
    )
    .map_err(io_err)?;
    writer.write_metadata(&Metadata {
        name: METADATA_NAME.to_string(),
        metadata: metadata.clone(),
    });
    let pb = schema::schema_bytes();
    let none = BTreeMap::new();
    let s_sample = writer.add_schema(SAMPLE_SCHEMA, "protobuf", &pb);
    let s_diag = writer.add_schema(DIAGNOSTIC_SCHEMA, "protobuf", &pb);
    let s_marker = writer.add_schema(MARKER_SCHEMA, "protobuf", &pb);
    let s_result = writer.add_schema(
        RESULT_SCHEMA,
        "jsonschema",
        schema::RESULT_JSON_SCHEMA.as_bytes(),
    );
    let (log_name, log_pb) = schema::foxglove_schema::<foxglove::messages::Log>();
    let s_log = writer.add_schema(&log_name, "protobuf", &log_pb);
    let (event_name, event_pb) = schema::foxglove_schema::<foxglove::messages::Event>();
    let s_event = writer.add_schema(&event_name, "protobuf", &event_pb);
    let s_metrics = writer.add_schema(
        schema::METRICS_SCHEMA,
        "jsonschema",
        schema::METRICS_JSON_SCHEMA.as_bytes(),
    );
    let (fix_name, fix_pb) = schema::foxglove_schema::<foxglove::messages::LocationFix>();
    let s_fix = writer.add_schema(&fix_name, "protobuf", &fix_pb);
    let s_gps_status = writer.add_schema(GPS_STATUS_SCHEMA, "protobuf", &pb);
    let s_speed = writer.add_schema(SPEED_SCHEMA, "protobuf", &pb);
    let ch = Channels {
        accel: writer.add_channel(s_sample, TOPIC_ACCEL, "protobuf", &none),
        diagnostics: writer.add_channel(s_diag, TOPIC_DIAGNOSTICS, "protobuf", &none),
        markers: writer.add_channel(s_marker, TOPIC_MARKERS, "protobuf", &none),
        results: writer.add_channel(s_result, TOPIC_RESULTS, "json", &none),
        log: writer.add_channel(s_log, TOPIC_LOG, "protobuf", &none),
        events: writer.add_channel(s_event, TOPIC_EVENTS, "protobuf", &none),
        metrics: writer.add_channel(s_metrics, TOPIC_METRICS, "json", &none),
        gps: writer.add_channel(s_fix, TOPIC_GPS, "protobuf", &none),
        gps_status: writer.add_channel(s_gps_status, TOPIC_GPS_STATUS, "protobuf", &none),
        speed: writer.add_channel(s_speed, TOPIC_SPEED, "protobuf", &none),
        notes: writer.add_channel(s_log, TOPIC_NOTES, "protobuf", &none),
    };
    debug_assert_eq!(ch, CHANNELS, "the channel ids every file has");
    Ok((writer, ch))
}

impl Recorder {
    /// Validate the config, check free space and open the first file (named from the wall
    /// clock until its first sample renames it to that sample's data time).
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
        Self::create_with_io(cfg, metadata, probe, SystemClock::shared(), plain_sink())
    }

    /// [`Recorder::create`] with an injected free-space probe and clock.
    pub fn create_with(
        cfg: &RecorderConfig,
        metadata: &BTreeMap<String, String>,
        probe: FreeSpaceProbe,
        clock: SharedClock,
    ) -> Result<Self, RecordError> {
        Self::create_with_io(cfg, metadata, probe, clock, plain_sink())
    }

    /// [`Recorder::create_with`] with every file wrapped by `wrap_sink` (tests inject write
    /// errors, e.g. a disk that fills).
    pub fn create_with_io(
        cfg: &RecorderConfig,
        metadata: &BTreeMap<String, String>,
        probe: FreeSpaceProbe,
        clock: SharedClock,
        wrap_sink: SinkWrapper,
    ) -> Result<Self, RecordError> {
        cfg.validate()?;
        fs::create_dir_all(&cfg.output_dir).map_err(|e| RecordError::io(&cfg.output_dir, e))?;
        let mut md = metadata.clone();
        md.entry("vehicle".into())
            .or_insert_with(|| cfg.vehicle.clone());
        md.entry("software_version".into())
            .or_insert_with(|| format!("springride {}", env!("CARGO_PKG_VERSION")));
        let now = clock.mono_ns();
        let mut rec = Recorder {
            flush_every: Duration::from_secs_f64(cfg.flush_interval_s),
            sync_every: Duration::from_secs_f64(cfg.sync_interval_s),
            cfg: cfg.clone(),
            metadata: md,
            probe,
            wrap_sink,
            clock,
            file: None,
            retry_at: None,
            ticks_deferred: false,
            backoff: Duration::ZERO,
            lost_since_error: 0,
            next_index: 0,
            files: Vec::new(),
            last_flush: now,
            last_sync: now,
            last_disk_check: now,
            last_log_time: None,
            paused_samples: 0,
            buf: Vec::with_capacity(128),
            stats: RecorderStats::default(),
            early: Vec::new(),
            ring: (cfg.snapshot_buffer_s > 0.0).then(|| SnapshotRing::new(cfg.snapshot_buffer_s)),
            snapshots: Vec::new(),
            finalised: None,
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
        if !rec.stats.disk_floor_active && !rec.snapshot_mode() {
            // The first file must open: a bad directory is a configuration error.
            let f = rec.open_file(clamp_ns(rec.clock.wall_ns()))?;
            rec.file = Some(f);
        }
        Ok(rec)
    }

    /// Call `hook` with the path of every file finalised from now on (recording files at
    /// rotation, split and finish; snapshot files). A file that could not be finalised is not
    /// reported (the uploader's scan at the next start finds it).
    pub fn on_finalised(&mut self, hook: FinalisedHook) {
        self.finalised = Some(hook);
    }

    /// Counters so far.
    pub fn stats(&self) -> RecorderStats {
        let mut s = self.stats.clone();
        s.current_file = self.file.as_ref().map(|f| f.path.clone());
        s.snapshot_ring_bytes = self.ring_bytes() as u64;
        s
    }

    /// `mode = "snapshot"`: no continuous file, only the ring.
    fn snapshot_mode(&self) -> bool {
        self.cfg.mode == RecorderMode::Snapshot
    }

    /// Heap bytes of the snapshot ring (0 without one).
    pub fn ring_bytes(&self) -> usize {
        self.ring.as_ref().map_or(0, SnapshotRing::memory_bytes)
    }

    /// The file being written.
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path.as_path())
    }

    /// The last free-space reading of the recording directory, bytes.
    pub fn last_free_bytes(&self) -> Option<u64> {
        self.stats.last_free_bytes
    }

    /// Files created so far (including the open one).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    fn open_file(&mut self, start_ns: u64) -> Result<OpenFile, RecordError> {
        let (path, file) = loop {
            let name = file_name(&self.cfg.vehicle, start_ns, self.next_index);
            let path = self.cfg.output_dir.join(name);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => break (path, f),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => self.next_index += 1,
                Err(e) => return Err(RecordError::io(&path, e)),
            }
        };
        match self.init_file(path.clone(), file) {
            Ok(mut f) => {
                f.index = Some(self.next_index);
                self.next_index += 1;
                Ok(f)
            }
            Err(e) => {
                // No empty or headless files left behind (a full disk retries later with
                // the same name).
                let _ = fs::remove_file(&path);
                Err(e)
            }
        }
    }

    /// Header, metadata, schemas and channels on a freshly created file, written at once with
    /// a trailer: an empty recording is already a valid MCAP file.
    fn init_file(&mut self, path: PathBuf, file: File) -> Result<OpenFile, RecordError> {
        let io_err = |e| RecordError::io(&path, e);
        let (mut writer, ch) =
            new_mcap_writer((self.wrap_sink)(file), &path, &self.metadata, &self.cfg)?;
        // Make the header, metadata and channels durable at once: an empty file is still valid.
        writer.flush().map_err(|e| io_err(e.source))?;
        writer.sink_mut().sync_data().map_err(io_err)?;
        tracing::info!(path = %path.display(), "recording to new file");
        self.files.push(path.clone());
        self.stats.files_opened += 1;
        Ok(OpenFile {
            writer,
            path,
            ch,
            start_log_time: None,
            index: None,
            named: false,
            sequence: 0,
            dirty: false,
            since_size_check: 0,
        })
    }

    /// Finalise a file: the last chunk, summary with offsets, footer, then `fsync`. On a
    /// write error the file keeps its last live trailer (valid, never closed) and the messages
    /// of the last chunk are counted as lost.
    fn close_file(&mut self, mut f: OpenFile) -> Result<PathBuf, RecordError> {
        match f.writer.finish() {
            Ok(_) => {
                tracing::info!(path = %f.path.display(), "recording file finalised");
                if let Some(h) = &self.finalised {
                    h(&f.path);
                }
                Ok(f.path)
            }
            Err(e) => {
                let msg = e.source.to_string();
                self.count_lost(&f.ch, &e);
                self.stats.write_errors += 1;
                tracing::error!(
                    path = %f.path.display(),
                    error = %msg,
                    valid_up_to_byte = f.writer.file_len(),
                    "recording file NOT finalised: last chunk lost; the file is readable up to its last complete chunk"
                );
                Err(RecordError::io(&f.path, e.source))
            }
        }
    }

    /// Move the messages of a chunk that could not be written from "written" to "not written".
    fn count_lost(&mut self, ch: &Channels, e: &FlushError) {
        let samples = e.lost.on(ch.accel);
        let others = e.lost.total() - samples;
        let st = &mut self.stats;
        st.samples_written = st.samples_written.saturating_sub(samples);
        st.samples_not_written += samples;
        st.markers_written = st.markers_written.saturating_sub(e.lost.on(ch.markers));
        st.diagnostics_written = st
            .diagnostics_written
            .saturating_sub(e.lost.on(ch.diagnostics));
        st.results_written = st.results_written.saturating_sub(e.lost.on(ch.results));
        st.events_not_written += others;
        self.lost_since_error += samples;
    }

    /// A write failed (full disk, I/O error): count the chunk as lost, keep the file (put
    /// back to its last complete chunk) and try again after a growing pause, on the same
    /// file — no new files are created while writing fails.
    fn write_failed(&mut self, e: FlushError) {
        let Some(f) = self.file.take() else { return };
        self.count_lost(&f.ch, &e);
        self.stats.write_errors += 1;
        self.backoff = (self.backoff * 2).clamp(self.flush_every, MAX_BACKOFF);
        self.retry_at = Some(self.retry_time());
        tracing::error!(
            path = %f.path.display(),
            error = %e.source,
            samples_lost = e.lost.on(f.ch.accel),
            file_valid_up_to_byte = f.writer.file_len(),
            repaired = e.repaired,
            retry_in_s = self.backoff.as_secs_f64(),
            "recording write failed: samples lost; the file stays valid up to its last complete chunk"
        );
        self.file = Some(f);
    }

    fn check_disk(&mut self) {
        self.last_disk_check = self.clock.mono_ns();
        let free = match (self.probe)(&self.cfg.output_dir) {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!(error = %e, dir = %self.cfg.output_dir.display(), "free-space probe failed");
                return;
            }
        };
        self.stats.last_free_bytes = Some(free);
        if self.snapshot_mode() {
            // No continuous file to pause or resume: the floor holds the snapshot files back.
            if !self.stats.disk_floor_active && free < self.cfg.min_free_bytes {
                tracing::error!(
                    free_bytes = free,
                    min_free_bytes = self.cfg.min_free_bytes,
                    "free disk space below floor: no snapshot files written"
                );
                self.stats.disk_floor_active = true;
                self.cut_snapshots(free);
            } else if self.stats.disk_floor_active && self.floor_cleared(free) {
                self.stats.disk_floor_active = false;
                tracing::warn!(
                    free_bytes = free,
                    "free disk space back: snapshot files again"
                );
            }
            return;
        }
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
            self.cut_snapshots(free);
        } else if self.stats.disk_floor_active && self.floor_cleared(free) {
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
            if self.retry_at.is_some_and(|t| self.clock.mono_ns() < t) {
                return;
            }
            let start = self
                .last_log_time
                .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()));
            match self.open_file(start) {
                Ok(f) => {
                    self.file = Some(f);
                    self.retry_at = None;
                }
                Err(e) => {
                    self.stats.write_errors += 1;
                    self.backoff = (self.backoff * 2).clamp(self.flush_every, MAX_BACKOFF);
                    self.retry_at = Some(self.retry_time());
                    tracing::error!(error = %e, retry_in_s = self.backoff.as_secs_f64(), "cannot open a new recording file");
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

    /// After a write error, once the pause is over: write again (on the same file), with a
    /// diagnostic that says how many samples were lost.
    fn retry_after_error(&mut self) {
        if self.file.is_none() || self.retry_at.is_none_or(|t| self.clock.mono_ns() < t) {
            return;
        }
        self.retry_at = None;
        let lost = self.lost_since_error + self.paused_samples;
        tracing::warn!(
            samples_lost = lost,
            "retrying the recording file after a write error"
        );
        let d = Diagnostic {
            mono_time_ns: self.clock.mono_ns(),
            kind: DiagnosticKind::Other,
            detail: format!("recording write failed: {lost} samples lost before this point"),
        };
        self.write_diagnostic_now(&d);
        // Written with the next chunk; if that fails too, the pause doubles.
        self.lost_since_error = 0;
        self.paused_samples = 0;
    }

    /// When to try again after a write error: the clock now plus the current back-off.
    fn retry_time(&self) -> u64 {
        let backoff_ns = u64::try_from(self.backoff.as_nanos()).unwrap_or(u64::MAX);
        self.clock.mono_ns().saturating_add(backoff_ns)
    }

    /// The disk floor is reached: every open snapshot file is finalised now (cut short,
    /// logged), so no snapshot writes below the floor.
    fn cut_snapshots(&mut self, free: u64) {
        for snap in std::mem::take(&mut self.snapshots) {
            tracing::warn!(
                path = %snap.path.display(),
                free_bytes = free,
                "snapshot cut short: free disk space below recorder.min_free_bytes"
            );
            self.finish_snapshot(snap);
        }
    }

    fn writable(&self) -> bool {
        if self.snapshot_mode() {
            // Only the ring (memory): the snapshot files keep to the floor on their own.
            return true;
        }
        self.file.is_some() && !self.stats.disk_floor_active && self.retry_at.is_none()
    }

    fn flush_now(&mut self, force_sync: bool) {
        self.last_flush = self.clock.mono_ns();
        let Some(f) = self.file.as_mut() else { return };
        match f.writer.flush() {
            Ok(_) => {}
            Err(e) => {
                self.write_failed(e);
                return;
            }
        }
        f.dirty = false;
        self.stats.flushes += 1;
        if self.retry_at.is_none() && self.lost_since_error == 0 {
            self.backoff = Duration::ZERO;
        }
        // Sync at the last flush that still falls within `sync_every` of the previous sync, so
        // no flushed chunk waits longer than `sync_interval_s` for its `fdatasync` (a rule of
        // "once `sync_every` has passed" syncs up to one flush interval late).
        let since_sync = elapsed(self.last_flush, self.last_sync);
        if force_sync
            || since_sync >= self.sync_every
            || since_sync + self.flush_every > self.sync_every
        {
            self.last_sync = self.last_flush;
            if let Err(e) = f.writer.sink_mut().sync_data() {
                // The data is in the page cache; count the error, keep going.
                self.stats.write_errors += 1;
                tracing::error!(path = %f.path.display(), error = %e, "fdatasync failed");
            } else {
                self.stats.syncs += 1;
            }
        }
        self.check_size();
    }

    /// The disk floor has cleared: `free` is at least `min_free_bytes` + `resume_margin_bytes`
    /// (the margin keeps recording and snapshots from flapping at the floor).
    fn floor_cleared(&self, free: u64) -> bool {
        free >= self
            .cfg
            .min_free_bytes
            .saturating_add(self.cfg.resume_margin_bytes)
    }

    fn check_size(&mut self) {
        let Some(f) = self.file.as_mut() else { return };
        f.since_size_check = 0;
        let len = f.writer.file_len();
        if len >= self.cfg.max_file_bytes && self.retry_at.is_none() {
            let start = self
                .last_log_time
                .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()));
            self.rotate(start);
        }
    }

    fn rotate(&mut self, start_ns: u64) {
        if let Some(f) = self.file.take() {
            if let Err(e) = self.close_file(f) {
                tracing::error!(error = %e, "finalising recording file failed");
            }
        }
        match self.open_file(start_ns) {
            Ok(f) => self.file = Some(f),
            Err(e) => {
                self.stats.write_errors += 1;
                self.backoff = (self.backoff * 2).clamp(self.flush_every, MAX_BACKOFF);
                self.retry_at = Some(self.retry_time());
                tracing::error!(error = %e, retry_in_s = self.backoff.as_secs_f64(), "cannot open the next recording file; will retry");
            }
        }
    }

    /// Timer duty, also run at every `write_*`: free-space check and flush every
    /// `flush_interval_s` (with `fdatasync` every `sync_interval_s`), size rotation, retry
    /// after a write error.
    pub fn tick(&mut self) -> Result<(), RecordError> {
        let now = self.clock.mono_ns();
        if self
            .early
            .first()
            .is_some_and(|(t, _)| elapsed(now, *t) >= EARLY_MAX_AGE)
        {
            self.write_early();
        }
        if elapsed(now, self.last_disk_check) >= self.flush_every {
            self.check_disk();
        }
        self.retry_after_error();
        if elapsed(now, self.last_flush) >= self.flush_every {
            if self.file.as_ref().is_some_and(|f| f.dirty) {
                self.flush_now(false);
            } else {
                self.last_flush = now;
            }
        }
        Ok(())
    }

    /// How long until [`Recorder::tick`] is due (the next flush and free-space check, a write
    /// retry, the held early events' age limit) by the recorder's clock: the writer thread
    /// sleeps that long, at least 1 ms and at most one flush interval.
    pub fn next_tick_in(&self) -> Duration {
        let now = self.clock.mono_ns();
        let until = |due_ns: u64| Duration::from_nanos(due_ns.saturating_sub(now));
        let mut d = self
            .flush_every
            .saturating_sub(elapsed(now, self.last_flush))
            .min(
                self.flush_every
                    .saturating_sub(elapsed(now, self.last_disk_check)),
            );
        // Only deadlines still ahead: one passed but not acted on (no file to retry) must not
        // turn the sleep into a busy loop; the next flush looks at it again.
        if let Some(t) = self.retry_at.filter(|t| *t > now) {
            d = d.min(until(t));
        }
        if let Some((t, _)) = self.early.first() {
            let age = elapsed(now, *t);
            if age < EARLY_MAX_AGE {
                d = d.min(EARLY_MAX_AGE - age);
            }
        }
        d.clamp(
            Duration::from_millis(1),
            self.flush_every.max(Duration::from_millis(1)),
        )
    }

    /// With `on`, writes no longer run the timer duty first: the caller calls
    /// [`Recorder::tick`] itself (the writer thread, after draining its queue, so a flush that
    /// fell due while it slept takes what was queued before it, not only what came before it
    /// woke).
    pub fn defer_ticks(&mut self, on: bool) {
        self.ticks_deferred = on;
    }

    /// Before writing a message at `log_time`: timer duty, rotation by duration.
    fn before_write(&mut self, log_time: u64) {
        if !self.ticks_deferred {
            let _ = self.tick();
        }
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
        if self.snapshot_mode() {
            self.keep(channel(&CHANNELS), log_time, publish_time);
            return true;
        }
        if self.retry_at.is_some() {
            return false;
        }
        let Some(f) = self.file.as_mut() else {
            return false;
        };
        let header = MessageHeader {
            channel_id: channel(&f.ch),
            // 0 = not set (MCAP spec), in lean recordings: a counter costs ~3 B per sample.
            sequence: if self.cfg.lean_samples { 0 } else { f.sequence },
            log_time,
            publish_time,
        };
        f.writer.write_message(&header, &self.buf);
        f.sequence = f.sequence.wrapping_add(1);
        f.dirty = true;
        f.start_log_time.get_or_insert(log_time);
        f.since_size_check += 1;
        let id = header.channel_id;
        if f.writer.open_chunk_bytes() as u64 >= self.cfg.chunk_size_bytes {
            // A full chunk goes to disk at once (with a trailer, like any flush).
            self.flush_now(false);
        } else if f.since_size_check >= 256 {
            self.check_size();
        }
        self.keep(id, log_time, publish_time);
        true
    }

    /// A message written (to the continuous file, or in snapshot mode only kept): into the
    /// ring and every open snapshot whose window holds it; a snapshot whose end it passes is
    /// finalised. The payload is `self.buf`.
    fn keep(&mut self, channel: u16, log_time: u64, publish_time: u64) {
        if let Some(r) = self.ring.as_mut() {
            r.push(channel, log_time, publish_time, &self.buf);
        }
        let mut i = 0;
        while i < self.snapshots.len() {
            let snap = &mut self.snapshots[i];
            if snap.end_ns.is_some_and(|e| log_time > e) {
                let snap = self.snapshots.remove(i);
                self.finish_snapshot(snap);
                continue;
            }
            if log_time >= snap.start_ns {
                write_to_snapshot(snap, &self.cfg, channel, log_time, publish_time, &self.buf);
            }
            i += 1;
        }
    }

    /// Start a snapshot file (see [`SnapshotRequest`]): the ring's messages from `start_ns`
    /// are written at once, the live ones follow until `end_ns`. Returns the file's path
    /// (the request's, or with `-2`, `-3`, … when it exists). A snapshot whose end has already
    /// been written is finalised now.
    ///
    /// Refused ([`RecordError::DiskFloor`]) while the free disk space is below
    /// `min_free_bytes` (read again now): a snapshot never writes below the recorder's floor.
    pub fn open_snapshot(&mut self, req: SnapshotRequest) -> Result<PathBuf, RecordError> {
        self.check_disk();
        if self.stats.disk_floor_active {
            return Err(RecordError::DiskFloor {
                path: req.path,
                free_bytes: self.stats.last_free_bytes.unwrap_or(0),
                min_free_bytes: self.cfg.min_free_bytes,
            });
        }
        let dir = match req.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&dir).map_err(|e| RecordError::io(&dir, e))?;
        let (path, file) = create_unique(&req.path)?;
        let mut md = self.metadata.clone();
        md.insert("snapshot_start_ns".into(), req.start_ns.to_string());
        for (k, v) in &req.metadata {
            md.insert(k.clone(), v.clone());
        }
        let (writer, _) = match new_mcap_writer((self.wrap_sink)(file), &path, &md, &self.cfg) {
            Ok(w) => w,
            Err(e) => {
                let _ = fs::remove_file(&path);
                return Err(e);
            }
        };
        let mut snap = OpenSnapshot {
            id: req.id,
            path: path.clone(),
            writer,
            start_ns: req.start_ns,
            end_ns: req.end_ns,
            sequence: 0,
        };
        if let Some(r) = self.ring.as_ref() {
            if r.oldest_ns().is_some_and(|o| o > req.start_ns) {
                tracing::warn!(
                    path = %path.display(),
                    "snapshot reaches back before the ring (recorder.snapshot_buffer_s): it starts later"
                );
            }
            let cfg = &self.cfg;
            r.for_each_since(req.start_ns, |m| {
                if req.end_ns.is_none_or(|e| m.log_time <= e) {
                    write_to_snapshot(
                        &mut snap,
                        cfg,
                        m.channel,
                        m.log_time,
                        m.publish_time,
                        m.payload,
                    );
                }
            });
        }
        tracing::info!(path = %path.display(), start_ns = req.start_ns, "snapshot started");
        let done = req
            .end_ns
            .is_some_and(|e| self.last_log_time.is_some_and(|t| t >= e));
        if done {
            self.finish_snapshot(snap);
        } else {
            self.snapshots.push(snap);
        }
        Ok(path)
    }

    /// The end of snapshot `id` is now known: messages up to `end_ns` go in, the first later
    /// one finalises it (at once if one was already written).
    pub fn close_snapshot(&mut self, id: u64, end_ns: u64) {
        let Some(i) = self.snapshots.iter().position(|s| s.id == id) else {
            return;
        };
        self.snapshots[i].end_ns = Some(end_ns);
        if self.last_log_time.is_some_and(|t| t > end_ns) {
            let snap = self.snapshots.remove(i);
            self.finish_snapshot(snap);
        }
    }

    fn finish_snapshot(&mut self, mut snap: OpenSnapshot) {
        match snap.writer.finish() {
            Ok(_) => {
                tracing::info!(path = %snap.path.display(), "snapshot file finalised");
                if let Some(h) = &self.finalised {
                    h(&snap.path);
                }
                self.stats.snapshot_files.push(snap.path);
            }
            Err(e) => {
                tracing::error!(path = %snap.path.display(), error = %e.source, "snapshot file NOT finalised")
            }
        }
    }

    /// Record an annotation on `/events` (logged at the latest sample's time).
    pub fn write_annotation(&mut self, a: &Annotation) -> Result<(), RecordError> {
        let t = self.other_log_time();
        self.before_write(t);
        if !self.writable() {
            self.stats.events_not_written += 1;
            return Ok(());
        }
        self.buf.clear();
        let _ = foxglove::Encode::encode(&a.to_event(), &mut self.buf);
        if !self.put(|c| c.events, t, t) {
            self.stats.events_not_written += 1;
        }
        Ok(())
    }

    /// One clock for every file name: a file is named by the data time of its first sample
    /// (its `log_time`). A file is opened (and made durable) before any data arrives, named
    /// from the time at hand (the wall clock at start, the last sample's time at a resume or
    /// size rotation); its first sample renames it when the stamp differs (events before it
    /// carry its time, or the wall clock when held longer than the early-event limit, which
    /// does not name the file). Crash-safe: until the rename the file is a valid recording
    /// under its first name; the rename is atomic and never replaces a file
    /// (`RENAME_NOREPLACE`; a taken name takes the next index), and the directory is
    /// `fsync`ed so the new name survives a power cut. A failed rename keeps the old name
    /// (logged).
    fn name_from_first_sample(&mut self, log_time: u64) {
        let Some(f) = self.file.as_mut() else { return };
        f.named = true;
        let Some(mut index) = f.index else { return };
        let dir = self.cfg.output_dir.clone();
        loop {
            let path = dir.join(file_name(&self.cfg.vehicle, log_time, index));
            if path == f.path {
                return;
            }
            match rename_no_replace(&f.path, &path) {
                Ok(()) => {
                    if let Err(e) = File::open(&dir).and_then(|d| d.sync_all()) {
                        tracing::error!(dir = %dir.display(), error = %e, "fsync of the recording directory failed");
                    }
                    tracing::info!(from = %f.path.display(), to = %path.display(), "recording file named by its first sample's time");
                    if let Some(p) = self.files.iter_mut().rev().find(|p| **p == f.path) {
                        *p = path.clone();
                    }
                    f.path = path;
                    f.index = Some(index);
                    self.next_index = self.next_index.max(index + 1);
                    return;
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => index += 1,
                Err(e) => {
                    tracing::warn!(path = %f.path.display(), to = %path.display(), error = %e, "cannot rename the recording file to its first sample's time; it keeps its name");
                    return;
                }
            }
        }
    }

    fn other_log_time(&self) -> u64 {
        self.last_log_time
            .unwrap_or_else(|| clamp_ns(self.clock.wall_ns()))
    }

    /// Write one event. Never fails on disk trouble: samples not written are counted in
    /// [`RecorderStats::samples_not_written`].
    pub fn write_event(&mut self, ev: &SourceEvent) -> Result<(), RecordError> {
        if !matches!(ev, SourceEvent::Sample(_))
            && self.last_log_time.is_none()
            && self.early.len() < EARLY_MAX_EVENTS
        {
            self.early.push((self.clock.mono_ns(), ev.clone()));
            return Ok(());
        }
        self.write_now(ev);
        Ok(())
    }

    /// Write the held early events at the latest sample's log time (the wall clock when there
    /// is none yet), in arrival order.
    fn write_early(&mut self) {
        for (_, ev) in std::mem::take(&mut self.early) {
            self.write_now(&ev);
        }
    }

    fn write_now(&mut self, ev: &SourceEvent) {
        match ev {
            SourceEvent::Sample(s) => self.write_sample(s),
            SourceEvent::Marker(m) => self.write_marker(m),
            SourceEvent::Fix(f) => self.write_fix(f),
            SourceEvent::Speed(s) => self.write_speed(s),
            SourceEvent::Diagnostic(d) => {
                let t = self.other_log_time();
                self.before_write(t);
                if !self.write_diagnostic_now(d) {
                    self.stats.events_not_written += 1;
                }
            }
        }
    }

    fn write_sample(&mut self, s: &Sample) {
        let log_time = clamp_ns(s.host_time_ns);
        self.before_write(log_time);
        self.last_log_time = Some(log_time);
        if !self.early.is_empty() {
            self.write_early();
        }
        if !self.writable() {
            self.stats.samples_not_written += 1;
            self.paused_samples += 1;
            return;
        }
        if self.file.as_ref().is_some_and(|f| !f.named) {
            self.name_from_first_sample(log_time);
        }
        let publish_time = schema::sample_publish_time(s);
        let pb = if self.cfg.lean_samples {
            schema::lean_sample_pb(s)
        } else {
            AccelSamplePb::from(s)
        };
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
        self.buf.clear();
        let _ = foxglove::Encode::encode(&schema::marker_event(m, t), &mut self.buf);
        self.put(|c| c.events, t, t);
    }

    /// The log time of an event with its own data time: that time, or the latest sample's
    /// when later (the log time never goes back).
    fn own_log_time(&self, host_time_ns: i64) -> u64 {
        clamp_ns(host_time_ns).max(self.last_log_time.unwrap_or(0))
    }

    /// A fix at its data time: `/gps/status`, then `/gps` (`foxglove.LocationFix`).
    fn write_fix(&mut self, f: &Fix) {
        let t = self.own_log_time(f.host_time_ns);
        self.before_write(t);
        if !self.writable() {
            self.stats.events_not_written += 1;
            return;
        }
        self.buf.clear();
        let _ = schema::fix_status_pb(f, t).encode(&mut self.buf);
        let status = self.put(|c| c.gps_status, t, t);
        self.buf.clear();
        let _ = foxglove::Encode::encode(&schema::fix_location(f, t), &mut self.buf);
        if !(status && self.put(|c| c.gps, t, t)) {
            self.stats.events_not_written += 1;
        }
    }

    /// A vehicle speed at its data time (`/speed`).
    fn write_speed(&mut self, s: &Speed) {
        let t = self.own_log_time(s.host_time_ns);
        self.before_write(t);
        self.buf.clear();
        let _ = schema::speed_pb(s, t).encode(&mut self.buf);
        if !(self.writable() && self.put(|c| c.speed, t, t)) {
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
            self.buf.clear();
            let _ = foxglove::Encode::encode(&schema::diagnostic_log(d, t), &mut self.buf);
            self.put(|c| c.log, t, t);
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

    /// Write one per-segment result (JSON text) at `time_ns` (data time, ns since the Unix
    /// epoch: the segment's last sample).
    pub fn write_result(&mut self, time_ns: i64, json: &str) -> Result<(), RecordError> {
        if self.write_json(|c| c.results, time_ns, json) {
            self.stats.results_written += 1;
        }
        Ok(())
    }

    /// Write an operator's note (`springride ctl note`) on `/notes` as a `foxglove.Log` at
    /// `time_ns` (data time, ns since the Unix epoch; never before the latest sample's).
    pub fn write_note(&mut self, time_ns: i64, text: &str) -> Result<(), RecordError> {
        let t = self.own_log_time(time_ns);
        self.before_write(t);
        self.buf.clear();
        let _ = foxglove::Encode::encode(&schema::note_log(text, t), &mut self.buf);
        if !(self.writable() && self.put(|c| c.notes, t, t)) {
            self.stats.events_not_written += 1;
        }
        Ok(())
    }

    /// Finalise the current file and open the next (`springride ctl split`), as a rotation
    /// does: the next index, named by the latest sample's data time (and renamed to its first
    /// message's, as every file). Returns the closed and the new file; every sample written
    /// before is in the closed one, every one after in the new one.
    pub fn split(&mut self) -> Result<(PathBuf, PathBuf), RecordError> {
        let closed = self
            .file
            .as_ref()
            .map(|f| f.path.clone())
            .ok_or_else(|| RecordError::Task("no recording file is open".into()))?;
        if !self.writable() {
            return Err(RecordError::Task(
                "recording is paused (disk floor or write error): nothing to split".into(),
            ));
        }
        let start = self.other_log_time();
        self.rotate(start);
        match self.file.as_ref() {
            Some(f) => Ok((closed, f.path.clone())),
            None => Err(RecordError::Task(
                "the next recording file could not be opened (retried later)".into(),
            )),
        }
    }

    /// Write one running-metrics snapshot (JSON text, `springride.LiveMetrics`) at `time_ns`
    /// (data time, ns since the Unix epoch).
    pub fn write_metrics(&mut self, time_ns: i64, json: &str) -> Result<(), RecordError> {
        self.write_json(|c| c.metrics, time_ns, json);
        Ok(())
    }

    /// One JSON message on `channel` at `time_ns`; a message that cannot be written is counted
    /// in `events_not_written`. True when written.
    fn write_json(&mut self, channel: fn(&Channels) -> u16, time_ns: i64, json: &str) -> bool {
        let t = clamp_ns(time_ns);
        self.before_write(t);
        if !self.writable() {
            self.stats.events_not_written += 1;
            return false;
        }
        self.buf.clear();
        self.buf.extend_from_slice(json.as_bytes());
        let written = self.put(channel, t, t);
        if !written {
            self.stats.events_not_written += 1;
        }
        written
    }

    /// Finalise the open file (summary, indexes, `fsync`) and return every file written.
    pub fn finish(self) -> Result<Vec<PathBuf>, RecordError> {
        let (files, _, err) = self.finish_with_stats();
        match err {
            Some(e) => Err(e),
            None => Ok(files),
        }
    }

    /// [`Recorder::finish`] that always returns the files and the final counters (with any
    /// error finalising the last file): what the daemon needs to say whether data was lost.
    pub fn finish_with_stats(mut self) -> (Vec<PathBuf>, RecorderStats, Option<RecordError>) {
        let mut err = None;
        self.write_early();
        for snap in std::mem::take(&mut self.snapshots) {
            self.finish_snapshot(snap);
        }
        if let Some(f) = self.file.take() {
            if let Err(e) = self.close_file(f) {
                err = Some(e);
            }
        }
        if self.paused_samples > 0 || self.lost_since_error > 0 {
            tracing::warn!(
                not_written = self.stats.samples_not_written,
                "recorder stopped while writing was paused or failing"
            );
        }
        tracing::info!(stats = ?self.stats, "recorder finished");
        let stats = self.stats();
        (std::mem::take(&mut self.files), stats, err)
    }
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
    write_samples_as(path, metadata, samples, compression, false)
}

/// [`write_samples`] with a given chunk compression and sample layout: `lean_samples` as
/// [`RecorderConfig::lean_samples`] (with [`ChunkCompression::Zstd`], the layout of the
/// daemon's live recordings; `synth --layout live`).
pub fn write_samples_as(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    samples: impl IntoIterator<Item = Sample>,
    compression: ChunkCompression,
    lean_samples: bool,
) -> Result<u64, RecordError> {
    let events = samples.into_iter().map(SourceEvent::Sample);
    write_events_as(path, metadata, events, compression, lean_samples)
}

/// [`write_samples_as`] with any events (samples, fixes, speeds, markers, diagnostics),
/// written in the order given (`synth`: fixes and speeds between the samples, in time
/// order). Returns the number of samples written.
pub fn write_events_as(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    events: impl IntoIterator<Item = SourceEvent>,
    compression: ChunkCompression,
    lean_samples: bool,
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
        lean_samples,
        ..RecorderConfig::default()
    };
    let mut md = metadata.clone();
    md.entry("software_version".into())
        .or_insert_with(|| format!("springride {}", env!("CARGO_PKG_VERSION")));
    let clock = SystemClock::shared();
    let now = clock.mono_ns();
    let mut rec = Recorder {
        flush_every: Duration::from_secs(3600),
        sync_every: Duration::from_secs(3600),
        cfg,
        metadata: md,
        probe: Arc::new(|_| Ok(u64::MAX)),
        wrap_sink: plain_sink(),
        clock,
        file: None,
        retry_at: None,
        backoff: Duration::ZERO,
        lost_since_error: 0,
        next_index: 0,
        files: Vec::new(),
        last_flush: now,
        last_sync: now,
        last_disk_check: now,
        last_log_time: None,
        paused_samples: 0,
        buf: Vec::with_capacity(128),
        stats: RecorderStats::default(),
        early: Vec::new(),
        ring: None,
        snapshots: Vec::new(),
        finalised: None,
        ticks_deferred: false,
    };
    let opened = rec.init_file(path.to_path_buf(), file)?;
    rec.file = Some(opened);
    for ev in events {
        match &ev {
            SourceEvent::Sample(s) => rec.write_sample(s),
            other => rec.write_now(other),
        }
        if rec.stats.write_errors > 0 {
            return Err(RecordError::Task(format!(
                "{}: write failed after {} samples",
                path.display(),
                rec.stats.samples_written
            )));
        }
    }
    if let Some(f) = rec.file.take() {
        rec.close_file(f)?;
    }
    if rec.stats.write_errors > 0 {
        return Err(RecordError::Task(format!(
            "{}: write failed after {} samples",
            path.display(),
            rec.stats.samples_written
        )));
    }
    Ok(rec.stats.samples_written)
}

#[cfg(test)]
mod clock_tests;
