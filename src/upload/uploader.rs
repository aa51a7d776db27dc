//! The uploader's tasks: an intake (the recorder's finalised files, a bounded queue), and
//! `max_concurrent` workers that each take a file, upload it (one `PUT`, or a resumable
//! multipart upload), verify it with a `HEAD` and journal it `done` (see the module doc of
//! [`crate::upload`]).

use std::collections::{BTreeMap, HashSet, VecDeque};
use std::io::{self, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use object_store::aws::{AmazonS3, AmazonS3Builder};
use object_store::multipart::{MultipartStore, PartId};
use object_store::path::Path as ObjectPath;
use object_store::{
    Attribute, AttributeValue, Attributes, BackoffConfig, ClientOptions, GetOptions, ObjectStore,
    PutMultipartOptions, PutOptions, PutPayload, RetryConfig,
};
use sha2::{Digest, Sha256};
use tokio::io::{AsyncReadExt, AsyncSeekExt};
use tokio::sync::{mpsc, watch, Notify};

use super::bandwidth::TokenBucket;
use super::journal::{Entry, FileState, InProgress, Journal};
use super::{UploadConfig, UploadDirs, UploadError, UploadStatus};

/// Finalised files waiting in the intake queue, at most (a full queue: the uploader rescans
/// the directories).
const INTAKE_CAPACITY: usize = 1024;

/// The object's user metadata key holding the SHA-256 of the file (`x-amz-meta-sha256`).
const SHA256_META: &str = "sha256";

/// Why a try failed, as far as what to do next goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FailKind {
    /// Connection refused/reset, timeout, a 5xx: back off and try again.
    Transient,
    /// 403: the credentials or the bucket policy.
    Refused,
    /// 404 `NoSuchBucket`.
    NoBucket,
    /// `RequestTimeTooSkewed`.
    ClockSkew,
    /// S3 does not know the multipart upload (or the object is not what was sent): start the
    /// file again from its first byte.
    Restart,
    /// The local file cannot be read (not "not found").
    Local,
}

impl FailKind {
    fn state(self) -> &'static str {
        match self {
            FailKind::Transient | FailKind::Restart => "retrying",
            FailKind::Refused => "refused",
            FailKind::NoBucket => "bucket_missing",
            FailKind::ClockSkew => "clock_skew",
            FailKind::Local => "retrying",
        }
    }
}

#[derive(Debug)]
struct Failure {
    kind: FailKind,
    message: String,
}

/// The error's text with its sources (object_store's carry S3's `<Code>` in the body).
fn error_text(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        let t = s.to_string();
        if !text.contains(&t) {
            text.push_str(": ");
            text.push_str(&t);
        }
        src = s.source();
    }
    text
}

fn classify(e: &object_store::Error) -> Failure {
    let message = error_text(e);
    let kind = if message.contains("NoSuchUpload") || message.contains("InvalidPart") {
        FailKind::Restart
    } else if message.contains("NoSuchBucket") {
        FailKind::NoBucket
    } else if message.contains("RequestTimeTooSkewed") {
        FailKind::ClockSkew
    } else if matches!(
        e,
        object_store::Error::PermissionDenied { .. } | object_store::Error::Unauthenticated { .. }
    ) || [
        "403 Forbidden",
        "AccessDenied",
        "InvalidAccessKeyId",
        "SignatureDoesNotMatch",
    ]
    .iter()
    .any(|c| message.contains(c))
    {
        FailKind::Refused
    } else {
        FailKind::Transient
    };
    Failure { kind, message }
}

fn local_failure(path: &Path, e: &io::Error) -> Failure {
    Failure {
        kind: FailKind::Local,
        message: format!("reading {}: {e}", path.display()),
    }
}

/// What happened to one file.
enum Outcome {
    Uploaded { bytes: u64, resumed_at_part: usize },
    AlreadyThere,
    Gone,
}

#[derive(Default)]
struct Queue {
    items: VecDeque<PathBuf>,
    /// Queued or being uploaded (a path is queued once).
    known: HashSet<PathBuf>,
    in_progress: usize,
    /// Shutting down: workers end when the queue is empty.
    closing: bool,
}

