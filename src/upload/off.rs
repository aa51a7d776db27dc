//! The uploader in a build without the `upload` feature (the Python wheel, which never runs the
//! daemon): the API of the full build's `uploader`, where [`Uploader::start`] refuses, so no
//! [`UploadHandle`] is ever made. (`[upload]` with `enabled = true` is already a config error
//! naming `upload.enabled`.)

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use super::{UploadConfig, UploadDirs, UploadError, UploadStatus};

/// Tells the uploader of a finalised file (nothing to tell in this build).
#[derive(Clone)]
pub struct UploadNotifier(());

impl UploadNotifier {
    pub fn file_finalised(&self, _path: &Path) {}
}

/// The running uploader (never made in this build: its field is private).
pub struct UploadHandle(());

/// Starts the uploader: in this build, [`UploadError::NotBuilt`].
pub struct Uploader;

impl Uploader {
    pub fn start(_cfg: &UploadConfig, _dirs: UploadDirs) -> Result<UploadHandle, UploadError> {
        Err(UploadError::NotBuilt)
    }
}

impl UploadHandle {
    pub fn notifier(&self) -> UploadNotifier {
        UploadNotifier(())
    }

    pub fn file_finalised(&self, _path: &Path) {}

    pub fn status(&self) -> UploadStatus {
        UploadStatus::default()
    }

    pub fn status_fn(&self) -> Arc<dyn Fn() -> UploadStatus + Send + Sync> {
        Arc::new(UploadStatus::default)
    }

    pub async fn wait_idle(&self, _timeout: Duration) -> bool {
        true
    }

    pub async fn stop(self, _grace: Duration) -> UploadStatus {
        UploadStatus::default()
    }
}
