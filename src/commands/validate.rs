//! `springride validate`.

/// Arguments of `springride validate`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride validate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`validate` is being built")
}
