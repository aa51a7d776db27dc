//! The HTML report for durability engineers: one self-contained file (inline CSS and SVG, no
//! script, no external resources) that prints to PDF from a browser.
//!
//! Contents: the design decision and the ride–life trade-off (a_w against blocks to failure per
//! road label, the life-target line, ISO 2631-1 Annex C comfort bands, the chosen variant
//! ringed); Table 2 as figures per damper, with the paper's points overlaid when the settings
//! are the paper's; travel (static sag and the dynamic deflection range) against the limit; damage per segment and cumulative
//! damage over the drive per variant; the rainflow range–mean matrix of the chosen variant;
//! stress-range histograms of every variant; the input PSD (log–log to 80 Hz) with the Wk
//! weighting; the running r.m.s. against time with the MTVV; every warning and quality flag;
//! the inputs (file, samples, duration, rate, SHA-256) and every setting.
//!
//! This module is the markup only: the data it draws is prepared by [`super::view`]
//! ([`ReportView`]).

use std::fmt::Write as _;

use super::svg::{color, escape, Axis, Chart, Marker};
use super::view::{
    ComfortView, DamperSeries, DesignView, ReportView, Table2View, TradeoffView, PSD_MAX_HZ,
    PSD_MIN_HZ,
};
pub use super::view::{InputInfo, Report};
use crate::iso2631::Comfort;
use crate::Named;

/// Figure ids, in page order (the browser test checks each has drawn data); the two maps only
/// where the inputs have GPS (the bundled fixtures do).
pub const FIGURES: [&str; 15] = [
    "fig-tradeoff",
    "fig-table2-aw",
    "fig-table2-life",
    "fig-travel",
    "fig-map-sections",
    "fig-map-damage",
    "fig-damage-segments",
    "fig-damage-cumulative",
    "fig-rainflow-matrix",
    "fig-level-crossings",
    "fig-stress-histograms",
    "fig-psd",
    "fig-running-rms",
    "fig-comfort-bands",
    "fig-input-qa",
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
    html(&ReportView::new(r))
}

