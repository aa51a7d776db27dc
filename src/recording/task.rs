//! Async front of the recorder: a bounded queue, `try_send` on the producer side, and a
//! dedicated writer thread owning the synchronous [`Recorder`].
//!
//! Memory is bounded by `queue_capacity` events (a std `sync_channel`); a full queue drops the
//! event, counts it, and the writer records a `QueueDrop` diagnostic with the count before its
//! next write. The producer never blocks, so a slow disk cannot stall a live source.
//!
//! The writer thread drains the queue, then sleeps until its next timer duty is due
//! ([`Recorder::next_tick_in`]: the next flush, at most one flush interval) instead of blocking
//! on the queue: a send never wakes it, so at 1 kHz with the default 1 s flush it wakes once a
//! second, not once per sample (wake-ups dominated the daemon's CPU time), and a flush is on
//! time. A send that finds the queue full wakes it (the drop, or the wait of a lossless
//! source, is then as short as the writer makes it).
//!
//! Only the waiting is real time: whether a flush, sync, retry or free-space check is due is
//! decided by the recorder's [`crate::clock::Clock`]. [`RecorderHandle::sync`] (and
//! [`RecorderHandle::sync_blocking`]) wake the thread, wait until it has written everything
//! queued before and run its timer duty once, and return its counters: with a
//! [`crate::clock::ManualClock`] a test advances the clock, calls `sync`, and sees exactly the
//! flushes the clock made due, without sleeping.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use super::annotation::Annotation;
use super::error::RecordError;
use super::snapshot::SnapshotRequest;
use super::writer::{
    plain_sink, statvfs_free_bytes, FinalisedHook, FreeSpaceProbe, Recorder, RecorderConfig,
    RecorderStats, SinkWrapper,
};
use crate::clock::{SharedClock, SystemClock};
use crate::event::SourceEvent;

/// Messages the writer thread handles between two timer duties at most, when its queue never
/// empties (an as-fast-as-possible replay): a flush is then late by at most this many messages.
const TICK_EVERY: usize = 1024;

type FinishResult = (Vec<PathBuf>, RecorderStats, Option<RecordError>);

enum Msg {
    Event(SourceEvent),
    Result {
        time_ns: i64,
        json: String,
    },
    Metrics {
        time_ns: i64,
        json: String,
    },
    /// Run the timer duty and answer with the counters (see [`RecorderHandle::sync`]).
    Sync(tokio::sync::oneshot::Sender<RecorderStats>),
    OpenSnapshot(SnapshotRequest),
    CloseSnapshot {
        id: u64,
        end_ns: u64,
    },
    Annotate(Annotation),
    /// An operator's note on `/notes`.
    Note {
        time_ns: i64,
        text: String,
    },
    /// Finalise the file, open the next; the callback gets the closed and the new file.
    Split(SplitReply),
}

/// Called on the writer thread with the result of a [`RecorderHandle::split`]: the closed and
/// the new file, or why not.
pub type SplitReply = Box<dyn FnOnce(Result<(PathBuf, PathBuf), String>) + Send>;

/// What the writer thread shows of itself ([`RecorderHandle::status`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecorderStatus {
    /// The file being written.
    pub file: Option<PathBuf>,
    /// The last free-space reading of the recording directory, bytes.
    pub free_disk_bytes: Option<u64>,
}

struct Shared {
    drops: AtomicU64,
    closed: AtomicBool,
    /// Published by the writer thread when it idles and after a split (≤ one flush interval
    /// old).
    status: std::sync::Mutex<RecorderStatus>,
}

impl Shared {
    /// Publish the recorder's file and free space if they changed.
    fn publish(&self, rec: &Recorder) {
        let file = rec.current_file();
        let free = rec.last_free_bytes();
        let Ok(mut st) = self.status.lock() else {
            return;
        };
        if st.file.as_deref() != file {
            st.file = file.map(Path::to_path_buf);
        }
        st.free_disk_bytes = free;
    }
}

/// Spawns the writer thread.
pub struct RecorderTask;

