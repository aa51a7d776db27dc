//! A small SVG chart writer for the HTML report: linear or log axes with readable ticks
//! (≥ 12 px text), a plot area, data marks carrying class `data` (the browser test counts them),
//! and the legend to the right of the plot area, never over the data. Output is plain inline
//! SVG (no script, no external resources), so the report prints to PDF as drawn.

use std::fmt::Write as _;

/// Width and height of a chart, px (fits an A4 page in portrait when printed).
pub const WIDTH: f64 = 860.0;
pub const HEIGHT: f64 = 330.0;
const LEFT: f64 = 78.0;
const RIGHT_LEGEND: f64 = 210.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 52.0;
/// Tick and legend text size, px.
pub const FONT_PX: f64 = 12.0;

/// Series colours (colour-blind-safe Okabe–Ito order, then greys).
pub const PALETTE: [&str; 10] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
    "#777777", "#8C564B",
];

/// The colour of series `i`.
pub fn color(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// One axis: range, scale and title.
#[derive(Debug, Clone)]
pub struct Axis {
    pub min: f64,
    pub max: f64,
    pub log: bool,
    pub title: String,
}

impl Axis {
    /// A linear axis over `[min, max]` padded by 5 % (a degenerate range is widened).
    pub fn linear(min: f64, max: f64, title: &str) -> Axis {
        let (mut lo, mut hi) = finite_range(min, max, 0.0, 1.0);
        if hi - lo < 1e-12 {
            lo -= 0.5;
            hi += 0.5;
        }
        let pad = (hi - lo) * 0.05;
        Axis {
            min: lo - pad,
            max: hi + pad,
            log: false,
            title: title.into(),
        }
    }

    /// A linear axis starting at exactly `min` (bars, counts).
    pub fn linear_from(min: f64, max: f64, title: &str) -> Axis {
        let mut a = Axis::linear(min, max, title);
        a.min = min;
        a
    }

    /// A log axis over whole decades covering the positive, finite `[min, max]`.
    pub fn log(min: f64, max: f64, title: &str) -> Axis {
        let (lo, hi) = finite_range(min.max(1e-300), max, 1.0, 10.0);
        let lo = lo.log10().floor();
        let mut hi = hi.log10().ceil();
        if hi <= lo {
            hi = lo + 1.0;
        }
        Axis {
            min: 10f64.powf(lo),
            max: 10f64.powf(hi),
            log: true,
            title: title.into(),
        }
    }

    /// Position of `v` as a fraction of the axis (0 = min, 1 = max).
    pub fn frac(&self, v: f64) -> f64 {
        if self.log {
            (v.max(self.min * 1e-3).log10() - self.min.log10())
                / (self.max.log10() - self.min.log10())
        } else {
            (v - self.min) / (self.max - self.min)
        }
    }

    /// Tick values and their labels.
    pub fn ticks(&self) -> Vec<(f64, String)> {
        if self.log {
            let (lo, hi) = (
                self.min.log10().round() as i32,
                self.max.log10().round() as i32,
            );
            let step = ((hi - lo) as f64 / 8.0).ceil().max(1.0) as i32;
            (lo..=hi)
                .step_by(step as usize)
                .map(|e| (10f64.powi(e), log_label(e)))
                .collect()
        } else {
            let span = self.max - self.min;
            let raw = span / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 2.5, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| span / s <= 7.0)
                .unwrap_or(10.0 * mag);
            let first = (self.min / step).ceil() as i64;
            let last = (self.max / step).floor() as i64;
            (first..=last)
                .map(|i| {
                    let v = i as f64 * step;
                    (v, trim_number(v, step))
                })
                .collect()
        }
    }
}

fn finite_range(min: f64, max: f64, dlo: f64, dhi: f64) -> (f64, f64) {
    if min.is_finite() && max.is_finite() && max >= min {
        (min, max)
    } else {
        (dlo, dhi)
    }
}

fn log_label(e: i32) -> String {
    match e {
        0 => "1".into(),
        1 => "10".into(),
        -1 => "0.1".into(),
        _ => format!("1e{e}"),
    }
}

fn trim_number(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
            + usize::from((step * 10f64.powf(-step.log10().floor())) % 1.0 != 0.0)
    };
    let s = format!("{v:.decimals$}");
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// Marker shapes for point series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Square,
    Diamond,
    Cross,
}

