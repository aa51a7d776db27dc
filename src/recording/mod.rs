//! Recording to disk: crash-safe rotating MCAP recorder ([`Recorder`], [`RecorderTask`]),
//! reader ([`read_events`]), and the logic behind `inspect` and `recover`.
//!
//! Layer 1: imports only `proto`, `event`, `clock` and `field_error` of the crate
//! (ARCHITECTURE.md; `python3 .ci/layers.py` checks it).
//!
//! The modules, one job each:
//! - writing: [`writer`] (the synchronous [`Recorder`]: rotation, disk floor, timers on the
//!   [`crate::clock::Clock`]), [`task`] (its queue and writer thread), [`live_file`] (the MCAP
//!   file written as whole chunks with a live trailer);
//! - names: [`schema`] (topics, schema names, wire types and their conversions), [`error`]
//!   ([`RecordError`]);
//! - reading, in the style of the `mcap` crate's sans-IO reader: [`framing`] (record framing,
//!   the record walker), `chunk` (chunk decompression), [`sample_decoder`] (the hand
//!   decoder of samples), `events` (the event state machine), `input` (files and
//!   streams), [`reader`] (the thin reader that opens them and logs), [`damage`] (what could
//!   not be read, and a reader that skips it);
//! - [`snapshot`] (the ring of the last seconds and snapshot files, `mode = "snapshot"`),
//!   [`annotation`] (time ranges on `/events`);
//! - [`inspect`] and [`recover`].

pub mod annotation;
mod chunk;
pub mod damage;
pub mod error;
mod events;
pub mod framing;
mod input;
pub mod inspect;
pub mod live_file;
pub mod reader;
pub mod recover;
pub mod sample_decoder;
pub mod schema;
pub mod snapshot;
pub mod task;
pub mod writer;

pub use self::annotation::Annotation;
pub use self::damage::{open_messages_skipping, scan_damage, ReadDamage, SkipDamage};
pub use self::error::RecordError;
pub use self::events::RecordedEvent;
pub use self::framing::{scan_records, ScanInfo, MCAP_MAGIC};
pub use self::input::open_messages;
pub use self::inspect::{inspect_file, ChannelReport, FileReport};
pub use self::live_file::{spill_file_in, FileSink, LiveMcapWriter, TrailerKind};
pub use self::reader::{read_events, read_events_from, read_events_from_seekable, EventReader};
pub use self::recover::{recover_file, RecoverReport};
pub use self::sample_decoder::{decode_sample, decode_sample_in};
pub use self::schema::{
    METADATA_NAME, RESULT_SCHEMA, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_GPS,
    TOPIC_GPS_STATUS, TOPIC_LOG, TOPIC_MARKERS, TOPIC_METRICS, TOPIC_NOTES, TOPIC_RESULTS,
    TOPIC_SPEED,
};
pub use self::snapshot::{snapshot_file_name, RecorderMode, SnapshotRequest, SnapshotRing};
pub use self::task::{
    RecorderHandle, RecorderJoin, RecorderStatus, RecorderTask, SplitReply, TaskOptions,
};
pub use self::writer::{
    file_name, plain_sink, statvfs_free_bytes, write_events_as, write_samples, write_samples_as,
    write_samples_with, ChunkCompression, FinalisedHook, FreeSpaceProbe, Recorder, RecorderConfig,
    RecorderStats, SinkWrapper,
};
