//! The bandwidth cap: one token bucket over the bytes every upload sends (per daemon).
//!
//! Tokens accrue at `rate` bytes/s up to one second's worth; a request of `n` bytes takes `n`
//! tokens, going into debt if there are fewer, and waits until the debt is paid
//! (`wait = debt / rate`) before it is sent. So over any window longer than one request the
//! bytes sent are at most `rate · window + rate · 1 s`; a single request (one part) still goes
//! at the link's speed.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A shared token bucket (see the module doc).
#[derive(Debug)]
pub struct TokenBucket {
    rate_bytes_per_s: f64,
    state: Mutex<(f64, Instant)>,
}

impl TokenBucket {
    /// A full bucket (one second's worth) for `rate_bytes_per_s`.
    pub fn new(rate_bytes_per_s: u64) -> Self {
        let rate = rate_bytes_per_s as f64;
        TokenBucket {
            rate_bytes_per_s: rate,
            state: Mutex::new((rate, Instant::now())),
        }
    }

    /// Take `bytes` tokens at `now`; the wait before sending them.
    pub fn take_at(&self, bytes: u64, now: Instant) -> Duration {
        let Ok(mut st) = self.state.lock() else {
            return Duration::ZERO;
        };
        let (tokens, last) = &mut *st;
        let dt = now.saturating_duration_since(*last).as_secs_f64();
        *tokens = (*tokens + dt * self.rate_bytes_per_s).min(self.rate_bytes_per_s);
        *last = now;
        *tokens -= bytes as f64;
        if *tokens >= 0.0 {
            Duration::ZERO
        } else {
            Duration::from_secs_f64(-*tokens / self.rate_bytes_per_s)
        }
    }

    /// Take `bytes` tokens and sleep until they are paid for.
    pub async fn take(&self, bytes: u64) {
        let wait = self.take_at(bytes, Instant::now());
        if !wait.is_zero() {
            tokio::time::sleep(wait).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_average_rate_is_the_cap() {
        let b = TokenBucket::new(1000);
        let t0 = Instant::now();
        // The first second's worth goes at once, then each 500 B waits 0.5 s.
        assert_eq!(b.take_at(1000, t0), Duration::ZERO);
        let w = b.take_at(500, t0);
        assert!((w.as_secs_f64() - 0.5).abs() < 1e-9, "{w:?}");
        let w = b.take_at(500, t0);
        assert!((w.as_secs_f64() - 1.0).abs() < 1e-9, "{w:?}");
        // 1 s later the debt (1000 B) is half paid.
        let w = b.take_at(0, t0 + Duration::from_millis(500));
        assert!((w.as_secs_f64() - 0.5).abs() < 1e-9, "{w:?}");
        // Tokens never exceed one second's worth.
        let w = b.take_at(2000, t0 + Duration::from_secs(100));
        assert!((w.as_secs_f64() - 1.0).abs() < 1e-9, "{w:?}");
    }
}