/// A chart being drawn.
pub struct Chart {
    x: Axis,
    y: Axis,
    /// Optional right-hand axis (drawn on the right edge of the plot area; the legend moves
    /// further right).
    y2: Option<Axis>,
    body: String,
    legend: Vec<(String, String)>,
    title: String,
    height: f64,
}

impl Chart {
    pub fn new(title: &str, x: Axis, y: Axis) -> Chart {
        Chart {
            x,
            y,
            y2: None,
            body: String::new(),
            legend: Vec::new(),
            title: title.into(),
            height: HEIGHT,
        }
    }

    /// A taller chart (many legend entries).
    pub fn with_height(mut self, h: f64) -> Chart {
        self.height = h.max(HEIGHT);
        self
    }

    /// Add a right-hand y axis.
    pub fn with_y2(mut self, y2: Axis) -> Chart {
        self.y2 = Some(y2);
        self
    }

    fn plot_w(&self) -> f64 {
        WIDTH - LEFT - RIGHT_LEGEND - if self.y2.is_some() { 50.0 } else { 0.0 }
    }
    fn plot_h(&self) -> f64 {
        self.height - TOP - BOTTOM
    }
    /// Pixel x of a data value.
    pub fn px(&self, x: f64) -> f64 {
        LEFT + self.x.frac(x).clamp(-0.02, 1.02) * self.plot_w()
    }
    /// Pixel y of a data value (left axis, or right axis when `right`).
    pub fn py_on(&self, y: f64, right: bool) -> f64 {
        let a = if right {
            self.y2.as_ref().unwrap_or(&self.y)
        } else {
            &self.y
        };
        TOP + (1.0 - a.frac(y).clamp(-0.02, 1.02)) * self.plot_h()
    }
    pub fn py(&self, y: f64) -> f64 {
        self.py_on(y, false)
    }

    fn visible(&self, x: f64, y: f64, right: bool) -> bool {
        let ya = if right {
            self.y2.as_ref().unwrap_or(&self.y)
        } else {
            &self.y
        };
        x.is_finite()
            && y.is_finite()
            && (!self.x.log || x > 0.0)
            && (!ya.log || y > 0.0)
            && (-1e-9..=1.0 + 1e-9).contains(&self.x.frac(x))
            && (-1e-9..=1.0 + 1e-9).contains(&ya.frac(y))
    }

    /// Add a legend entry (drawn outside the plot area).
    pub fn legend(&mut self, label: &str, swatch: &str) {
        self.legend.push((label.into(), swatch.into()));
    }

    /// A polyline through the visible points (gaps where a point is not visible).
    pub fn line(&mut self, label: Option<&str>, color: &str, pts: &[(f64, f64)], dashed: bool) {
        self.line_on(label, color, pts, dashed, false)
    }

