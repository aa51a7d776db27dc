//! Recording to disk: crash-safe rotating MCAP recorder ([`Recorder`], [`RecorderTask`]),
//! reader ([`read_events`]), and the logic behind `inspect` and `recover`.

pub mod inspect;
pub mod read;
pub mod recover;
pub mod schema;
pub mod task;
pub mod writer;

pub use self::inspect::{inspect_file, ChannelReport, FileReport};
pub use self::read::{
    read_events, read_events_from, read_events_from_seekable, scan_records, EventReader,
    RecordedEvent, ScanInfo,
};
pub use self::recover::{recover_file, RecoverReport};
pub use self::task::{RecorderHandle, RecorderJoin, RecorderTask, TaskOptions};
pub use self::writer::{
    file_name, statvfs_free_bytes, write_samples, write_samples_with, ChunkCompression,
    FreeSpaceProbe, RecordError, Recorder, RecorderConfig, RecorderStats, TOPIC_ACCEL,
    TOPIC_DIAGNOSTICS, TOPIC_MARKERS, TOPIC_RESULTS,
};
