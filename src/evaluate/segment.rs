//! Splitting a drive into road segments.
//!
//! Five ways, chosen by [`SegmentMode`]: fixed-duration blocks (default 60 s), one segment per
//! input (`whole`), marker events (a marker starts a new segment carrying its label), the
//! sections of a route (`route`: the car enters and leaves named sections, from its GPS fixes)
//! or fixed distances (`distance`: every `segment_m` metres driven). A segments file
//! (`start_s,end_s,label`, seconds from the start of the input) overrides the mode for replay.
//! The segmenter only decides; the pipeline evaluates (and, for `route` and `distance`, tells
//! it where the car is: [`Segmenter::enter`], [`Segmenter::leave`],
//! [`Segmenter::distance_reached`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// How the drive is split into road segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SegmentMode {
    /// Fixed-duration segments of `segment_s`.
    #[default]
    Fixed,
    /// One segment per input (file or run).
    Whole,
    /// A marker event (serial marker frame, CAN marker ID, MCAP marker channel) starts a segment.
    Markers,
    /// The sections of a route file (`route_file`): a segment per visit of a section.
    Route,
    /// Fixed distances of `segment_m` driven (from GPS fixes or the vehicle speed).
    Distance,
}

/// `segment = "route"`: what becomes of the drive outside every section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RouteOutside {
    /// Nothing outside the sections is evaluated (the whole-drive damage still runs over it).
    #[default]
    Skip,
    /// Each stretch outside every section is a segment labelled [`OUTSIDE_LABEL`].
    Segment,
}

impl crate::Named for RouteOutside {
    const ALL: &'static [Self] = &[RouteOutside::Skip, RouteOutside::Segment];
    fn name(self) -> &'static str {
        match self {
            RouteOutside::Skip => "skip",
            RouteOutside::Segment => "segment",
        }
    }
}

/// The label of a stretch outside every section (`route_outside = "segment"`).
pub const OUTSIDE_LABEL: &str = "outside";

/// One row of a segments file.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSpec {
    pub start_s: f64,
    pub end_s: f64,
    pub label: String,
}

/// Errors reading a segments file; they name the file and line.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error("cannot read segments file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("segments file {path}, line {line}: {message}")]
    Row {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Read a segments file: CSV with header `start_s,end_s,label`; rows sorted, not overlapping.
pub fn read_segments_file(path: &Path) -> Result<Vec<SegmentSpec>, SegmentError> {
    let text = std::fs::read_to_string(path).map_err(|source| SegmentError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_segments(&text, path)
}

/// Parse segments-file text (see [`read_segments_file`]); `path` only names the source in errors.
pub fn parse_segments(text: &str, path: &Path) -> Result<Vec<SegmentSpec>, SegmentError> {
    let err = |line: usize, message: String| SegmentError::Row {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut out: Vec<SegmentSpec> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let row = raw.trim();
        if row.is_empty() || row.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = row.split(',').map(str::trim).collect();
        if line == 1 && cols.first() == Some(&"start_s") {
            continue;
        }
        if cols.len() != 3 {
            return Err(err(
                line,
                format!("expected 3 columns start_s,end_s,label, got {}", cols.len()),
            ));
        }
        let num = |s: &str, name: &str| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(line, format!("column {name}: not a number: {s:?}")))
        };
        let start_s = num(cols[0], "start_s")?;
        let end_s = num(cols[1], "end_s")?;
        if end_s <= start_s {
            return Err(err(
                line,
                format!("end_s {end_s} must be after start_s {start_s}"),
            ));
        }
        if let Some(prev) = out.last() {
            if start_s < prev.end_s {
                return Err(err(
                    line,
                    format!(
                        "segment starts at {start_s} s, before the previous one ends ({} s)",
                        prev.end_s
                    ),
                ));
            }
        }
        out.push(SegmentSpec {
            start_s,
            end_s,
            label: cols[2].to_string(),
        });
    }
    Ok(out)
}

/// What to do with the sample just seen.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// The sample belongs to the open segment.
    Continue,
    /// Close the open segment (if any); the sample starts a new one with this label (and, in
    /// route mode, in this section of the route).
    Start {
        label: String,
        section: Option<String>,
    },
    /// Close the open segment (if any); the sample belongs to no segment.
    Outside,
}

