//! `[upload]`: every finalised recording, snapshot, results and summary file goes from the car to
//! an S3-compatible bucket, as `<prefix>/<vehicle>/<file name>` (the layout `springride-fleet`
//! reads: every `.mcap` under a prefix).
//!
//! Layer 2 (beside `sources` and `live`): imports only the bottom layer (`field_error`); the
//! config embeds [`UploadConfig`], the daemon (`app`) starts the [`Uploader`] and feeds it the
//! recorder's finalised files (`recording::FinalisedHook`, a `try_send`: the recorder never waits).
//!
//! **How a file goes up** ([`uploader`]): its size and SHA-256 are taken locally; an object
//! already under its key with the same size and SHA-256 is taken as uploaded (nothing twice);
//! a file of at most `part_size_bytes` is one `PUT`, a larger one an S3 multipart upload with
//! `part_size_bytes` parts (S3: every part but the last ≥ 5 MiB). The SHA-256 goes with the object
//! as user metadata (`x-amz-meta-sha256`); each request's body is covered by its SigV4 payload
//! hash (`x-amz-content-sha256`, checked by S3). After the upload a `HEAD` must give the local
//! size and SHA-256; only then does the journal say `done`, and only then (with
//! `delete_after_upload`) is the local file deleted.
//!
//! **Resume** ([`journal`]): object_store's high-level `MultipartUpload` hides the upload id, so
//! the uploader drives its lower-level [`object_store::multipart::MultipartStore`] API
//! (`create_multipart_opts`, `put_part`, `complete_multipart`), which S3 implements, and
//! journals the upload id at the start and each part's ETag when S3 has it. After a reconnect
//! or a restart of the daemon the upload goes on from the first part not journalled, under
//! the same key and upload id: a true resume. If S3 no longer knows the upload (`NoSuchUpload`:
//! aborted, expired by a lifecycle rule, a store that lost its state) or the local file changed
//! (size or SHA-256), the file is uploaded again from its start under the same key (an
//! overwrite, never a second name).
//!
//! **Faults**: offline (connection refused, reset, timeout) → retries with exponential
//! back-off from `retry_initial_s` to `retry_max_s`; credentials refused (403) or the bucket
//! missing (`NoSuchBucket`) → an error naming the credentials or `upload.bucket`, retried every
//! `retry_max_s`, nothing deleted; S3's own message otherwise (`RequestTimeTooSkewed` for a
//! clock that is off). Each is logged once per change of state, not per try. A file deleted
//! by hand while queued is a warning, dropped from the queue, and journalled as `gone`. A journal
//! write that fails is logged and counted; the daemon goes on (a file whose `done` could not be
//! journalled is not deleted; the next start finds the object by its `HEAD`).
//!
//! **Never slowing the recording**: the uploader is tokio tasks on the daemon's runtime that
//! only read files (`tokio::fs`, hashing and journal `fsync`s on the blocking pool); the
//! recorder's thread only `try_send`s a path into a bounded queue (a full queue sets a flag
//! and the uploader rescans the directories). At most `max_concurrent` files go up at once;
//! `bandwidth_limit_bytes_per_s` is a token bucket over the bytes of every request
//! ([`bandwidth`]).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::field_error::FieldError;

pub mod bandwidth;
pub mod journal;
#[cfg(not(feature = "upload"))]
#[path = "off.rs"]
pub mod uploader;
#[cfg(feature = "upload")]
pub mod uploader;

pub use self::uploader::{UploadHandle, UploadNotifier, Uploader};

/// Where the uploader looks for files at start (the backlog) and what it calls the vehicle.
#[derive(Debug, Clone)]
pub struct UploadDirs {
    /// The recording directory (`recorder.output_dir`): recordings, results, summaries.
    pub recording_dir: PathBuf,
    /// The snapshot directory, if it is another one.
    pub snapshot_dir: Option<PathBuf>,
    /// The vehicle's folder in the bucket (`upload.vehicle`, else `vehicle.name`).
    pub vehicle: String,
}