/// The markup of a prepared report.
pub fn html(v: &ReportView) -> String {
    let s = v.summary;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width\">\
         <title>springride report</title><style>{CSS}</style></head><body>\n\
         <h1>springride: spring and damper choice from a test drive</h1>\n"
    );
    let _ = writeln!(
        h,
        "<p>{} samples ({:.1} s at {} Hz) in {} segments, {} variants ({} springs × {} dampers). \
         a_w: ISO 2631-1 Wk-weighted r.m.s. of the sprung-mass acceleration of a quarter car driven \
         by the measured lower-arm acceleration; life: blocks to failure of the coil spring \
         (rainflow, {:?} local model, {:?} life, Miner), a block being all segments of a road label.</p>",
        s.samples,
        v.duration_s,
        v.sample_rate_hz,
        s.segments,
        s.drive.len(),
        v.springs,
        v.dampers,
        v.cfg.local,
        v.cfg.life_model,
    );
    warnings_html(&mut h, v);
    h.push_str("<h2>Design decision</h2>\n");
    match &v.design {
        Some(dv) => {
            let d = dv.decision;
            let cls = if d.chosen.is_some() { "ok" } else { "warn" };
            let _ = writeln!(
                h,
                "<div class=\"{cls}\">{}</div>",
                match (d.chosen_stiffness_n_per_mm, d.chosen_damping_ns_per_m, d.chosen_mean_aw_mps2) {
                    (Some(k), Some(c), Some(aw)) => format!(
                        "<b>Build {k} N/mm with {c} N·s/m</b>: the lowest mean a_w ({aw:.3} m/s²) among the \
                         variants that reach {} on every road label and stay within {} mm of travel.",
                        d.target_text(), d.travel_limit_mm
                    ),
                    _ => format!(
                        "<b>No variant</b> reaches {} on every road label within {} mm of travel.",
                        d.target_text(), d.travel_limit_mm
                    ),
                }
            );
            verdict_table(&mut h, dv);
        }
        None => h.push_str(
            "<p class=\"warn\">No life target set (<code>--life-target-blocks</code> / \
             <code>life_target_blocks</code>): no decision, only the trade-off.</p>\n",
        ),
    }
    fig(&mut h, "fig-tradeoff", v.tradeoff.as_ref().map(|t| tradeoff(v, t)), "Ride against durability per road label and damper. \
        Dashed vertical: the life target. Shaded: ISO 2631-1 Annex C comfort categories (lower bounds \
        0.315, 0.5, 0.8, 1.25, 2 m/s²). Ring: the chosen variant. Better is up-right for life, down for ride.");
    fig(
        &mut h,
        "fig-comfort-bands",
        Some(comfort_bands(&v.comfort)),
        "ISO 2631-1:1997 Annex C: likely reactions to the weighted r.m.s. a_w (m/s²), with the \
         standard's overlapping ranges: < 0.315 not uncomfortable, 0.315–0.63 a little, 0.5–1 fairly, \
         0.8–1.6 uncomfortable, 1.25–2.5 very, > 2 extremely uncomfortable. Bottom rows: this drive's \
         a_w of every variant per road label (ring: the chosen variant). The JSON's comfort field and \
         the trade-off shading give an a_w in an overlap the harsher reaction (a category starts at its \
         lower bound).",
    );

    h.push_str("<h2>Table 2: ride and life against natural frequency</h2>\n");
    let note = if v.paper {
        " Crosses: the paper's Table 2 (fixtures/paper_table2.csv)."
    } else {
        " (The paper's points are overlaid only with the paper's settings: 350 kg, motion ratio 1, labels residential/rural.)"
    };
    fig(
        &mut h,
        "fig-table2-aw",
        v.table2_aw.as_ref().map(|t| table2(v, t)),
        &format!("a_w per label and damper.{note}"),
    );
    fig(
        &mut h,
        "fig-table2-life",
        v.table2_life.as_ref().map(|t| table2(v, t)),
        &format!("Blocks to failure per label and damper; dashed: the life target.{note}"),
    );
    h.push_str(&table2_html(v));

    h.push_str("<h2>Suspension travel</h2>\n");
    fig(
        &mut h,
        "fig-travel",
        travel(v),
        "Spring travel from its free length per variant: the bar spans static sag + the smallest to \
        static sag + the largest dynamic deflection over all evaluated segments (compression \
        positive); diamond: the static sag m·g/k; dashed: the travel limit (bump stop). Crosses: \
        variants that touched the bump stop (contacts in the tooltip); a variant whose sag is above \
        the line sits on the bump stop at rest.",
    );

    if v.map.is_some() {
        h.push_str("<h2>Where the car was</h2>\n");
        fig(
            &mut h,
            "fig-map-sections",
            map_sections(v),
            "The GPS track of every segment (east and north from the track's centre, equal scale; \
            no map tiles), coloured by route section (or road label).",
        );
        fig(
            &mut h,
            "fig-map-damage",
            map_damage(v),
            "The same track coloured by the damage rate (Miner damage per km, log scale) of the \
            variant named in the title; grey: segments without a distance.",
        );
    }

    h.push_str("<h2>Damage</h2>\n");
    fig(
        &mut h,
        "fig-damage-segments",
        damage_segments(v),
        "Miner damage of each segment (an independent block) per variant.",
    );
    fig(
        &mut h,
        "fig-damage-cumulative",
        damage_cumulative(v),
        "Cumulative damage over the drive per variant \
        (segments in drive order; x = end of the segment on the concatenated evaluated time).",
    );
    whole_drive_table(&mut h, v);

    h.push_str("<h2>Rainflow</h2>\n");
    let caption = match v.detail {
        Some(d) => format!(
            "Range–mean matrix of the nominal spring stress over the whole drive, {} N/mm / {} N·s/m \
             ({:.1} cycles, {} MPa bins, residue closed as configured).",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.matrix.cycles, d.matrix.range_bin_mpa
        ),
        None => "No drive detail (no variant evaluated).".into(),
    };
    fig(&mut h, "fig-rainflow-matrix", matrix(v), &caption);
    fig(
        &mut h,
        "fig-level-crossings",
        level_crossings(v),
        "Level crossings of the spring force over the drive (ASTM E1049-85 §5.1.1: rising \
         crossings of the levels at or above the reference, the static force, falling ones \
         below it; the segments' counts summed) of the detailed variant, with its \
         damage-equivalent load; the full spectra of every variant are in spectra.parquet.",
    );
    fig(
        &mut h,
        "fig-stress-histograms",
        histograms(v),
        "Stress-range histograms (all segments summed) of every variant.",
    );

    h.push_str("<h2>Input and ride over time</h2>\n");
    fig(&mut h, "fig-psd", psd(v), "Welch PSD of the measured lower-arm acceleration per road label \
        (mean over its segments), log–log to 80 Hz; right axis: the ISO 2631-1 weighting |W(f)| used for a_w.");
    let caption = match v.detail {
        Some(d) => format!(
            "ISO 2631-1 running r.m.s. (1 s) of the weighted sprung-mass acceleration, {} N/mm / {} N·s/m, \
             over the drive (inputs concatenated; max per 0.1 s). MTVV {:.3} m/s² at {:.1} s.",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.mtvv_mps2, d.mtvv_time_s
        ),
        None => "No drive detail.".into(),
    };
    fig(&mut h, "fig-running-rms", running(v), &caption);

    segments_html(&mut h, v);
    qa_html(&mut h, v);
    inputs_html(&mut h, v);
    let _ = writeln!(
        h,
        "<h2>Settings</h2>\n<pre>{}</pre>\n<p>springride {}</p></body></html>",
        escape(v.settings_toml),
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

const MARKERS: [Marker; 4] = [
    Marker::Circle,
    Marker::Square,
    Marker::Diamond,
    Marker::Cross,
];

fn warnings_html(h: &mut String, v: &ReportView) {
    if v.warnings.is_empty() && v.flagged.is_empty() {
        h.push_str("<p class=\"ok\">No warnings: every variant is a plausible car and no segment has a quality flag.</p>\n");
        return;
    }
    h.push_str("<h2>Warnings</h2>\n");
    for w in v.warnings {
        let _ = writeln!(
            h,
            "<div class=\"warn\"><b>{}</b>: {}</div>",
            escape(w.kind),
            escape(&w.message)
        );
    }
    for s in &v.flagged {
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

fn verdict_table(h: &mut String, d: &DesignView) {
    for line in &d.pareto {
        let _ = writeln!(h, "<p>{}</p>", escape(line));
    }
    h.push_str("<table><tr><th>k N/mm</th><th>c N·s/m</th><th>static sag mm</th><th>max compression mm</th><th>travel used mm</th><th>bump-stop contacts</th><th>mean a_w m/s²</th><th class=\"l\">verdict</th></tr>\n");
    for (v, why) in &d.verdicts {
        let why = match why {
            None => "<b>chosen</b>".to_string(),
            Some(why) => escape(why),
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.1}</td><td>{}</td><td>{:.1}</td><td>{}</td><td>{:.4}</td><td class=\"l\">{why}</td></tr>",
            v.stiffness_n_per_mm,
            v.damping_ns_per_m,
            v.static_sag_mm,
            v.max_compression_mm.map_or("–".into(), |x| format!("{x:.1}")),
            v.travel_used_mm,
            v.bump_stop_contacts.map_or("–".into(), |n| n.to_string()),
            v.mean_aw_mps2
        );
    }
    h.push_str("</table>\n");
}

/// A damper series' colour, marker and dashing (labels × dampers colours, a marker per damper).
fn series_style(view: &ReportView, s: &DamperSeries) -> (&'static str, Marker, bool) {
    (
        color(s.label_index * view.dampers + s.damper),
        MARKERS[s.damper % 4],
        s.damper > 0,
    )
}

fn tradeoff(view: &ReportView, t: &TradeoffView) -> String {
    let n_legend = view.summary.labels.len() * view.dampers + 2;
    let mut c = Chart::new(
        "Ride (a_w) against spring life, per road label",
        Axis::log(t.blocks.min, t.blocks.max, "blocks to failure (log)"),
        Axis::linear_from(0.0, t.aw_max_mps2 * 1.1, "a_w (m/s²)"),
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
    if let Some(t) = t.life_target_blocks {
        c.vline(t, "#b00020", &format!("target {t:.0e}"));
    }
    for s in &t.series {
        let (col, marker, dashed) = series_style(view, s);
        let cd = s.damping_ns_per_m;
        let line: Vec<(f64, f64)> = s
            .variants
            .iter()
            .map(|v| (v.blocks_to_failure, v.aw_mps2))
            .collect();
        c.line(None, col, &line, dashed);
        let p: Vec<(f64, f64, String)> = s
            .variants
            .iter()
            .map(|v| {
                (
                    v.blocks_to_failure,
                    v.aw_mps2,
                    format!(
                        "{}: {} — a_w {:.3}, life {:.3e}",
                        s.label,
                        variant_name(v.stiffness_n_per_mm, cd),
                        v.aw_mps2,
                        v.blocks_to_failure
                    ),
                )
            })
            .collect();
        c.points(Some(&format!("{} · {cd} N·s/m", s.label)), col, marker, &p);
    }
    // The three-objective front (a_w, life, travel used): ringed in grey.
    if let Some(d) = &view.summary.design {
        let mut first = true;
        for (f, l) in d.pareto_aw_life_travel.iter().zip(&view.summary.labels) {
            let pts: Vec<(f64, f64, String)> = f
                .variants
                .iter()
                .filter_map(|&i| l.variants.get(i))
                .map(|v| {
                    let travel = d
                        .verdicts
                        .get(v.variant.index)
                        .map_or(f64::NAN, |x| x.travel_used_mm);
                    (
                        v.blocks_to_failure,
                        v.aw_mps2,
                        format!(
                            "{}: {} on the a_w–life–travel front (travel used {travel:.0} mm)",
                            l.label,
                            variant_name(v.stiffness_n_per_mm, v.damping_ns_per_m)
                        ),
                    )
                })
                .collect();
            let label = first.then_some("on the a_w–life–travel front");
            c.points(label, "#777", Marker::Square, &pts);
            first = false;
        }
    }
    if view.chosen().is_some() {
        for v in &t.chosen {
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
    c.finish()
}

/// ISO 2631-1:1997 Annex C: the reactions and their (overlapping) a_w ranges, m/s² (`None` =
/// open-ended).
const ANNEX_C: [(Comfort, f64, Option<f64>, &str); 6] = [
    (Comfort::NotUncomfortable, 0.0, Some(0.315), "< 0.315"),
    (
        Comfort::ALittleUncomfortable,
        0.315,
        Some(0.63),
        "0.315–0.63",
    ),
    (Comfort::FairlyUncomfortable, 0.5, Some(1.0), "0.5–1"),
    (Comfort::Uncomfortable, 0.8, Some(1.6), "0.8–1.6"),
    (Comfort::VeryUncomfortable, 1.25, Some(2.5), "1.25–2.5"),
    (Comfort::ExtremelyUncomfortable, 2.0, None, "> 2"),
];

/// The Annex C ranges as one bar per reaction on an a_w axis (overlapping as in the standard),
/// with this drive's a_w of every variant per road label in rows below them.
fn comfort_bands(v: &ComfortView) -> String {
    const ROW_PX: f64 = 30.0;
    let xmax = v.aw_axis_max_mps2;
    let nl = v.rows.len();
    let rows = nl + ANNEX_C.len();
    let mut c = Chart::new(
        "ISO 2631-1 Annex C comfort reactions against a_w",
        Axis::linear_from(0.0, xmax, "frequency-weighted r.m.s. a_w (m/s²)"),
        Axis::rows(rows, "reaction / road label"),
    )
    .with_height((ROW_PX * rows as f64 + 82.0).max(variant_legend_height(nl + 1)));
    let fills = [
        "#a5d6a7", "#c5e1a5", "#fff59d", "#ffcc80", "#ffab91", "#ef9a9a",
    ];
    let plot_px = c.px(xmax) - c.px(0.0);
    c.mark_class("comfort-band");
    for (i, (cat, lo, hi, range)) in ANNEX_C.iter().enumerate() {
        let row = (nl + i) as f64;
        // Open-ended: to the plot's right edge (the axis pads 5 %).
        let hi_x = hi.unwrap_or(xmax * 1.05);
        c.rect(
            *lo,
            hi_x,
            row - 0.35,
            row + 0.35,
            fills[i],
            &format!("ISO 2631-1 Annex C: {} ({range} m/s²)", cat.label()),
        );
        // The row's name beside its bar: right of it where it fits, else left of it.
        let text = format!("{} ({range} m/s²)", cat.label());
        let need_px = 6.8 * text.chars().count() as f64 + 8.0;
        let right_px = plot_px * (1.0 - hi_x / xmax);
        if hi.is_some() && right_px >= need_px {
            c.text(hi_x + 6.0 * xmax / plot_px, row, "start", &text);
        } else {
            c.text(lo - 6.0 * xmax / plot_px, row, "end", &text);
        }
    }
    c.mark_class("comfort-aw");
    for (li, l) in v.rows.iter().enumerate() {
        let row = li as f64;
        let pts: Vec<(f64, f64, String)> = l
            .variants
            .iter()
            .map(|v| {
                (
                    v.aw_mps2,
                    row,
                    format!(
                        "{}: {} — a_w {:.3} m/s², {}",
                        l.label,
                        variant_name(v.stiffness_n_per_mm, v.damping_ns_per_m),
                        v.aw_mps2,
                        Comfort::from_aw(v.aw_mps2).label()
                    ),
                )
            })
            .collect();
        c.points(
            Some(&format!("{}: a_w per variant", l.label)),
            color(li),
            Marker::Circle,
            &pts,
        );
        c.text(l.aw_max_mps2 + 12.0 * xmax / plot_px, row, "start", l.label);
        if let Some(v) = l.chosen {
            c.highlight(v.aw_mps2, row, "");
        }
    }
    c.mark_class("");
    c.finish()
}

fn table2(view: &ReportView, t: &Table2View) -> String {
    let s = view.summary;
    let yaxis = if t.life {
        Axis::log(t.value.min, t.value.max, "blocks to failure (log)")
    } else {
        Axis::linear_from(t.value.min, t.value.max, "a_w (m/s²)")
    };
    let n_legend = s.labels.len() * (view.dampers + usize::from(t.any_paper));
    let mut c = Chart::new(
        if t.life {
            "Spring life against natural frequency"
        } else {
            "Ride a_w against natural frequency"
        },
        Axis::linear(
            t.natural_frequency_hz.min,
            t.natural_frequency_hz.max,
            "natural frequency f_n (Hz)",
        ),
        yaxis,
    )
    .with_height(60.0 + 18.0 * n_legend as f64);
    if t.life {
        if let Some(target) = t.life_target_blocks {
            c.hline(target, "#b00020", &format!("life target {target:.0e}"));
        }
    }
    for (li, paper) in &t.paper {
        for ds in t.series.iter().filter(|ds| ds.label_index == *li) {
            let (col, marker, dashed) = series_style(view, ds);
            let cd = ds.damping_ns_per_m;
            let line: Vec<(f64, f64)> = ds
                .variants
                .iter()
                .map(|v| (v.natural_frequency_hz, t.value(v)))
                .collect();
            c.line(None, col, &line, dashed);
            let p: Vec<(f64, f64, String)> = ds
                .variants
                .iter()
                .map(|v| {
                    (
                        v.natural_frequency_hz,
                        t.value(v),
                        format!(
                            "{}: {} — {:.4e}",
                            ds.label,
                            variant_name(v.stiffness_n_per_mm, cd),
                            t.value(v)
                        ),
                    )
                })
                .collect();
            c.points(Some(&format!("{} · {cd} N·s/m", ds.label)), col, marker, &p);
        }
        let mine: Vec<(f64, f64, String)> = paper
            .iter()
            .map(|p| {
                (
                    p.natural_frequency_hz,
                    t.paper_value(p),
                    format!("paper {}: f_n {} Hz", p.road, p.natural_frequency_hz),
                )
            })
            .collect();
        if !mine.is_empty() {
            c.points(
                Some(&format!("paper · {}", s.labels[*li].label)),
                color(li * view.dampers),
                Marker::Cross,
                &mine,
            );
        }
    }
    c.finish()
}

fn table2_html(v: &ReportView) -> String {
    let s = v.summary;
    let mut t = String::from("<table><tr><th>f_n Hz</th><th>k N/mm</th><th>c N·s/m</th>");
    for l in &s.labels {
        let _ = write!(
            t,
            "<th>{0} a_w m/s²</th><th>{0} blocks</th>",
            escape(&l.label)
        );
    }
    t.push_str("</tr>\n");
    if let Some(l0) = s.labels.first() {
        for v0 in &l0.variants {
            let _ = write!(
                t,
                "<tr><td>{:.3}</td><td>{}</td><td>{}</td>",
                v0.natural_frequency_hz, v0.stiffness_n_per_mm, v0.damping_ns_per_m
            );
            for l in &s.labels {
                let v = &l.variants[v0.variant.index];
                let _ = write!(
                    t,
                    "<td>{:.4}</td><td>{:.3e}</td>",
                    v.aw_mps2, v.blocks_to_failure
                );
            }
            t.push_str("</tr>\n");
        }
    }
    t.push_str("</table>\n");
    t
}

/// Per variant: static sag, and sag + the deflection range over the drive, against the limit.
fn travel(view: &ReportView) -> Option<String> {
    let t = view.travel.as_ref()?;
    let limit = t.limit_mm;
    let bar = t.bar;
    let mut c = Chart::new(
        "Spring travel (static sag + dynamic deflection) against the travel limit",
        Axis::linear(t.stiffness.min, t.stiffness.max, "spring rate k (N/mm)"),
        Axis::linear_from(
            0.0,
            t.top_mm * 1.08,
            "travel from the spring's free length (mm)",
        ),
    )
    .with_height(variant_legend_height(t.dampers_ns_per_m.len().max(1) + 3));
    c.hline(limit, "#b00020", &format!("travel limit {limit} mm"));
    c.mark_class("travel-range");
    for (ci, &cd) in t.dampers_ns_per_m.iter().enumerate() {
        let mut any = false;
        for v in t.variants.iter().filter(|v| v.damper == ci) {
            let (Some((lo, hi)), Some((t_lo, t_hi))) = (v.deflection_mm, v.travel_mm) else {
                continue;
            };
            any = true;
            c.rect(
                v.x - bar * 0.45,
                v.x + bar * 0.45,
                t_lo,
                t_hi,
                color(ci),
                &format!(
                    "{}: sag {:.1} mm, deflection {:.1} … {:.1} mm → travel {:.1} … {:.1} mm of {limit} mm, {} bump-stop contacts",
                    variant_name(v.stiffness_n_per_mm, cd),
                    v.static_sag_mm,
                    lo,
                    hi,
                    t_lo,
                    t_hi,
                    v.bump_stop_contacts
                ),
            );
        }
        if any {
            c.legend(
                &format!("sag + deflection · {cd} N·s/m"),
                &format!(
                    "<rect x=\"0\" y=\"-6\" width=\"18\" height=\"12\" fill=\"{}\"/>",
                    color(ci)
                ),
            );
        }
    }
    c.mark_class("travel-sag");
    let sag: Vec<(f64, f64, String)> = t
        .variants
        .iter()
        .map(|v| {
            (
                v.x,
                v.static_sag_mm,
                format!(
                    "{}: static sag m·g/k {:.1} mm",
                    variant_name(v.stiffness_n_per_mm, v.damping_ns_per_m),
                    v.static_sag_mm
                ),
            )
        })
        .collect();
    c.points(Some("static sag m·g/k"), "#000", Marker::Diamond, &sag);
    c.mark_class("travel-contact");
    let hit: Vec<(f64, f64, String)> = t
        .variants
        .iter()
        .filter(|v| v.bump_stop_contacts > 0)
        .map(|v| {
            (
                v.x,
                v.peak_mm,
                format!(
                    "{}: {} bump-stop contacts",
                    variant_name(v.stiffness_n_per_mm, v.damping_ns_per_m),
                    v.bump_stop_contacts
                ),
            )
        })
        .collect();
    if !hit.is_empty() {
        c.points(Some("bump-stop contact"), "#b00020", Marker::Cross, &hit);
    }
    c.mark_class("");
    Some(c.finish())
}

fn variant_legend_height(n: usize) -> f64 {
    60.0 + 18.0 * n as f64
}

fn damage_segments(view: &ReportView) -> Option<String> {
    let dv = &view.damage;
    let span = dv.per_segment?;
    let segs = &dv.segments;
    let drive = view.drive();
    let mut c = Chart::new(
        "Damage per segment and variant",
        Axis::linear(
            segs[0].0.segment as f64,
            segs[segs.len() - 1].0.segment as f64,
            "segment",
        ),
        Axis::log(span.min, span.max, "damage per segment (log)"),
    )
    .with_height(variant_legend_height(drive.len()));
    for (i, d) in drive.iter().enumerate() {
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

fn damage_cumulative(view: &ReportView) -> Option<String> {
    let dv = &view.damage;
    let span = dv.cumulative_span?;
    let drive = view.drive();
    let tmax = dv.segments[dv.segments.len() - 1].1;
    let mut c = Chart::new(
        "Cumulative damage over the drive",
        Axis::linear_from(0.0, tmax, "evaluated drive time (s)"),
        Axis::log(span.min, span.max, "cumulative damage (log)"),
    )
    .with_height(variant_legend_height(drive.len()));
    for (i, pts) in dv.cumulative.iter().enumerate() {
        let d = &drive[i];
        c.line(
            Some(&variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)),
            color(i),
            pts,
            i >= 10,
        );
    }
    Some(c.finish())
}

fn whole_drive_table(h: &mut String, v: &ReportView) {
    h.push_str("<table><tr><th>k N/mm</th><th>c N·s/m</th><th>f_n Hz</th><th>cycles</th><th>drive damage</th><th>drives to failure</th></tr>\n");
    for d in v.drive() {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.1}</td><td>{:.3e}</td><td>{:.3e}</td></tr>",
            d.stiffness_n_per_mm, d.damping_ns_per_m, d.natural_frequency_hz, d.cycles, d.damage, d.blocks_to_failure
        );
    }
    h.push_str("</table>\n<p>Whole drive: one continuous chain per variant, the rainflow residue carried across segments.</p>\n");
}

/// The matrix's colour scale: white to blue over the shade 0–1.
fn shade_color(f: f64) -> String {
    let r = (255.0 - f * 225.0) as u8;
    let g = (255.0 - f * 160.0) as u8;
    let b = (255.0 - f * 75.0) as u8;
    format!("#{r:02x}{g:02x}{b:02x}")
}

fn matrix(view: &ReportView) -> Option<String> {
    let (d, m) = (view.detail?, view.matrix.as_ref()?);
    let mut c = Chart::new(
        &format!(
            "Rainflow range–mean matrix, {}",
            variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)
        ),
        Axis::linear(m.mean_mpa.min, m.mean_mpa.max, "mean stress (MPa)"),
        Axis::linear_from(0.0, m.range_max_mpa, "stress range (MPa)"),
    );
    for cell in &m.cells {
        let ((r0, r1), (m0, m1), n) = (cell.range_mpa, cell.mean_mpa, cell.cycles);
        c.rect(
            m0,
            m1,
            r0,
            r1,
            &shade_color(cell.shade),
            &format!("range {r0}–{r1} MPa, mean {m0}–{m1} MPa: {n} cycles"),
        );
    }
    for (label, n, shade) in m.legend {
        c.legend(
            &format!("{label} ({n})"),
            &format!(
                "<rect x=\"0\" y=\"-6\" width=\"18\" height=\"12\" fill=\"{}\" stroke=\"#888\"/>",
                shade_color(shade)
            ),
        );
    }
    Some(c.finish())
}

/// The detailed variant's drive level-crossing curve: crossings (log) against the level.
fn level_crossings(view: &ReportView) -> Option<String> {
    let d = view.detail?;
    let drive = view.drive().get(d.variant)?;
    let s = drive.spectra.as_deref()?;
    let l = s.levels.as_ref()?;
    let b = s.cycles.bins();
    let pts: Vec<(f64, f64)> = l
        .level_crossings
        .iter()
        .map(|(k, n)| (n, b.centre(k)))
        .collect();
    let (lo, hi) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), p| {
            (a.min(p.1), z.max(p.1))
        });
    let n_max = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    if pts.is_empty() {
        return None;
    }
    let w = b.width_n();
    let mut c = Chart::new(
        &format!(
            "Level crossings, {}",
            variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)
        ),
        Axis::log(0.5, n_max * 2.0, "crossings over the drive (log)"),
        Axis::linear(lo - w, hi + w, "spring force level (N)"),
    );
    c.line(Some("level crossings"), color(0), &pts, false);
    let tips: Vec<(f64, f64, String)> = pts
        .iter()
        .map(|(n, lv)| (*n, *lv, format!("level {lv:.0} N: {n} crossings")))
        .collect();
    c.points(None, color(0), Marker::Circle, &tips);
    c.hline(
        l.reference_n,
        "#555",
        &format!(
            "reference {:.0} N; DEL {:.0} N",
            l.reference_n,
            drive.del_n.unwrap_or(f64::NAN)
        ),
    );
    Some(c.finish())
}