/// Options for [`RecorderTask::spawn_with`].
#[derive(Clone)]
pub struct TaskOptions {
    /// Free-space probe (default: `statvfs`).
    pub free_space_probe: FreeSpaceProbe,
    /// Artificial delay per written event: simulates a slow disk (tests); zero in production.
    pub write_delay: Duration,
    /// Host time for file names and the recorder's own diagnostics (default: the system clock).
    pub clock: SharedClock,
    /// Wraps every recording file (tests inject write errors); the file itself by default.
    pub wrap_sink: SinkWrapper,
    /// Told of every finalised file on the writer thread (the uploader); none by default.
    pub on_finalised: Option<FinalisedHook>,
}

impl Default for TaskOptions {
    fn default() -> Self {
        TaskOptions {
            free_space_probe: Arc::new(statvfs_free_bytes),
            write_delay: Duration::ZERO,
            clock: SystemClock::shared(),
            wrap_sink: plain_sink(),
            on_finalised: None,
        }
    }
}

/// Producer side; cheap to clone, never blocks.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: SyncSender<Msg>,
    shared: Arc<Shared>,
    /// The writer thread, to wake it for a [`RecorderHandle::sync`].
    thread: std::thread::Thread,
    /// Every message waits for room in a full queue ([`RecorderHandle::wait_for_room`]).
    wait: bool,
}