/// Errors starting the uploader.
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    #[cfg(feature = "upload")]
    #[error(
        "upload: cannot build the S3 client (upload.endpoint_url, upload.region, credentials): {0}"
    )]
    Store(#[source] object_store::Error),
    /// A build without the `upload` feature (the Python wheel).
    #[cfg(not(feature = "upload"))]
    #[error("upload: this build of springride has no S3 upload (cargo feature `upload`)")]
    NotBuilt,
}

/// What `ctl status` shows of the uploader.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct UploadStatus {
    /// `idle`, `uploading`, `retrying` (offline or a server error), `refused` (credentials),
    /// `bucket_missing`, `clock_skew`, `stopped`.
    pub state: String,
    /// Files waiting.
    pub queued: u64,
    /// Files being uploaded now.
    pub in_progress: u64,
    /// Files uploaded and verified (or found already in the bucket) since the start.
    pub done: u64,
    /// Files given up: deleted by hand before they were uploaded, or unreadable.
    pub failed: u64,
    /// Tries that failed (each retried after a back-off).
    pub retries: u64,
    /// Bytes sent in parts and `PUT`s since the start.
    pub bytes_uploaded: u64,
    /// Journal writes that failed (the daemon goes on).
    pub journal_errors: u64,
    pub last_error: Option<String>,
}

/// S3's smallest part (every part of a multipart upload but the last), bytes.
pub const MIN_PART_BYTES: u64 = 5 * 1024 * 1024;
/// S3's largest part, bytes.
pub const MAX_PART_BYTES: u64 = 5 * 1024 * 1024 * 1024;

/// `[upload]`: where and how the car uploads its recordings (off unless the table is there;
/// `enabled = false` keeps it but turns it off).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UploadConfig {
    pub enabled: bool,
    /// The bucket (S3 naming: 3–63 lowercase letters, digits, `.` and `-`).
    pub bucket: String,
    /// The key prefix (no leading or trailing `/` needed); objects are
    /// `<prefix>/<vehicle>/<file name>`.
    pub prefix: String,
    /// An S3-compatible endpoint, e.g. `https://s3.example.net` or a loopback
    /// `http://127.0.0.1:9000` (plain http only on loopback). Default: AWS for `region`.
    pub endpoint_url: Option<String>,
    /// The region (default: `AWS_REGION`/`AWS_DEFAULT_REGION`, else `us-east-1`).
    pub region: Option<String>,
    /// The vehicle's folder in the bucket (default: `vehicle.name`).
    pub vehicle: Option<String>,
    /// Files uploaded at once, at most.
    pub max_concurrent: usize,
    /// All uploads together send at most this many bytes per second (averaged over a part).
    pub bandwidth_limit_bytes_per_s: Option<u64>,
    /// Multipart part size, bytes (≥ 5 MiB); a file no larger goes up in one `PUT`.
    pub part_size_bytes: u64,
    /// First wait after a failed try, s; doubled per failure up to `retry_max_s`.
    pub retry_initial_s: f64,
    pub retry_max_s: f64,
    /// Delete a local file once its object is verified (size and SHA-256).
    pub delete_after_upload: bool,
    /// The journal (default: `.upload-journal` in the recording directory).
    pub journal: Option<PathBuf>,
    /// At shutdown, the uploader may finish what is queued for this long, s (the rest is
    /// resumed at the next start).
    pub drain_on_stop_s: f64,
}

impl Default for UploadConfig {
    fn default() -> Self {
        UploadConfig {
            enabled: true,
            bucket: String::new(),
            prefix: String::new(),
            endpoint_url: None,
            region: None,
            vehicle: None,
            max_concurrent: 2,
            bandwidth_limit_bytes_per_s: None,
            part_size_bytes: 8 * 1024 * 1024,
            retry_initial_s: 1.0,
            retry_max_s: 300.0,
            delete_after_upload: false,
            journal: None,
            drain_on_stop_s: 10.0,
        }
    }
}