struct Shared {
    cfg: UploadConfig,
    dirs: UploadDirs,
    store: AmazonS3,
    queue: Mutex<Queue>,
    wake: Notify,
    journal: Mutex<Option<Journal>>,
    /// Multipart uploads in progress by file (from the journal, then as they go).
    progress: Mutex<BTreeMap<String, InProgress>>,
    /// Files the journal says are done (or gone): never queued again.
    finished: Mutex<HashSet<String>>,
    bucket: Option<TokenBucket>,
    /// The intake queue was full: rescan the directories.
    overflow: Arc<AtomicBool>,
    status: Mutex<(String, Option<String>)>,
    done: AtomicU64,
    failed: AtomicU64,
    retries: AtomicU64,
    bytes: AtomicU64,
    journal_errors: AtomicU64,
}

/// Tells the uploader of a finalised file; cheap to clone, never blocks (the recorder's thread
/// calls it).
#[derive(Clone)]
pub struct UploadNotifier {
    tx: mpsc::Sender<PathBuf>,
    overflow: Arc<AtomicBool>,
}

impl UploadNotifier {
    /// Queue `path` for upload (`try_send`: a full queue sets the rescan flag instead).
    pub fn file_finalised(&self, path: &Path) {
        if self.tx.try_send(path.to_path_buf()).is_err() {
            self.overflow.store(true, Ordering::Relaxed);
        }
    }
}

/// The running uploader.
pub struct UploadHandle {
    shared: Arc<Shared>,
    notifier: UploadNotifier,
    stop_tx: watch::Sender<bool>,
    tasks: tokio::task::JoinSet<()>,
}

/// Starts the uploader.
pub struct Uploader;

/// Is `name` a file the daemon finalises (recording, snapshot, results, summary)?
fn uploadable(name: &str) -> bool {
    !name.starts_with('.')
        && (name.ends_with(".mcap")
            || name.ends_with("_results.jsonl")
            || name.ends_with(".summary.json"))
}

impl Uploader {
    /// The S3 client `[upload]` configures, credentials as the AWS SDKs find them in the
    /// environment (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, web
    /// identity, ECS/EC2 instance credentials; [`AmazonS3Builder::from_env`]).
    ///
    /// Without `AWS_ACCESS_KEY_ID`, the shared credentials file is read as the SDKs read it
    /// (`AWS_SHARED_CREDENTIALS_FILE`, else `~/.aws/credentials`; profile `AWS_PROFILE`, else
    /// `default`); without that either, object_store asks the instance metadata service.
    pub fn builder(cfg: &UploadConfig) -> AmazonS3Builder {
        let mut b = AmazonS3Builder::from_env();
        if std::env::var_os("AWS_ACCESS_KEY_ID").is_none() {
            match profile_credentials() {
                Some((file, id, secret, token)) => {
                    tracing::info!(file = %file.display(), "upload: credentials from the shared credentials file");
                    b = b.with_access_key_id(id).with_secret_access_key(secret);
                    if let Some(t) = token {
                        b = b.with_token(t);
                    }
                }
                None => tracing::warn!(
                    "upload: no AWS_ACCESS_KEY_ID and no shared credentials file: trying the instance role (EC2/ECS metadata)"
                ),
            }
        }
        Self::configure(b, cfg)
    }

    /// Apply `[upload]` to `b` (tests hand in a builder with static credentials).
    pub fn configure(b: AmazonS3Builder, cfg: &UploadConfig) -> AmazonS3Builder {
        // rustls without a bundled provider: install ring's once (an error means one is set).
        #[allow(deprecated)] // ring: builds statically with only cc; no post-quantum key exchange
        let _ = rustls::crypto::ring::default_provider().install_default();
        let mut b = b
            .with_bucket_name(&cfg.bucket)
            .with_client_options(
                ClientOptions::new()
                    .with_allow_http(
                        cfg.endpoint_url
                            .as_deref()
                            .is_some_and(|u| u.starts_with("http://")),
                    )
                    .with_connect_timeout(Duration::from_secs(10))
                    .with_timeout(Duration::from_secs(120)),
            )
            // A few quick retries inside a try; the uploader's own back-off does the rest.
            .with_retry(RetryConfig {
                backoff: BackoffConfig::default(),
                max_retries: 2,
                retry_timeout: Duration::from_secs(30),
            });
        if let Some(r) = &cfg.region {
            b = b.with_region(r);
        }
        if let Some(u) = &cfg.endpoint_url {
            b = b.with_endpoint(u);
        }
        b
    }

