//! The HTML report for durability engineers: one self-contained file (inline CSS and SVG, no
//! script, no external resources) that prints to PDF from a browser.
//!
//! Contents: the design decision and the ride–life trade-off (a_w against blocks to failure per
//! road label, the life-target line, ISO 2631-1 Annex C comfort bands, the chosen variant
//! ringed); Table 2 as figures per damper, with the paper's points overlaid when the settings
//! are the paper's; travel (static sag) against the limit; damage per segment and cumulative
//! damage over the drive per variant; the rainflow range–mean matrix of the chosen variant;
//! stress-range histograms of every variant; the input PSD (log–log to 80 Hz) with the Wk
//! weighting; the running r.m.s. against time with the MTVV; every warning and quality flag;
//! the inputs (file, samples, duration, rate, SHA-256) and every setting.

use std::fmt::Write as _;

use super::svg::{color, escape, Axis, Chart, Marker};
use crate::evaluate::analysis::AnalysisConfig;
use crate::evaluate::detail::DriveDetail;
use crate::evaluate::evaluator::{DriveSummary, LabelVariant, SegmentReport};
use crate::iso2631::{Comfort, WeightingFilter};

/// The paper's Table 2 (Fig. 6/7 points): `natural_frequency_hz,road,aw_mps2,blocks_to_failure`.
const PAPER_TABLE2: &str = include_str!("../../../fixtures/paper_table2.csv");
/// ISO 2631-1 weighting runs to 80 Hz.
const PSD_MAX_HZ: f64 = 80.0;
const PSD_MIN_HZ: f64 = 0.5;

/// One input file as the report lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct InputInfo {
    pub path: String,
    pub samples: u64,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    /// SHA-256 of the file's bytes, hex.
    pub sha256: String,
}

/// Everything the report shows.
pub struct Report<'a> {
    pub segments: &'a [SegmentReport],
    pub summary: &'a DriveSummary,
    pub cfg: &'a AnalysisConfig,
    pub sample_rate_hz: f64,
    pub inputs: &'a [InputInfo],
    pub detail: Option<&'a DriveDetail>,
    /// The effective settings as TOML.
    pub settings_toml: &'a str,
}

/// Figure ids, in page order (the browser test checks each has drawn data).
pub const FIGURES: [&str; 11] = [
    "fig-tradeoff",
    "fig-table2-aw",
    "fig-table2-life",
    "fig-travel",
    "fig-damage-segments",
    "fig-damage-cumulative",
    "fig-rainflow-matrix",
    "fig-stress-histograms",
    "fig-psd",
    "fig-running-rms",
    "fig-comfort-legend",
];

const CSS: &str = "body{font-family:sans-serif;max-width:900px;margin:1.5em auto;color:#222;font-size:15px;line-height:1.4}\
h1{font-size:24px}h2{font-size:19px;margin-top:1.6em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;font-size:13px;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}\
th{background:#f2f2f2}td.l,th.l{text-align:left}\
pre{background:#f6f6f6;padding:8px;font-size:12px;white-space:pre-wrap}\
figure{margin:1em 0;break-inside:avoid;page-break-inside:avoid}figcaption{font-size:13px;color:#444;max-width:860px}\
.warn{background:#fff4e5;border-left:4px solid #e69f00;padding:6px 10px;margin:.4em 0}\
.ok{background:#eef8f0;border-left:4px solid #009e73;padding:6px 10px}\
svg{max-width:100%;height:auto}\
@media print{body{max-width:none;margin:0;font-size:12px}h2{break-after:avoid}}";

