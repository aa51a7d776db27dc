//! `springride export`: recordings to ASAM MDF4 (raw acceleration + per-segment results) or to
//! the CSV that `analyze` reads.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use super::shared::{load_config, AnalysisFlags};
use crate::app::analysis::input_label;
use crate::evaluate::evaluator::{Evaluator, SegmentReport};
use crate::evaluate::segment::read_segments_file;
use crate::event::SourceEvent;
use crate::export::mdf4::{Mdf4Export, SegmentRow};
use crate::export::CsvExport;
use crate::sources::replay::{estimate_sample_rate_hz, open_file, ReplayOptions};

/// Output formats of `export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// ASAM MDF 4.1: raw acceleration per input + a `segment_results` channel group.
    Mdf4,
    /// `time_s,accel_mps2`, the CSV `analyze` reads (raw signal only).
    Csv,
}

/// Arguments of `springride export`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples:
  springride export fixtures/residential.mcap fixtures/rural.mcap --to mdf4 drive.mf4
  springride export fixtures/residential.mcap --to csv residential.csv

MDF4 channel groups: `accel_raw <input stem>` (time [s] master, accel_z [m/s²], seq) per input,
then `segment_results` (one record per segment and variant; see the README).")]
pub struct Args {
    /// Recorded files (MCAP, CSV, candump `-l` logs), in time order.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Output format.
    #[arg(long, value_enum)]
    pub to: Target,
    /// Output file (`.mf4` for mdf4, `.csv` for csv).
    #[arg(long = "out", short = 'o', value_name = "OUT")]
    pub out_flag: Option<PathBuf>,
    /// Config file (its `[analysis]` table sets the per-segment results of the MDF4 export).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Segments file: CSV `start_s,end_s,label`, seconds from the start of each input.
    #[arg(long, value_name = "FILE")]
    pub segments: Option<PathBuf>,
    #[command(flatten)]
    pub flags: AnalysisFlags,
}

/// Run `springride export`. The output is the last positional argument when `--out` is absent
/// (`export IN… --to mdf4 OUT.mf4`).
pub fn run(mut args: Args) -> anyhow::Result<()> {
    let out = match args.out_flag.take() {
        Some(o) => o,
        None => {
            if args.inputs.len() < 2 {
                bail!("export needs at least one input and an output file (IN… OUT)");
            }
            args.inputs.pop().expect("checked above")
        }
    };
    if args.inputs.iter().any(|p| p == &out) {
        bail!("{}: the output is also an input", out.display());
    }
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    match (args.to, ext) {
        (Target::Mdf4, "mf4" | "mdf" | "MF4" | "MDF") | (Target::Csv, "csv" | "CSV") => {}
        _ => bail!(
            "{}: --to {:?} writes `{}` files",
            out.display(),
            args.to,
            if args.to == Target::Mdf4 {
                ".mf4"
            } else {
                ".csv"
            }
        ),
    }
    let cfg = load_config(args.config.as_deref(), &args.flags)?;
    let opts = cfg.replay_options();
    let n = match args.to {
        Target::Csv => export_csv(&args.inputs, &opts, &out)?,
        Target::Mdf4 => {
            let specs = match args
                .segments
                .as_ref()
                .or(cfg.analysis.segments_file.as_ref())
            {
                Some(p) => Some(read_segments_file(p)?),
                None => None,
            };
            let fs = match opts.sample_rate_hz {
                Some(fs) => fs,
                None => estimate_sample_rate_hz(&args.inputs[0], &opts)?,
            };
            let eval = Evaluator::new(&cfg.analysis, fs, specs, None)?;
            export_mdf4(&args.inputs, &opts, eval, &out)?
        }
    };
    eprintln!("wrote {n} samples to {}", out.display());
    Ok(())
}

