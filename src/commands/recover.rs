//! `springride recover`.

/// Arguments of `springride recover`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride recover`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`recover` is being built")
}