/// Render the whole report as one HTML document.
pub fn render(r: &Report) -> String {
    let s = r.summary;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width\">\
         <title>springride report</title><style>{CSS}</style></head><body>\n\
         <h1>springride: spring and damper choice from a test drive</h1>\n"
    );
    let duration: f64 = r.inputs.iter().map(|i| i.duration_s).sum();
    let _ = writeln!(
        h,
        "<p>{} samples ({:.1} s at {} Hz) in {} segments, {} variants ({} springs × {} dampers). \
         a_w: ISO 2631-1 Wk-weighted r.m.s. of the sprung-mass acceleration of a quarter car driven \
         by the measured lower-arm acceleration; life: blocks to failure of the coil spring \
         (rainflow, {:?} local model, {:?} life, Miner), a block being all segments of a road label.</p>",
        s.samples,
        duration,
        r.sample_rate_hz,
        s.segments,
        s.drive.len(),
        r.cfg.stiffness_n_per_mm.len(),
        r.cfg.damping_ns_per_m.len(),
        r.cfg.local,
        r.cfg.life_model,
    );
    warnings_html(&mut h, r);
    h.push_str("<h2>Design decision</h2>\n");
    match &s.design {
        Some(d) => {
            let cls = if d.chosen.is_some() { "ok" } else { "warn" };
            let _ = writeln!(
                h,
                "<div class=\"{cls}\">{}</div>",
                match (d.chosen_stiffness_n_per_mm, d.chosen_damping_ns_per_m, d.chosen_mean_aw_mps2) {
                    (Some(k), Some(c), Some(aw)) => format!(
                        "<b>Build {k} N/mm with {c} N·s/m</b>: the lowest mean a_w ({aw:.3} m/s²) among the \
                         variants that reach {:.3e} blocks on every road label and stay within {} mm of travel.",
                        d.life_target_blocks, d.travel_limit_mm
                    ),
                    _ => format!(
                        "<b>No variant</b> reaches {:.3e} blocks on every road label within {} mm of travel.",
                        d.life_target_blocks, d.travel_limit_mm
                    ),
                }
            );
            verdict_table(&mut h, d);
        }
        None => h.push_str(
            "<p class=\"warn\">No life target set (<code>--life-target-blocks</code> / \
             <code>life_target_blocks</code>): no decision, only the trade-off.</p>\n",
        ),
    }
    fig(&mut h, "fig-tradeoff", tradeoff(r), "Ride against durability per road label and damper. \
        Dashed vertical: the life target. Shaded: ISO 2631-1 Annex C comfort categories (lower bounds \
        0.315, 0.5, 0.8, 1.25, 2 m/s²). Ring: the chosen variant. Better is up-right for life, down for ride.");
    fig(
        &mut h,
        "fig-comfort-legend",
        comfort_legend(),
        "ISO 2631-1 Annex C reactions used for the bands.",
    );

    h.push_str("<h2>Table 2: ride and life against natural frequency</h2>\n");
    let paper = paper_settings(r);
    let note = if paper {
        " Crosses: the paper's Table 2 (fixtures/paper_table2.csv)."
    } else {
        " (The paper's points are overlaid only with the paper's settings: 350 kg, motion ratio 1, labels residential/rural.)"
    };
    fig(
        &mut h,
        "fig-table2-aw",
        table2(r, false, paper),
        &format!("a_w per label and damper.{note}"),
    );
    fig(
        &mut h,
        "fig-table2-life",
        table2(r, true, paper),
        &format!("Blocks to failure per label and damper; dashed: the life target.{note}"),
    );
    h.push_str(&table2_html(s));

    h.push_str("<h2>Suspension travel</h2>\n");
    fig(
        &mut h,
        "fig-travel",
        travel(r),
        "Static sag m·g/k per variant against the travel limit \
        (free length to bump stop). Variants above the line sit on the bump stop at rest.",
    );

    h.push_str("<h2>Damage</h2>\n");
    fig(
        &mut h,
        "fig-damage-segments",
        damage_segments(r),
        "Miner damage of each segment (an independent block) per variant.",
    );
    fig(
        &mut h,
        "fig-damage-cumulative",
        damage_cumulative(r),
        "Cumulative damage over the drive per variant \
        (segments in drive order; x = end of the segment on the concatenated evaluated time).",
    );
    whole_drive_table(&mut h, s);

    h.push_str("<h2>Rainflow</h2>\n");
    let caption = match r.detail {
        Some(d) => format!(
            "Range–mean matrix of the nominal spring stress over the whole drive, {} N/mm / {} N·s/m \
             ({:.1} cycles, {} MPa bins, residue closed as configured).",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.matrix.cycles, d.matrix.range_bin_mpa
        ),
        None => "No drive detail (no variant evaluated).".into(),
    };
    fig(&mut h, "fig-rainflow-matrix", matrix(r), &caption);
    fig(
        &mut h,
        "fig-stress-histograms",
        histograms(r),
        "Stress-range histograms (all segments summed) of every variant.",
    );

    h.push_str("<h2>Input and ride over time</h2>\n");
    fig(&mut h, "fig-psd", psd(r), "Welch PSD of the measured lower-arm acceleration per road label \
        (mean over its segments), log–log to 80 Hz; right axis: the ISO 2631-1 weighting |W(f)| used for a_w.");
    let caption = match r.detail {
        Some(d) => format!(
            "ISO 2631-1 running r.m.s. (1 s) of the weighted sprung-mass acceleration, {} N/mm / {} N·s/m, \
             over the drive (inputs concatenated; max per 0.1 s). MTVV {:.3} m/s² at {:.1} s.",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.mtvv_mps2, d.mtvv_time_s
        ),
        None => "No drive detail.".into(),
    };
    fig(&mut h, "fig-running-rms", running(r), &caption);

    segments_html(&mut h, r);
    inputs_html(&mut h, r);
    let _ = writeln!(
        h,
        "<h2>Settings</h2>\n<pre>{}</pre>\n<p>springride {}</p></body></html>",
        escape(r.settings_toml),
        env!("CARGO_PKG_VERSION")
    );
    h
}

