//! `springride inspect`: channels, time range, samples, rate, gaps and completeness of
//! recordings (truncated ones too).

use std::path::PathBuf;

use crate::recording::{inspect_file, FileReport};

/// Arguments of `springride inspect`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride inspect fixtures/residential.mcap
  springride inspect --json recordings/*.mcap > inspect.json")]
pub struct Args {
    /// MCAP files to inspect.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print one JSON array of reports instead of text.
    #[arg(long)]
    pub json: bool,
}

fn print_text(r: &FileReport) {
    println!("{}", r.path.display());
    match r.status.as_str() {
        "complete" => println!("  status: complete ({} bytes)", r.file_len),
        "not_closed" => println!(
            "  status: NOT CLOSED: the recorder stopped without finalising (killed or power \
             loss); valid and readable up to its last flush ({} bytes); `springride recover` \
             writes a finalised copy",
            r.file_len
        ),
        "damaged" => println!(
            "  status: DAMAGED: {} part(s) could not be read (listed below); readable up to byte {} of {}",
            r.damage.len(),
            r.valid_end,
            r.file_len
        ),
        _ => {
            println!(
                "  status: TRUNCATED: readable up to byte {} of {}",
                r.valid_end, r.file_len
            );
        }
    }
    for d in &r.damage {
        println!("  lost: {d}");
    }
    if let Some(e) = &r.read_error {
        println!("  read stopped: {e}");
    }
    println!("  channels:");
    for c in &r.channels {
        println!(
            "    {:<14} schema {} ({}), encoding {}, {} messages",
            c.topic, c.schema, c.schema_encoding, c.message_encoding, c.message_count
        );
    }
    match (r.start_log_time_ns, r.end_log_time_ns) {
        (Some(a), Some(b)) => println!(
            "  time range: {} .. {} ns (log time), {:.3} s",
            a, b, r.duration_s
        ),
        _ => println!("  time range: (no messages)"),
    }
    match (r.first_seq, r.last_seq) {
        (Some(a), Some(b)) => println!("  samples: {} (sequence {a} .. {b})", r.sample_count),
        _ => println!("  samples: {}", r.sample_count),
    }
    match (r.sample_rate_hz, r.median_dt_s) {
        (Some(f), Some(dt)) => println!("  sample rate: {f:.3} Hz (median dt {:.6} s)", dt),
        _ => println!("  sample rate: (fewer than two samples)"),
    }
    println!(
        "  gaps: {} in sequence numbers ({} samples missing); {} gap diagnostics ({} missing)",
        r.seq_gaps, r.seq_missing, r.gap_diagnostics, r.gap_diagnostic_missing
    );
    if !r.diagnostics.is_empty() {
        let d: Vec<String> = r
            .diagnostics
            .iter()
            .map(|(k, n)| format!("{k}={n}"))
            .collect();
        println!("  diagnostics: {}", d.join(", "));
    }
    for (k, v) in &r.metadata {
        if !v.contains('\n') {
            println!("  metadata {k}: {v}");
        }
    }
}

/// Run `springride inspect`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut reports = Vec::new();
    for f in &args.files {
        let r = inspect_file(f)?;
        if !args.json {
            print_text(&r);
        }
        reports.push(r);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}
