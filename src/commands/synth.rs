//! `springride synth`: write a synthetic road recording (MCAP or CSV) as fast as possible.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::commands::choice::choice;
use crate::config::SyntheticConfig;
use crate::recording::writer::write_samples;
use crate::road::RoadPreset;
use crate::sources::replay::FileKind;
use crate::sources::synthetic::SyntheticSamples;

/// Arguments of `springride synth`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Presets:\n  \
    residential  smooth road (ISO 8608) at low speed, half-sine speed bumps every 20–40 s\n  \
    rural        rougher road at higher speed, no bumps\n\
    Example:\n  springride synth --road residential --seconds 60 --seed 1 fixtures/residential.mcap")]
pub struct Args {
    /// Road preset.
    #[arg(long, value_parser = choice::<RoadPreset>(), default_value = "residential")]
    pub road: RoadPreset,
    /// Length of the recording, s.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Random seed: the same seed gives the same samples, bit for bit.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub sample_rate_hz: f64,
    /// Output file: `.mcap` (springride recording) or `.csv` (`time_s,accel_mps2`).
    #[arg(value_name = "OUT")]
    pub out: PathBuf,
}

/// Run `springride synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be > 0, got {}", args.seconds);
    }
    let cfg = SyntheticConfig {
        road: args.road,
        seed: args.seed,
        sample_rate_hz: args.sample_rate_hz,
        speed: 0.0,
    };
    let mut gen = SyntheticSamples::new(&cfg).context("--road/--sample-rate-hz")?;
    let n = (args.seconds * args.sample_rate_hz).round() as u64;
    let samples = (0..n).map(move |_| gen.next_sample());
    match FileKind::of(&args.out) {
        Some(FileKind::Mcap) => {
            let mut meta = BTreeMap::new();
            meta.insert("vehicle".into(), "synthetic".into());
            meta.insert("road".into(), format!("{:?}", args.road).to_lowercase());
            meta.insert("seed".into(), args.seed.to_string());
            meta.insert("sample_rate_hz".into(), args.sample_rate_hz.to_string());
            meta.insert(
                "software_version".into(),
                format!("springride {}", env!("CARGO_PKG_VERSION")),
            );
            meta.insert(
                "command".into(),
                format!(
                    "springride synth --road {} --seconds {} --seed {} --sample-rate-hz {} {}",
                    format!("{:?}", args.road).to_lowercase(),
                    args.seconds,
                    args.seed,
                    args.sample_rate_hz,
                    args.out.display()
                ),
            );
            write_samples(&args.out, &meta, samples)
                .with_context(|| format!("writing {}", args.out.display()))?;
        }
        Some(FileKind::Csv) => {
            let f = std::fs::File::create(&args.out)
                .with_context(|| format!("creating {}", args.out.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "time_s,accel_mps2")?;
            for s in samples {
                // `{:?}` prints the shortest string that parses back to the same f64.
                writeln!(w, "{:?},{:?}", s.time_s(), s.az_mps2)?;
            }
            w.flush()?;
        }
        _ => bail!("{}: output must end in .mcap or .csv", args.out.display()),
    }
    eprintln!("wrote {n} samples to {}", args.out.display());
    Ok(())
}