fn fig(h: &mut String, id: &str, svg: Option<String>, caption: &str) {
    match svg {
        Some(svg) => {
            let _ = writeln!(
                h,
                "<figure id=\"{id}\">{svg}<figcaption>{}</figcaption></figure>",
                escape(caption)
            );
        }
        None => {
            let _ = writeln!(h, "<p id=\"{id}\">(no data for this figure)</p>");
        }
    }
}

fn variant_name(k: f64, c: f64) -> String {
    format!("{k} N/mm / {c} N·s/m")
}

fn dampers(cfg: &AnalysisConfig) -> &[f64] {
    &cfg.damping_ns_per_m
}

const MARKERS: [Marker; 4] = [
    Marker::Circle,
    Marker::Square,
    Marker::Diamond,
    Marker::Cross,
];

fn warnings_html(h: &mut String, r: &Report) {
    let flagged: Vec<&SegmentReport> = r
        .segments
        .iter()
        .filter(|s| !s.quality.is_empty())
        .collect();
    if r.summary.warnings.is_empty() && flagged.is_empty() {
        h.push_str("<p class=\"ok\">No warnings: every variant is a plausible car and no segment has a quality flag.</p>\n");
        return;
    }
    h.push_str("<h2>Warnings</h2>\n");
    for w in &r.summary.warnings {
        let _ = writeln!(
            h,
            "<div class=\"warn\"><b>{}</b>: {}</div>",
            escape(w.kind),
            escape(&w.message)
        );
    }
    for s in flagged {
        let _ = writeln!(
            h,
            "<div class=\"warn\"><b>segment {} [{}]</b> {:.1}–{:.1} s: {}</div>",
            s.segment,
            escape(&s.label),
            s.start_s,
            s.end_s,
            escape(&s.quality.join(", "))
        );
    }
}

fn verdict_table(h: &mut String, d: &crate::evaluate::design::Decision) {
    h.push_str(
        &super::decision_text(d)
            .lines()
            .filter(|l| l.contains("Pareto"))
            .map(|l| format!("<p>{}</p>\n", escape(l.trim())))
            .collect::<String>(),
    );
    h.push_str("<table><tr><th>k N/mm</th><th>c N·s/m</th><th>static sag mm</th><th>mean a_w m/s²</th><th class=\"l\">verdict</th></tr>\n");
    let text = super::decision_text(d);
    for v in &d.verdicts {
        let why = if v.chosen {
            "<b>chosen</b>".to_string()
        } else {
            let key = format!(
                "rejected {} N/mm / {} N·s/m: ",
                v.stiffness_n_per_mm, v.damping_ns_per_m
            );
            text.lines()
                .find_map(|l| l.trim().strip_prefix(&key).map(escape))
                .unwrap_or_default()
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.1}</td><td>{:.4}</td><td class=\"l\">{why}</td></tr>",
            v.stiffness_n_per_mm, v.damping_ns_per_m, v.static_sag_mm, v.mean_aw_mps2
        );
    }
    h.push_str("</table>\n");
}

