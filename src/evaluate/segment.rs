//! Splitting a drive into road segments.
//!
//! Three ways, chosen by [`SegmentMode`]: fixed-duration blocks (default 60 s), one segment per
//! input (`whole`), or marker events (a marker starts a new segment carrying its label). A
//! segments file (`start_s,end_s,label`, seconds from the start of the input) overrides the mode
//! for replay. The segmenter only decides; the pipeline evaluates.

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
}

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
    /// Close the open segment (if any); the sample starts a new one with this label.
    Start { label: String },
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
    new_input: bool,
    /// Times safely inside the open fixed block (no division needed to decide).
    inside: (f64, f64),
}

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
            new_input: true,
            inside: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }

    /// A new input (file, run) begins: the next sample starts a segment labelled `label`.
    pub fn begin_input(&mut self, label: &str) {
        self.input_label = label.to_string();
        self.open = None;
        self.pending_marker = None;
        self.new_input = true;
    }

    /// A marker arrived; in marker mode the next sample starts a segment with its label
    /// (an empty label keeps the input's label).
    pub fn marker(&mut self, label: &str) {
        if self.mode == SegmentMode::Markers && self.specs.is_none() {
            let l = if label.is_empty() {
                self.input_label.clone()
            } else {
                label.to_string()
            };
            self.pending_marker = Some(l);
        }
    }

    /// Decide for a sample at `t_rel_s` seconds from the start of the input.
    pub fn decide(&mut self, t_rel_s: f64) -> Decision {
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
                },
                (None, true) => Decision::Outside,
                (None, false) => Decision::Continue,
            };
        }
        match self.mode {
            SegmentMode::Fixed => {
                if !self.new_input && t_rel_s > self.inside.0 && t_rel_s < self.inside.1 {
                    return Decision::Continue;
                }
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
                    }
                } else {
                    Decision::Continue
                }
            }
            SegmentMode::Whole => {
                if std::mem::take(&mut self.new_input) {
                    Decision::Start {
                        label: self.input_label.clone(),
                    }
                } else {
                    Decision::Continue
                }
            }
            SegmentMode::Markers => {
                if let Some(label) = self.pending_marker.take() {
                    self.new_input = false;
                    Decision::Start { label }
                } else if std::mem::take(&mut self.new_input) {
                    Decision::Start {
                        label: self.input_label.clone(),
                    }
                } else {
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
                label: "drive".into()
            }
        );
        assert_eq!(s.decide(0.1), Decision::Continue);
        s.marker("rural");
        assert_eq!(
            s.decide(0.2),
            Decision::Start {
                label: "rural".into()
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
        assert_eq!(s.decide(1.0), Decision::Start { label: "a".into() });
        assert_eq!(s.decide(2.5), Decision::Start { label: "b".into() });
        assert_eq!(s.decide(3.5), Decision::Outside);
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
