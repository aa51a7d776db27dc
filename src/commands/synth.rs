//! `springride synth`.

/// Arguments of `springride synth`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Run `springride synth`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`synth` is being built")
}