fn tradeoff(r: &Report) -> Option<String> {
    let s = r.summary;
    let pts: Vec<(f64, f64)> = s
        .labels
        .iter()
        .flat_map(|l| l.variants.iter().map(|v| (v.blocks_to_failure, v.aw_mps2)))
        .filter(|(b, a)| b.is_finite() && *b > 0.0 && a.is_finite())
        .collect();
    if pts.is_empty() {
        return None;
    }
    let target = s.design.as_ref().map(|d| d.life_target_blocks);
    let bmin = pts
        .iter()
        .map(|p| p.0)
        .fold(f64::INFINITY, f64::min)
        .min(target.unwrap_or(f64::INFINITY));
    let bmax = pts
        .iter()
        .map(|p| p.0)
        .fold(0.0, f64::max)
        .max(target.unwrap_or(0.0));
    let amax = pts.iter().map(|p| p.1).fold(0.0, f64::max);
    let n_legend = s.labels.len() * dampers(r.cfg).len() + 2;
    let mut c = Chart::new(
        "Ride (a_w) against spring life, per road label",
        Axis::log(bmin, bmax, "blocks to failure (log)"),
        Axis::linear_from(0.0, amax * 1.1, "a_w (m/s²)"),
    )
    .with_height(60.0 + 18.0 * n_legend as f64);
    let bands = [
        (0.0, 0.315, "#e8f5e9", Comfort::NotUncomfortable),
        (0.315, 0.5, "#f1f8e9", Comfort::ALittleUncomfortable),
        (0.5, 0.8, "#fffde7", Comfort::FairlyUncomfortable),
        (0.8, 1.25, "#fff3e0", Comfort::Uncomfortable),
        (1.25, 2.0, "#fbe9e7", Comfort::VeryUncomfortable),
        (2.0, 1e9, "#ffebee", Comfort::ExtremelyUncomfortable),
    ];
    for (lo, hi, fill, cat) in bands {
        c.hband(lo, hi, fill, cat.label());
    }
    if let Some(t) = target {
        c.vline(t, "#b00020", &format!("target {t:.0e}"));
    }
    let nc = dampers(r.cfg).len();
    let nk = r.cfg.stiffness_n_per_mm.len();
    for (li, l) in s.labels.iter().enumerate() {
        for (ci, &cd) in dampers(r.cfg).iter().enumerate() {
            let vs = &l.variants[ci * nk..(ci + 1) * nk];
            let line: Vec<(f64, f64)> = vs
                .iter()
                .map(|v| (v.blocks_to_failure, v.aw_mps2))
                .collect();
            let col = color(li * nc + ci);
            c.line(None, col, &line, ci > 0);
            let p: Vec<(f64, f64, String)> = vs
                .iter()
                .map(|v| {
                    (
                        v.blocks_to_failure,
                        v.aw_mps2,
                        format!(
                            "{}: {} — a_w {:.3}, life {:.3e}",
                            l.label,
                            variant_name(v.stiffness_n_per_mm, cd),
                            v.aw_mps2,
                            v.blocks_to_failure
                        ),
                    )
                })
                .collect();
            c.points(
                Some(&format!("{} · {cd} N·s/m", l.label)),
                col,
                MARKERS[ci % 4],
                &p,
            );
        }
    }
    if let Some(i) = s.design.as_ref().and_then(|d| d.chosen) {
        for l in &s.labels {
            let v = &l.variants[i];
            c.highlight(
                v.blocks_to_failure,
                v.aw_mps2,
                &format!("chosen {} N/mm", v.stiffness_n_per_mm),
            );
        }
        c.legend(
            "chosen variant",
            "<circle cx=\"9\" cy=\"0\" r=\"7\" fill=\"none\" stroke=\"#000\" stroke-width=\"2\"/>",
        );
    }
    Some(c.finish())
}

fn comfort_legend() -> Option<String> {
    let mut c = Chart::new(
        "ISO 2631-1 Annex C comfort categories (a_w, m/s²)",
        Axis::linear_from(0.0, 2.5, "a_w (m/s²)"),
        Axis::linear_from(0.0, 1.0, ""),
    );
    let cats = [
        (0.0, 0.315, Comfort::NotUncomfortable),
        (0.315, 0.5, Comfort::ALittleUncomfortable),
        (0.5, 0.8, Comfort::FairlyUncomfortable),
        (0.8, 1.25, Comfort::Uncomfortable),
        (1.25, 2.0, Comfort::VeryUncomfortable),
        (2.0, 2.5, Comfort::ExtremelyUncomfortable),
    ];
    let fills = [
        "#a5d6a7", "#c5e1a5", "#fff59d", "#ffcc80", "#ffab91", "#ef9a9a",
    ];
    for (i, (lo, hi, cat)) in cats.iter().enumerate() {
        c.rect(*lo, *hi, 0.0, 1.0, fills[i], cat.label());
        c.legend(
            cat.label(),
            &format!(
                "<rect x=\"0\" y=\"-6\" width=\"18\" height=\"12\" fill=\"{}\"/>",
                fills[i]
            ),
        );
    }
    Some(c.with_height(200.0).finish())
}

/// The paper's settings: 350 kg, motion ratio 1, and the paper's road labels.
fn paper_settings(r: &Report) -> bool {
    r.cfg.sprung_mass_kg == 350.0
        && r.cfg.motion_ratio == 1.0
        && r.summary
            .labels
            .iter()
            .any(|l| l.label == "residential" || l.label == "rural")
}

fn paper_points() -> Vec<(f64, String, f64, f64)> {
    PAPER_TABLE2
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.first()?.parse().ok()?,
                f.get(1)?.to_string(),
                f.get(2)?.parse().ok()?,
                f.get(3)?.parse().ok()?,
            ))
        })
        .collect()
}

