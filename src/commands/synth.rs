//! `springride synth`: write a synthetic road recording (MCAP or CSV) as fast as possible.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::commands::choice::choice;
use crate::config::SyntheticConfig;
use crate::event::{SourceEvent, Speed};
use crate::recording::writer::{write_events_as, ChunkCompression};
use crate::road::{RoadParams, RoadPreset};
use crate::sources::replay::FileKind;
use crate::sources::synthetic::SyntheticSamples;
use crate::sources::track::Track;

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
    /// GPS fixes per second on `/gps` (0 = none): the car drives the track's centre line at
    /// the road preset's speed, lapping it.
    #[arg(long, default_value_t = 10.0)]
    pub gps_rate_hz: f64,
    /// Vehicle-speed readings per second on `/speed` (0 = none): the preset's speed.
    #[arg(long, default_value_t = 10.0)]
    pub speed_rate_hz: f64,
    /// Centre line to drive (GeoJSON `LineString`, closed; in a FeatureCollection the one whose
    /// property `road` is the preset). Default: the built-in `fixtures/route/track.geojson`.
    #[arg(long, value_name = "FILE")]
    pub track: Option<PathBuf>,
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

/// Data times `start + k / rate` (ns) before `end`, `k = 0, 1, …`; none for rate 0.
fn ticks(start_ns: i64, end_ns: i64, rate_hz: f64) -> impl Iterator<Item = i64> {
    let period_ns = if rate_hz > 0.0 {
        1e9 / rate_hz
    } else {
        f64::INFINITY
    };
    (0u64..)
        .map(move |k| start_ns.saturating_add((k as f64 * period_ns).round().min(9e18) as i64))
        .take_while(move |&t| rate_hz > 0.0 && t < end_ns)
}

/// Samples, fixes and speeds in data-time order: a fix or speed goes before the sample of the
/// same time (as a CSV replay emits them), a fix before a speed of the same time. Fixes and
/// speeds after the last sample are left out.
fn merge_by_time(
    samples: impl Iterator<Item = crate::event::Sample>,
    fixes: impl Iterator<Item = SourceEvent>,
    speeds: impl Iterator<Item = SourceEvent>,
) -> impl Iterator<Item = SourceEvent> {
    let time = |e: &SourceEvent| match e {
        SourceEvent::Fix(f) => f.host_time_ns,
        SourceEvent::Speed(s) => s.host_time_ns,
        _ => i64::MAX,
    };
    let mut samples = samples.peekable();
    let mut fixes = fixes.peekable();
    let mut speeds = speeds.peekable();
    std::iter::from_fn(move || {
        let t = samples.peek()?.host_time_ns;
        let tf = fixes.peek().map(time).filter(|&x| x <= t);
        let tv = speeds.peek().map(time).filter(|&x| x <= t);
        match (tf, tv) {
            (Some(f), Some(v)) if v < f => speeds.next(),
            (Some(_), _) => fixes.next(),
            (None, Some(_)) => speeds.next(),
            (None, None) => samples.next().map(SourceEvent::Sample),
        }
    })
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
    for (flag, v) in [
        ("--gps-rate-hz", args.gps_rate_hz),
        ("--speed-rate-hz", args.speed_rate_hz),
    ] {
        if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
            bail!("{flag} must be in [0, 1000], got {v}");
        }
    }
    let road_name = format!("{:?}", args.road).to_lowercase();
    let track = match &args.track {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading --track {}", p.display()))?;
            Track::from_geojson(&text, &road_name)
                .with_context(|| format!("--track {}", p.display()))?
        }
        None => Track::builtin(&road_name).context("the built-in track")?,
    };
    let speed_mps = RoadParams::preset(args.road).speed_mps();
    let mut gen = SyntheticSamples::new(&cfg).context("--road/--sample-rate-hz")?;
    let n = (args.seconds * args.sample_rate_hz).round() as u64;
    let start_ns = args.start;
    let samples = (0..n).map(move |_| {
        let mut s = gen.next_sample();
        let offset_ns = s.daq_time_us.unwrap_or(0).saturating_mul(1000);
        s.host_time_ns = start_ns.saturating_add(i64::try_from(offset_ns).unwrap_or(i64::MAX));
        s
    });
    let end_ns = start_ns.saturating_add((args.seconds * 1e9).round() as i64);
    let fixes = ticks(start_ns, end_ns, args.gps_rate_hz).map(move |t_ns| {
        let s_m = speed_mps * (t_ns - start_ns) as f64 * 1e-9;
        SourceEvent::Fix(Box::new(track.fix_at(s_m, t_ns, speed_mps)))
    });
    let speeds = ticks(start_ns, end_ns, args.speed_rate_hz).map(move |t_ns| {
        SourceEvent::Speed(Speed {
            host_time_ns: t_ns,
            speed_mps,
        })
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
                    "springride synth --road {} --seconds {} --seed {} --sample-rate-hz {} --gps-rate-hz {} --speed-rate-hz {}{} --start {} {}",
                    road_name,
                    args.seconds,
                    args.seed,
                    args.sample_rate_hz,
                    args.gps_rate_hz,
                    args.speed_rate_hz,
                    args.track
                        .as_ref()
                        .map(|p| format!(" --track {}", p.display()))
                        .unwrap_or_default(),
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
            let events = merge_by_time(samples, fixes, speeds);
            write_events_as(&args.out, &meta, events, compression, lean)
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