/// Decides segment boundaries from sample times (relative to the start of the input).
#[derive(Debug, Clone)]
pub struct Segmenter {
    mode: SegmentMode,
    segment_s: f64,
    specs: Option<Vec<SegmentSpec>>,
    input_label: String,
    /// Index of the open fixed block or spec row.
    open: Option<usize>,
    pending_marker: Option<String>,
    /// Route and distance modes: the decision the car's position asks for at the next sample.
    pending_place: Option<Decision>,
    route_outside: RouteOutside,
    new_input: bool,
    /// Times at which [`Segmenter::decide`] is `Continue` with no change of state (safely
    /// inside the open fixed block; any time in the other modes once nothing is pending),
    /// as an open interval; empty ([`NOTHING_INSIDE`]) after anything that may start or
    /// end a segment (a new input, a marker, a place), until the next full decision.
    inside: (f64, f64),
}

/// The empty [`Segmenter::inside`]: every time takes the full decision.
const NOTHING_INSIDE: (f64, f64) = (f64::INFINITY, f64::NEG_INFINITY);
/// Every finite time.
const ALL_INSIDE: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);

impl Segmenter {
    /// `specs` (from a segments file) override `mode`.
    pub fn new(mode: SegmentMode, segment_s: f64, specs: Option<Vec<SegmentSpec>>) -> Self {
        Segmenter {
            mode,
            segment_s,
            specs,
            input_label: String::new(),
            open: None,
            pending_marker: None,
            pending_place: None,
            route_outside: RouteOutside::Skip,
            new_input: true,
            inside: NOTHING_INSIDE,
        }
    }

    /// Route mode: what to do outside every section (default [`RouteOutside::Skip`]).
    pub fn with_route_outside(mut self, outside: RouteOutside) -> Self {
        self.route_outside = outside;
        self
    }

    /// Route mode: the car entered section `section` (road label `label`); the next sample
    /// starts its segment.
    pub fn enter(&mut self, section: &str, label: &str) {
        self.inside = NOTHING_INSIDE;
        if self.mode == SegmentMode::Route && self.specs.is_none() {
            self.pending_place = Some(Decision::Start {
                label: label.to_string(),
                section: Some(section.to_string()),
            });
        }
    }

    /// Route mode: the car left every section (or its position was lost); the next sample
    /// closes the section's segment.
    pub fn leave(&mut self) {
        self.inside = NOTHING_INSIDE;
        if self.mode == SegmentMode::Route && self.specs.is_none() {
            self.pending_place = Some(self.outside());
        }
    }

    /// Distance mode: the open segment has its `segment_m`; the next sample starts the next.
    pub fn distance_reached(&mut self) {
        self.inside = NOTHING_INSIDE;
        if self.mode == SegmentMode::Distance && self.specs.is_none() {
            self.pending_place = Some(Decision::Start {
                label: self.input_label.clone(),
                section: None,
            });
        }
    }

    /// Route mode's decision outside every section.
    fn outside(&self) -> Decision {
        match self.route_outside {
            RouteOutside::Skip => Decision::Outside,
            RouteOutside::Segment => Decision::Start {
                label: OUTSIDE_LABEL.to_string(),
                section: None,
            },
        }
    }

    /// A new input (file, run) begins: the next sample starts a segment labelled `label`.
    pub fn begin_input(&mut self, label: &str) {
        self.input_label = label.to_string();
        self.open = None;
        self.pending_marker = None;
        self.pending_place = None;
        self.new_input = true;
        self.inside = NOTHING_INSIDE;
    }

    /// A marker arrived; in marker mode the next sample starts a segment with its label
    /// (an empty label keeps the input's label).
    pub fn marker(&mut self, label: &str) {
        self.inside = NOTHING_INSIDE;
        if self.mode == SegmentMode::Markers && self.specs.is_none() {
            let l = if label.is_empty() {
                self.input_label.clone()
            } else {
                label.to_string()
            };
            self.pending_marker = Some(l);
        }
    }

    /// The open interval of times at which [`Self::decide`] is `Continue` without a change of
    /// state (empty after anything that may start or end a segment, until the next full
    /// decision): samples whose times all lie strictly inside it need no decision.
    #[inline(always)]
    pub fn continuing(&self) -> (f64, f64) {
        self.inside
    }