fn table2(r: &Report, life: bool, paper: bool) -> Option<String> {
    let s = r.summary;
    let l0 = s.labels.first()?;
    let nk = r.cfg.stiffness_n_per_mm.len();
    let nc = dampers(r.cfg).len();
    let val = |v: &LabelVariant| if life { v.blocks_to_failure } else { v.aw_mps2 };
    let mut ys: Vec<f64> = s
        .labels
        .iter()
        .flat_map(|l| l.variants.iter().map(val))
        .filter(|y| y.is_finite())
        .collect();
    let pp = if paper { paper_points() } else { Vec::new() };
    let pp: Vec<_> = pp
        .into_iter()
        .filter(|p| s.labels.iter().any(|l| l.label == p.1))
        .collect();
    ys.extend(pp.iter().map(|p| if life { p.3 } else { p.2 }));
    let fmin = l0
        .variants
        .iter()
        .map(|v| v.natural_frequency_hz)
        .fold(f64::INFINITY, f64::min)
        .min(if pp.is_empty() { f64::INFINITY } else { 0.92 });
    let fmax = l0
        .variants
        .iter()
        .map(|v| v.natural_frequency_hz)
        .fold(0.0, f64::max)
        .max(if pp.is_empty() { 0.0 } else { 1.45 });
    let ymin = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let ymax = ys.iter().copied().fold(0.0, f64::max);
    let target = s.design.as_ref().map(|d| d.life_target_blocks);
    let yaxis = if life {
        Axis::log(
            ymin.min(target.unwrap_or(f64::INFINITY)),
            ymax.max(target.unwrap_or(0.0)),
            "blocks to failure (log)",
        )
    } else {
        Axis::linear_from(0.0, ymax * 1.1, "a_w (m/s²)")
    };
    let n_legend = s.labels.len() * (nc + usize::from(!pp.is_empty()));
    let mut c = Chart::new(
        if life {
            "Spring life against natural frequency"
        } else {
            "Ride a_w against natural frequency"
        },
        Axis::linear(fmin, fmax, "natural frequency f_n (Hz)"),
        yaxis,
    )
    .with_height(60.0 + 18.0 * n_legend as f64);
    if life {
        if let Some(t) = target {
            c.hline(t, "#b00020", &format!("life target {t:.0e}"));
        }
    }
    for (li, l) in s.labels.iter().enumerate() {
        for (ci, &cd) in dampers(r.cfg).iter().enumerate() {
            let vs = &l.variants[ci * nk..(ci + 1) * nk];
            let col = color(li * nc + ci);
            let line: Vec<(f64, f64)> = vs
                .iter()
                .map(|v| (v.natural_frequency_hz, val(v)))
                .collect();
            c.line(None, col, &line, ci > 0);
            let p: Vec<(f64, f64, String)> = vs
                .iter()
                .map(|v| {
                    (
                        v.natural_frequency_hz,
                        val(v),
                        format!(
                            "{}: {} — {:.4e}",
                            l.label,
                            variant_name(v.stiffness_n_per_mm, cd),
                            val(v)
                        ),
                    )
                })
                .collect();
            c.points(
                Some(&format!("{} · {cd} N·s/m", l.label)),
                col,
                MARKERS[ci % 4],
                &p,
            );
        }
        let mine: Vec<(f64, f64, String)> = pp
            .iter()
            .filter(|p| p.1 == l.label)
            .map(|p| {
                (
                    p.0,
                    if life { p.3 } else { p.2 },
                    format!("paper {}: f_n {} Hz", p.1, p.0),
                )
            })
            .collect();
        if !mine.is_empty() {
            c.points(
                Some(&format!("paper · {}", l.label)),
                color(li * nc),
                Marker::Cross,
                &mine,
            );
        }
    }
    Some(c.finish())
}

fn table2_html(s: &DriveSummary) -> String {
    let mut t = String::from("<table><tr><th>f_n Hz</th><th>k N/mm</th><th>c N·s/m</th>");
    for l in &s.labels {
        let _ = write!(
            t,
            "<th>{0} a_w m/s²</th><th>{0} blocks</th>",
            escape(&l.label)
        );
    }
    t.push_str("</tr>\n");
    let n = s.labels.first().map_or(0, |l| l.variants.len());
    for i in 0..n {
        let v0 = &s.labels[0].variants[i];
        let _ = write!(
            t,
            "<tr><td>{:.3}</td><td>{}</td><td>{}</td>",
            v0.natural_frequency_hz, v0.stiffness_n_per_mm, v0.damping_ns_per_m
        );
        for l in &s.labels {
            let v = &l.variants[i];
            let _ = write!(
                t,
                "<td>{:.4}</td><td>{:.3e}</td>",
                v.aw_mps2, v.blocks_to_failure
            );
        }
        t.push_str("</tr>\n");
    }
    t.push_str("</table>\n");
    t
}

fn travel(r: &Report) -> Option<String> {
    let limit = r.cfg.travel_limit_mm;
    let sag = |k: f64| crate::evaluate::design::static_sag_mm(r.cfg.sprung_mass_kg, k);
    let ks = &r.cfg.stiffness_n_per_mm;
    let kmin = ks.iter().copied().fold(f64::INFINITY, f64::min);
    let kmax = ks.iter().copied().fold(0.0, f64::max);
    let smax = ks.iter().map(|&k| sag(k)).fold(limit, f64::max);
    let mut c = Chart::new(
        "Static sag m·g/k against the travel limit",
        Axis::linear(kmin, kmax, "spring rate k (N/mm)"),
        Axis::linear_from(0.0, smax * 1.1, "travel from free length (mm)"),
    );
    c.hline(limit, "#b00020", &format!("travel limit {limit} mm"));
    let p: Vec<(f64, f64, String)> = ks
        .iter()
        .map(|&k| (k, sag(k), format!("{k} N/mm: sag {:.1} mm", sag(k))))
        .collect();
    let line: Vec<(f64, f64)> = p.iter().map(|p| (p.0, p.1)).collect();
    c.line(None, color(0), &line, false);
    c.points(
        Some("static sag (any damper)"),
        color(0),
        Marker::Circle,
        &p,
    );
    Some(c.finish())
}

