//! A periodic wake-up on a Linux `timerfd` (`CLOCK_MONOTONIC`) registered with tokio's
//! reactor: one epoll event per period and nothing else.
//!
//! Why not `tokio::time::interval`: tokio's timer wheel keeps a deadline that lies beyond the
//! current 64 ms window of its finest level in the next level up, and wakes the runtime at
//! that window's boundary to move it down, then again at the deadline. A 50 ms period
//! crosses a 64 ms boundary on ~78 % of its ticks, so the synthetic source woke the daemon
//! ~36 times a second instead of 20 (`strace`, 2026-12-24). A timerfd has no wheel entry.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::time::Duration;

use tokio::io::unix::AsyncFd;
use tokio::io::Interest;

/// A periodic timer: [`Ticker::tick`] resolves once per elapsed period (missed periods are
/// collapsed into one tick, as `MissedTickBehavior::Delay` would).
pub struct Ticker {
    fd: AsyncFd<OwnedFd>,
}

impl Ticker {
    /// A timer whose first tick is `period` from now, then every `period`.
    pub fn new(period: Duration) -> std::io::Result<Ticker> {
        let t = Ticker::unarmed()?;
        t.arm(period, period)?;
        Ok(t)
    }

    /// A timer that does not tick until [`Ticker::arm`]ed.
    pub fn unarmed() -> std::io::Result<Ticker> {
        // SAFETY: a plain syscall; the descriptor it returns is owned by the `OwnedFd`.
        let fd = unsafe {
            let raw = libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            );
            if raw < 0 {
                return Err(std::io::Error::last_os_error());
            }
            OwnedFd::from_raw_fd(raw)
        };
        // SAFETY: the `OwnedFd` is the timer's only owner and moves into the `AsyncFd`, so
        // the descriptor stays open and the same for the registration's lifetime.
        let fd = unsafe { AsyncFd::register_with_interest(fd, Interest::READABLE) }?;
        Ok(Ticker { fd })
    }

    /// (Re)arms the timer: its next tick is `first` from now (not zero), then every
    /// `period` (`Duration::ZERO`: once). One `timerfd_settime`, no wake-up; expirations not
    /// yet ticked are forgotten.
    pub fn arm(&self, first: Duration, period: Duration) -> std::io::Result<()> {
        let ts = |d: Duration| libc::timespec {
            tv_sec: d.as_secs() as libc::time_t,
            tv_nsec: d.subsec_nanos() as libc::c_long,
        };
        let spec = libc::itimerspec {
            it_interval: ts(period),
            it_value: ts(first.max(Duration::from_nanos(1))),
        };
        // SAFETY: `fd` is a timerfd; `spec` outlives the call.
        if unsafe {
            libc::timerfd_settime(
                self.fd.get_ref().as_raw_fd(),
                0,
                &spec,
                std::ptr::null_mut(),
            )
        } < 0
        {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }

    /// Wait for the next expiry; returns the periods elapsed since the last tick (≥ 1).
    pub async fn tick(&mut self) -> std::io::Result<u64> {
        loop {
            let mut guard = self.fd.readable().await?;
            match guard.try_io(|fd| read_expirations(fd.get_ref().as_raw_fd())) {
                Ok(r) => {
                    // The read took every expiration: the next one is a new edge, so the
                    // next tick waits for it instead of first reading `EAGAIN`.
                    guard.clear_ready();
                    return r;
                }
                Err(_would_block) => continue,
            }
        }
    }
}

/// Read a timerfd's expiration count (8 bytes, native endian).
fn read_expirations(fd: RawFd) -> std::io::Result<u64> {
    let mut n = [0u8; 8];
    // SAFETY: reads at most 8 bytes into `n`.
    let r = unsafe { libc::read(fd, n.as_mut_ptr().cast(), n.len()) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(u64::from_ne_bytes(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn ticks_at_its_period() {
        let mut t = Ticker::new(Duration::from_millis(20)).unwrap();
        let t0 = std::time::Instant::now();
        let mut n = 0;
        for _ in 0..5 {
            n += t.tick().await.unwrap();
        }
        let dt = t0.elapsed();
        assert!(n >= 5, "{n} periods");
        // 5 periods of 20 ms: at least 100 ms, and the periods counted cover the time.
        assert!(dt >= Duration::from_millis(99), "{dt:?}");
        assert!(
            n as u128 * 20 >= dt.as_millis().saturating_sub(20),
            "{n} periods in {dt:?}"
        );
    }

    #[tokio::test]
    async fn one_shot_rearmed_ticks_once_after_the_last_arm() {
        let mut t = Ticker::unarmed().unwrap();
        let t0 = std::time::Instant::now();
        t.arm(Duration::from_millis(30), Duration::ZERO).unwrap();
        tokio::time::sleep(Duration::from_millis(15)).await;
        // Re-armed before it expired: it ticks 30 ms after this, not after the first arm.
        t.arm(Duration::from_millis(30), Duration::ZERO).unwrap();
        assert_eq!(t.tick().await.unwrap(), 1);
        assert!(
            t0.elapsed() >= Duration::from_millis(44),
            "{:?}",
            t0.elapsed()
        );
        let again = tokio::time::timeout(Duration::from_millis(60), t.tick()).await;
        assert!(again.is_err(), "a one-shot timer ticks once");
    }
}
