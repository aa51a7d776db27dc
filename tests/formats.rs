//! Bytes in and out: the CAN, candump, CSV and serial codecs and sources (a pty), the MCAP
//! recorder and its readers (crashes, damage, the Python and TypeScript readers), and the MDF4/CSV
//! export, against references written here or the formats' own readers.
//!
//! One test binary, one module per area in tests/formats/ (`cargo test --test formats <area>::`).

mod common;

mod can_cantools;
mod can_decode;
mod candump_parse;
mod csv_fast_parse;
mod csv_replay;
mod export;
mod record_core;
mod record_crash;
mod record_damage;
mod serial_config;
mod serial_protocol;
mod serial_pty;
