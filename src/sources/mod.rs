//! Sources: everything that yields [`SourceEvent`](crate::event::SourceEvent)s — live DAQs
//! (serial, SocketCAN), replayed files (MCAP, CSV, candump) and the synthetic road.
//!
//! Layer rule: a source imports [`crate::event`], [`crate::clock`], [`crate::codec`] and
//! [`crate::recording`] (to replay MCAP), never [`crate::config`], [`crate::evaluate`] or the
//! commands. Each source owns its config type.
//!
//! Live sources are async tasks that send events into a bounded channel; replay readers are
//! plain synchronous iterators (so `analyze` runs at full speed without tokio), wrapped by an
//! async pacer for `run`.

pub mod can;
pub mod candump;
pub mod csv;
pub mod replay;
pub mod serial;
pub mod synthetic;
