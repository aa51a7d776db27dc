//! `springride synth`: write a synthetic road recording (MCAP or CSV) as fast as possible.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::commands::choice::choice;
use crate::config::SyntheticConfig;
use crate::recording::writer::{write_samples_as, ChunkCompression};
use crate::road::RoadPreset;
use crate::sources::replay::FileKind;
use crate::sources::synthetic::SyntheticSamples;

/// The MCAP layout `synth` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Layout {
    /// Full samples (every field in the payload, MCAP `sequence` set), lz4 chunks: ~56 B per
    /// sample, the analyze benchmarks' input.
    Full,
    /// The daemon's live recordings: lean samples (no times repeated in the payload, MCAP
    /// `sequence` 0), zstd chunks: ~32 B per sample.
    Live,
}

/// Arguments of `springride synth`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Presets:
  residential  smooth road (ISO 8608) at low speed, half-sine speed bumps every 20-40 s
  rural        rougher road at higher speed, no bumps

Examples (one command per line):
  springride synth --road residential --seconds 60 --seed 1 fixtures/residential.mcap
  springride synth --road rural --seconds 600 --seed 2 rural.csv")]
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
    /// Data time of the first sample (RFC 3339, UTC): each sample's `host_time_ns` and MCAP
    /// `log_time` is this plus its sample time, so Foxglove places the file on a real date.
    #[arg(long, value_name = "RFC3339", default_value = "2026-01-01T00:00:00Z", value_parser = parse_start_ns)]
    pub start: i64,
    /// MCAP layout: `full` (full samples, lz4) or `live` (the daemon's: lean samples, zstd).
    /// Same samples, same `analyze` results; `live` files are smaller and slower to decode.
    #[arg(long, value_enum, default_value = "full")]
    pub layout: Layout,
    /// Output file: `.mcap` (springride recording) or `.csv` (`time_s,accel_mps2`).
    #[arg(value_name = "OUT")]
    pub out: PathBuf,
}

/// `--start`: an RFC 3339 time → ns since the Unix epoch (after 1970, before 2262).
fn parse_start_ns(text: &str) -> Result<i64, String> {
    let t = chrono::DateTime::parse_from_rfc3339(text)
        .map_err(|e| format!("expected RFC 3339 such as 2026-01-01T00:00:00Z: {e}"))?;
    match t.timestamp_nanos_opt() {
        Some(ns) if ns > 0 => Ok(ns),
        _ => Err("must be after 1970-01-01 and before 2262".into()),
    }
}

fn format_start(ns: i64) -> String {
    chrono::DateTime::from_timestamp_nanos(ns).to_rfc3339_opts(chrono::SecondsFormat::AutoSi, true)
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
    let start_ns = args.start;
    let samples = (0..n).map(move |_| {
        let mut s = gen.next_sample();
        let offset_ns = s.daq_time_us.unwrap_or(0).saturating_mul(1000);
        s.host_time_ns = start_ns.saturating_add(i64::try_from(offset_ns).unwrap_or(i64::MAX));
        s
    });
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
                    "springride synth --road {} --seconds {} --seed {} --sample-rate-hz {} --start {} {}",
                    format!("{:?}", args.road).to_lowercase(),
                    args.seconds,
                    args.seed,
                    args.sample_rate_hz,
                    format_start(args.start),
                    args.out.display()
                ),
            );
            let (compression, lean) = match args.layout {
                Layout::Full => (ChunkCompression::Lz4, false),
                Layout::Live => {
                    let cmd = meta.get_mut("command").expect("inserted above");
                    *cmd = cmd.replacen(" --start ", " --layout live --start ", 1);
                    (ChunkCompression::Zstd, true)
                }
            };
            write_samples_as(&args.out, &meta, samples, compression, lean)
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
