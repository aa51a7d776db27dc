//! The `springride` binary end to end: synth → analyze → report, `run` on a replay, train and
//! predict, `--help` and the README's command table, `analyze --jobs`, damaged input, and the HTML report in a headless browser.
//!
//! One test binary; each area is a module in tests/commands/
//! (`cargo test --test commands <area>::`), named by `#[path]`: a tests/commands/main.rs root would make proptest look for the areas'
//! regressions in tests/proptest-regressions/, not next to each area's file.

mod common;

#[path = "commands/analyze_jobs.rs"]
mod analyze_jobs;
#[path = "commands/cli.rs"]
mod cli;
#[path = "commands/cli_train.rs"]
mod cli_train;
#[path = "commands/ctl.rs"]
mod ctl;
#[path = "commands/damaged_input.rs"]
mod damaged_input;
#[path = "commands/edit.rs"]
mod edit;
#[path = "commands/help.rs"]
mod help;
#[path = "commands/readme.rs"]
mod readme;
#[path = "commands/report_browser.rs"]
mod report_browser;
#[path = "commands/run_faults.rs"]
mod run_faults;
#[path = "commands/spectra.rs"]
mod spectra;
#[path = "commands/upload.rs"]
mod upload;
