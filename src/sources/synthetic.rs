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

/// Run the synthetic source into `tx` at `cfg.speed` × real time (0 = as fast as possible),
/// in batches of 10 ms, host times from `ctx.clock`. Returns when the receiver is gone or a
/// shutdown is requested.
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
    let batch = ((cfg.sample_rate_hz * 0.01).round() as usize).max(1);
    let batch_period =
        Duration::from_secs_f64(batch as f64 / cfg.sample_rate_hz / cfg.speed.max(1e-9));
    let mut tick = tokio::time::interval(batch_period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    loop {
        if cfg.speed > 0.0 {
            tokio::select! {
                _ = tick.tick() => {}
                _ = ctx.stopped() => return Ok(()),
            }
        }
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
