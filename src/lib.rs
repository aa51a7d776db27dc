//! springride — suspension test-drive DAQ and streaming durability / ride evaluation.
//!
//! Layers (see `ARCHITECTURE.md`); a module imports only modules of a lower layer:
//!
//! 0. [`proto`] (the recording schema's generated code), [`event`] (samples, markers,
//!    diagnostics, gap detection), [`clock`] (host time), [`field_error`] (a config error
//!    naming its field), and the pure core
//!    (`springride-core`: [`quarter_car`], [`iso2631`], [`rainflow`], [`strain_life`],
//!    [`fatigue`], [`stats`], [`welch`], [`road`], [`network`], [`sweep`], [`geo`], [`route`], …).
//! 1. [`codec`] (sans-IO decoders) and [`recording`] (MCAP writer, reader, inspect, recover).
//! 2. [`sources`] (serial, SocketCAN, replay, synthetic), [`evaluate`] (segmenter,
//!    evaluator, reports) and [`live`] (the Foxglove live view).
//! 3. [`config`] (the TOML file, embedding each layer's own config type).
//! 4. [`app`] (an analysis run and the daemon: what the commands and the Python binding use).
//! 5. [`commands`] (the CLI's subcommands: thin adapters from arguments to [`app`]).

// Pure core: the `springride-core` crate, re-exported under its old paths.
pub use springride_core::{
    damage_edit, envelope, fatigue, geo, iso2631, lanes, named, qa, quarter_car, rainflow, road,
    route, spectra, stats, strain_life, sweep, welch, Named,
};

/// The core's [`springride_core::network`], and [`read_table`](network::read_table), which
/// opens a training table file (the core only parses; the file is the shell's,
/// [`model_file::read_table`]).
pub mod network {
    pub use crate::model_file::read_table;
    pub use springride_core::network::*;
}

// Layer 0.
pub mod clock;
pub mod event;
pub mod field_error;
pub mod proto;
// Layer 1.
pub mod codec;
pub mod export;
pub mod model_file;
pub mod recording;
// Layer 2.
pub mod evaluate;
pub mod live;
pub mod sources;
pub mod upload;
// Layer 3.
pub mod config;
// Layer 4.
pub mod app;
// Layer 5.
pub mod commands;

pub use event::Sample;

/// The springride version (the CLI's `--version`, the Python package's `__version__`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
