//! `springride recover`: rewrite a truncated recording as a valid, indexed MCAP file.

use std::path::PathBuf;

use anyhow::Context;

use crate::recording::recover_file;

/// Arguments of `springride recover`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The (possibly truncated) input recording.
    pub input: PathBuf,
    /// The file to write (must differ from the input).
    pub output: PathBuf,
}

/// Run `springride recover`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let r = recover_file(&args.input, &args.output).with_context(|| {
        format!(
            "recovering {} into {}",
            args.input.display(),
            args.output.display()
        )
    })?;
    if r.input_was_complete {
        println!(
            "{} was complete ({} bytes); copied",
            r.input.display(),
            r.input_len
        );
    } else {
        println!(
            "{}: input ended at byte {} of {} (last complete record)",
            r.input.display(),
            r.input_valid_end,
            r.input_len
        );
    }
    println!(
        "saved {} messages and {} metadata records to {}",
        r.messages_saved,
        r.metadata_records,
        r.output.display()
    );
    Ok(())
}
