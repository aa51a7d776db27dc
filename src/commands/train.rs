//! `springride train`.

/// Arguments of `springride train`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride train`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`train` is being built")
}
