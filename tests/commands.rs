//! The `springride` binary end to end: synth → analyze → report, `run` on a replay, train and
//! predict, `--help`, `analyze --jobs`, damaged input, and the HTML report in a headless browser.
//!
//! One test binary, one module per area in tests/commands/ (`cargo test --test commands <area>::`).

mod common;

mod analyze_jobs;
mod cli;
mod cli_train;
mod damaged_input;
mod help;
mod report_browser;
