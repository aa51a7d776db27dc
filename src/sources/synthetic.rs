//! Synthetic road source: a seeded ISO 8608 road (plus speed bumps, by preset) through a 2-DOF
//! quarter car ([`crate::road::SyntheticRoad`]), yielding lower-arm acceleration as a DAQ would:
//! sequence numbers, DAQ time in µs from the sample index, host wall and monotonic times.
//!
//! It is the default source, so `springride run` records something real on any machine.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::SourceContext;
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, SourceEvent};
use crate::road::{RoadError, RoadParams, RoadPreset, SyntheticRoad};

/// `[source.synthetic]`: the seeded synthetic road (ISO 8608 profile through a 2-DOF quarter car).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticConfig {
    pub road: RoadPreset,
    pub seed: u64,
    pub sample_rate_hz: f64,
    /// Pace relative to real time (1 = real time; 0 = as fast as possible).
    pub speed: f64,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            road: RoadPreset::Residential,
            seed: 1,
            sample_rate_hz: 1000.0,
            speed: 1.0,
        }
    }
}

/// A synchronous generator of [`Sample`]s (used by `synth` and by the async source).
pub struct SyntheticSamples {
    road: SyntheticRoad,
    seq: u64,
    period_us: f64,
}

impl SyntheticSamples {
    /// A generator for `cfg.road` at `cfg.sample_rate_hz`, seeded by `cfg.seed`.
    pub fn new(cfg: &SyntheticConfig) -> Result<Self, RoadError> {
        let params = RoadParams::preset(cfg.road);
        Ok(SyntheticSamples {
            road: SyntheticRoad::new(&params, cfg.sample_rate_hz, cfg.seed)?,
            seq: 0,
            period_us: 1e6 / cfg.sample_rate_hz,
        })
    }

    /// The next sample (host times left at zero; the async source stamps them).
    pub fn next_sample(&mut self) -> Sample {
        let az = self.road.next_accel_mps2();
        let s = Sample::vertical(
            self.seq,
            Some((self.seq as f64 * self.period_us).round() as u64),
            az,
        );
        self.seq += 1;
        s
    }
}

/// Samples generated per wake-up of the paced source: 50 ms of data, as a USB/serial DAQ
/// delivers bursts; one timer wake-up per burst instead of one per sample keeps the daemon's
/// CPU low.
pub const BURST_S: f64 = 0.05;

/// Run the synthetic source into `tx` at `cfg.speed` × real time (0 = as fast as possible).
/// Paced, it wakes every [`BURST_S`] / `speed` and sends the samples due by then (a late
/// wake-up catches up, none is skipped). Host times are stamped at reception, as the serial
/// source does: one wall and monotonic clock reading per burst for all its samples (the DAQ
/// time, from the sample index, is each sample's own). As fast as possible: batches of 10 ms of
/// data, stamped when sent. Returns when the receiver is gone or a shutdown is requested.
pub async fn run(cfg: SyntheticConfig, ctx: SourceContext) -> Result<(), RoadError> {
    let mut gen = SyntheticSamples::new(&cfg)?;
    let connected = SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns: ctx.mono_ns(),
        kind: DiagnosticKind::Connected,
        detail: format!("synthetic {:?} road, seed {}", cfg.road, cfg.seed),
    });
    if ctx.send(connected).await.is_err() {
        return Ok(());
    }
    if cfg.speed <= 0.0 {
        let batch = ((cfg.sample_rate_hz * 0.01).round() as usize).max(1);
        loop {
            for _ in 0..batch {
                let mut s = gen.next_sample();
                s.host_time_ns = ctx.wall_ns();
                s.mono_time_ns = ctx.mono_ns();
                if ctx.send(SourceEvent::Sample(s)).await.is_err() {
                    return Ok(());
                }
            }
        }
    }
    // Host-time spacing of the samples, ns.
    let step_ns = 1e9 / (cfg.sample_rate_hz * cfg.speed);
    let period = Duration::from_secs_f64(BURST_S / cfg.speed);
    let mut tick = Pacer::new(period);
    let mono0 = ctx.mono_ns();
    let mut sent: u64 = 0;
    // Made once: a fresh pair of shutdown listeners per burst costs more than needed.
    let stopped = ctx.stopped();
    tokio::pin!(stopped);
    // The first burst (the first sample) goes at once, then one burst per tick.
    loop {
        let (host, mono) = (ctx.wall_ns(), ctx.mono_ns());
        let due = (mono.saturating_sub(mono0) as f64 / step_ns).floor() as u64 + 1;
        while sent < due {
            let mut s = gen.next_sample();
            s.host_time_ns = host;
            s.mono_time_ns = mono;
            sent += 1;
            if ctx.send(SourceEvent::Sample(s)).await.is_err() {
                return Ok(());
            }
        }
        tokio::select! {
            _ = tick.tick() => {}
            _ = &mut stopped => return Ok(()),
        }
    }
}

/// The paced source's wake-up: a timerfd ([`super::ticker::Ticker`]: one epoll event per
/// burst); tokio's interval where a timerfd cannot be made.
enum Pacer {
    Timerfd(super::ticker::Ticker),
    Tokio(tokio::time::Interval),
}

impl Pacer {
    fn new(period: Duration) -> Pacer {
        match super::ticker::Ticker::new(period) {
            Ok(t) => Pacer::Timerfd(t),
            Err(e) => {
                tracing::debug!("synthetic source: no timerfd ({e}); tokio's interval paces it");
                let mut i = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
                i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                Pacer::Tokio(i)
            }
        }
    }

    async fn tick(&mut self) {
        match self {
            Pacer::Timerfd(t) => {
                if t.tick().await.is_err() {
                    // A failed read (none is expected): do not spin.
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
            Pacer::Tokio(i) => {
                i.tick().await;
            }
        }
    }
}

impl SyntheticConfig {
    /// Checks every field; errors name it as `source.synthetic.<field>`.
    pub fn validate(&self) -> Result<(), crate::field_error::FieldError> {
        use crate::field_error::FieldError;
        if !(100.0..=10_000.0).contains(&self.sample_rate_hz) {
            return Err(FieldError::new(
                "source.synthetic.sample_rate_hz",
                format!("must be 100–10000 Hz, got {}", self.sample_rate_hz),
            ));
        }
        super::check_speed("source.synthetic.speed", self.speed)
    }
}

/// `[source.synthetic]` as a daemon source: [`run`] on its own task.
impl super::Source for SyntheticConfig {
    fn kind(&self) -> &'static str {
        "synthetic"
    }

    fn sample_rate_hz(&self) -> Option<f64> {
        Some(self.sample_rate_hz)
    }

    fn lossless(&self) -> bool {
        self.speed == 0.0
    }

    fn build(&self, ctx: SourceContext) -> super::SourceTask {
        let cfg = self.clone();
        Box::pin(async move { run(cfg, ctx).await.map_err(Into::into) })
    }
}
