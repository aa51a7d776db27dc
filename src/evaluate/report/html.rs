//! A self-contained HTML report with inline SVG plots (plotters, SVG backend): per segment the
//! input time history (min/max envelope) and PSD, per road label a_w and fatigue life against
//! f_n (the paper's Table 2 as a figure), the rainflow range histogram of the nominal spring,
//! and the settings used.

use std::fmt::Write as _;
use std::ops::Range;

use plotters::prelude::*;

use crate::evaluate::evaluator::{DriveSummary, SegmentReport, VariantReport};

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const W: u32 = 760;
const H: u32 = 280;
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Render the whole report as one HTML document.
pub fn render(segments: &[SegmentReport], summary: &DriveSummary, settings_toml: &str) -> String {
    let mut html = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>springride report</title><style>\
         body{font-family:sans-serif;max-width:820px;margin:2em auto;color:#222}\
         table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}\
         pre{background:#f6f6f6;padding:8px;font-size:12px;overflow-x:auto}\
         figure{margin:1em 0}</style></head><body>\n<h1>springride report</h1>\n",
    );
    let _ = writeln!(
        html,
        "<p>{} samples in {} segments. a_w: ISO 2631-1 weighted RMS of the sprung-mass \
         acceleration; life: blocks to failure (SWT/Miner) of the coil spring.</p>",
        summary.samples, summary.segments
    );

    html.push_str("<h2>Ride and durability against natural frequency (Table 2)</h2>\n");
    html.push_str(&figure(plot_table2(summary, false)));
    html.push_str(&figure(plot_table2(summary, true)));
    html.push_str(&table2_html(summary));
    if let Some(d) = &summary.design {
        let _ = writeln!(
            html,
            "<p><b>Design answer</b> for a life target of {:.3e} blocks on every road label: {}</p>",
            d.life_target_blocks,
            match (d.best_n_per_mm, d.best_aw_mps2) {
                (Some(k), Some(aw)) => format!(
                    "variants meeting it: {:?} N/mm; best ride {k} N/mm (mean a_w {aw:.4} m/s²)",
                    d.meeting_target_n_per_mm
                ),
                _ => "no stiffness variant meets it".to_string(),
            }
        );
    }

    for s in segments {
        let _ = writeln!(
            html,
            "<h2>Segment {} — {} ({:.1}–{:.1} s)</h2>\n<p>{} samples, {} gaps{}; input RMS {:.3} m/s², \
             kurtosis {:.2}, crest factor {:.2}, PSD peak {}.</p>",
            s.segment,
            escape(&s.label),
            s.start_s,
            s.end_s,
            s.samples,
            s.gaps,
            if s.quality.is_empty() {
                String::new()
            } else {
                format!(" ({})", escape(&s.quality.join(", ")))
            },
            s.input.rms_mps2,
            s.input.kurtosis,
            s.input.crest_factor,
            s.input
                .psd_peak_hz
                .map_or("–".to_string(), |f| format!("{f:.2} Hz"))
        );
        html.push_str(&figure(plot_time(s)));
        html.push_str(&figure(plot_psd(s)));
        if let Some(v) = nominal(&s.variants) {
            html.push_str(&figure(plot_histogram(s, v)));
        }
    }
    let _ = writeln!(
        html,
        "<h2>Settings</h2>\n<pre>{}</pre>\n<p>springride {}</p></body></html>",
        escape(settings_toml),
        env!("CARGO_PKG_VERSION")
    );
    html
}

/// The variant closest to the paper's nominal 20 N/mm.
fn nominal(vs: &[VariantReport]) -> Option<&VariantReport> {
    vs.iter().min_by(|a, b| {
        (a.stiffness_n_per_mm - 20.0)
            .abs()
            .total_cmp(&(b.stiffness_n_per_mm - 20.0).abs())
    })
}

fn figure(svg: Result<String, String>) -> String {
    match svg {
        Ok(s) => format!("<figure>{s}</figure>\n"),
        Err(e) => format!("<p>(plot unavailable: {})</p>\n", escape(&e)),
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Draw into an SVG string.
fn svg(
    draw: impl FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> PlotResult,
) -> Result<String, String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    // Drop the XML declaration, if any, so the SVG can be inlined.
    Ok(match buf.find("<svg") {
        Some(i) => buf[i..].to_string(),
        None => buf,
    })
}

fn padded(lo: f64, hi: f64) -> Range<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad)..(hi + pad)
}

fn plot_time(s: &SegmentReport) -> Result<String, String> {
    let env = &s.plots.envelope;
    if env.is_empty() {
        return Err("no samples".into());
    }
    let t0 = env[0].t_s;
    let t1 = env[env.len() - 1].t_s.max(t0 + 1e-3);
    let lo = env.iter().map(|b| b.min).fold(f64::INFINITY, f64::min);
    let hi = env.iter().map(|b| b.max).fold(f64::NEG_INFINITY, f64::max);
    svg(|root| {
        let mut c = ChartBuilder::on(root)
            .caption(
                "Input: lower-arm acceleration (min/max envelope)",
                ("sans-serif", 15),
            )
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(52)
            .build_cartesian_2d(t0..t1, padded(lo, hi))?;
        c.configure_mesh()
            .x_desc("time from input start (s)")
            .y_desc("accel (m/s²)")
            .draw()?;
        c.draw_series(LineSeries::new(
            env.iter().map(|b| (b.t_s, b.max)),
            PALETTE[0],
        ))?;
        c.draw_series(LineSeries::new(
            env.iter().map(|b| (b.t_s, b.min)),
            PALETTE[0],
        ))?;
        Ok(())
    })
}

