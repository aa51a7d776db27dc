//! The CLI's subcommands, one module each; `main.rs` only parses and dispatches.

pub mod analyze;
pub mod choice;
pub mod inspect;
pub mod predict;
pub mod recover;
pub mod run;
pub mod shared;
pub mod synth;
pub mod train;
pub mod validate;