    /// A polyline on the left or right axis.
    pub fn line_on(
        &mut self,
        label: Option<&str>,
        color: &str,
        pts: &[(f64, f64)],
        dashed: bool,
        right: bool,
    ) {
        let dash = if dashed {
            " stroke-dasharray=\"6 4\""
        } else {
            ""
        };
        let mut d = String::new();
        let mut pen_down = false;
        for &(x, y) in pts {
            if self.visible(x, y, right) {
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if pen_down { "L" } else { "M" },
                    self.px(x),
                    self.py_on(y, right)
                );
                pen_down = true;
            } else {
                pen_down = false;
            }
        }
        if !d.is_empty() {
            let _ = writeln!(
                self.body,
                "<path class=\"data\" d=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"1.6\"{dash}/>"
            );
        }
        if let Some(l) = label {
            self.legend(
                l,
                &format!("<line x1=\"0\" y1=\"0\" x2=\"18\" y2=\"0\" stroke=\"{color}\" stroke-width=\"2\"{dash}/>"),
            );
        }
    }

    /// Point markers, each with a `<title>` tooltip.
    pub fn points(
        &mut self,
        label: Option<&str>,
        color: &str,
        marker: Marker,
        pts: &[(f64, f64, String)],
    ) {
        for (x, y, tip) in pts {
            if !self.visible(*x, *y, false) {
                continue;
            }
            let (cx, cy) = (self.px(*x), self.py(*y));
            let _ = writeln!(
                self.body,
                "<g class=\"data\">{}<title>{}</title></g>",
                marker_svg(marker, cx, cy, color, 4.5),
                escape(tip)
            );
        }
        if let Some(l) = label {
            self.legend(l, &marker_svg(marker, 9.0, 0.0, color, 4.5));
        }
    }

    /// A ring around a point (e.g. the chosen variant), with a text label.
    pub fn highlight(&mut self, x: f64, y: f64, text: &str) {
        if !self.visible(x, y, false) {
            return;
        }
        let (cx, cy) = (self.px(x), self.py(y));
        let _ = writeln!(
            self.body,
            "<circle class=\"data\" cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"10\" fill=\"none\" stroke=\"#000\" stroke-width=\"2\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" font-weight=\"bold\">{}</text>",
            cx + 12.0,
            cy - 10.0,
            escape(text)
        );
    }

    /// A vertical reference line across the plot area, labelled at its top.
    pub fn vline(&mut self, x: f64, color: &str, text: &str) {
        let inside = x.is_finite() && (0.0..=1.0).contains(&self.x.frac(x));
        if !(self.visible(x, self.y.min, false) || inside) {
            return;
        }
        let px = self.px(x);
        let _ = writeln!(
            self.body,
            "<line class=\"ref\" x1=\"{px:.1}\" y1=\"{TOP}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"{color}\" stroke-width=\"2\" stroke-dasharray=\"8 3\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" fill=\"{color}\">{}</text>",
            TOP + self.plot_h(),
            px + 4.0,
            TOP + 14.0,
            escape(text)
        );
    }

    /// A horizontal reference line, labelled at its right end.
    pub fn hline(&mut self, y: f64, color: &str, text: &str) {
        if !(y.is_finite() && (0.0..=1.0).contains(&self.y.frac(y))) {
            return;
        }
        let py = self.py(y);
        let _ = writeln!(
            self.body,
            "<line class=\"ref\" x1=\"{LEFT}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"{color}\" stroke-width=\"2\" stroke-dasharray=\"8 3\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" fill=\"{color}\" text-anchor=\"end\">{}</text>",
            LEFT + self.plot_w(),
            LEFT + self.plot_w() - 4.0,
            py - 4.0,
            escape(text)
        );
    }

    /// A horizontal band `[y0, y1]` (clipped to the axis), labelled inside at the left.
    pub fn hband(&mut self, y0: f64, y1: f64, fill: &str, text: &str) {
        let lo = y0.max(self.y.min);
        let hi = y1.min(self.y.max);
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        let (top, bot) = (self.py(hi), self.py(lo));
        let _ = writeln!(
            self.body,
            "<rect class=\"band\" x=\"{LEFT}\" y=\"{top:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{fill}\"/>",
            self.plot_w(),
            bot - top
        );
        if bot - top >= FONT_PX + 2.0 {
            let _ = writeln!(
                self.body,
                "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" fill=\"#555\">{}</text>",
                LEFT + 4.0,
                bot - 4.0,
                escape(text)
            );
        }
    }

    /// A filled rectangle in data coordinates (bars, histogram bins, matrix cells).
    pub fn rect(&mut self, x0: f64, x1: f64, y0: f64, y1: f64, fill: &str, tip: &str) {
        let (a, b) = (self.px(x0), self.px(x1));
        let (c, d) = (self.py(y1), self.py(y0));
        if !(a.is_finite() && b.is_finite() && c.is_finite() && d.is_finite()) {
            return;
        }
        let _ = writeln!(
            self.body,
            "<rect class=\"data\" x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{fill}\"><title>{}</title></rect>",
            a.min(b),
            c.min(d),
            (b - a).abs().max(0.5),
            (d - c).abs().max(0.5),
            escape(tip)
        );
    }

    /// Finish: axes, ticks, titles, legend; returns the `<svg>` element.
    pub fn finish(self) -> String {
        let (pw, ph) = (self.plot_w(), self.plot_h());
        let mut s = String::new();
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {WIDTH} {h}\" width=\"{WIDTH}\" height=\"{h}\" \
             font-family=\"sans-serif\" role=\"img\" aria-label=\"{t}\">\
             <text x=\"{LEFT}\" y=\"18\" font-size=\"14\" font-weight=\"bold\">{t}</text>\
             <rect class=\"plot-area\" x=\"{LEFT}\" y=\"{TOP}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"#fff\" stroke=\"#444\"/>",
            h = self.height,
            t = escape(&self.title)
        );
        // Grid + ticks.
        for (v, label) in self.x.ticks() {
            let x = self.px(v);
            let _ = writeln!(
                s,
                "<line x1=\"{x:.1}\" y1=\"{TOP}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e4e4e4\"/>\
                 <text class=\"tick\" x=\"{x:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" text-anchor=\"middle\">{label}</text>",
                TOP + ph,
                TOP + ph + 17.0
            );
        }
        for (v, label) in self.y.ticks() {
            let y = self.py(v);
            let _ = writeln!(
                s,
                "<line x1=\"{LEFT}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#e4e4e4\"/>\
                 <text class=\"tick\" x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\" text-anchor=\"end\">{label}</text>",
                LEFT + pw,
                LEFT - 6.0,
                y + 4.0
            );
        }
        s.push_str(&self.body);
        // Redraw the frame over bands and grid.
        let _ = writeln!(
            s,
            "<rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"#444\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"13\" text-anchor=\"middle\">{}</text>\
             <text transform=\"translate(16 {:.1}) rotate(-90)\" font-size=\"13\" text-anchor=\"middle\">{}</text>",
            LEFT + pw / 2.0,
            self.height - 10.0,
            escape(&self.x.title),
            TOP + ph / 2.0,
            escape(&self.y.title)
        );
        if let Some(y2) = &self.y2 {
            for (v, label) in y2.ticks() {
                let y = TOP + (1.0 - y2.frac(v)) * ph;
                let _ = writeln!(
                    s,
                    "<text class=\"tick\" x=\"{:.1}\" y=\"{:.1}\" font-size=\"{FONT_PX}\">{label}</text>",
                    LEFT + pw + 6.0,
                    y + 4.0
                );
            }
            let _ = writeln!(
                s,
                "<text transform=\"translate({:.1} {:.1}) rotate(90)\" font-size=\"13\" text-anchor=\"middle\">{}</text>",
                LEFT + pw + 44.0,
                TOP + ph / 2.0,
                escape(&y2.title)
            );
        }
        // Legend, right of the plot area (and of a right axis).
        let lx = WIDTH - RIGHT_LEGEND + 12.0;
        let _ = write!(s, "<g class=\"legend\">");
        for (i, (label, swatch)) in self.legend.iter().enumerate() {
            let y = TOP + 10.0 + 18.0 * i as f64;
            let _ = write!(
                s,
                "<g transform=\"translate({lx:.1} {y:.1})\">{swatch}<text x=\"24\" y=\"4\" font-size=\"{FONT_PX}\">{}</text></g>",
                escape(label)
            );
        }
        s.push_str("</g></svg>\n");
        s
    }
}