fn plot_psd(s: &SegmentReport) -> Result<String, String> {
    let pts: Vec<(f64, f64)> = s
        .plots
        .psd
        .iter()
        .copied()
        .filter(|(f, p)| *f > 0.0 && *f <= 50.0 && *p > 0.0)
        .collect();
    if pts.len() < 2 {
        return Err("segment too short for a PSD".into());
    }
    let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let f1 = pts[pts.len() - 1].0;
    svg(|root| {
        let mut c = ChartBuilder::on(root)
            .caption("Input PSD (Welch, Hann, 50 % overlap)", ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..f1, (lo * 0.8..hi * 1.25).log_scale())?;
        c.configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("PSD ((m/s²)²/Hz)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        c.draw_series(LineSeries::new(pts.iter().copied(), PALETTE[1]))?;
        Ok(())
    })
}

fn plot_histogram(s: &SegmentReport, v: &VariantReport) -> Result<String, String> {
    let h = &v.stress_range_histogram;
    let w = h.bin_width_mpa;
    let bins: Vec<(f64, f64, f64)> = h
        .counts
        .iter()
        .enumerate()
        .map(|(i, &n)| (i as f64 * w, (i + 1) as f64 * w, n))
        .filter(|b| b.2 > 0.0)
        .collect();
    if bins.is_empty() {
        return Err("no rainflow cycles".into());
    }
    let xmax = bins.iter().map(|b| b.1).fold(0.0, f64::max);
    let ymax = bins.iter().map(|b| b.2).fold(0.0, f64::max);
    let title = format!(
        "Rainflow histogram of nominal stress ranges, k = {} N/mm ({})",
        v.stiffness_n_per_mm, s.label
    );
    svg(|root| {
        let mut c = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..xmax, (0.4..ymax * 1.5).log_scale())?;
        c.configure_mesh()
            .x_desc("nominal stress range (MPa)")
            .y_desc("cycles")
            .draw()?;
        c.draw_series(
            bins.iter()
                .map(|&(a, b, n)| Rectangle::new([(a, 0.4), (b, n.max(0.4))], PALETTE[2].filled())),
        )?;
        Ok(())
    })
}

fn plot_table2(summary: &DriveSummary, life: bool) -> Result<String, String> {
    if summary.labels.is_empty() {
        return Err("no evaluated segments".into());
    }
    let series: Vec<(String, Vec<(f64, f64)>)> = summary
        .labels
        .iter()
        .map(|l| {
            let pts = l
                .variants
                .iter()
                .map(|v| {
                    (
                        v.natural_frequency_hz,
                        if life { v.blocks_to_failure } else { v.aw_mps2 },
                    )
                })
                .filter(|p| p.1.is_finite() && p.1 > 0.0)
                .collect();
            (l.label.clone(), pts)
        })
        .collect();
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    if all.is_empty() {
        return Err("nothing finite to plot".into());
    }
    let xlo = all.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let xhi = all.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let ylo = all.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let yhi = all.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let title = if life {
        "Spring fatigue life against natural frequency"
    } else {
        "ISO 2631-1 a_w against natural frequency"
    };
    svg(|root| {
        let mut cb = ChartBuilder::on(root);
        cb.caption(title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(60);
        if life {
            let mut c =
                cb.build_cartesian_2d(padded(xlo, xhi), (ylo * 0.5..yhi * 2.0).log_scale())?;
            c.configure_mesh()
                .x_desc("natural frequency f_n (Hz)")
                .y_desc("blocks to failure")
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()?;
            draw_labelled(&mut c, &series)?;
        } else {
            let mut c = cb.build_cartesian_2d(padded(xlo, xhi), padded(ylo, yhi))?;
            c.configure_mesh()
                .x_desc("natural frequency f_n (Hz)")
                .y_desc("a_w (m/s²)")
                .draw()?;
            draw_labelled(&mut c, &series)?;
        }
        Ok(())
    })
}

fn draw_labelled<'a, X, Y>(
    c: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    series: &[(String, Vec<(f64, f64)>)],
) -> PlotResult
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for (i, (label, pts)) in series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        c.draw_series(LineSeries::new(pts.iter().copied(), color))?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn table2_html(summary: &DriveSummary) -> String {
    let mut t = String::from("<table><tr><th>k (N/mm)</th><th>f_n (Hz)</th>");
    for l in &summary.labels {
        let _ = write!(
            t,
            "<th>{0} a_w (m/s²)</th><th>{0} life (blocks)</th>",
            escape(&l.label)
        );
    }
    t.push_str("</tr>\n");
    if let Some(first) = summary.labels.first() {
        for i in 0..first.variants.len() {
            let v0 = &first.variants[i];
            let _ = write!(
                t,
                "<tr><td>{}</td><td>{:.3}</td>",
                v0.stiffness_n_per_mm, v0.natural_frequency_hz
            );
            for l in &summary.labels {
                let v = &l.variants[i];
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
