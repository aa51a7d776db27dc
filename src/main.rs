//! The `springride` command line: parse, set up logging, dispatch to [`springride::commands`].

use clap::{Parser, Subcommand};
use springride::commands;

/// Suspension test-drive DAQ daemon and streaming durability / ride evaluator.
///
/// Reads a lower-control-arm accelerometer (serial DAQ, SocketCAN, replayed file or synthetic
/// road), records it to MCAP, and per road segment evaluates a quarter-car model over a sweep of
/// spring stiffnesses: coil-spring fatigue life (rainflow, Neuber, SWT, Miner) and ride comfort
/// (ISO 2631-1 weighted RMS, VDV, MTVV).
#[derive(Parser, Debug)]
#[command(name = "springride", version, about, long_about = None)]
struct Cli {
    /// Log filter (tracing env-filter syntax), e.g. `info`, `springride=debug`.
    #[arg(long, global = true, env = "SPRINGRIDE_LOG", default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Acquire and record (the daemon); with no config, a synthetic road at real-time pace.
    Run(commands::run::Args),
    /// Evaluate recordings per segment and stiffness variant, as fast as possible.
    Analyze(commands::analyze::Args),
    /// Write a synthetic road recording (MCAP or CSV) as fast as possible.
    Synth(commands::synth::Args),
    /// Show channels, counts, time range, sample rate and gaps of MCAP files (truncated too).
    Inspect(commands::inspect::Args),
    /// Write recordings as ASAM MDF4, an RPC-III rig file, or the CSV `analyze` reads.
    Export(commands::export::Args),
    /// Damage editing: a shorter drive that keeps a share of one spring's damage (rig files).
    Edit(commands::edit::Args),
    /// Rewrite a truncated MCAP file as a valid one.
    Recover(commands::recover::Args),
    /// Check a config file and exit (for systemd ExecStartPre).
    Validate(commands::validate::Args),
    /// Fit the ride–durability neural network to a table of (f_n, life, a_w).
    Train(commands::train::Args),
    /// Predict a_w from natural frequency and fatigue life with a trained network.
    Predict(commands::predict::Args),
    /// Control a running daemon: status, mark/end a segment, note, split, snapshot.
    Ctl(commands::ctl::Args),
}

fn main() -> std::process::ExitCode {
    // `run` handles SIGTERM/SIGINT as a clean stop from this first instant: held (pending)
    // until its handlers are installed; the other commands keep the default action.
    springride::app::daemon::signals::hold();
    let cli = Cli::parse();
    if !matches!(cli.command, Command::Run(_)) {
        springride::app::daemon::signals::release();
        quiet_broken_pipe();
    }
    init_logging(&cli.log);
    let result = match cli.command {
        Command::Run(a) => commands::run::run(a),
        Command::Analyze(a) => commands::analyze::run(a),
        Command::Synth(a) => commands::synth::run(a),
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Edit(a) => commands::edit::run(a),
        Command::Recover(a) => commands::recover::run(a),
        Command::Validate(a) => commands::validate::run(a),
        Command::Train(a) => commands::train::run(a),
        Command::Predict(a) => commands::predict::run(a),
        Command::Ctl(a) => commands::ctl::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", commands::error_report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// A closed stdout (`springride inspect FILE | head -1`) ends a one-shot command quietly, as
/// for any Unix filter: the default SIGPIPE action (Rust ignores it, so `println!` would panic
/// on EPIPE). Not for `run`: the daemon must not die on a peer's broken socket.
fn quiet_broken_pipe() {
    // SAFETY: resetting a signal disposition to its default, before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Logs to journald when started by systemd (`JOURNAL_STREAM` set and the journal socket
/// reachable), otherwise to stderr.
fn init_logging(filter: &str) {
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let journald = std::env::var_os("JOURNAL_STREAM").and_then(|_| tracing_journald::layer().ok());
    let registry = tracing_subscriber::registry().with(filter);
    match journald {
        Some(layer) => registry.with(layer).init(),
        None => registry
            .with(
                tracing_subscriber::fmt::layer()
                    .with_writer(std::io::stderr)
                    // No colour codes when stderr is a file or a pipe.
                    .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())),
            )
            .init(),
    }
}
