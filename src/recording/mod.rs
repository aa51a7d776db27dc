//! Recording to disk: crash-safe rotating MCAP recorder ([`Recorder`], [`RecorderTask`]),
//! reader ([`read_events`]), and the logic behind `inspect` and `recover`.

pub mod inspect;
pub mod live_file;
pub mod read;
pub mod recover;
pub mod schema;
pub mod task;
pub mod writer;

pub use self::inspect::{inspect_file, ChannelReport, FileReport};
pub use self::live_file::{spill_file_in, FileSink, LiveMcapWriter, TrailerKind};
pub use self::read::{
    read_events, read_events_from, read_events_from_seekable, scan_damage, scan_records,
    EventReader, ReadDamage, RecordedEvent, ScanInfo,
};
pub use self::recover::{recover_file, RecoverReport};
pub use self::task::{RecorderHandle, RecorderJoin, RecorderTask, TaskOptions};
pub use self::writer::{
    file_name, plain_sink, statvfs_free_bytes, write_samples, write_samples_as, write_samples_with,
    ChunkCompression, FreeSpaceProbe, RecordError, Recorder, RecorderConfig, RecorderStats,
    SinkWrapper, TOPIC_ACCEL, TOPIC_DIAGNOSTICS, TOPIC_EVENTS, TOPIC_LOG, TOPIC_MARKERS,
    TOPIC_METRICS, TOPIC_RESULTS,
};
