//! `springride validate`: parse and check a config file, then exit (for `ExecStartPre=`).

use std::path::PathBuf;

use anyhow::Context;

use crate::config::Config;

/// Arguments of `springride validate`.
#[derive(clap::Args, Debug)]
#[command(
    after_long_help = "Exit status 0 when the file is valid; otherwise the error names the field.

Examples (one command per line):
  springride validate --config config/serial.toml
  ExecStartPre=/usr/bin/springride validate --config /etc/springride/springride.toml"
)]
pub struct Args {
    /// The config file to check.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
}

/// Run `springride validate`: the config parses and validates, and everything `run` checks at
/// start-up holds (the files it names exist and parse; see [`crate::app::daemon::startup`]).
/// A missing serial device is a warning (it may be plugged in later).
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(&args.config)?;
    let (_, warnings) = crate::app::daemon::startup(&cfg, false)
        .with_context(|| format!("{}: `run` would stop at start-up", args.config.display()))?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", args.config.display());
    }
    println!(
        "{}: valid ({:?} source, {} variants ({} springs × {} dampers), recording into {})",
        args.config.display(),
        cfg.source.kind(),
        cfg.analysis.variants().len(),
        cfg.analysis.stiffness_n_per_mm.len(),
        cfg.analysis.damping_ns_per_m.len(),
        cfg.recorder.output_dir.display()
    );
    Ok(())
}
