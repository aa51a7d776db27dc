//! Sources: everything that yields [`crate::event::SourceEvent`]s — live DAQs
//! (serial, SocketCAN), replayed files (MCAP, CSV, candump) and the synthetic road.
//!
//! Layer rule: a source imports [`crate::event`], [`crate::clock`], [`crate::codec`] and
//! [`crate::recording`] (to replay MCAP), never [`crate::config`], [`crate::evaluate`] or the
//! commands. Each source owns its config type.
//!
//! Live sources are async tasks that send events into a bounded channel; replay readers are
//! plain synchronous iterators (so `analyze` runs at full speed without tokio), wrapped by an
//! async pacer for `run`.
//!
//! Every source's config type implements [`Source`]: `build(ctx)` returns the running task (as
//! Vector's `SourceConfig::build(cx)`). The daemon runs several at once on one clock; each
//! event arrives [`Tagged`] with the [`SourceId`] its context carries.

pub mod can;
pub mod candump;
pub mod csv;
pub mod gps;
pub mod replay;
pub mod serial;
pub mod speed;
pub mod synthetic;
pub mod ticker;
pub mod track;

use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use tokio::sync::{mpsc, watch, Notify};

use crate::clock::{SharedClock, SystemClock};
use crate::event::SourceEvent;

/// A shutdown request shared by the daemon and its source (clones share it).
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<ShutdownState>);

#[derive(Debug, Default)]
struct ShutdownState {
    requested: AtomicBool,
    notify: Notify,
}

impl Shutdown {
    /// A shutdown that has not been requested yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask every holder to stop (idempotent).
    pub fn request(&self) {
        self.0.requested.store(true, Ordering::SeqCst);
        self.0.notify.notify_waiters();
    }

    /// Has a shutdown been requested?
    pub fn is_requested(&self) -> bool {
        self.0.requested.load(Ordering::SeqCst)
    }

    /// Resolves once a shutdown is requested.
    pub async fn requested(&self) {
        loop {
            let notified = self.0.notify.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.is_requested() {
                return;
            }
            notified.await;
        }
    }
}

/// The source stopped being wanted: the receiver is gone or a shutdown was requested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped;

/// A pace factor (`speed`) is ≥ 0: 1 = as recorded / real time, 0 = as fast as possible.
pub(crate) fn check_speed(field: &str, speed: f64) -> Result<(), crate::field_error::FieldError> {
    if speed.is_finite() && speed >= 0.0 {
        Ok(())
    } else {
        Err(crate::field_error::FieldError::new(
            field,
            format!("must be ≥ 0 (0 = as fast as possible), got {speed}"),
        ))
    }
}

/// Which of the daemon's sources an event came from: its index in the daemon's source list
/// (0 is the accelerometer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct SourceId(pub u16);

/// An event and the source it came from (what the daemon's queue carries).
#[derive(Debug, Clone, PartialEq)]
pub struct Tagged {
    pub source: SourceId,
    pub event: SourceEvent,
}

/// The error a source ends with (its own typed error, boxed; the source is kept).
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A running source: sends events until its input ends (`Ok`), it fails, or it is stopped
/// (the receiver is gone or a shutdown is requested: `Ok`).
pub type SourceTask = Pin<Box<dyn Future<Output = Result<(), SourceError>> + Send + 'static>>;

/// A configured source. Each source's config type implements it in its own module; the daemon
/// builds every configured source with a [`SourceContext`] of its own (one clock, one queue,
/// one shutdown) and runs the tasks concurrently.
pub trait Source {
    /// The source's kind for logs and metadata: `serial`, `can`, `replay`, `synthetic`.
    fn kind(&self) -> &'static str;
    /// The sample rate the source is configured for, Hz (`None`: measured, as for a replay).
    fn sample_rate_hz(&self) -> Option<f64> {
        None
    }
    /// True when the source runs as fast as it can (a replay or synthesis at speed 0): the
    /// daemon then waits for the recorder instead of dropping events.
    fn lossless(&self) -> bool {
        false
    }
    /// What to check before starting, beyond the config's own validation (a file opens, a
    /// device exists): `Err` stops the daemon at start-up, the `Ok` strings are warnings.
    fn preflight(&self) -> Result<Vec<String>, SourceError> {
        Ok(Vec::new())
    }
    /// The running task.
    fn build(&self, ctx: SourceContext) -> SourceTask;
}

/// "The daemon loop just handled a burst of the accelerometer's samples" (clones share it). A
/// source that can read its input late without losing the reception time (gpsd's socket,
/// stamped by the kernel on arrival: [`gps`]) reads it then, in a wake-up the daemon has
/// anyway, instead of waking the daemon for each of its reports.
#[derive(Debug, Clone)]
pub struct Bursts(Arc<watch::Sender<()>>);

impl Default for Bursts {
    fn default() -> Self {
        Bursts(Arc::new(watch::channel(()).0))
    }
}

impl Bursts {
    /// A burst was handled: wakes every subscriber (a queue push each, no syscall on the
    /// daemon's own thread).
    pub fn notify(&self) {
        self.0.send_replace(());
    }

    /// A receiver whose `changed()` resolves at the next [`Bursts::notify`].
    pub fn subscribe(&self) -> watch::Receiver<()> {
        self.0.subscribe()
    }
}

/// What a running source is handed: where its events go (tagged with its id), when to stop,
/// the clock it stamps host times with, and the daemon's bursts.
#[derive(Debug, Clone)]
pub struct SourceContext {
    pub tx: mpsc::Sender<Tagged>,
    pub id: SourceId,
    pub shutdown: Shutdown,
    pub clock: SharedClock,
    pub bursts: Bursts,
}

impl SourceContext {
    pub fn new(tx: mpsc::Sender<Tagged>, shutdown: Shutdown, clock: SharedClock) -> Self {
        SourceContext {
            tx,
            id: SourceId::default(),
            shutdown,
            clock,
            bursts: Bursts::default(),
        }
    }

    /// The same queue, shutdown and clock for the source `id`.
    pub fn for_source(&self, id: SourceId) -> Self {
        SourceContext { id, ..self.clone() }
    }

    /// A context on the system clock with its own (never requested) shutdown.
    pub fn system(tx: mpsc::Sender<Tagged>) -> Self {
        Self::new(tx, Shutdown::new(), SystemClock::shared())
    }

    /// Sends one event, waiting for room; `Err(Stopped)` once the source should end.
    pub async fn send(&self, ev: SourceEvent) -> Result<(), Stopped> {
        if self.shutdown.is_requested() {
            return Err(Stopped);
        }
        let ev = Tagged {
            source: self.id,
            event: ev,
        };
        // Room in the queue (the usual case): no waiting futures per sample.
        let ev = match self.tx.try_send(ev) {
            Ok(()) => return Ok(()),
            Err(mpsc::error::TrySendError::Closed(_)) => return Err(Stopped),
            Err(mpsc::error::TrySendError::Full(ev)) => ev,
        };
        tokio::select! {
            biased;
            _ = self.shutdown.requested() => Err(Stopped),
            r = self.tx.send(ev) => r.map_err(|_| Stopped),
        }
    }

    /// Resolves once the source should end (receiver gone or shutdown requested).
    pub async fn stopped(&self) {
        tokio::select! {
            _ = self.tx.closed() => {}
            _ = self.shutdown.requested() => {}
        }
    }

    /// Host monotonic time now, ns.
    pub fn mono_ns(&self) -> u64 {
        self.clock.mono_ns()
    }

    /// Host wall-clock time now, ns since the UNIX epoch.
    pub fn wall_ns(&self) -> i64 {
        self.clock.wall_ns()
    }
}