/// Drive-time end of each evaluated segment (evaluated segments concatenated).
fn evaluated<'a>(r: &Report<'a>) -> Vec<(&'a SegmentReport, f64)> {
    let mut t = 0.0;
    r.segments
        .iter()
        .filter(|s| s.evaluated)
        .map(|s| {
            t += s.end_s - s.start_s;
            (s, t)
        })
        .collect()
}

fn variant_legend_height(n: usize) -> f64 {
    60.0 + 18.0 * n as f64
}

fn damage_segments(r: &Report) -> Option<String> {
    let segs = evaluated(r);
    let nv = r.summary.drive.len();
    let ds: Vec<f64> = segs
        .iter()
        .flat_map(|(s, _)| s.variants.iter().map(|v| v.damage))
        .filter(|d| *d > 0.0 && d.is_finite())
        .collect();
    if ds.is_empty() {
        return None;
    }
    let mut c = Chart::new(
        "Damage per segment and variant",
        Axis::linear(
            segs[0].0.segment as f64,
            segs[segs.len() - 1].0.segment as f64,
            "segment",
        ),
        Axis::log(
            ds.iter().copied().fold(f64::INFINITY, f64::min),
            ds.iter().copied().fold(0.0, f64::max),
            "damage per segment (log)",
        ),
    )
    .with_height(variant_legend_height(nv));
    for i in 0..nv {
        let d = &r.summary.drive[i];
        let p: Vec<(f64, f64, String)> = segs
            .iter()
            .map(|(s, _)| {
                (
                    s.segment as f64,
                    s.variants[i].damage,
                    format!(
                        "segment {} [{}] {}: {:.3e}",
                        s.segment,
                        s.label,
                        variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m),
                        s.variants[i].damage
                    ),
                )
            })
            .collect();
        let line: Vec<(f64, f64)> = p.iter().map(|p| (p.0, p.1)).collect();
        c.line(None, color(i), &line, false);
        c.points(
            Some(&variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)),
            color(i),
            MARKERS[(i / 10) % 4],
            &p,
        );
    }
    Some(c.finish())
}

fn damage_cumulative(r: &Report) -> Option<String> {
    let segs = evaluated(r);
    let nv = r.summary.drive.len();
    if segs.is_empty() || nv == 0 {
        return None;
    }
    let cum: Vec<Vec<(f64, f64)>> = (0..nv)
        .map(|i| {
            let mut acc = 0.0;
            segs.iter()
                .map(|(s, t)| {
                    acc += s.variants[i].damage;
                    (*t, acc)
                })
                .collect()
        })
        .collect();
    let all: Vec<f64> = cum
        .iter()
        .flatten()
        .map(|p| p.1)
        .filter(|d| *d > 0.0)
        .collect();
    if all.is_empty() {
        return None;
    }
    let tmax = segs[segs.len() - 1].1;
    let mut c = Chart::new(
        "Cumulative damage over the drive",
        Axis::linear_from(0.0, tmax, "evaluated drive time (s)"),
        Axis::log(
            all.iter().copied().fold(f64::INFINITY, f64::min),
            all.iter().copied().fold(0.0, f64::max),
            "cumulative damage (log)",
        ),
    )
    .with_height(variant_legend_height(nv));
    for (i, pts) in cum.iter().enumerate() {
        let d = &r.summary.drive[i];
        let mut line = vec![(0.0, f64::NAN)];
        line.extend(pts.iter().copied());
        c.line(
            Some(&variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)),
            color(i),
            pts,
            i >= 10,
        );
    }
    Some(c.finish())
}

fn whole_drive_table(h: &mut String, s: &DriveSummary) {
    h.push_str("<table><tr><th>k N/mm</th><th>c N·s/m</th><th>f_n Hz</th><th>cycles</th><th>drive damage</th><th>drives to failure</th></tr>\n");
    for d in &s.drive {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.1}</td><td>{:.3e}</td><td>{:.3e}</td></tr>",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.natural_frequency_hz, d.cycles, d.damage, d.blocks_to_failure
        );
    }
    h.push_str("</table>\n<p>Whole drive: one continuous chain per variant, the rainflow residue carried across segments.</p>\n");
}

