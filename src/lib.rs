//! springride — suspension test-drive DAQ and streaming durability / ride evaluation.
//!
//! Layout (data flows one way: source → samples → recorder, segmenter → evaluators → reports):
//!
//! * Pure synchronous core, no tokio: [`quarter_car`], [`iso2631`], [`rainflow`],
//!   [`strain_life`], [`fatigue`], [`stats`], [`welch`], [`road`], [`network`], and [`sweep`]
//!   (the chain for all stiffness variants at once, in SIMD [`lanes`]).
//! * Async shell: [`source`] (serial, SocketCAN, replay, synthetic), [`record`] (MCAP),
//!   [`pipeline`], [`segment`], [`report`], [`config`], [`commands`] (the CLI's subcommands).

// Pure core: the `springride-core` crate, re-exported under its old paths.
pub use springride_core::{
    envelope, fatigue, iso2631, lanes, named, network, quarter_car, rainflow, road, stats,
    strain_life, sweep, welch, Named,
};

// Shell.
pub mod commands;
pub mod config;
pub mod pipeline;
pub mod record;
pub mod report;
pub mod sample;
pub mod segment;
pub mod source;

pub use sample::Sample;

/// The springride version (the CLI's `--version`, the Python package's `__version__`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