/// Owner of the writer thread; [`RecorderJoin::finish`] closes the queue and finalises the file.
pub struct RecorderJoin {
    shared: Arc<Shared>,
    done: tokio::sync::oneshot::Receiver<FinishResult>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RecorderTask {
    /// Create the recorder (opens the first file) and start its writer thread.
    pub fn spawn(
        cfg: RecorderConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<(RecorderHandle, RecorderJoin), RecordError> {
        Self::spawn_with(cfg, metadata, TaskOptions::default())
    }

    /// [`RecorderTask::spawn`] with an injected probe / write delay.
    pub fn spawn_with(
        cfg: RecorderConfig,
        metadata: BTreeMap<String, String>,
        opts: TaskOptions,
    ) -> Result<(RecorderHandle, RecorderJoin), RecordError> {
        let mut rec = Recorder::create_with_io(
            &cfg,
            &metadata,
            opts.free_space_probe,
            opts.clock,
            opts.wrap_sink,
        )?;
        if let Some(h) = opts.on_finalised {
            rec.on_finalised(h);
        }
        let (tx, rx) = mpsc::sync_channel::<Msg>(cfg.queue_capacity);
        let shared = Arc::new(Shared {
            drops: AtomicU64::new(0),
            closed: AtomicBool::new(false),
            status: std::sync::Mutex::new(RecorderStatus::default()),
        });
        shared.publish(&rec);
        let (done_tx, done_rx) = tokio::sync::oneshot::channel();
        let sh = shared.clone();
        let delay = opts.write_delay;
        let thread = std::thread::Builder::new()
            .name("springride-recorder".into())
            .spawn(move || {
                let mut reported = 0u64;
                // The timer duty runs after each drain (and every TICK_EVERY messages of a
                // queue that never empties), not before the first message drained.
                rec.defer_ticks(true);
                let mut since_tick = 0usize;
                loop {
                    let msg = match rx.try_recv() {
                        Ok(m) => Some(m),
                        Err(TryRecvError::Empty) => None,
                        Err(TryRecvError::Disconnected) => break,
                    };
                    let drops = sh.drops.load(Ordering::Relaxed);
                    if drops > reported {
                        let _ = rec.note_queue_drops(
                            drops - reported,
                            "recorder queue full: events dropped",
                        );
                        reported = drops;
                    }
                    let got = msg.is_some();
                    match msg {
                        Some(Msg::Split(reply)) => {
                            let r = rec.split().map_err(|e| e.to_string());
                            sh.publish(&rec);
                            reply(r);
                        }
                        Some(m) => {
                            handle(&mut rec, m);
                            since_tick += 1;
                            if since_tick == TICK_EVERY {
                                since_tick = 0;
                                let _ = rec.tick();
                            }
                        }
                        None => {
                            since_tick = 0;
                            let _ = rec.tick();
                            sh.publish(&rec);
                        }
                    }
                    if !delay.is_zero() && got {
                        std::thread::sleep(delay);
                    }
                    if !got {
                        if sh.closed.load(Ordering::Acquire) {
                            break;
                        }
                        // Empty queue: sleep until the next duty instead of blocking on it
                        // (see the module doc); `sync`, `split` and a full queue wake it early.
                        std::thread::park_timeout(rec.next_tick_in());
                    }
                }
                // Drain what was queued before close, then finalise.
                while let Ok(m) = rx.try_recv() {
                    handle(&mut rec, m);
                }
                let drops = sh.drops.load(Ordering::Relaxed);
                if drops > reported {
                    let _ = rec.note_queue_drops(drops - reported, "recorder queue full");
                }
                let _ = done_tx.send(rec.finish_with_stats());
            })
            .map_err(|e| RecordError::Task(format!("cannot start the writer thread: {e}")))?;
        Ok((
            RecorderHandle {
                tx,
                shared: shared.clone(),
                thread: thread.thread().clone(),
                wait: false,
            },
            RecorderJoin {
                shared,
                done: done_rx,
                thread: Some(thread),
            },
        ))
    }
}

/// One queued message, written by the writer thread.
fn handle(rec: &mut Recorder, m: Msg) {
    match m {
        Msg::Event(ev) => {
            let _ = rec.write_event(&ev);
        }
        Msg::Result { time_ns, json } => {
            let _ = rec.write_result(time_ns, &json);
        }
        Msg::Metrics { time_ns, json } => {
            let _ = rec.write_metrics(time_ns, &json);
        }
        Msg::Sync(reply) => {
            let _ = rec.tick();
            let _ = reply.send(rec.stats());
        }
        Msg::OpenSnapshot(req) => {
            let path = req.path.clone();
            if let Err(e) = rec.open_snapshot(req) {
                tracing::error!(path = %path.display(), error = %e, "cannot start the snapshot file");
            }
        }
        Msg::CloseSnapshot { id, end_ns } => rec.close_snapshot(id, end_ns),
        Msg::Annotate(a) => {
            let _ = rec.write_annotation(&a);
        }
        Msg::Note { time_ns, text } => {
            let _ = rec.write_note(time_ns, &text);
        }
        Msg::Split(reply) => reply(rec.split().map_err(|e| e.to_string())),
    }
}

impl RecorderHandle {
    /// Queue a sync request (waiting while the queue is full) and wake the writer thread.
    fn request_sync(&self) -> Option<tokio::sync::oneshot::Receiver<RecorderStats>> {
        if self.shared.closed.load(Ordering::Acquire) {
            return None;
        }
        let (reply, rx) = tokio::sync::oneshot::channel();
        self.tx.send(Msg::Sync(reply)).ok()?;
        self.thread.unpark();
        Some(rx)
    }

    /// Wait until the writer thread has written every message queued before this call and
    /// run its timer duty ([`Recorder::tick`]) once, and return its counters; `None` once
    /// the recorder is finishing. Waits while the queue is full. With a
    /// [`crate::clock::ManualClock`]: advance the clock, then `sync`, and the flushes, syncs
    /// and retries the clock made due have happened.
    pub async fn sync(&self) -> Option<RecorderStats> {
        self.request_sync()?.await.ok()
    }

    /// [`RecorderHandle::sync`] for synchronous code (not from inside an async runtime).
    pub fn sync_blocking(&self) -> Option<RecorderStats> {
        self.request_sync()?.blocking_recv().ok()
    }

    /// With `on`, results, metrics, annotations, notes and snapshot requests wait for room in
    /// a full queue as [`RecorderHandle::send_event_blocking`] does, instead of being
    /// dropped: for an as-fast-as-possible replay, where the queue is full most of the time
    /// and the producer can simply slow down (the soak found `/live/metrics` messages dropped
    /// there: 43 over 24 h of data).
    pub fn wait_for_room(&mut self, on: bool) {
        self.wait = on;
    }

    fn offer(&self, m: Msg) {
        if self.shared.closed.load(Ordering::Acquire) {
            self.shared.drops.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.enqueue(m, self.wait);
    }

    /// Queue `m`; a full queue wakes the writer thread (rather than leaving it to its timer),
    /// then `m` waits for room if `wait`, else it is dropped. A drop is counted.
    fn enqueue(&self, m: Msg, wait: bool) {
        let sent = match self.tx.try_send(m) {
            Ok(()) => true,
            Err(TrySendError::Full(m)) => {
                self.thread.unpark();
                wait && self.tx.send(m).is_ok()
            }
            Err(TrySendError::Disconnected(_)) => false,
        };
        if !sent {
            self.shared.drops.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Queue an event for writing; a full queue drops it and counts the drop.
    pub fn send_event(&self, ev: SourceEvent) {
        self.offer(Msg::Event(ev));
    }

    /// Queue an event, waiting while the queue is full (for as-fast-as-possible replay, where
    /// every sample must be recorded and the producer can simply slow down).
    pub fn send_event_blocking(&self, ev: SourceEvent) {
        self.enqueue(Msg::Event(ev), true);
    }

    /// Queue a per-segment result (JSON text) logged at `time_ns`.
    pub fn send_result(&self, time_ns: i64, json: String) {
        self.offer(Msg::Result { time_ns, json });
    }

    /// Queue a running-metrics snapshot (JSON text) logged at `time_ns` (data time).
    pub fn send_metrics(&self, time_ns: i64, json: String) {
        self.offer(Msg::Metrics { time_ns, json });
    }

    /// Queue a snapshot file (see [`super::Recorder::open_snapshot`]); written on the writer
    /// thread.
    pub fn send_snapshot(&self, req: SnapshotRequest) {
        self.offer(Msg::OpenSnapshot(req));
    }

    /// Queue the end of snapshot `id` (see [`super::Recorder::close_snapshot`]).
    pub fn send_snapshot_end(&self, id: u64, end_ns: u64) {
        self.offer(Msg::CloseSnapshot { id, end_ns });
    }

    /// Queue an annotation for `/events`.
    pub fn send_annotation(&self, a: Annotation) {
        self.offer(Msg::Annotate(a));
    }

    /// Queue an operator's note (`/notes`) at `time_ns` (data time).
    pub fn send_note(&self, time_ns: i64, text: String) {
        self.offer(Msg::Note { time_ns, text });
    }

    /// Queue a split (after every event queued before it: samples concatenate exactly) and
    /// wake the writer thread; `reply` is called on it with the closed and the new file. With
    /// the queue full or closed, `reply` gets the error at once.
    pub fn split(&self, reply: SplitReply) {
        if self.shared.closed.load(Ordering::Acquire) {
            reply(Err("the recorder is finishing".into()));
            return;
        }
        match self.tx.try_send(Msg::Split(reply)) {
            Ok(()) => self.thread.unpark(),
            Err(TrySendError::Full(Msg::Split(r))) => {
                r(Err("the recorder's queue is full; try again".into()))
            }
            Err(TrySendError::Disconnected(Msg::Split(r))) => {
                r(Err("the recorder has stopped".into()))
            }
            Err(_) => {}
        }
    }

    /// The file being written and the last free-space reading (as the writer thread last
    /// published them: at most one flush interval old, current right after a split).
    pub fn status(&self) -> RecorderStatus {
        self.shared
            .status
            .lock()
            .map(|s| s.clone())
            .unwrap_or_default()
    }

    /// Events dropped so far because the queue was full (or closed).
    pub fn drops(&self) -> u64 {
        self.shared.drops.load(Ordering::Relaxed)
    }
}

impl RecorderJoin {
    /// Close the queue (later sends are counted as drops), write what was queued, finalise
    /// the open file and return every file written.
    pub async fn finish(self) -> Result<Vec<PathBuf>, RecordError> {
        let (files, _, err) = self.finish_with_stats().await;
        match err {
            Some(e) => Err(e),
            None => Ok(files),
        }
    }

    /// [`RecorderJoin::finish`] that also returns the final counters, and the files even when
    /// finalising the last one failed (the daemon reports the loss and exits non-zero).
    pub async fn finish_with_stats(mut self) -> FinishResult {
        self.shared.closed.store(true, Ordering::Release);
        // It may sleep until its next flush is due: finish now.
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
        let res = match (&mut self.done).await {
            Ok(r) => r,
            Err(_) => (
                Vec::new(),
                RecorderStats::default(),
                Some(RecordError::Task(
                    "writer thread ended without a result".into(),
                )),
            ),
        };
        if let Some(t) = self.thread.take() {
            // The thread has sent its result; joining is immediate.
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
        res
    }
}