fn histograms(view: &ReportView) -> Option<String> {
    let hv = view.histograms.as_ref()?;
    let drive = view.drive();
    let mut c = Chart::new(
        "Stress-range histograms (rainflow, all segments)",
        Axis::linear_from(0.0, hv.range_max_mpa, "nominal stress range (MPa)"),
        Axis::log(0.1, hv.cycles_max, "cycles per bin (log)"),
    )
    .with_height(variant_legend_height(drive.len()));
    for (i, pts) in hv.steps.iter().enumerate() {
        let d = &drive[i];
        c.line(
            Some(&variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)),
            color(i),
            pts,
            i >= 10,
        );
    }
    Some(c.finish())
}

fn map_chart(m: &crate::evaluate::report::view::MapView, title: &str) -> Chart {
    Chart::new(
        title,
        Axis::linear(m.x.min, m.x.max, "east (m)"),
        Axis::linear(m.y.min, m.y.max, "north (m)"),
    )
    .with_height(560.0)
}

fn map_sections(view: &ReportView) -> Option<String> {
    let m = view.map.as_ref()?;
    let mut c = map_chart(m, "Track by section");
    for (i, name) in m.names.iter().enumerate() {
        let mut first = true;
        for seg in m.segments.iter().filter(|s| &s.name == name) {
            c.line(first.then_some(name.as_str()), color(i), &seg.points, false);
            first = false;
        }
    }
    Some(c.finish())
}

