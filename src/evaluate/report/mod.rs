//! Reports: JSON Lines (one object per segment), CSV tables (the paper's Table 2 shape, and one
//! row per segment and variant), a readable terminal summary, an HTML report ([`html`], its data
//! prepared by [`view`]), and the long table as Arrow / Parquet ([`table`]).
//!
//! Per-variant lists are in the grid's damper-major order; they are grouped by each row's
//! [`VariantIndex`](crate::sweep::VariantIndex), never by comparing floats.

pub mod html;
pub mod spectra_table;
pub mod svg;
pub mod table;
pub mod view;

use std::fmt::Write as _;
use std::io::Write;

use crate::evaluate::design::{ParetoFront, Verdict};
use crate::evaluate::evaluator::{DriveSummary, NotEvaluated, SegmentReport, VariantReport};

/// One JSON object per segment, one line each (the `--format json` / `results.jsonl` format).
pub fn segment_json(seg: &SegmentReport) -> String {
    serde_json::to_string(seg).expect("segment reports serialise")
}

/// The drive summary as one JSON document (`summary.json`): whole-drive damage, the label
/// table, the implausible-car warnings and the design decision.
pub fn summary_json(summary: &DriveSummary) -> String {
    serde_json::to_string_pretty(summary).expect("summaries serialise")
}

/// Write the JSON Lines of all segments.
pub fn write_jsonl(mut w: impl Write, segments: &[SegmentReport]) -> std::io::Result<()> {
    for s in segments {
        writeln!(w, "{}", segment_json(s))?;
    }
    Ok(())
}

/// The paper's Table 2 shape: one row per variant (damper-major, so each damper's rows form
/// its own Table 2), f_n first, then per road label its a_w (m/s²) and fatigue life (blocks to
/// failure).
pub fn table2_csv(summary: &DriveSummary) -> String {
    let mut out = String::from("natural_frequency_hz,stiffness_n_per_mm,damping_ns_per_m");
    for l in &summary.labels {
        let _ = write!(
            out,
            ",{0}_aw_mps2,{0}_blocks_to_failure",
            csv_field(&l.label)
        );
    }
    out.push('\n');
    let n = summary.labels.first().map_or(0, |l| l.variants.len());
    for i in 0..n {
        let v0 = &summary.labels[0].variants[i];
        let _ = write!(
            out,
            "{:.4},{},{}",
            v0.natural_frequency_hz, v0.stiffness_n_per_mm, v0.damping_ns_per_m
        );
        for l in &summary.labels {
            let v = &l.variants[i];
            let _ = write!(out, ",{:.6},{:.6e}", v.aw_mps2, v.blocks_to_failure);
        }
        out.push('\n');
    }
    out
}

