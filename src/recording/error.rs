//! The recording's one error type: what the recorder, the readers, `inspect` and `recover`
//! fail with. Each names the file.

use std::io;
use std::path::{Path, PathBuf};

use crate::field_error::FieldError;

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
    #[error(
        "{}: not written: free disk space {free_bytes} B is below recorder.min_free_bytes = \
         {min_free_bytes} B",
        path.display()
    )]
    DiskFloor {
        path: PathBuf,
        free_bytes: u64,
        min_free_bytes: u64,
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