    /// Decide for a sample at `t_rel_s` seconds from the start of the input.
    ///
    /// Inlined: a time in the window where nothing can change (nearly every sample) is two
    /// compares; the full decision is out of line.
    #[inline(always)]
    pub fn decide(&mut self, t_rel_s: f64) -> Decision {
        if t_rel_s > self.inside.0 && t_rel_s < self.inside.1 {
            return Decision::Continue;
        }
        self.decide_full(t_rel_s)
    }

    /// [`Self::decide`] outside [`Self::inside`]; sets it for the next samples.
    #[inline(never)]
    fn decide_full(&mut self, t_rel_s: f64) -> Decision {
        if let Some(specs) = &self.specs {
            let idx = specs
                .iter()
                .position(|s| t_rel_s >= s.start_s && t_rel_s < s.end_s);
            let changed = idx != self.open || self.new_input;
            self.new_input = false;
            self.open = idx;
            return match (idx, changed) {
                (Some(_), false) => Decision::Continue,
                (Some(i), true) => Decision::Start {
                    label: specs[i].label.clone(),
                    section: None,
                },
                (None, true) => Decision::Outside,
                (None, false) => Decision::Continue,
            };
        }
        match self.mode {
            SegmentMode::Fixed => {
                let block = (t_rel_s.max(0.0) / self.segment_s).floor() as usize;
                // Away from the edges by a relative 1e-9 the floor above is unambiguous.
                let (lo, hi) = (block as f64, block as f64 + 1.0);
                self.inside = (
                    self.segment_s * (lo + 1e-9 * hi),
                    self.segment_s * (hi - 1e-9 * hi),
                );
                if self.new_input || self.open != Some(block) {
                    self.new_input = false;
                    self.open = Some(block);
                    Decision::Start {
                        label: self.input_label.clone(),
                        section: None,
                    }
                } else {
                    Decision::Continue
                }
            }
            SegmentMode::Whole => {
                if std::mem::take(&mut self.new_input) {
                    Decision::Start {
                        label: self.input_label.clone(),
                        section: None,
                    }
                } else {
                    self.inside = ALL_INSIDE;
                    Decision::Continue
                }
            }
            SegmentMode::Markers => {
                if let Some(label) = self.pending_marker.take() {
                    self.new_input = false;
                    Decision::Start {
                        label,
                        section: None,
                    }
                } else if std::mem::take(&mut self.new_input) {
                    Decision::Start {
                        label: self.input_label.clone(),
                        section: None,
                    }
                } else {
                    self.inside = ALL_INSIDE;
                    Decision::Continue
                }
            }
            SegmentMode::Route | SegmentMode::Distance => {
                if let Some(d) = self.pending_place.take() {
                    self.new_input = false;
                    d
                } else if std::mem::take(&mut self.new_input) {
                    match self.mode {
                        // Until a fix places the car in a section.
                        SegmentMode::Route => self.outside(),
                        _ => Decision::Start {
                            label: self.input_label.clone(),
                            section: None,
                        },
                    }
                } else {
                    self.inside = ALL_INSIDE;
                    Decision::Continue
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn starts(seg: &mut Segmenter, times: &[f64]) -> Vec<(usize, Decision)> {
        times
            .iter()
            .enumerate()
            .map(|(i, &t)| (i, seg.decide(t)))
            .filter(|(_, d)| *d != Decision::Continue)
            .collect()
    }

    #[test]
    fn fixed_blocks_start_on_the_boundary() {
        let mut s = Segmenter::new(SegmentMode::Fixed, 1.0, None);
        s.begin_input("road");
        let t: Vec<f64> = (0..35).map(|i| i as f64 * 0.1).collect();
        let got = starts(&mut s, &t);
        let idx: Vec<usize> = got.iter().map(|g| g.0).collect();
        assert_eq!(idx, vec![0, 10, 20, 30]);
    }

    #[test]
    fn markers_start_segments_with_their_labels() {
        let mut s = Segmenter::new(SegmentMode::Markers, 60.0, None);
        s.begin_input("drive");
        assert_eq!(
            s.decide(0.0),
            Decision::Start {
                label: "drive".into(),
                section: None
            }
        );
        assert_eq!(s.decide(0.1), Decision::Continue);
        s.marker("rural");
        assert_eq!(
            s.decide(0.2),
            Decision::Start {
                label: "rural".into(),
                section: None
            }
        );
        assert_eq!(s.decide(0.3), Decision::Continue);
    }

    #[test]
    fn segments_file_rows_and_outside() {
        let specs =
            parse_segments("start_s,end_s,label\n1,2,a\n2,3,b\n", Path::new("s.csv")).unwrap();
        let mut s = Segmenter::new(SegmentMode::Fixed, 60.0, Some(specs));
        s.begin_input("x");
        assert_eq!(s.decide(0.5), Decision::Outside);
        assert_eq!(s.decide(0.9), Decision::Continue);
        let start = |l: &str| Decision::Start {
            label: l.into(),
            section: None,
        };
        assert_eq!(s.decide(1.0), start("a"));
        assert_eq!(s.decide(2.5), start("b"));
        assert_eq!(s.decide(3.5), Decision::Outside);
    }

    #[test]
    fn route_mode_opens_on_entry_and_closes_on_leaving() {
        let mut s = Segmenter::new(SegmentMode::Route, 60.0, None);
        s.begin_input("drive");
        assert_eq!(s.decide(0.0), Decision::Outside, "no fix yet: outside");
        assert_eq!(s.decide(0.1), Decision::Continue);
        s.enter("pave_1", "pave");
        let pave = Decision::Start {
            label: "pave".into(),
            section: Some("pave_1".into()),
        };
        assert_eq!(s.decide(0.2), pave);
        assert_eq!(s.decide(0.3), Decision::Continue);
        s.leave();
        assert_eq!(s.decide(0.4), Decision::Outside);
        let mut s = Segmenter::new(SegmentMode::Route, 60.0, None)
            .with_route_outside(RouteOutside::Segment);
        s.begin_input("drive");
        let outside = Decision::Start {
            label: OUTSIDE_LABEL.into(),
            section: None,
        };
        assert_eq!(s.decide(0.0), outside);
        s.enter("pave_1", "pave");
        assert_eq!(s.decide(0.1), pave);
        s.leave();
        assert_eq!(s.decide(0.2), outside);
        // Markers and distances do not move a route segmentation.
        s.marker("x");
        s.distance_reached();
        assert_eq!(s.decide(0.3), Decision::Continue);
    }

    #[test]
    fn distance_mode_starts_when_the_distance_is_reached() {
        let mut s = Segmenter::new(SegmentMode::Distance, 60.0, None);
        s.begin_input("drive");
        let drive = Decision::Start {
            label: "drive".into(),
            section: None,
        };
        assert_eq!(s.decide(0.0), drive);
        assert_eq!(s.decide(70.0), Decision::Continue, "time does not cut it");
        s.enter("a", "b");
        assert_eq!(s.decide(70.1), Decision::Continue, "nor a section");
        s.distance_reached();
        assert_eq!(s.decide(70.2), drive);
        assert_eq!(s.decide(70.3), Decision::Continue);
    }

    /// A new input starts a segment even at a time inside the window where the last input's
    /// samples took the fast path (whole input, fixed blocks).
    #[test]
    fn a_new_input_starts_inside_the_fast_window() {
        for mode in [SegmentMode::Whole, SegmentMode::Fixed] {
            let mut s = Segmenter::new(mode, 60.0, None);
            let start = |l: &str| Decision::Start {
                label: l.into(),
                section: None,
            };
            s.begin_input("one");
            assert_eq!(s.decide(0.0), start("one"));
            assert_eq!(s.decide(1.0), Decision::Continue);
            assert_eq!(s.decide(2.0), Decision::Continue);
            s.begin_input("two");
            assert_eq!(s.decide(2.0), start("two"), "{mode:?}");
            assert_eq!(s.decide(3.0), Decision::Continue);
        }
    }

    #[test]
    fn segments_file_errors_name_the_line() {
        let e = parse_segments("start_s,end_s,label\n1,2,a\n1.5,3,b\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3"), "{e}");
        let e = parse_segments("0,x,a\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("end_s"), "{e}");
    }
}