/// A value of one [`VariantColumn`].
#[derive(Clone, Copy)]
enum Cell {
    Num(f64),
    /// A number that may be unknown (printed blank).
    Opt(Option<f64>),
    Count(u64),
    Text(&'static str),
}

/// How a [`Cell::Num`] is printed (counts and text are printed as they are).
#[derive(Clone, Copy)]
enum Fmt {
    /// Rust's shortest round-trip decimal (`{}`).
    Shortest,
    /// Fixed point with this many decimals (`{:.N}`).
    Fixed(usize),
    /// Scientific with this many mantissa decimals (`{:.Ne}`).
    Exp(usize),
}

impl Cell {
    /// Append the cell, right-aligned in `width` characters (0: no padding).
    fn write(self, out: &mut String, fmt: Fmt, width: usize) {
        let _ = match (self, fmt) {
            (Cell::Num(x), Fmt::Shortest) => write!(out, "{x:>width$}"),
            (Cell::Num(x), Fmt::Fixed(p)) => write!(out, "{x:>width$.p$}"),
            (Cell::Num(x), Fmt::Exp(p)) => write!(out, "{x:>width$.p$e}"),
            (Cell::Opt(Some(x)), f) => {
                Cell::Num(x).write(out, f, width);
                Ok(())
            }
            (Cell::Opt(None), _) => write!(out, "{:>width$}", ""),
            (Cell::Count(n), _) => write!(out, "{n:>width$}"),
            (Cell::Text(t), _) => write!(out, "{t:>width$}"),
        };
    }
}

/// A variant's column in the console table: its heading (`label`, then ` unit` when
/// `with_unit`), width and number format.
struct TableColumn {
    label: &'static str,
    with_unit: bool,
    width: usize,
    fmt: Fmt,
}

/// One [`VariantReport`] field as the per-variant outputs show it: `name` is its JSON field and
/// [`segments_csv`] column (unit suffix in the name), `unit` the unit as printed, `value` reads
/// it; `csv` is its CSV number format and `table` its console column (none: CSV only).
struct VariantColumn {
    name: &'static str,
    unit: &'static str,
    value: fn(&VariantReport) -> Cell,
    csv: Fmt,
    table: Option<TableColumn>,
}

/// A [`VariantColumn`] from (name, unit, value, CSV format, table column): a `const`
/// constructor, so that the list is one line a field.
const fn vc(
    name: &'static str,
    unit: &'static str,
    value: fn(&VariantReport) -> Cell,
    csv: Fmt,
    table: Option<TableColumn>,
) -> VariantColumn {
    VariantColumn {
        name,
        unit,
        value,
        csv,
        table,
    }
}

/// A console table column (see [`TableColumn`]).
const fn col(label: &'static str, with_unit: bool, width: usize, fmt: Fmt) -> Option<TableColumn> {
    Some(TableColumn {
        label,
        with_unit,
        width,
        fmt,
    })
}

/// The variant fields of [`segments_csv`] and [`push_segment_table`], in column order: the one
/// source of both (the table leaves out `crest_factor` and `deflection_rms_mm`).
#[rustfmt::skip]
const VARIANT_COLUMNS: [VariantColumn; 22] = {
    use Cell::{Count, Num, Opt, Text};
    use Fmt::{Exp, Fixed, Shortest};
    [
        vc("stiffness_n_per_mm", "N/mm", |v| Num(v.stiffness_n_per_mm), Shortest, col("k", true, 6, Fixed(1))),
        vc("damping_ns_per_m", "N·s/m", |v| Num(v.damping_ns_per_m), Shortest, col("c", true, 7, Fixed(1))),
        vc("natural_frequency_hz", "Hz", |v| Num(v.natural_frequency_hz), Fixed(4), col("fn", true, 6, Fixed(3))),
        vc("damping_ratio", "", |v| Num(v.damping_ratio), Fixed(4), col("zeta", false, 5, Fixed(2))),
        vc("aw_mps2", "m/s²", |v| Num(v.aw_mps2), Fixed(6), col("aw", true, 8, Fixed(4))),
        vc("aw_band_mps2", "m/s²", |v| Num(v.aw_band_mps2), Fixed(6), col("aw_band", false, 8, Fixed(4))),
        vc("vdv_mps175", "m/s^1.75", |v| Num(v.vdv_mps175), Fixed(6), col("VDV", false, 8, Fixed(4))),
        vc("mtvv_mps2", "m/s²", |v| Num(v.mtvv_mps2), Fixed(6), col("MTVV", false, 8, Fixed(4))),
        vc("crest_factor", "", |v| Num(v.crest_factor), Fixed(4), None),
        vc("comfort", "", |v| Text(v.comfort.label()), Shortest, col("comfort", false, 22, Shortest)),
        vc("spring_force_min_n", "N", |v| Num(v.spring_force_min_n), Fixed(3), col("F min", true, 9, Fixed(0))),
        vc("spring_force_max_n", "N", |v| Num(v.spring_force_max_n), Fixed(3), col("F max", true, 9, Fixed(0))),
        vc("cycles", "", |v| Num(v.cycles), Shortest, col("cycles", false, 8, Fixed(1))),
        vc("damage", "", |v| Num(v.damage), Exp(6), col("damage", false, 10, Exp(3))),
        vc("blocks_to_failure", "blocks", |v| Num(v.blocks_to_failure), Exp(6), col("blocks", false, 10, Exp(3))),
        vc("damage_per_km", "1/km", |v| Opt(v.damage_per_km), Exp(6), None),
        vc("km_to_failure", "km", |v| Opt(v.km_to_failure), Exp(6), col("life", true, 10, Exp(3))),
        vc("static_sag_mm", "mm", |v| Num(v.static_sag_mm), Fixed(3), col("sag", true, 7, Fixed(1))),
        vc("deflection_min_mm", "mm", |v| Num(v.deflection_min_mm), Fixed(3), col("dmin", true, 7, Fixed(1))),
        vc("deflection_max_mm", "mm", |v| Num(v.deflection_max_mm), Fixed(3), col("dmax", true, 7, Fixed(1))),
        vc("deflection_rms_mm", "mm", |v| Num(v.deflection_rms_mm), Fixed(3), None),
        vc("bump_stop_contacts", "", |v| Count(v.bump_stop_contacts), Shortest, col("stops", false, 5, Shortest)),
    ]
};

/// The segment's columns of [`segments_csv`], before the variant's.
const SEGMENT_COLUMNS: &str =
    "segment,label,start_s,end_s,samples,gaps,section,lap,distance_m,mean_speed_kmh,gps_fix_fraction";

/// The header line of [`segments_csv`]: the segment's columns, then the variant fields' names.
pub fn segments_csv_header() -> String {
    let mut out = String::from(SEGMENT_COLUMNS);
    for c in &VARIANT_COLUMNS {
        out.push(',');
        out.push_str(c.name);
    }
    out.push_str(QA_COLUMNS);
    out.push('\n');
    out
}

/// The segment's load-data checks at the end of each [`segments_csv`] row (`qa` in the JSON).
const QA_COLUMNS: &str = ",qa_spikes,qa_flat_samples,qa_clipped_samples,qa_dropouts,\
    qa_mean_mps2,qa_drift_mps2_per_min,qa_noise_mps2,qa_flagged_share";

/// One row per segment and variant (long format; `springride train` reads it too, by column
/// name). The travel columns are the JSON's: mm, deflections compression positive.
pub fn segments_csv(segments: &[SegmentReport]) -> String {
    let mut out = segments_csv_header();
    for s in segments {
        push_segment_csv_rows(&mut out, s);
    }
    out
}

/// Append the [`segments_csv`] rows of one segment (for streaming them out).
pub fn push_segment_csv_rows(out: &mut String, s: &SegmentReport) {
    for v in &s.variants {
        let _ = write!(
            out,
            "{},{},{:.3},{:.3},{},{},{},{},",
            s.segment,
            csv_field(&s.label),
            s.start_s,
            s.end_s,
            s.samples,
            s.gaps,
            s.section.as_deref().map(csv_field).unwrap_or_default(),
            s.lap.map(|l| l.to_string()).unwrap_or_default(),
        );
        Cell::Opt(s.distance_m).write(out, Fmt::Fixed(1), 0);
        out.push(',');
        Cell::Opt(s.mean_speed_kmh).write(out, Fmt::Fixed(2), 0);
        out.push(',');
        Cell::Opt(s.gps_fix_fraction).write(out, Fmt::Fixed(4), 0);
        for c in &VARIANT_COLUMNS {
            out.push(',');
            (c.value)(v).write(out, c.csv, 0);
        }
        let q = &s.qa;
        if !q.checked() {
            // `--qa off`: nothing checked, empty cells.
            out.push_str(&",".repeat(QA_COLUMNS.matches(',').count()));
            out.push('\n');
            continue;
        }
        let _ = write!(
            out,
            ",{},{},{},{},",
            q.spikes.check.count, q.flat.samples, q.clipped.runs.samples, q.dropouts.check.count
        );
        Cell::Num(q.offset.mean_mps2).write(out, Fmt::Fixed(6), 0);
        out.push(',');
        Cell::Num(q.drift.slope_mps2_per_min).write(out, Fmt::Fixed(6), 0);
        out.push(',');
        Cell::Opt(q.noise.rms_mps2).write(out, Fmt::Fixed(6), 0);
        out.push(',');
        Cell::Num(q.flagged_share).write(out, Fmt::Exp(6), 0);
        out.push('\n');
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The readable summary printed by `analyze` by default: the segments, then
/// [`summary_tail`].
pub fn summary_table(segments: &[SegmentReport], summary: &DriveSummary) -> String {
    let mut out = String::new();
    for s in segments {
        push_segment_table(&mut out, s);
    }
    out.push_str(&summary_tail(summary));
    out
}

/// The table block of one segment (printed as each segment ends).
pub fn push_segment_table(out: &mut String, s: &SegmentReport) {
    {
        let _ = writeln!(
            out,
            "\nsegment {} [{}] {:.1}–{:.1} s, {} samples, {} gaps{}  input: rms {:.3} m/s², kurtosis {:.2}, crest {:.2}, PSD peak {}",
            s.segment,
            s.label,
            s.start_s,
            s.end_s,
            s.samples,
            s.gaps,
            if s.quality.is_empty() {
                String::new()
            } else {
                format!(" ({})", s.quality.join(", "))
            },
            s.input.rms_mps2,
            s.input.kurtosis,
            s.input.crest_factor,
            s.input
                .psd_peak_hz
                .map_or("-".to_string(), |f| format!("{f:.2} Hz"))
        );
        if let Some(line) = where_line(s) {
            let _ = writeln!(out, "  {line}");
        }
        if let Some(line) = s.qa.text() {
            let _ = writeln!(out, "  {line}");
        }
        if !s.evaluated {
            let why = s.not_evaluated_reason.map_or("", NotEvaluated::text);
            let _ = writeln!(out, "  not evaluated: {why}");
            return;
        }
        let table = || {
            VARIANT_COLUMNS
                .iter()
                .filter_map(|c| c.table.as_ref().map(|t| (c, t)))
        };
        out.push(' ');
        for (c, t) in table() {
            out.push(' ');
            let heading = if t.with_unit {
                format!("{} {}", t.label, c.unit)
            } else {
                t.label.to_string()
            };
            let _ = write!(out, "{heading:>0$}", t.width);
        }
        out.push('\n');
        for v in &s.variants {
            out.push(' ');
            for (c, t) in table() {
                out.push(' ');
                (c.value)(v).write(out, t.fmt, t.width);
            }
            out.push('\n');
        }
    }
}

/// Where a segment was driven, in words: its section and lap, distance, mean speed and GPS
/// cover (`None` when nothing of it is known).
fn where_line(s: &SegmentReport) -> Option<String> {
    let mut parts = Vec::new();
    if let Some(section) = &s.section {
        parts.push(format!("section {section} lap {}", s.lap.unwrap_or(0)));
    }
    if let Some(d) = s.distance_m {
        let speed = s
            .mean_speed_kmh
            .map(|v| format!(" at {v:.1} km/h"))
            .unwrap_or_default();
        parts.push(format!("{:.3} km{speed}", d / 1000.0));
    }
    if let Some(f) = s.gps_fix_fraction {
        parts.push(format!("GPS fix {:.0} % of the time", f * 100.0));
    }
    if s.gps_jumps > 0 {
        parts.push(format!("{} GPS jumps ignored", s.gps_jumps));
    }
    (!parts.is_empty()).then(|| parts.join(", "))
}

/// The end of the summary table: counts, Table 2, the whole drive, the design answer.
pub fn summary_tail(summary: &DriveSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n{} samples, {} segments{}",
        summary.samples,
        summary.segments,
        summary
            .distance_km
            .map(|d| format!(", {d:.3} km driven"))
            .unwrap_or_default()
    );
    if summary.bad_rows > 0 {
        let n = summary.bad_rows;
        let _ = writeln!(out, "{n} bad row{} skipped", if n == 1 { "" } else { "s" });
    }
    if !summary.input_damage.is_empty() {
        let _ = writeln!(out, "input damage over the drive:");
        for d in &summary.input_damage {
            let _ = writeln!(out, "  {d}");
        }
    }
    if let Some(l0) = summary.labels.first() {
        // One Table 2 per damper: the variants of one grid damper are consecutive.
        for rows in l0
            .variants
            .chunk_by(|a, b| a.variant.damper == b.variant.damper)
        {
            let c = rows[0].damping_ns_per_m;
            let _ = writeln!(
                out,
                "\nTable 2, damper {c} N·s/m (per road label; a block = all segments of the label)"
            );
            let mut head = format!("  {:>6} {:>6}", "k N/mm", "fn Hz");
            for l in &summary.labels {
                let _ = write!(head, " {:>12} {:>12}", format!("{} aw", l.label), "blocks");
            }
            let _ = writeln!(out, "{head}");
            for v0 in rows {
                let mut row = format!(
                    "  {:>6.1} {:>6.3}",
                    v0.stiffness_n_per_mm, v0.natural_frequency_hz
                );
                for l in &summary.labels {
                    let v = &l.variants[v0.variant.index];
                    let _ = write!(row, " {:>12.4} {:>12.3e}", v.aw_mps2, v.blocks_to_failure);
                }
                let _ = writeln!(out, "{row}");
            }
        }
    }
    if summary.labels.iter().any(|l| l.distance_km.is_some()) {
        per_km_table(&mut out, summary);
    }
    let _ = writeln!(
        out,
        "\nWhole drive (continuous, residue carried across segments)"
    );
    for d in &summary.drive {
        let _ = writeln!(
            out,
            "  k {:>5.1} N/mm  c {:>7.1} N·s/m  fn {:.3} Hz  cycles {:>9.1}  damage {:.3e}  drives to failure {:.3e}",
            d.stiffness_n_per_mm,
            d.damping_ns_per_m,
            d.natural_frequency_hz,
            d.cycles,
            d.damage,
            d.blocks_to_failure
        );
    }
    if let Some(d) = &summary.design {
        out.push_str(&decision_text(d));
    }
    if !summary.warnings.is_empty() {
        let _ = writeln!(out, "\nWarnings (implausible cars):");
        for w in &summary.warnings {
            let _ = writeln!(out, "  {}: {}", w.kind, w.message);
        }
    }
    out
}

/// Per road label with a known distance: the kilometres driven and, per variant, the damage
/// per km and the km of that road to failure.
fn per_km_table(out: &mut String, summary: &DriveSummary) {
    let labels: Vec<_> = summary
        .labels
        .iter()
        .filter(|l| l.distance_km.is_some())
        .collect();
    let _ = writeln!(
        out,
        "\nPer kilometre (Miner's rule over each label's segments)"
    );
    for l in &labels {
        let _ = writeln!(
            out,
            "  {}: {:.3} km in {} segments",
            l.label,
            l.distance_km.unwrap_or(0.0),
            l.segments
        );
    }
    let mut head = format!("  {:>6} {:>7}", "k N/mm", "c N·s/m");
    for l in &labels {
        let _ = write!(
            head,
            " {:>12} {:>12}",
            format!("{} dmg/km", l.label),
            "km to fail"
        );
    }
    let _ = writeln!(out, "{head}");
    let n = labels.first().map_or(0, |l| l.variants.len());
    for i in 0..n {
        let v0 = &labels[0].variants[i];
        let mut row = format!(
            "  {:>6.1} {:>7.1}",
            v0.stiffness_n_per_mm, v0.damping_ns_per_m
        );
        for l in &labels {
            let v = &l.variants[i];
            row.push(' ');
            Cell::Opt(v.damage_per_km).write(&mut row, Fmt::Exp(3), 12);
            row.push(' ');
            Cell::Opt(v.km_to_failure).write(&mut row, Fmt::Exp(3), 12);
        }
        let _ = writeln!(out, "{row}");
    }
}

/// The design decision in words: the chosen variant, the Pareto fronts, and why each other
/// variant was rejected.
pub fn decision_text(d: &crate::evaluate::design::Decision) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nDesign decision: life ≥ {} on every road label, travel ≤ {} mm, then the lowest mean a_w",
        d.target_text(),
        d.travel_limit_mm
    );
    match (
        d.chosen_stiffness_n_per_mm,
        d.chosen_damping_ns_per_m,
        d.chosen_mean_aw_mps2,
    ) {
        (Some(k), Some(c), Some(aw)) => {
            let _ = writeln!(
                out,
                "  chosen: {k} N/mm with {c} N·s/m (mean a_w {aw:.4} m/s²)"
            );
        }
        _ => {
            let _ = writeln!(out, "  no variant meets every constraint");
        }
    }
    if !d.left_out_segments.is_empty() {
        let list: Vec<String> = d.left_out_segments.iter().map(u64::to_string).collect();
        let _ = writeln!(
            out,
            "  left out: segments {} (qa_failed: the load-data checks flagged too many samples)",
            list.join(", ")
        );
    }
    for f in &d.pareto {
        let _ = writeln!(out, "  {}", pareto_text(d, f));
    }
    for f in &d.pareto_aw_life_travel {
        let _ = writeln!(out, "  {}", pareto3_text(d, f));
    }
    for v in d.verdicts.iter().filter(|v| !v.chosen) {
        let _ = writeln!(
            out,
            "  rejected {} N/mm / {} N·s/m: {}",
            v.stiffness_n_per_mm,
            v.damping_ns_per_m,
            rejection_text(v)
        );
    }
    out
}

