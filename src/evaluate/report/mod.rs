//! Reports: JSON Lines (one object per segment), CSV tables (the paper's Table 2 shape, and one
//! row per segment and variant), a readable terminal summary, an HTML report ([`html`]), and
//! the long table as Arrow / Parquet ([`table`]).

pub mod html;
pub mod table;

use std::fmt::Write as _;
use std::io::Write;

use crate::evaluate::evaluator::{DriveSummary, SegmentReport};

/// One JSON object per segment, one line each (the `--format json` / `results.jsonl` format).
pub fn segment_json(seg: &SegmentReport) -> String {
    serde_json::to_string(seg).expect("segment reports serialise")
}

/// Write the JSON Lines of all segments.
pub fn write_jsonl(mut w: impl Write, segments: &[SegmentReport]) -> std::io::Result<()> {
    for s in segments {
        writeln!(w, "{}", segment_json(s))?;
    }
    Ok(())
}

/// The paper's Table 2 shape: one row per stiffness variant, f_n first, then per road label
/// its a_w (m/s²) and fatigue life (blocks to failure).
pub fn table2_csv(summary: &DriveSummary) -> String {
    let mut out = String::from("natural_frequency_hz,stiffness_n_per_mm");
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
            "{:.4},{}",
            v0.natural_frequency_hz, v0.stiffness_n_per_mm
        );
        for l in &summary.labels {
            let v = &l.variants[i];
            let _ = write!(out, ",{:.6},{:.6e}", v.aw_mps2, v.blocks_to_failure);
        }
        out.push('\n');
    }
    out
}

/// One row per segment and variant (long format; `springride train` reads it too).
pub fn segments_csv(segments: &[SegmentReport]) -> String {
    let mut out = String::from(
        "segment,label,start_s,end_s,samples,gaps,stiffness_n_per_mm,natural_frequency_hz,\
         damping_ratio,aw_mps2,aw_band_mps2,vdv_mps175,mtvv_mps2,crest_factor,comfort,\
         spring_force_min_n,spring_force_max_n,cycles,damage,blocks_to_failure\n",
    );
    for s in segments {
        for v in &s.variants {
            let _ = writeln!(
                out,
                "{},{},{:.3},{:.3},{},{},{},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6},{:.4},{},{:.3},{:.3},{},{:.6e},{:.6e}",
                s.segment,
                csv_field(&s.label),
                s.start_s,
                s.end_s,
                s.samples,
                s.gaps,
                v.stiffness_n_per_mm,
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
                v.blocks_to_failure
            );
        }
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The readable summary printed by `analyze` by default.
pub fn summary_table(segments: &[SegmentReport], summary: &DriveSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} samples, {} segments",
        summary.samples, summary.segments
    );
    for s in segments {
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
            continue;
        }
        let _ = writeln!(
            out,
            "  {:>6} {:>6} {:>5} {:>8} {:>8} {:>8} {:>8} {:>22} {:>9} {:>9} {:>8} {:>10} {:>10}",
            "k N/mm",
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
            "blocks"
        );
        for v in &s.variants {
            let _ = writeln!(
                out,
                "  {:>6.1} {:>6.3} {:>5.2} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>22} {:>9.0} {:>9.0} {:>8.1} {:>10.3e} {:>10.3e}",
                v.stiffness_n_per_mm,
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
                v.blocks_to_failure
            );
        }
    }
    if !summary.labels.is_empty() {
        let _ = writeln!(
            out,
            "\nTable 2 (per road label; a block = all segments of the label)"
        );
        let mut head = format!("  {:>6} {:>6}", "k N/mm", "fn Hz");
        for l in &summary.labels {
            let _ = write!(head, " {:>12} {:>12}", format!("{} aw", l.label), "blocks");
        }
        let _ = writeln!(out, "{head}");
        for i in 0..summary.labels[0].variants.len() {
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
        }
    }
    let _ = writeln!(
        out,
        "\nWhole drive (continuous, residue carried across segments)"
    );
    for d in &summary.drive {
        let _ = writeln!(
            out,
            "  k {:>5.1} N/mm  fn {:.3} Hz  cycles {:>9.1}  damage {:.3e}  drives to failure {:.3e}",
            d.stiffness_n_per_mm,
            d.natural_frequency_hz,
            d.cycles,
            d.damage,
            d.blocks_to_failure
        );
    }
    if let Some(d) = &summary.design {
        let _ = writeln!(
            out,
            "\nDesign answer for a life target of {:.3e} blocks on every road label:",
            d.life_target_blocks
        );
        if d.meeting_target_n_per_mm.is_empty() {
            let _ = writeln!(out, "  no stiffness variant meets the target");
        } else {
            let ks: Vec<String> = d
                .meeting_target_n_per_mm
                .iter()
                .map(|k| format!("{k}"))
                .collect();
            let _ = writeln!(out, "  meeting it: {} N/mm", ks.join(", "));
            if let (Some(k), Some(aw)) = (d.best_n_per_mm, d.best_aw_mps2) {
                let _ = writeln!(
                    out,
                    "  best ride among them: {k} N/mm (mean a_w {aw:.4} m/s²)"
                );
            }
        }
    }
    out
}