fn matrix(r: &Report) -> Option<String> {
    let d = r.detail?;
    let m = &d.matrix;
    if m.cells.is_empty() {
        return None;
    }
    let (wr, wm) = (m.range_bin_mpa, m.mean_bin_mpa);
    let rmax = m
        .cells
        .iter()
        .map(|c| (c.0 .0 + 1) as f64 * wr)
        .fold(0.0, f64::max);
    let mmin = m
        .cells
        .iter()
        .map(|c| c.0 .1 as f64 * wm)
        .fold(f64::INFINITY, f64::min);
    let mmax = m
        .cells
        .iter()
        .map(|c| (c.0 .1 + 1) as f64 * wm)
        .fold(f64::NEG_INFINITY, f64::max);
    let cmax = m.cells.iter().map(|c| c.1).fold(0.0, f64::max);
    let mut c = Chart::new(
        &format!(
            "Rainflow range–mean matrix, {}",
            variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)
        ),
        Axis::linear(mmin, mmax, "mean stress (MPa)"),
        Axis::linear_from(0.0, rmax, "stress range (MPa)"),
    );
    // Colour by log10(count) from 0.5 (a half cycle) to the maximum.
    let shade = |n: f64| {
        let f = ((n.max(0.5) / 0.5).log10() / (cmax / 0.5).log10().max(1e-9)).clamp(0.0, 1.0);
        let r = (255.0 - f * 225.0) as u8;
        let g = (255.0 - f * 160.0) as u8;
        let b = (255.0 - f * 75.0) as u8;
        format!("#{r:02x}{g:02x}{b:02x}")
    };
    for ((i, j), n) in &m.cells {
        let (r0, m0) = (*i as f64 * wr, *j as f64 * wm);
        c.rect(
            m0,
            m0 + wm,
            r0,
            r0 + wr,
            &shade(*n),
            &format!(
                "range {r0}–{} MPa, mean {m0}–{} MPa: {n} cycles",
                r0 + wr,
                m0 + wm
            ),
        );
    }
    for (label, n) in [("0.5 cycle", 0.5), ("max", cmax)] {
        c.legend(
            &format!("{label} ({n})"),
            &format!(
                "<rect x=\"0\" y=\"-6\" width=\"18\" height=\"12\" fill=\"{}\" stroke=\"#888\"/>",
                shade(n)
            ),
        );
    }
    Some(c.finish())
}

fn histograms(r: &Report) -> Option<String> {
    let segs = evaluated(r);
    let nv = r.summary.drive.len();
    let first = segs.first()?.0.variants.first()?;
    let w = first.stress_range_histogram.bin_width_mpa;
    let nb = first.stress_range_histogram.counts.len();
    let sums: Vec<Vec<f64>> = (0..nv)
        .map(|i| {
            let mut acc = vec![0.0; nb];
            for (s, _) in &segs {
                for (a, c) in acc
                    .iter_mut()
                    .zip(&s.variants[i].stress_range_histogram.counts)
                {
                    *a += c;
                }
            }
            acc
        })
        .collect();
    let last = sums
        .iter()
        .filter_map(|v| v.iter().rposition(|&c| c > 0.0))
        .max()?;
    let cmax = sums.iter().flatten().copied().fold(0.0, f64::max);
    let mut c = Chart::new(
        "Stress-range histograms (rainflow, all segments)",
        Axis::linear_from(0.0, (last + 1) as f64 * w, "nominal stress range (MPa)"),
        Axis::log(0.1, cmax, "cycles per bin (log)"),
    )
    .with_height(variant_legend_height(nv));
    for (i, v) in sums.iter().enumerate() {
        let d = &r.summary.drive[i];
        // Step outline up to this variant's last counted bin; empty bins drop to the floor.
        let mine = v.iter().rposition(|&c| c > 0.0).unwrap_or(0);
        let mut pts = Vec::new();
        for (b, &n) in v.iter().enumerate().take(mine + 1) {
            let y = if n > 0.0 { n } else { 0.1 };
            pts.push((b as f64 * w, y));
            pts.push(((b + 1) as f64 * w, y));
        }
        c.line(
            Some(&variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)),
            color(i),
            &pts,
            i >= 10,
        );
    }
    Some(c.finish())
}

/// One label's averaged PSD: label, (frequency Hz, PSD) points, segments averaged.
type LabelPsd = (String, Vec<(f64, f64)>, usize);

