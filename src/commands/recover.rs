//! `springride recover`: rewrite a truncated recording as a valid, indexed MCAP file.

use std::path::PathBuf;

use anyhow::Context;

use crate::recording::recover_file;

/// Arguments of `springride recover`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride recover recordings/car_20261215T031100Z_000.mcap recovered.mcap
  springride inspect recovered.mcap")]
pub struct Args {
    /// The (possibly truncated or damaged) input recording.
    pub input: PathBuf,
    /// The file to write (must differ from the input; not overwritten without --force).
    pub output: PathBuf,
    /// Replace OUTPUT if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Run `springride recover`. Exits non-zero when anything of the input could not be saved.
pub fn run(args: Args) -> anyhow::Result<()> {
    let r = recover_file(&args.input, &args.output, args.force).with_context(|| {
        format!(
            "recovering {} into {}",
            args.input.display(),
            args.output.display()
        )
    })?;
    if r.input_was_closed && !r.lost_anything() {
        println!(
            "{} was complete and closed ({} bytes); copied",
            r.input.display(),
            r.input_len
        );
    } else if r.input_was_complete && !r.lost_anything() {
        println!(
            "{} was never closed (valid up to its last flush, {} bytes); every message copied",
            r.input.display(),
            r.input_len
        );
    } else if r.summary_regenerated && !r.lost_anything() {
        println!(
            "{}: summary section cut at byte {} of {} (after the data end): every message copied, summary regenerated",
            r.input.display(),
            r.input_valid_end,
            r.input_len
        );
    } else if !r.input_was_complete {
        println!(
            "{}: input ended at byte {} of {} (last complete record)",
            r.input.display(),
            r.input_valid_end,
            r.input_len
        );
    }
    for d in &r.lost {
        println!("could not save: {d}");
    }
    if let Some(e) = &r.read_error {
        println!("could not save: the rest after a read error: {e}");
    }
    println!(
        "saved {} messages and {} metadata records to {}",
        r.messages_saved,
        r.metadata_records,
        r.output.display()
    );
    if r.lost_anything() {
        anyhow::bail!(
            "{}: {} damaged part(s) of the input could not be saved (listed above); {} messages saved",
            r.input.display(),
            r.lost.len() + usize::from(r.read_error.is_some()),
            r.messages_saved
        );
    }
    Ok(())
}