fn marker_svg(m: Marker, cx: f64, cy: f64, color: &str, r: f64) -> String {
    match m {
        Marker::Circle => format!("<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{r}\" fill=\"{color}\"/>"),
        Marker::Square => format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{color}\"/>",
            cx - r,
            cy - r,
            2.0 * r,
            2.0 * r
        ),
        Marker::Diamond => format!(
            "<path d=\"M{cx:.1},{:.1} L{:.1},{cy:.1} L{cx:.1},{:.1} L{:.1},{cy:.1} Z\" fill=\"{color}\"/>",
            cy - r * 1.3,
            cx + r * 1.3,
            cy + r * 1.3,
            cx - r * 1.3
        ),
        Marker::Cross => format!(
            "<path d=\"M{:.1},{:.1} L{:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1}\" stroke=\"{color}\" stroke-width=\"2.2\" fill=\"none\"/>",
            cx - r,
            cy - r,
            cx + r,
            cy + r,
            cx - r,
            cy + r,
            cx + r,
            cy - r
        ),
    }
}

/// Escape text for HTML/SVG.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let a = Axis::linear(0.28, 0.44, "a_w");
        let t = a.ticks();
        assert!(t.len() >= 3 && t.len() <= 8, "{t:?}");
        assert!(t.iter().all(|(v, _)| *v >= a.min && *v <= a.max));
        let l = Axis::log(7.0e3, 2.6e6, "life");
        assert_eq!((l.min, l.max), (1e3, 1e7));
        let labels: Vec<String> = l.ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(labels, ["1e3", "1e4", "1e5", "1e6", "1e7"]);
        assert!((l.frac(1e5) - 0.5).abs() < 1e-12);
    }
}
