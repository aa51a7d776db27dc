//! `springride run`: the daemon ([`crate::app::daemon`]). With no config it runs the embedded
//! default: the synthetic residential road at real-time pace, recorded into `./recordings`.
//! This module only turns the arguments into a [`crate::config::Config`] and [`DaemonOptions`].
//!
//! With `--live ADDR` (or `[live] bind`), a Foxglove WebSocket server ([`crate::live`]) shows
//! the drive as it is recorded; it stops with the daemon. Running per-variant metrics go to
//! `/live/metrics` in the recording (and live) every `[live] metrics_interval_s` of data time.

use std::path::PathBuf;

use anyhow::Context;

use super::shared::{load_config, AnalysisFlags};
use crate::app::daemon::{Daemon, DaemonOptions};

/// Arguments of `springride run`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride run
  springride run --config /etc/springride/serial.toml
  springride run --config config/replay.toml --duration 60 --output-dir /tmp/rec
  springride run --live 127.0.0.1:8765

With no config: the synthetic residential road at real-time pace, recorded into ./recordings,
analysed in 60 s segments. With --live, watch it in Foxglove: ws://127.0.0.1:8765.")]
pub struct Args {
    /// Config file (TOML; see config/*.toml). Without it: the embedded synthetic default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Recording directory (overrides `recorder.output_dir`).
    #[arg(long, value_name = "DIR")]
    pub output_dir: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT or the source ends).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Serve a Foxglove live view on IP:PORT (overrides `[live] bind`; port 0 = any free port).
    #[arg(long, value_name = "IP:PORT")]
    pub live: Option<String>,
    #[command(flatten)]
    pub flags: AnalysisFlags,
}

/// Run `springride run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = load_config(args.config.as_deref(), &args.flags)?;
    if let Some(dir) = &args.output_dir {
        cfg.recorder.output_dir = dir.clone();
    }
    if let Some(addr) = &args.live {
        cfg.live.bind = Some(addr.clone());
        cfg.live.validate().context("--live")?;
    }
    // One name for the vehicle: `[vehicle] name` names the recording files.
    cfg.recorder.vehicle = cfg.vehicle.name.clone();
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be > 0 s, got {d}"
        );
    }
    let config_text = match &args.config {
        Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
        None => String::from("# embedded default (no --config)\n"),
    };
    let opts = DaemonOptions {
        config_text,
        duration_s: args.duration,
        force_sample_rate: args.flags.force_sample_rate,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(Daemon::run(cfg, opts)).map(|_| ())
}
