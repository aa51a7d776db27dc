//! `springride predict`.

/// Arguments of `springride predict`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride predict`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`predict` is being built")
}
