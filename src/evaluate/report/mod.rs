//! Reports: JSON Lines (one object per segment), CSV tables (the paper's Table 2 shape, and one
//! row per segment and variant), a readable terminal summary, an HTML report ([`html`]), and
//! the long table as Arrow / Parquet ([`table`]).

pub mod html;
pub mod svg;
pub mod table;

use std::fmt::Write as _;
use std::io::Write;

use crate::evaluate::evaluator::{DriveSummary, SegmentReport};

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

/// The header line of [`segments_csv`].
pub const SEGMENTS_CSV_HEADER: &str =
    "segment,label,start_s,end_s,samples,gaps,stiffness_n_per_mm,damping_ns_per_m,natural_frequency_hz,\
     damping_ratio,aw_mps2,aw_band_mps2,vdv_mps175,mtvv_mps2,crest_factor,comfort,\
     spring_force_min_n,spring_force_max_n,cycles,damage,blocks_to_failure,\
     static_sag_mm,deflection_min_mm,deflection_max_mm,deflection_rms_mm,bump_stop_contacts\n";

/// One row per segment and variant (long format; `springride train` reads it too, by column
/// name). The travel columns are the JSON's: mm, deflections compression positive.
pub fn segments_csv(segments: &[SegmentReport]) -> String {
    let mut out = String::from(SEGMENTS_CSV_HEADER);
    for s in segments {
        push_segment_csv_rows(&mut out, s);
    }
    out
}

/// Append the [`segments_csv`] rows of one segment (for streaming them out).
pub fn push_segment_csv_rows(out: &mut String, s: &SegmentReport) {
    {
        for v in &s.variants {
            let _ = writeln!(
                out,
                "{},{},{:.3},{:.3},{},{},{},{},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6},{:.4},{},{:.3},{:.3},{},{:.6e},{:.6e},{:.3},{:.3},{:.3},{:.3},{}",
                s.segment,
                csv_field(&s.label),
                s.start_s,
                s.end_s,
                s.samples,
                s.gaps,
                v.stiffness_n_per_mm,
                v.damping_ns_per_m,
                v.natural_frequency_hz,
                v.damping_ratio,
                v.aw_mps2,
                v.aw_band_mps2,
                v.vdv_mps175,
                v.mtvv_mps2,
                v.crest_factor,
                v.comfort.label(),
                v.spring_force_min_n,
                v.spring_force_max_n,
                v.cycles,
                v.damage,
                v.blocks_to_failure,
                v.static_sag_mm,
                v.deflection_min_mm,
                v.deflection_max_mm,
                v.deflection_rms_mm,
                v.bump_stop_contacts
            );
        }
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
        if !s.evaluated {
            let _ = writeln!(
                out,
                "  not evaluated: shorter than the minimum segment length"
            );
            return;
        }
        let _ = writeln!(
            out,
            "  {:>6} {:>7} {:>6} {:>5} {:>8} {:>8} {:>8} {:>8} {:>22} {:>9} {:>9} {:>8} {:>10} {:>10} {:>7} {:>7} {:>7} {:>5}",
            "k N/mm",
            "c N·s/m",
            "fn Hz",
            "zeta",
            "aw m/s²",
            "aw_band",
            "VDV",
            "MTVV",
            "comfort",
            "F min N",
            "F max N",
            "cycles",
            "damage",
            "blocks",
            "sag mm",
            "dmin mm",
            "dmax mm",
            "stops"
        );
        for v in &s.variants {
            let _ = writeln!(
                out,
                "  {:>6.1} {:>7.1} {:>6.3} {:>5.2} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>22} {:>9.0} {:>9.0} {:>8.1} {:>10.3e} {:>10.3e} {:>7.1} {:>7.1} {:>7.1} {:>5}",
                v.stiffness_n_per_mm,
                v.damping_ns_per_m,
                v.natural_frequency_hz,
                v.damping_ratio,
                v.aw_mps2,
                v.aw_band_mps2,
                v.vdv_mps175,
                v.mtvv_mps2,
                v.comfort.label(),
                v.spring_force_min_n,
                v.spring_force_max_n,
                v.cycles,
                v.damage,
                v.blocks_to_failure,
                v.static_sag_mm,
                v.deflection_min_mm,
                v.deflection_max_mm,
                v.bump_stop_contacts
            );
        }
    }
}

/// The end of the summary table: counts, Table 2, the whole drive, the design answer.
pub fn summary_tail(summary: &DriveSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n{} samples, {} segments",
        summary.samples, summary.segments
    );
    if !summary.labels.is_empty() {
        let n = summary.labels[0].variants.len();
        let mut i = 0;
        while i < n {
            let c = summary.labels[0].variants[i].damping_ns_per_m;
            let _ = writeln!(
                out,
                "\nTable 2, damper {c} N·s/m (per road label; a block = all segments of the label)"
            );
            let mut head = format!("  {:>6} {:>6}", "k N/mm", "fn Hz");
            for l in &summary.labels {
                let _ = write!(head, " {:>12} {:>12}", format!("{} aw", l.label), "blocks");
            }
            let _ = writeln!(out, "{head}");
            while i < n && summary.labels[0].variants[i].damping_ns_per_m == c {
                let v0 = &summary.labels[0].variants[i];
                let mut row = format!(
                    "  {:>6.1} {:>6.3}",
                    v0.stiffness_n_per_mm, v0.natural_frequency_hz
                );
                for l in &summary.labels {
                    let v = &l.variants[i];
                    let _ = write!(row, " {:>12.4} {:>12.3e}", v.aw_mps2, v.blocks_to_failure);
                }
                let _ = writeln!(out, "{row}");
                i += 1;
            }
        }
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

/// The design decision in words: the chosen variant, the Pareto fronts, and why each other
/// variant was rejected.
pub fn decision_text(d: &crate::evaluate::design::Decision) -> String {
    use crate::evaluate::design::Rejection;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nDesign decision: life ≥ {:.3e} blocks on every road label, travel ≤ {} mm, then the lowest mean a_w",
        d.life_target_blocks, d.travel_limit_mm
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
    for f in &d.pareto {
        let names: Vec<String> = f
            .variants
            .iter()
            .map(|&i| {
                let v = &d.verdicts[i];
                format!("{}/{}", v.stiffness_n_per_mm, v.damping_ns_per_m)
            })
            .collect();
        let _ = writeln!(
            out,
            "  Pareto front (a_w vs life) on {}: {} (k N/mm / c N·s/m)",
            f.label,
            names.join(", ")
        );
    }
    for v in d.verdicts.iter().filter(|v| !v.chosen) {
        let why: Vec<String> = v
            .rejected_because
            .iter()
            .map(|r| match r {
                Rejection::LifeBelowTarget {
                    label,
                    blocks_to_failure,
                    ..
                } => format!("life {blocks_to_failure:.3e} blocks on {label}"),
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
                } => format!(
                    "feasible, mean a_w {mean_aw_mps2:.4} > {chosen_mean_aw_mps2:.4} m/s²"
                ),
            })
            .collect();
        let _ = writeln!(
            out,
            "  rejected {} N/mm / {} N·s/m: {}",
            v.stiffness_n_per_mm,
            v.damping_ns_per_m,
            why.join("; ")
        );
    }
    out
}
