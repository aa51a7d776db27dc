//! `springride run`.

/// Arguments of `springride run`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride run`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`run` is being built")
}