    /// Start with the S3 client from [`Uploader::builder`].
    pub fn start(cfg: &UploadConfig, dirs: UploadDirs) -> Result<UploadHandle, UploadError> {
        Self::start_with(cfg, dirs, Self::builder(cfg))
    }

    /// Open the journal, queue the backlog (files the journal does not say are done: in
    /// progress first, then every finalised file in the directories, by name) and spawn the
    /// tasks on the current tokio runtime. Call it before the recorder opens its first file.
    pub fn start_with(
        cfg: &UploadConfig,
        dirs: UploadDirs,
        builder: AmazonS3Builder,
    ) -> Result<UploadHandle, UploadError> {
        let store = builder.build().map_err(UploadError::Store)?;
        let journal_path = cfg
            .journal
            .clone()
            .unwrap_or_else(|| dirs.recording_dir.join(".upload-journal"));
        let (journal, state) = match Journal::open(&journal_path) {
            Ok((j, s)) => (Some(j), s),
            Err(e) => {
                tracing::error!(journal = %journal_path.display(), error = %e, "upload journal cannot be opened: uploading without it (the bucket's HEAD keeps files from going up twice)");
                (None, Default::default())
            }
        };
        if state.skipped_lines > 0 {
            tracing::warn!(journal = %journal_path.display(), lines = state.skipped_lines, "upload journal: skipped lines that do not parse (a torn last line after a power cut)");
        }
        let mut progress = BTreeMap::new();
        let mut finished = HashSet::new();
        let mut pending = Vec::new();
        for (file, s) in state.files {
            match s {
                FileState::InProgress(p) => {
                    pending.push(PathBuf::from(&file));
                    progress.insert(file, p);
                }
                FileState::Pending => pending.push(PathBuf::from(&file)),
                FileState::Done { .. } | FileState::Gone => {
                    finished.insert(file);
                }
            }
        }
        let (tx, mut rx) = mpsc::channel::<PathBuf>(INTAKE_CAPACITY);
        let overflow = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Shared {
            cfg: cfg.clone(),
            dirs,
            store,
            queue: Mutex::new(Queue::default()),
            wake: Notify::new(),
            journal: Mutex::new(journal),
            progress: Mutex::new(progress),
            finished: Mutex::new(finished),
            bucket: cfg.bandwidth_limit_bytes_per_s.map(TokenBucket::new),
            overflow: overflow.clone(),
            status: Mutex::new(("idle".into(), None)),
            done: AtomicU64::new(0),
            failed: AtomicU64::new(0),
            retries: AtomicU64::new(0),
            bytes: AtomicU64::new(0),
            journal_errors: AtomicU64::new(0),
        });
        for p in pending {
            shared.enqueue(p);
        }
        shared.scan();
        let queued = shared.queue.lock().map_or(0, |q| q.items.len());
        tracing::info!(
            bucket = %cfg.bucket,
            prefix = %cfg.prefix,
            vehicle = %shared.dirs.vehicle,
            endpoint = cfg.endpoint_url.as_deref().unwrap_or("AWS"),
            queued,
            "upload: started"
        );
        let (stop_tx, stop_rx) = watch::channel(false);
        let mut tasks = tokio::task::JoinSet::new();
        {
            let sh = shared.clone();
            let mut stop = stop_rx.clone();
            tasks.spawn(async move {
                loop {
                    tokio::select! {
                        p = rx.recv() => match p {
                            Some(p) => sh.enqueue(p),
                            None => break,
                        },
                        _ = stop.changed() => break,
                        _ = tokio::time::sleep(Duration::from_secs(5)) => {}
                    }
                    if sh.overflow.swap(false, Ordering::Relaxed) {
                        sh.scan();
                    }
                }
            });
        }
        for _ in 0..cfg.max_concurrent {
            let sh = shared.clone();
            let stop = stop_rx.clone();
            tasks.spawn(async move { sh.worker(stop).await });
        }
        Ok(UploadHandle {
            shared,
            notifier: UploadNotifier { tx, overflow },
            stop_tx,
            tasks,
        })
    }
}