fn psd(r: &Report) -> Option<String> {
    let mut per_label: Vec<LabelPsd> = Vec::new();
    for s in r
        .segments
        .iter()
        .filter(|s| s.evaluated && !s.plots.psd.is_empty())
    {
        match per_label.iter_mut().find(|l| l.0 == s.label) {
            Some(l) if l.1.len() == s.plots.psd.len() => {
                for (a, b) in l.1.iter_mut().zip(&s.plots.psd) {
                    a.1 += b.1;
                }
                l.2 += 1;
            }
            Some(_) => {}
            None => per_label.push((s.label.clone(), s.plots.psd.clone(), 1)),
        }
    }
    let series: Vec<(String, Vec<(f64, f64)>)> = per_label
        .into_iter()
        .map(|(l, p, n)| {
            (
                l,
                p.into_iter()
                    .filter(|(f, v)| *f >= PSD_MIN_HZ && *f <= PSD_MAX_HZ && *v > 0.0)
                    .map(|(f, v)| (f, v / n as f64))
                    .collect(),
            )
        })
        .filter(|s: &(String, Vec<(f64, f64)>)| s.1.len() >= 2)
        .collect();
    if series.is_empty() {
        return None;
    }
    let vals: Vec<f64> = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .collect();
    let mut c = Chart::new(
        "Input PSD (lower-arm acceleration) and the ISO 2631-1 weighting",
        Axis::log(PSD_MIN_HZ, PSD_MAX_HZ, "frequency (Hz, log)"),
        Axis::log(
            vals.iter().copied().fold(f64::INFINITY, f64::min),
            vals.iter().copied().fold(0.0, f64::max),
            "PSD ((m/s²)²/Hz, log)",
        ),
    )
    .with_y2(Axis::log(0.01, 2.0, "weighting |W(f)| (log)"))
    .with_height(variant_legend_height(series.len() + 1));
    for (i, (l, p)) in series.iter().enumerate() {
        c.line(Some(&format!("PSD {l}")), color(i), p, false);
    }
    if let Ok(w) = WeightingFilter::new(r.cfg.weighting, r.sample_rate_hz) {
        let pts: Vec<(f64, f64)> = (0..=200)
            .map(|i| {
                let f = PSD_MIN_HZ * (PSD_MAX_HZ / PSD_MIN_HZ).powf(i as f64 / 200.0);
                (f, w.magnitude(f))
            })
            .collect();
        c.line_on(
            Some(&format!("|W| ({:?})", r.cfg.weighting)),
            "#000",
            &pts,
            true,
            true,
        );
    }
    Some(c.finish())
}

fn running(r: &Report) -> Option<String> {
    let d = r.detail?;
    if d.running_rms.len() < 2 {
        return None;
    }
    // At most ~1500 points: the maximum of each group, so peaks (the MTVV) stay visible.
    let step = d.running_rms.len().div_ceil(1500);
    let pts: Vec<(f64, f64)> = d
        .running_rms
        .chunks(step)
        .map(|ch| {
            ch.iter()
                .copied()
                .fold((ch[0].0, 0.0f64), |a, b| (a.0, a.1.max(b.1)))
        })
        .collect();
    let tmax = pts[pts.len() - 1].0;
    let mut c = Chart::new(
        &format!(
            "Running r.m.s. (1 s), {}",
            variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)
        ),
        Axis::linear_from(0.0, tmax, "drive time (s)"),
        Axis::linear_from(0.0, d.mtvv_mps2 * 1.15, "running r.m.s. a_w(t) (m/s²)"),
    );
    c.line(Some("running r.m.s."), color(0), &pts, false);
    c.hline(
        d.mtvv_mps2,
        "#b00020",
        &format!("MTVV {:.3} m/s²", d.mtvv_mps2),
    );
    c.highlight(
        d.mtvv_time_s,
        d.mtvv_mps2,
        &format!("MTVV at {:.1} s", d.mtvv_time_s),
    );
    Some(c.finish())
}

fn segments_html(h: &mut String, r: &Report) {
    h.push_str("<h2>Segments and quality</h2>\n<table><tr><th>#</th><th class=\"l\">label</th><th>start s</th><th>end s</th><th>samples</th><th>gaps</th><th>missing</th><th>input rms m/s²</th><th>kurtosis</th><th>crest</th><th>PSD peak Hz</th><th class=\"l\">quality flags</th></tr>\n");
    for s in r.segments {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"l\">{}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.2}</td><td>{:.2}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            s.segment,
            escape(&s.label),
            s.start_s,
            s.end_s,
            s.samples,
            s.gaps,
            s.missing_samples,
            s.input.rms_mps2,
            s.input.kurtosis,
            s.input.crest_factor,
            s.input.psd_peak_hz.map_or("–".into(), |f| format!("{f:.2}")),
            if s.quality.is_empty() { "none".into() } else { escape(&s.quality.join(", ")) }
        );
    }
    h.push_str("</table>\n");
}

fn inputs_html(h: &mut String, r: &Report) {
    h.push_str("<h2>Inputs</h2>\n<table><tr><th class=\"l\">file</th><th>samples</th><th>duration s</th><th>sample rate Hz</th><th class=\"l\">SHA-256</th></tr>\n");
    for i in r.inputs {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{:.3}</td><td>{}</td><td class=\"l\"><code>{}</code></td></tr>",
            escape(&i.path),
            i.samples,
            i.duration_s,
            i.sample_rate_hz,
            i.sha256
        );
    }
    h.push_str("</table>\n");
}