/// The colour of damage rate `d` on a log scale over `span`: five classes, light to dark red.
fn damage_color(
    d: Option<f64>,
    span: Option<&crate::evaluate::report::view::Span>,
) -> (&'static str, usize) {
    const CLASSES: [&str; 5] = ["#fcbba1", "#fc9272", "#fb6a4a", "#de2d26", "#a50f15"];
    match (d.filter(|d| *d > 0.0 && d.is_finite()), span) {
        (Some(d), Some(s)) if s.max > s.min => {
            let f = (d.ln() - s.min.ln()) / (s.max.ln() - s.min.ln());
            let k = ((f * 5.0).floor() as usize).min(4);
            (CLASSES[k], k)
        }
        (Some(_), Some(_)) => (CLASSES[4], 4),
        _ => ("#999999", 5),
    }
}

fn map_damage(view: &ReportView) -> Option<String> {
    let m = view.map.as_ref()?;
    let (k, c0) = m.variant;
    let mut c = map_chart(m, &format!("Damage per km, {}", variant_name(k, c0)));
    let mut legend = [false; 6];
    for seg in &m.segments {
        let (col, class) = damage_color(seg.damage_per_km, m.damage_per_km.as_ref());
        let label = match (&m.damage_per_km, class) {
            (_, 5) => "no distance".to_string(),
            (Some(s), k) => {
                let r = (s.max / s.min).max(1.0);
                let lo = s.min * r.powf(k as f64 / 5.0);
                let hi = s.min * r.powf((k + 1) as f64 / 5.0);
                format!("{lo:.2e}–{hi:.2e} /km")
            }
            (None, _) => String::new(),
        };
        let first = !std::mem::replace(&mut legend[class], true);
        c.line(first.then_some(label.as_str()), col, &seg.points, false);
    }
    Some(c.finish())
}