fn export_csv(inputs: &[PathBuf], opts: &ReplayOptions, out: &Path) -> anyhow::Result<u64> {
    let mut w = CsvExport::create(out)?;
    let mut n = 0u64;
    let mut err = None;
    // The CSV is `time_s,accel_mps2`: position and speed are counted and said, not dropped
    // silently.
    let (mut fixes, mut speeds) = (0u64, 0u64);
    for path in inputs {
        open_file(path, opts)?.for_each_event(|ev| match (ev, &err) {
            (SourceEvent::Sample(s), None) => match w.push(s) {
                Ok(()) => n += 1,
                Err(e) => err = Some(e),
            },
            (SourceEvent::Fix(_), _) => fixes += 1,
            (SourceEvent::Speed(_), _) => speeds += 1,
            _ => {}
        })?;
        if let Some(e) = err.take() {
            return Err(e).with_context(|| format!("exporting {}", path.display()));
        }
    }
    w.finish()?;
    if fixes + speeds > 0 {
        tracing::warn!(
            fixes,
            speeds,
            "the CSV export holds time_s,accel_mps2 only: {fixes} GPS fixes and {speeds} \
             vehicle-speed readings of the input are not in it (export to MDF4, or analyze the \
             MCAP, for distances and per-km results)"
        );
    }
    Ok(n)
}

fn export_mdf4(
    inputs: &[PathBuf],
    opts: &ReplayOptions,
    mut eval: Evaluator,
    out: &Path,
) -> anyhow::Result<u64> {
    let mut w = Mdf4Export::create(out)?;
    let mut rows = Vec::new();
    let mut n = 0u64;
    // Segment times are relative to their input's first sample; the MDF time axis is the raw one.
    let mut t0_s: Option<f64> = None;
    let add = |seg: SegmentReport, t0: f64, rows: &mut Vec<SegmentRow>| {
        rows.extend(seg.variants.iter().map(|v| SegmentRow {
            start_time_s: t0 + seg.start_s,
            end_time_s: t0 + seg.end_s,
            segment: seg.segment,
            stiffness_n_per_mm: v.stiffness_n_per_mm,
            damping_ns_per_m: v.damping_ns_per_m,
            natural_frequency_hz: v.natural_frequency_hz,
            damping_ratio: v.damping_ratio,
            aw_mps2: v.aw_mps2,
            vdv_mps175: v.vdv_mps175,
            mtvv_mps2: v.mtvv_mps2,
            cycles: v.cycles,
            damage: v.damage,
            blocks_to_failure: v.blocks_to_failure,
            static_sag_mm: v.static_sag_mm,
            deflection_min_mm: v.deflection_min_mm,
            deflection_max_mm: v.deflection_max_mm,
            deflection_rms_mm: v.deflection_rms_mm,
            bump_stop_contacts: v.bump_stop_contacts,
            lap: seg.lap.map_or(0, u64::from),
            distance_m: seg.distance_m.unwrap_or(f64::NAN),
            mean_speed_kmh: seg.mean_speed_kmh.unwrap_or(f64::NAN),
            damage_per_km: v.damage_per_km.unwrap_or(f64::NAN),
            km_to_failure: v.km_to_failure.unwrap_or(f64::NAN),
        }));
    };
    for path in inputs {
        let label = input_label(path);
        if let Some(seg) = eval.begin_input(&label) {
            add(seg, t0_s.unwrap_or(0.0), &mut rows);
        }
        t0_s = None;
        w.begin_raw(&label)?;
        let mut err = None;
        open_file(path, opts)?.for_each_event(|ev| {
            if err.is_some() {
                return;
            }
            if let SourceEvent::Sample(s) = ev {
                t0_s.get_or_insert(s.time_s());
                if let Err(e) = w.push(s) {
                    err = Some(e);
                    return;
                }
                n += 1;
            }
            if let Some(seg) = eval.push_event(ev) {
                add(seg, t0_s.unwrap_or(0.0), &mut rows);
            }
        })?;
        if let Some(e) = err {
            return Err(e).with_context(|| format!("exporting {}", path.display()));
        }
        w.end_raw()?;
    }
    let (last, _) = eval.finish();
    if let Some(seg) = last {
        add(seg, t0_s.unwrap_or(0.0), &mut rows);
    }
    w.finish(&rows)?;
    Ok(n)
}
