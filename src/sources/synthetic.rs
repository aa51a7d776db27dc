//! Synthetic road source: a seeded ISO 8608 road (plus speed bumps, by preset) through a 2-DOF
//! quarter car ([`crate::road::SyntheticRoad`]), yielding lower-arm acceleration as a DAQ would:
//! sequence numbers, DAQ time in µs from the sample index, host wall and monotonic times.
//!
//! It is the default source, so `springride run` records something real on any machine.

use std::time::Duration;

use tokio::sync::mpsc;

use crate::clock::{mono_now_ns, wall_now_ns};
use crate::config::SyntheticConfig;
use crate::event::Sample;
use crate::event::{Diagnostic, DiagnosticKind, SourceEvent};
use crate::road::{RoadError, RoadParams, SyntheticRoad};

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
/// in batches of 10 ms. Returns when the receiver is gone.
pub async fn run(cfg: SyntheticConfig, tx: mpsc::Sender<SourceEvent>) -> Result<(), RoadError> {
    let mut gen = SyntheticSamples::new(&cfg)?;
    let connected = SourceEvent::Diagnostic(Diagnostic {
        mono_time_ns: mono_now_ns(),
        kind: DiagnosticKind::Connected,
        detail: format!("synthetic {:?} road, seed {}", cfg.road, cfg.seed),
    });
    if tx.send(connected).await.is_err() {
        return Ok(());
    }
    let batch = ((cfg.sample_rate_hz * 0.01).round() as usize).max(1);
    let batch_period =
        Duration::from_secs_f64(batch as f64 / cfg.sample_rate_hz / cfg.speed.max(1e-9));
    let mut tick = tokio::time::interval(batch_period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    loop {
        if cfg.speed > 0.0 {
            tick.tick().await;
        }
        for _ in 0..batch {
            let mut s = gen.next_sample();
            s.host_time_ns = wall_now_ns();
            s.mono_time_ns = mono_now_ns();
            if tx.send(SourceEvent::Sample(s)).await.is_err() {
                return Ok(());
            }
        }
    }
}