fn psd(view: &ReportView) -> Option<String> {
    let p = view.psd.as_ref()?;
    let mut c = Chart::new(
        "Input PSD (lower-arm acceleration) and the ISO 2631-1 weighting",
        Axis::log(PSD_MIN_HZ, PSD_MAX_HZ, "frequency (Hz, log)"),
        Axis::log(p.psd.min, p.psd.max, "PSD ((m/s²)²/Hz, log)"),
    )
    .with_y2(Axis::log(0.01, 2.0, "weighting |W(f)| (log)"))
    .with_height(variant_legend_height(p.series.len() + 1));
    for (i, (l, pts)) in p.series.iter().enumerate() {
        c.line(Some(&format!("PSD {l}")), color(i), pts, false);
    }
    if let Some(pts) = &p.weighting {
        c.line_on(
            Some(&format!("|W| ({:?})", view.cfg.weighting)),
            "#000",
            pts,
            true,
            true,
        );
    }
    Some(c.finish())
}

fn running(view: &ReportView) -> Option<String> {
    let (d, r) = (view.detail?, view.running.as_ref()?);
    let mut c = Chart::new(
        &format!(
            "Running r.m.s. (1 s), {}",
            variant_name(d.stiffness_n_per_mm, d.damping_ns_per_m)
        ),
        Axis::linear_from(0.0, r.t_max_s, "drive time (s)"),
        Axis::linear_from(0.0, d.mtvv_mps2 * 1.15, "running r.m.s. a_w(t) (m/s²)"),
    );
    c.line(Some("running r.m.s."), color(0), &r.points, false);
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

fn segments_html(h: &mut String, r: &ReportView) {
    h.push_str("<h2>Segments and quality</h2>\n<table><tr><th>#</th><th class=\"l\">label</th><th class=\"l\">section</th><th>lap</th><th>start s</th><th>end s</th><th>km</th><th>km/h</th><th>GPS fix</th><th>samples</th><th>gaps</th><th>missing</th><th>input rms m/s²</th><th>kurtosis</th><th>crest</th><th>PSD peak Hz</th><th class=\"l\">quality flags</th></tr>\n");
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("–".to_string(), f);
    for s in r.segments {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.3}</td><td>{:.2}</td><td>{:.2}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            s.segment,
            escape(&s.label),
            s.section.as_deref().map_or("–".into(), escape),
            s.lap.map_or("–".into(), |l| l.to_string()),
            s.start_s,
            s.end_s,
            opt(s.distance_m, &|d| format!("{:.3}", d / 1000.0)),
            opt(s.mean_speed_kmh, &|v| format!("{v:.1}")),
            opt(s.gps_fix_fraction, &|f| format!("{:.0} %", f * 100.0)),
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

/// The load-data checks: a table per segment (the count of each check, with its measured
/// value) and the input signal with the flagged positions marked.
fn qa_html(h: &mut String, r: &ReportView) {
    let _ = writeln!(
        h,
        "<h2>Load-data quality</h2>\n<p>Mode <code>{}</code>; a segment with more than {} % of \
         its samples flagged (spikes, flat lines, clipping) is <code>qa_failed</code> and left out of \
         the labels and the design decision.</p>",
        r.cfg.qa.mode.name(),
        100.0 * r.cfg.qa.max_flagged_share
    );
    h.push_str("<table><tr><th>#</th><th>spikes</th><th>flat runs (samples)</th><th>clipped runs (samples)</th><th>dropouts (missing)</th><th>mean m/s²</th><th>drift m/s²/min</th><th>noise floor m/s²</th><th>flagged %</th><th>replaced</th></tr>\n");
    let flag = |fired: bool, text: String| {
        if fired {
            format!("<b>{text}</b>")
        } else {
            text
        }
    };
    for s in r.segments {
        let q = &s.qa;
        if !q.checked() {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td colspan=\"9\">not checked (<code>--qa off</code>)</td></tr>",
                s.segment
            );
            continue;
        }
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            s.segment,
            flag(q.spikes.check.count > 0, q.spikes.check.count.to_string()),
            flag(q.flat.check.count > 0, format!("{} ({})", q.flat.check.count, q.flat.samples)),
            flag(
                q.clipped.runs.check.count > 0,
                format!("{} ({})", q.clipped.runs.check.count, q.clipped.runs.samples)
            ),
            flag(
                q.dropouts.check.count > 0,
                format!("{} ({})", q.dropouts.check.count, q.dropouts.missing_samples)
            ),
            flag(q.offset.check.count > 0, format!("{:.3}", q.offset.mean_mps2)),
            flag(q.drift.check.count > 0, format!("{:.3}", q.drift.slope_mps2_per_min)),
            flag(
                q.noise.check.count > 0,
                q.noise.rms_mps2.map_or("–".into(), |n| format!("{n:.4}"))
            ),
            flag(
                s.quality.iter().any(|f| f == "qa_failed"),
                format!("{:.3}", 100.0 * q.flagged_share)
            ),
            s.qa_replaced_samples.map_or("–".into(), |n| n.to_string()),
        );
    }
    h.push_str("</table>\n");
    fig(
        h,
        "fig-input-qa",
        input_qa(r),
        "Measured lower-arm acceleration (min/max envelope), the segments laid end to end; \
         marks at the top: the positions the load-data checks flagged (spikes, flat and clipped \
         run starts, dropouts; the segment-wide offset, drift and noise checks at the segment start).",
    );
}