/// `http://` or `https://`, the host, and whether it is loopback.
fn endpoint_parts(url: &str) -> Option<(bool, String)> {
    let (https, rest) = if let Some(r) = url.strip_prefix("https://") {
        (true, r)
    } else {
        (false, url.strip_prefix("http://")?)
    };
    let authority = rest.split('/').next()?;
    let host = if let Some(v6) = authority.strip_prefix('[') {
        v6.split(']').next()?.to_string()
    } else {
        authority.split(':').next()?.to_string()
    };
    (!host.is_empty()).then_some((https, host))
}

fn is_loopback(host: &str) -> bool {
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

impl UploadConfig {
    /// Checks every field; errors name it (`upload.part_size_bytes`, …).
    pub fn validate(&self) -> Result<(), FieldError> {
        if cfg!(not(feature = "upload")) {
            return Err(FieldError::new(
                "upload.enabled",
                "this build of springride has no S3 upload (built without the cargo feature \
                 `upload`, as the Python wheel is): set it to false or remove [upload]",
            ));
        }
        let b = &self.bucket;
        if b.len() < 3
            || b.len() > 63
            || !b
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '.' || c == '-')
            || b.starts_with(['.', '-'])
            || b.ends_with(['.', '-'])
        {
            return Err(FieldError::new(
                "upload.bucket",
                format!(
                    "must be an S3 bucket name (3-63 lowercase letters, digits, '.' or '-'), got {b:?}"
                ),
            ));
        }
        if self.prefix.split('/').any(|p| p == "." || p == "..") || self.prefix.contains('\\') {
            return Err(FieldError::new(
                "upload.prefix",
                format!(
                    "must be a key prefix without '.', '..' or '\\', got {:?}",
                    self.prefix
                ),
            ));
        }
        if let Some(u) = &self.endpoint_url {
            match endpoint_parts(u) {
                None => {
                    return Err(FieldError::new(
                        "upload.endpoint_url",
                        format!("must be http(s)://HOST[:PORT], got {u:?}"),
                    ))
                }
                Some((false, host)) if !is_loopback(&host) => {
                    return Err(FieldError::new(
                        "upload.endpoint_url",
                        format!("plain http only to a loopback address (credentials and data would cross the network unencrypted); use https, got {u:?}"),
                    ))
                }
                _ => {}
            }
        }
        if let Some(r) = &self.region {
            if r.is_empty() || !r.chars().all(|c| c.is_ascii_alphanumeric() || c == '-') {
                return Err(FieldError::new(
                    "upload.region",
                    format!("must be a region name such as eu-central-1, got {r:?}"),
                ));
            }
        }
        if let Some(v) = &self.vehicle {
            if v.is_empty()
                || !v
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(FieldError::new(
                    "upload.vehicle",
                    format!("must be non-empty ASCII letters, digits, '-' or '_', got {v:?}"),
                ));
            }
        }
        if self.max_concurrent == 0 || self.max_concurrent > 16 {
            return Err(FieldError::new(
                "upload.max_concurrent",
                format!("must be 1..=16, got {}", self.max_concurrent),
            ));
        }
        if self.bandwidth_limit_bytes_per_s == Some(0) {
            return Err(FieldError::new(
                "upload.bandwidth_limit_bytes_per_s",
                "must be > 0 (leave it out for no limit)",
            ));
        }
        if !(MIN_PART_BYTES..=MAX_PART_BYTES).contains(&self.part_size_bytes) {
            return Err(FieldError::new(
                "upload.part_size_bytes",
                format!(
                    "must be {MIN_PART_BYTES}..={MAX_PART_BYTES} (S3: 5 MiB to 5 GiB), got {}",
                    self.part_size_bytes
                ),
            ));
        }
        if !(self.retry_initial_s.is_finite() && self.retry_initial_s > 0.0) {
            return Err(FieldError::new(
                "upload.retry_initial_s",
                format!("must be > 0 s, got {}", self.retry_initial_s),
            ));
        }
        if !(self.retry_max_s.is_finite() && self.retry_max_s >= self.retry_initial_s) {
            return Err(FieldError::new(
                "upload.retry_max_s",
                format!(
                    "must be ≥ upload.retry_initial_s ({} s), got {}",
                    self.retry_initial_s, self.retry_max_s
                ),
            ));
        }
        if !(self.drain_on_stop_s.is_finite() && self.drain_on_stop_s >= 0.0) {
            return Err(FieldError::new(
                "upload.drain_on_stop_s",
                format!("must be ≥ 0 s, got {}", self.drain_on_stop_s),
            ));
        }
        if self
            .journal
            .as_ref()
            .is_some_and(|j| j.file_name().is_none())
        {
            return Err(FieldError::new(
                "upload.journal",
                format!("must be a file path, got {:?}", self.journal),
            ));
        }
        Ok(())
    }

    /// The object key of `file_name` for `vehicle`: `<prefix>/<vehicle>/<file name>`.
    pub fn key(&self, vehicle: &str, file_name: &str) -> String {
        let prefix = self.prefix.trim_matches('/');
        if prefix.is_empty() {
            format!("{vehicle}/{file_name}")
        } else {
            format!("{prefix}/{vehicle}/{file_name}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok() -> UploadConfig {
        UploadConfig {
            bucket: "drives".into(),
            ..UploadConfig::default()
        }
    }

    #[test]
    fn errors_name_the_field() {
        assert!(ok().validate().is_ok());
        let cases: Vec<(UploadConfig, &str)> = vec![
            (UploadConfig::default(), "upload.bucket"),
            (
                UploadConfig {
                    bucket: "Drives".into(),
                    ..ok()
                },
                "upload.bucket",
            ),
            (
                UploadConfig {
                    prefix: "a/../b".into(),
                    ..ok()
                },
                "upload.prefix",
            ),
            (
                UploadConfig {
                    endpoint_url: Some("ftp://x".into()),
                    ..ok()
                },
                "upload.endpoint_url",
            ),
            (
                UploadConfig {
                    endpoint_url: Some("http://s3.example.net".into()),
                    ..ok()
                },
                "upload.endpoint_url",
            ),
            (
                UploadConfig {
                    vehicle: Some("a b".into()),
                    ..ok()
                },
                "upload.vehicle",
            ),
            (
                UploadConfig {
                    max_concurrent: 0,
                    ..ok()
                },
                "upload.max_concurrent",
            ),
            (
                UploadConfig {
                    bandwidth_limit_bytes_per_s: Some(0),
                    ..ok()
                },
                "upload.bandwidth_limit_bytes_per_s",
            ),
            (
                UploadConfig {
                    part_size_bytes: 1 << 20,
                    ..ok()
                },
                "upload.part_size_bytes",
            ),
            (
                UploadConfig {
                    retry_initial_s: 0.0,
                    ..ok()
                },
                "upload.retry_initial_s",
            ),
            (
                UploadConfig {
                    retry_max_s: 0.5,
                    ..ok()
                },
                "upload.retry_max_s",
            ),
            (
                UploadConfig {
                    drain_on_stop_s: -1.0,
                    ..ok()
                },
                "upload.drain_on_stop_s",
            ),
        ];
        for (c, field) in cases {
            let e = c.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
        for url in [
            "http://127.0.0.1:9000",
            "http://localhost:1",
            "http://[::1]:5",
            "https://s3.example.net/",
        ] {
            let c = UploadConfig {
                endpoint_url: Some(url.into()),
                ..ok()
            };
            assert!(c.validate().is_ok(), "{url}");
        }
    }

    #[test]
    fn keys_are_prefix_vehicle_file() {
        let c = UploadConfig {
            prefix: "/raw/".into(),
            ..ok()
        };
        assert_eq!(c.key("car1", "a.mcap"), "raw/car1/a.mcap");
        assert_eq!(ok().key("car1", "a.mcap"), "car1/a.mcap");
    }
}
