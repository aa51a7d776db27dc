//! `springride inspect`.

/// Arguments of `springride inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride inspect`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`inspect` is being built")
}
