//! The application layer: what a command does, without the command line. An analysis run
//! ([`analysis`]: inputs, scheduling, the report's second pass, sinks) and the daemon
//! ([`daemon`]: built from the config, started, run until shutdown, stopped). `commands` are
//! thin adapters from arguments to these types; the Python binding uses them directly.
//!
//! Layer rule: `app` imports every layer below it (config, sources, evaluate, recording, live,
//! …), never `commands`.

pub mod analysis;
pub mod daemon;
pub mod settings;