/// One label's Pareto front in words (a line of [`decision_text`]).
pub fn pareto_text(d: &crate::evaluate::design::Decision, f: &ParetoFront) -> String {
    let names: Vec<String> = f
        .variants
        .iter()
        .map(|&i| {
            let v = &d.verdicts[i];
            format!("{}/{}", v.stiffness_n_per_mm, v.damping_ns_per_m)
        })
        .collect();
    format!(
        "Pareto front (a_w vs life) on {}: {} (k N/mm / c N·s/m)",
        f.label,
        names.join(", ")
    )
}

/// One label's three-objective front (a_w, life, travel used) in words.
pub fn pareto3_text(d: &crate::evaluate::design::Decision, f: &ParetoFront) -> String {
    let names: Vec<String> = f
        .variants
        .iter()
        .map(|&i| {
            let v = &d.verdicts[i];
            format!(
                "{}/{} ({:.0} mm)",
                v.stiffness_n_per_mm, v.damping_ns_per_m, v.travel_used_mm
            )
        })
        .collect();
    format!(
        "Pareto front (a_w, life, travel used) on {}: {} (k N/mm / c N·s/m (travel))",
        f.label,
        names.join(", ")
    )
}

/// Why a variant was rejected, in words (`; `-separated; empty for the chosen one).
pub fn rejection_text(v: &Verdict) -> String {
    use crate::evaluate::design::Rejection;
    let why: Vec<String> = v
        .rejected_because
        .iter()
        .map(|r| match r {
            Rejection::LifeBelowTarget {
                label,
                blocks_to_failure,
                ..
            } => format!("life {blocks_to_failure:.3e} blocks on {label}"),
            Rejection::KmBelowTarget {
                label,
                km_to_failure,
                ..
            } => format!("life {km_to_failure:.0} km on {label}"),
            Rejection::BeyondTravel {
                static_sag_mm,
                travel_used_mm,
                travel_limit_mm,
            } => format!(
                "travel {travel_used_mm:.1} mm (static sag {static_sag_mm:.1} mm) > {travel_limit_mm} mm"
            ),
            Rejection::BumpStopContacts { contacts } => {
                format!("{contacts} bump-stop contacts")
            }
            Rejection::WorseRide {
                mean_aw_mps2,
                chosen_mean_aw_mps2,
            } => format!("feasible, mean a_w {mean_aw_mps2:.4} > {chosen_mean_aw_mps2:.4} m/s²"),
        })
        .collect();
    why.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::analysis::AnalysisConfig;
    use crate::evaluate::evaluator::Evaluator;
    use crate::event::{Sample, SourceEvent};

    /// One whole segment of 30 s of two sines at 1 kHz, two variants.
    fn segment() -> SegmentReport {
        let cfg = AnalysisConfig {
            stiffness_n_per_mm: vec![14.0, 26.0],
            ..AnalysisConfig::default()
        };
        let mut e = Evaluator::new(&cfg, 1000.0, None, None).unwrap();
        let mut segs: Vec<SegmentReport> = e.begin_input("road").into_iter().collect();
        for i in 0..30_000u64 {
            let t = i as f64 * 1e-3;
            let a = 2.0 * (7.0 * t).sin() + 0.7 * (61.0 * t).sin();
            let s = Sample::vertical(i, Some(i * 1000), a);
            segs.extend(e.push_event(&SourceEvent::Sample(s)));
        }
        segs.extend(e.finish().0);
        assert_eq!(segs.len(), 1);
        segs.pop().unwrap()
    }

    /// The console's Table 2 is one table per damper of the grid (grouped by index).
    #[test]
    fn the_summary_has_a_table_2_per_damper() {
        let cfg = AnalysisConfig {
            stiffness_n_per_mm: vec![14.0, 26.0, 32.0],
            damping_ns_per_m: vec![1556.4, 700.0],
            ..AnalysisConfig::default()
        };
        let mut e = Evaluator::new(&cfg, 1000.0, None, None).unwrap();
        e.begin_input("road");
        for i in 0..10_000u64 {
            let a = 2.0 * (7.0 * i as f64 * 1e-3).sin();
            e.push_event(&SourceEvent::Sample(Sample::vertical(i, Some(i * 1000), a)));
        }
        let (_, summary) = e.finish();
        let tail = summary_tail(&summary);
        let heads: Vec<&str> = tail.lines().filter(|l| l.starts_with("Table 2")).collect();
        assert_eq!(heads.len(), 2, "{tail}");
        assert!(heads[0].contains("damper 1556.4 N·s/m"));
        assert!(heads[1].contains("damper 700 N·s/m"));
        let rows = tail
            .lines()
            .skip_while(|l| !l.starts_with("Table 2, damper 700"));
        assert_eq!(rows.skip(2).take_while(|l| l.starts_with("  ")).count(), 3);
    }

    /// Every CSV column of a variant is the JSON field of its name, printed to the column's
    /// precision (`Fixed(p)`: within half a unit of the last decimal; `Exp(p)`: within half a
    /// unit relative; shortest and counts: the same number; the comfort label: the JSON's name with spaces); and the
    /// console table has the table columns' headings in order and one line per variant.
    #[test]
    fn variant_columns_are_the_json_fields_they_name() {
        let seg = segment();
        let json: serde_json::Value = serde_json::from_str(&segment_json(&seg)).unwrap();
        let csv = segments_csv(std::slice::from_ref(&seg));
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        // The segment's columns come first, the QA counts last.
        let first = SEGMENT_COLUMNS.split(',').count();
        let qa = QA_COLUMNS.trim_start_matches(',').split(',').count();
        assert_eq!(header.len(), first + VARIANT_COLUMNS.len() + qa);
        assert_eq!(header[first + VARIANT_COLUMNS.len()], "qa_spikes");
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), seg.variants.len());
        for (row, v) in rows.iter().zip(json["variants"].as_array().unwrap()) {
            for (i, c) in VARIANT_COLUMNS.iter().enumerate() {
                assert_eq!(header[first + i], c.name);
                let cell = row[first + i];
                let want = &v[c.name];
                assert!(v.get(c.name).is_some(), "{} is not a JSON field", c.name);
                if want.is_null() {
                    assert_eq!(cell, "", "{}: null is an empty cell", c.name);
                    continue;
                }
                match (want.as_f64(), c.csv) {
                    (Some(x), Fmt::Fixed(p)) => {
                        let got: f64 = cell.parse().unwrap();
                        assert!((got - x).abs() <= 0.5 * 10f64.powi(-(p as i32)) * (1.0 + 1e-9));
                    }
                    (Some(x), Fmt::Exp(p)) => {
                        let got: f64 = cell.parse().unwrap();
                        let tol = 0.5 * 10f64.powi(-(p as i32)) * (1.0 + 1e-9);
                        assert!(
                            (got - x).abs() <= tol * x.abs(),
                            "{}: {cell} vs {x}",
                            c.name
                        );
                    }
                    // Rust's `{}` of an f64 reads back exactly; JSON's numbers do too.
                    (Some(x), Fmt::Shortest) => {
                        assert_eq!(cell.parse::<f64>().unwrap(), x, "{}", c.name)
                    }
                    // The comfort category: the CSV prints its label, the JSON its snake_case
                    // name.
                    (None, _) => {
                        let got = cell.replace(' ', "_");
                        assert_eq!(Some(got.as_str()), want.as_str(), "{}", c.name)
                    }
                }
            }
        }
        // The console table: the headings of the table columns, in order, each with its unit
        // when it shows one.
        let mut table = String::new();
        push_segment_table(&mut table, &seg);
        let heading_line = table.lines().nth(2).unwrap();
        let mut at = 0;
        for c in VARIANT_COLUMNS.iter() {
            if let Some(t) = &c.table {
                let h = if t.with_unit {
                    format!("{} {}", t.label, c.unit)
                } else {
                    t.label.to_string()
                };
                let found = heading_line[at..].find(&h).unwrap_or_else(|| panic!("{h}"));
                at += found + h.len();
            }
        }
        assert_eq!(table.lines().count(), 3 + seg.variants.len());
    }
}