fn input_qa(view: &ReportView) -> Option<String> {
    let q = view.qa_signal.as_ref()?;
    let mut c = Chart::new(
        "Input signal and load-data flags",
        Axis::linear_from(0.0, q.t_max_s, "time over the segments (s)"),
        Axis::linear(q.y_min, q.y_max, "acceleration (m/s²)"),
    );
    let max: Vec<(f64, f64)> = q.envelope.iter().map(|e| (e.0, e.2)).collect();
    let min: Vec<(f64, f64)> = q.envelope.iter().map(|e| (e.0, e.1)).collect();
    c.line(Some("max"), color(0), &max, false);
    c.line(Some("min"), color(1), &min, false);
    c.mark_class("qa-mark");
    let kinds: [(&str, Marker, usize); 7] = [
        ("spikes", Marker::Cross, 2),
        ("flat", Marker::Square, 3),
        ("clipped", Marker::Diamond, 4),
        ("dropouts", Marker::Circle, 5),
        ("offset", Marker::Circle, 6),
        ("drift", Marker::Square, 6),
        ("noise", Marker::Diamond, 6),
    ];
    let top = q.y_max - 0.02 * (q.y_max - q.y_min);
    for (name, marker, col) in kinds {
        let pts: Vec<(f64, f64, String)> = q
            .marks
            .iter()
            .filter(|m| m.1 == name)
            .map(|m| (m.0, top, m.2.clone()))
            .collect();
        if !pts.is_empty() {
            c.points(Some(name), color(col), marker, &pts);
        }
    }
    Some(c.finish())
}

fn inputs_html(h: &mut String, r: &ReportView) {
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
