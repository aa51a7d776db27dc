//! springride — suspension test-drive DAQ and streaming durability / ride evaluation.
//!
//! Layout (data flows one way: source → samples → recorder, segmenter → evaluators → reports):
//!
//! * Pure synchronous core, no tokio: [`quarter_car`], [`iso2631`], [`rainflow`],
//!   [`strain_life`], [`fatigue`], [`stats`], [`welch`], [`road`], [`network`], and [`sweep`]
//!   (the chain for all stiffness variants at once, in SIMD [`lanes`]).
//! * Async shell: [`source`] (serial, SocketCAN, replay, synthetic), [`record`] (MCAP),
//!   [`pipeline`], [`segment`], [`report`], [`config`], [`commands`] (the CLI's subcommands).

// Pure core.
pub mod fatigue;
pub mod iso2631;
pub mod lanes;
pub mod network;
pub mod quarter_car;
pub mod rainflow;
pub mod road;
pub mod stats;
pub mod strain_life;
pub mod sweep;
pub mod welch;

// Shell.
pub mod commands;
pub mod config;
pub mod envelope;
pub mod pipeline;
pub mod record;
pub mod report;
pub mod sample;
pub mod segment;
pub mod source;

pub use sample::Sample;
