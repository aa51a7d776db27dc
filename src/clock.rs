//! Host time for sources and the recorder: a [`Clock`] they are handed, never a free function
//! they call, so tests and replays can drive time ([`ManualClock`]).
//!
//! Bottom layer: imports nothing else of the crate.

use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::Arc;

/// The two host clocks every event is stamped with.
pub trait Clock: Send + Sync + std::fmt::Debug {
    /// Monotonic time, ns since an arbitrary origin (never goes backwards).
    fn mono_ns(&self) -> u64;
    /// Wall-clock time, ns since the UNIX epoch.
    fn wall_ns(&self) -> i64;
}

/// A shared clock handle, as sources and the recorder hold it.
pub type SharedClock = Arc<dyn Clock>;

/// The host's clocks: `CLOCK_MONOTONIC` and the system wall clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl SystemClock {
    /// A [`SharedClock`] reading the system clocks.
    pub fn shared() -> SharedClock {
        Arc::new(SystemClock)
    }
}

impl Clock for SystemClock {
    fn mono_ns(&self) -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes into the timespec we own.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    fn wall_ns(&self) -> i64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i64)
            .unwrap_or(0)
    }
}

/// A clock that only moves when told to (tests, deterministic replays). Clones share the time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    mono_ns: Arc<AtomicU64>,
    wall_ns: Arc<AtomicI64>,
}

impl ManualClock {
    /// A clock reading `mono_ns` and `wall_ns` until set or advanced.
    pub fn new(mono_ns: u64, wall_ns: i64) -> Self {
        ManualClock {
            mono_ns: Arc::new(AtomicU64::new(mono_ns)),
            wall_ns: Arc::new(AtomicI64::new(wall_ns)),
        }
    }

    /// Moves both clocks forward by `ns`.
    pub fn advance_ns(&self, ns: u64) {
        self.mono_ns.fetch_add(ns, Ordering::SeqCst);
        self.wall_ns.fetch_add(ns as i64, Ordering::SeqCst);
    }

    /// Sets both clocks.
    pub fn set(&self, mono_ns: u64, wall_ns: i64) {
        self.mono_ns.store(mono_ns, Ordering::SeqCst);
        self.wall_ns.store(wall_ns, Ordering::SeqCst);
    }

    /// This clock as a [`SharedClock`] (sharing the time with `self`).
    pub fn shared(&self) -> SharedClock {
        Arc::new(self.clone())
    }
}

impl Clock for ManualClock {
    fn mono_ns(&self) -> u64 {
        self.mono_ns.load(Ordering::SeqCst)
    }

    fn wall_ns(&self) -> i64 {
        self.wall_ns.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_when_told() {
        let c = ManualClock::new(5, 1_000);
        let shared = c.shared();
        assert_eq!((shared.mono_ns(), shared.wall_ns()), (5, 1_000));
        c.advance_ns(10);
        assert_eq!((shared.mono_ns(), shared.wall_ns()), (15, 1_010));
    }

    #[test]
    fn system_monotonic_clock_does_not_go_backwards() {
        let c = SystemClock;
        let a = c.mono_ns();
        let b = c.mono_ns();
        assert!(b >= a);
        assert!(c.wall_ns() > 1_600_000_000_000_000_000, "after 2020");
    }
}
