//! `springride analyze`.

/// Arguments of `springride analyze`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride analyze`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`analyze` is being built")
}
