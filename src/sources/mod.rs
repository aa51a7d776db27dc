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

pub mod can;
pub mod candump;
pub mod csv;
pub mod replay;
pub mod serial;
pub mod synthetic;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use tokio::sync::{mpsc, Notify};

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

/// What a running source is handed: where its events go, when to stop, and the clock it stamps
/// host times with.
#[derive(Debug, Clone)]
pub struct SourceContext {
    pub tx: mpsc::Sender<SourceEvent>,
    pub shutdown: Shutdown,
    pub clock: SharedClock,
}

impl SourceContext {
    pub fn new(tx: mpsc::Sender<SourceEvent>, shutdown: Shutdown, clock: SharedClock) -> Self {
        SourceContext {
            tx,
            shutdown,
            clock,
        }
    }

    /// A context on the system clock with its own (never requested) shutdown.
    pub fn system(tx: mpsc::Sender<SourceEvent>) -> Self {
        Self::new(tx, Shutdown::new(), SystemClock::shared())
    }

    /// Sends one event, waiting for room; `Err(Stopped)` once the source should end.
    pub async fn send(&self, ev: SourceEvent) -> Result<(), Stopped> {
        if self.shutdown.is_requested() {
            return Err(Stopped);
        }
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