impl UploadHandle {
    /// The notifier the recorder's hook calls.
    pub fn notifier(&self) -> UploadNotifier {
        self.notifier.clone()
    }

    /// Queue `path` (the daemon's results and summary at stop).
    pub fn file_finalised(&self, path: &Path) {
        self.notifier.file_finalised(path);
    }

    /// What `ctl status` shows.
    pub fn status(&self) -> UploadStatus {
        self.shared.status()
    }

    /// A function giving [`UploadHandle::status`] (for the daemon's `ctl status`).
    pub fn status_fn(&self) -> Arc<dyn Fn() -> UploadStatus + Send + Sync> {
        let sh = self.shared.clone();
        Arc::new(move || sh.status())
    }

    /// Wait until nothing is queued or in progress (files sent to the notifier before are
    /// counted once the intake has them), or `timeout`; true if idle.
    pub async fn wait_idle(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        // Let the intake take what was sent.
        tokio::time::sleep(Duration::from_millis(20)).await;
        loop {
            let idle = self.notifier.tx.capacity() == INTAKE_CAPACITY
                && self
                    .shared
                    .queue
                    .lock()
                    .is_ok_and(|q| q.items.is_empty() && q.in_progress == 0);
            if idle {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Stop: what is queued may finish within `grace`; then every task is stopped (an
    /// upload cut short resumes at the next start, from the journal).
    pub async fn stop(mut self, grace: Duration) -> UploadStatus {
        let idle = self.wait_idle(grace).await;
        if let Ok(mut q) = self.shared.queue.lock() {
            q.closing = true;
        }
        let _ = self.stop_tx.send(true);
        self.shared.wake.notify_waiters();
        while self.tasks.join_next().await.is_some() {}
        let st = self.shared.status();
        if !idle {
            tracing::warn!(
                queued = st.queued + st.in_progress,
                "upload: stopped with files left; they go up at the next start"
            );
        }
        if let Ok(mut s) = self.shared.status.lock() {
            s.0 = "stopped".into();
        }
        self.shared.status()
    }
}

/// The shared credentials file's key id, secret and session token for the profile (see
/// [`Uploader::builder`]), with the file's path.
fn profile_credentials() -> Option<(PathBuf, String, String, Option<String>)> {
    let file = match std::env::var_os("AWS_SHARED_CREDENTIALS_FILE") {
        Some(f) => PathBuf::from(f),
        None => PathBuf::from(std::env::var_os("HOME")?).join(".aws/credentials"),
    };
    let profile = std::env::var("AWS_PROFILE").unwrap_or_else(|_| "default".into());
    let text = std::fs::read_to_string(&file).ok()?;
    let (mut id, mut secret, mut token, mut inside) = (None, None, None, false);
    for line in text.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            inside = name.trim() == profile;
        } else if let (true, Some((k, v))) = (inside, line.split_once('=')) {
            let v = Some(v.trim().to_string());
            match k.trim() {
                "aws_access_key_id" => id = v,
                "aws_secret_access_key" => secret = v,
                "aws_session_token" => token = v,
                _ => {}
            }
        }
    }
    Some((file, id?, secret?, token))
}

/// SHA-256 (hex) and size of a file, read on the blocking pool.
async fn hash_file(path: &Path) -> io::Result<(u64, String)> {
    let p = path.to_path_buf();
    tokio::task::spawn_blocking(move || {
        use std::io::Read;
        let mut f = std::fs::File::open(&p)?;
        let mut h = Sha256::new();
        let mut buf = vec![0u8; 1 << 20];
        let mut n_total = 0u64;
        loop {
            let n = f.read(&mut buf)?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
            n_total += n as u64;
        }
        let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Ok((n_total, hex))
    })
    .await
    .map_err(io::Error::other)?
}

impl Shared {
    fn status(&self) -> UploadStatus {
        let (queued, in_progress) = self
            .queue
            .lock()
            .map_or((0, 0), |q| (q.items.len() as u64, q.in_progress as u64));
        let (state, last_error) = self
            .status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_else(|_| ("?".into(), None));
        UploadStatus {
            state: if state == "idle" && in_progress > 0 {
                "uploading".into()
            } else {
                state
            },
            queued,
            in_progress,
            done: self.done.load(Ordering::Relaxed),
            failed: self.failed.load(Ordering::Relaxed),
            retries: self.retries.load(Ordering::Relaxed),
            bytes_uploaded: self.bytes.load(Ordering::Relaxed),
            journal_errors: self.journal_errors.load(Ordering::Relaxed),
            last_error,
        }
    }

    fn is_finished(&self, path: &Path) -> bool {
        self.finished
            .lock()
            .is_ok_and(|f| f.contains(&path.to_string_lossy().into_owned()))
    }

    fn enqueue(&self, path: PathBuf) {
        if self.is_finished(&path) {
            return;
        }
        let Ok(mut q) = self.queue.lock() else { return };
        if q.known.insert(path.clone()) {
            q.items.push_back(path);
            drop(q);
            self.wake.notify_one();
        }
    }

    /// Queue every finalised file of the directories that the journal does not know as done,
    /// by name (data time: the drive's order).
    fn scan(&self) {
        let mut dirs = vec![self.dirs.recording_dir.clone()];
        if let Some(s) = &self.dirs.snapshot_dir {
            if *s != self.dirs.recording_dir {
                dirs.push(s.clone());
            }
        }
        for d in dirs {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            let mut names: Vec<String> = rd
                .filter_map(|e| e.ok())
                .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| uploadable(n))
                .collect();
            names.sort();
            for n in names {
                self.enqueue(d.join(n));
            }
        }
    }

    /// Append to the journal on the blocking pool; a failure is logged and counted.
    async fn journal(self: &Arc<Self>, e: Entry) -> bool {
        let sh = self.clone();
        let r = tokio::task::spawn_blocking(move || {
            let mut j = sh
                .journal
                .lock()
                .map_err(|_| io::Error::other("poisoned"))?;
            match j.as_mut() {
                Some(j) => j.append(&e),
                None => Err(io::Error::other("no journal")),
            }
        })
        .await
        .map_err(io::Error::other)
        .and_then(|r| r);
        match r {
            Ok(()) => true,
            Err(e) => {
                self.journal_errors.fetch_add(1, Ordering::Relaxed);
                let msg = format!("upload journal write failed: {e}");
                tracing::error!("{msg}");
                if let Ok(mut s) = self.status.lock() {
                    s.1 = Some(msg);
                }
                false
            }
        }
    }

    /// The next file, or `None` once stopping (or closing with an empty queue).
    async fn next(&self, stop: &mut watch::Receiver<bool>) -> Option<PathBuf> {
        loop {
            if *stop.borrow() {
                return None;
            }
            {
                let mut q = self.queue.lock().ok()?;
                if let Some(p) = q.items.pop_front() {
                    q.in_progress += 1;
                    return Some(p);
                }
                if q.closing {
                    return None;
                }
            }
            tokio::select! {
                _ = self.wake.notified() => {}
                _ = stop.changed() => {}
                _ = tokio::time::sleep(Duration::from_millis(500)) => {}
            }
        }
    }

    fn release(&self, path: &Path) {
        if let Ok(mut q) = self.queue.lock() {
            q.in_progress = q.in_progress.saturating_sub(1);
            q.known.remove(path);
        }
    }

    async fn worker(self: Arc<Self>, mut stop: watch::Receiver<bool>) {
        while let Some(path) = self.next(&mut stop).await {
            self.upload_with_retries(&path, &mut stop).await;
            self.release(&path);
        }
    }

    /// Note a state; log only when it changes.
    fn set_state(&self, state: &str, error: Option<String>) {
        let Ok(mut s) = self.status.lock() else {
            return;
        };
        let changed = s.0 != state;
        if changed {
            match (&error, state) {
                (Some(e), _) => tracing::error!(state, "upload: {e}"),
                (None, _) if s.0 != "idle" && s.0 != "uploading" => {
                    tracing::info!(was = %s.0, "upload: working again")
                }
                _ => {}
            }
            s.0 = state.to_string();
        }
        if error.is_some() {
            s.1 = error;
        }
    }

    fn explain(&self, f: &Failure) -> String {
        let bucket = &self.cfg.bucket;
        match f.kind {
            FailKind::Refused => format!(
                "S3 refused the request (403) for upload.bucket = {bucket:?}: check the credentials (AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY or the instance role) and the bucket's policy; nothing is deleted, retrying every {} s: {}",
                self.cfg.retry_max_s, f.message
            ),
            FailKind::NoBucket => format!(
                "upload.bucket = {bucket:?} does not exist at {}; nothing is deleted, retrying every {} s: {}",
                self.cfg.endpoint_url.as_deref().unwrap_or("AWS"),
                self.cfg.retry_max_s,
                f.message
            ),
            FailKind::ClockSkew => format!("S3 rejected the request time (is the clock right?): {}", f.message),
            FailKind::Transient => format!("cannot reach the bucket or it failed; retrying with back-off: {}", f.message),
            FailKind::Restart => format!("upload restarted from its first byte: {}", f.message),
            FailKind::Local => f.message.clone(),
        }
    }

    async fn upload_with_retries(self: &Arc<Self>, path: &Path, stop: &mut watch::Receiver<bool>) {
        let initial = Duration::from_secs_f64(self.cfg.retry_initial_s);
        let max = Duration::from_secs_f64(self.cfg.retry_max_s);
        let mut backoff = initial;
        let mut local_failures = 0;
        loop {
            let t0 = Instant::now();
            let r = tokio::select! {
                r = self.upload_file(path) => r,
                _ = stop.changed() => return,
            };
            match r {
                Ok(Outcome::Uploaded {
                    bytes,
                    resumed_at_part,
                }) => {
                    self.done.fetch_add(1, Ordering::Relaxed);
                    self.set_state("idle", None);
                    let s = t0.elapsed().as_secs_f64();
                    tracing::info!(
                        file = %path.display(),
                        bytes,
                        seconds = s,
                        mb_per_s = bytes as f64 / 1e6 / s.max(1e-9),
                        resumed_at_part,
                        "uploaded and verified"
                    );
                    return;
                }
                Ok(Outcome::AlreadyThere) => {
                    self.done.fetch_add(1, Ordering::Relaxed);
                    self.set_state("idle", None);
                    tracing::info!(file = %path.display(), "already in the bucket (same size and SHA-256): marked uploaded");
                    return;
                }
                Ok(Outcome::Gone) => {
                    self.failed.fetch_add(1, Ordering::Relaxed);
                    let msg = format!(
                        "{} was deleted before it was uploaded: dropped from the queue",
                        path.display()
                    );
                    tracing::warn!("upload: {msg}");
                    if let Ok(mut s) = self.status.lock() {
                        s.1 = Some(msg);
                    }
                    return;
                }
                Err(f) => {
                    self.retries.fetch_add(1, Ordering::Relaxed);
                    let text = self.explain(&f);
                    if f.kind == FailKind::Restart {
                        tracing::warn!(file = %path.display(), "upload: {text}");
                        continue;
                    }
                    if f.kind == FailKind::Local {
                        local_failures += 1;
                        if local_failures >= 3 {
                            self.failed.fetch_add(1, Ordering::Relaxed);
                            tracing::error!(file = %path.display(), "upload: given up: {text}");
                            if let Ok(mut s) = self.status.lock() {
                                s.1 = Some(text);
                            }
                            return;
                        }
                    }
                    let wait = match f.kind {
                        FailKind::Refused | FailKind::NoBucket => max,
                        _ => backoff,
                    };
                    backoff = (backoff * 2).min(max);
                    self.set_state(f.kind.state(), Some(text));
                    tokio::select! {
                        _ = tokio::time::sleep(wait) => {}
                        _ = stop.changed() => return,
                    }
                }
            }
        }
    }

    /// The object's size and SHA-256 metadata, `None` if there is none.
    async fn remote(&self, key: &ObjectPath) -> Result<Option<(u64, Option<String>)>, Failure> {
        match self
            .store
            .get_opts(key, GetOptions::new().with_head(true))
            .await
        {
            Ok(r) => Ok(Some((
                r.meta.size,
                r.attributes
                    .get(&Attribute::Metadata(SHA256_META.into()))
                    .map(|v| v.to_string()),
            ))),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(classify(&e)),
        }
    }

    fn set_progress(&self, file: &str, p: Option<InProgress>) {
        if let Ok(mut m) = self.progress.lock() {
            match p {
                Some(p) => m.insert(file.to_string(), p),
                None => m.remove(file),
            };
        }
    }

    async fn throttle(&self, bytes: u64) {
        if let Some(b) = &self.bucket {
            b.take(bytes).await;
        }
    }

    async fn restart(self: &Arc<Self>, file: &str) {
        self.set_progress(file, None);
        self.journal(Entry::Restart {
            file: file.to_string(),
        })
        .await;
    }

    /// One try at one file (see the module doc of [`crate::upload`]).
    async fn upload_file(self: &Arc<Self>, path: &Path) -> Result<Outcome, Failure> {
        let file = path.to_string_lossy().into_owned();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            return Ok(Outcome::Gone);
        };
        let key_s = self.cfg.key(&self.dirs.vehicle, name);
        let key = ObjectPath::from(key_s.as_str());
        let (size, sha) = match hash_file(path).await {
            Ok(v) => v,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                self.set_progress(&file, None);
                self.journal(Entry::Gone { file }).await;
                return Ok(Outcome::Gone);
            }
            Err(e) => return Err(local_failure(path, &e)),
        };
        let done = Entry::Done {
            file: file.clone(),
            key: key_s.clone(),
            size,
            sha256: sha.clone(),
        };
        if let Some((s, h)) = self.remote(&key).await? {
            if s == size && h.as_deref() == Some(sha.as_str()) {
                self.set_progress(&file, None);
                let journalled = self.journal(done).await;
                self.mark_finished(&file);
                self.delete_local(path, &file, journalled).await;
                return Ok(Outcome::AlreadyThere);
            }
        }
        let mut attributes = Attributes::new();
        attributes.insert(
            Attribute::Metadata(SHA256_META.into()),
            AttributeValue::from(sha.clone()),
        );
        let part = self.cfg.part_size_bytes;
        let mut resumed_at_part = 0;
        if size <= part {
            self.journal(Entry::Start {
                file: file.clone(),
                key: key_s.clone(),
                size,
                sha256: sha.clone(),
                upload_id: None,
            })
            .await;
            let data = match tokio::fs::read(path).await {
                Ok(d) => d,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    self.journal(Entry::Gone { file }).await;
                    return Ok(Outcome::Gone);
                }
                Err(e) => return Err(local_failure(path, &e)),
            };
            if data.len() as u64 != size {
                return Err(Failure {
                    kind: FailKind::Restart,
                    message: format!("{} changed while it was read", path.display()),
                });
            }
            self.throttle(size).await;
            let opts = PutOptions {
                attributes,
                ..PutOptions::default()
            };
            self.store
                .put_opts(&key, PutPayload::from(data), opts)
                .await
                .map_err(|e| classify(&e))?;
            self.bytes.fetch_add(size, Ordering::Relaxed);
        } else {
            let known = self
                .progress
                .lock()
                .ok()
                .and_then(|m| m.get(&file).cloned());
            let (id, mut etags) = match known {
                Some(p)
                    if p.key == key_s
                        && p.size == size
                        && p.sha256 == sha
                        && p.upload_id.is_some() =>
                {
                    (p.upload_id.unwrap_or_default(), p.parts)
                }
                other => {
                    if let Some(old) = other.and_then(|p| p.upload_id.map(|id| (p.key, id))) {
                        // The file changed: the old upload is abandoned.
                        let _ = self
                            .store
                            .abort_multipart(&ObjectPath::from(old.0.as_str()), &old.1)
                            .await;
                    }
                    let opts = PutMultipartOptions {
                        attributes,
                        ..PutMultipartOptions::default()
                    };
                    let id = self
                        .store
                        .create_multipart_opts(&key, opts)
                        .await
                        .map_err(|e| classify(&e))?;
                    self.journal(Entry::Start {
                        file: file.clone(),
                        key: key_s.clone(),
                        size,
                        sha256: sha.clone(),
                        upload_id: Some(id.clone()),
                    })
                    .await;
                    (id, Vec::new())
                }
            };
            let mut prog = InProgress {
                key: key_s.clone(),
                size,
                sha256: sha.clone(),
                upload_id: Some(id.clone()),
                parts: etags.clone(),
            };
            self.set_progress(&file, Some(prog.clone()));
            resumed_at_part = etags.len();
            if resumed_at_part > 0 {
                tracing::info!(file = %path.display(), part = resumed_at_part, "upload: resuming the multipart upload");
            }
            let n_parts = size.div_ceil(part) as usize;
            let mut f = match tokio::fs::File::open(path).await {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    let _ = self.store.abort_multipart(&key, &id).await;
                    self.set_progress(&file, None);
                    self.journal(Entry::Gone { file }).await;
                    return Ok(Outcome::Gone);
                }
                Err(e) => return Err(local_failure(path, &e)),
            };
            for idx in etags.len()..n_parts {
                let off = idx as u64 * part;
                let len = part.min(size - off);
                let mut buf = vec![0u8; len as usize];
                f.seek(SeekFrom::Start(off))
                    .await
                    .map_err(|e| local_failure(path, &e))?;
                f.read_exact(&mut buf)
                    .await
                    .map_err(|e| local_failure(path, &e))?;
                self.throttle(len).await;
                match self
                    .store
                    .put_part(&key, &id, idx, PutPayload::from(buf))
                    .await
                {
                    Ok(pid) => {
                        self.bytes.fetch_add(len, Ordering::Relaxed);
                        etags.push(pid.content_id.clone());
                        prog.parts.push(pid.content_id.clone());
                        self.set_progress(&file, Some(prog.clone()));
                        self.journal(Entry::Part {
                            file: file.clone(),
                            index: idx,
                            etag: pid.content_id,
                        })
                        .await;
                    }
                    Err(e) => {
                        let f = classify(&e);
                        if f.kind == FailKind::Restart {
                            self.restart(&file).await;
                        }
                        return Err(f);
                    }
                }
            }
            let parts = etags
                .into_iter()
                .map(|content_id| PartId { content_id })
                .collect();
            if let Err(e) = self.store.complete_multipart(&key, &id, parts).await {
                let f = classify(&e);
                if f.kind == FailKind::Restart {
                    // Completed by the try that was cut off? The HEAD below says.
                    if let Ok(Some((s, Some(h)))) = self.remote(&key).await {
                        if s == size && h == sha {
                            return self.finish(path, &file, done, resumed_at_part).await;
                        }
                    }
                    self.restart(&file).await;
                }
                return Err(f);
            }
        }
        match self.remote(&key).await? {
            Some((s, Some(h))) if s == size && h == sha => {}
            other => {
                self.restart(&file).await;
                return Err(Failure {
                    kind: FailKind::Transient,
                    message: format!(
                        "verifying {key_s}: the bucket has {other:?} (size, SHA-256), the file {size} B {sha}; uploading again"
                    ),
                });
            }
        }
        self.finish(path, &file, done, resumed_at_part).await
    }

    fn mark_finished(&self, file: &str) {
        if let Ok(mut f) = self.finished.lock() {
            f.insert(file.to_string());
        }
    }

    async fn finish(
        self: &Arc<Self>,
        path: &Path,
        file: &str,
        done: Entry,
        resumed_at_part: usize,
    ) -> Result<Outcome, Failure> {
        let bytes = match &done {
            Entry::Done { size, .. } => *size,
            _ => 0,
        };
        self.set_progress(file, None);
        let journalled = self.journal(done).await;
        self.mark_finished(file);
        self.delete_local(path, file, journalled).await;
        Ok(Outcome::Uploaded {
            bytes,
            resumed_at_part,
        })
    }

    /// With `delete_after_upload`, delete a verified file whose `done` is journalled.
    async fn delete_local(self: &Arc<Self>, path: &Path, file: &str, journalled: bool) {
        if !self.cfg.delete_after_upload {
            return;
        }
        if !journalled {
            tracing::warn!(file = %path.display(), "uploaded but not journalled: kept (deleted after the next start's check)");
            return;
        }
        match tokio::fs::remove_file(path).await {
            Ok(()) => {
                self.journal(Entry::Deleted {
                    file: file.to_string(),
                })
                .await;
            }
            Err(e) => {
                tracing::warn!(file = %path.display(), error = %e, "upload: cannot delete the uploaded file")
            }
        }
    }
}
