//! Where the per-segment results go as each segment ends: the run's text output and the files
//! of the output directory (nothing is held, except for the HTML report, which plots every
//! segment, and the Parquet table).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{Outputs, TextFormat};
use crate::evaluate::evaluator::SegmentReport;
use crate::evaluate::report;

pub(super) struct Sink<'w> {
    format: TextFormat,
    pub(super) out: &'w mut dyn Write,
    pub(super) jsonl: Option<std::io::BufWriter<std::fs::File>>,
    pub(super) csv: Option<std::io::BufWriter<std::fs::File>>,
    /// Kept for the HTML report and the Parquet table only.
    pub(super) held: Option<Vec<SegmentReport>>,
    text: String,
}

impl<'w> Sink<'w> {
    /// `segments.csv` (with its header) and `results.jsonl` created in `dir`, if any.
    pub(super) fn new(
        outputs: &Outputs,
        dir: Option<&Path>,
        out: &'w mut dyn Write,
    ) -> anyhow::Result<Sink<'w>> {
        let create = |name: &str| -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
            let p = dir
                .map(|d| d.join(name))
                .unwrap_or_else(|| PathBuf::from(name));
            let f =
                std::fs::File::create(&p).with_context(|| format!("writing {}", p.display()))?;
            Ok(std::io::BufWriter::new(f))
        };
        let (jsonl, csv) = match dir {
            Some(_) => {
                let mut csv = create("segments.csv")?;
                csv.write_all(report::segments_csv_header().as_bytes())?;
                (Some(create("results.jsonl")?), Some(csv))
            }
            None => (None, None),
        };
        Ok(Sink {
            format: outputs.text,
            out,
            jsonl,
            csv,
            held: (outputs.html || outputs.parquet).then(Vec::new),
            text: String::new(),
        })
    }

    pub(super) fn emit(&mut self, seg: SegmentReport) -> anyhow::Result<()> {
        let json = (self.format == TextFormat::Json || self.jsonl.is_some())
            .then(|| report::segment_json(&seg));
        match self.format {
            TextFormat::Json => writeln!(self.out, "{}", json.as_deref().unwrap_or_default())?,
            TextFormat::Table => {
                self.text.clear();
                report::push_segment_table(&mut self.text, &seg);
                self.out.write_all(self.text.as_bytes())?;
            }
            TextFormat::Csv | TextFormat::Nothing => {}
        }
        if let (Some(w), Some(j)) = (self.jsonl.as_mut(), json.as_deref()) {
            writeln!(w, "{j}")?;
        }
        if let Some(w) = self.csv.as_mut() {
            self.text.clear();
            report::push_segment_csv_rows(&mut self.text, &seg);
            w.write_all(self.text.as_bytes())?;
        }
        if let Some(held) = self.held.as_mut() {
            held.push(seg);
        }
        Ok(())
    }
}

/// `DIR/results.parquet`: the long table of `segments` (see [`report::table`]).
#[cfg(feature = "parquet")]
pub(super) fn write_parquet(dir: &Path, segments: &[SegmentReport]) -> anyhow::Result<()> {
    let p = dir.join("results.parquet");
    let file = std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
    let batch = report::table::segments_batch(segments)?;
    report::table::write_parquet(std::io::BufWriter::new(file), &batch)
        .with_context(|| format!("writing {}", p.display()))
}

#[cfg(not(feature = "parquet"))]
pub(super) fn write_parquet(_dir: &Path, _segments: &[SegmentReport]) -> anyhow::Result<()> {
    anyhow::bail!("this springride was built without the `parquet` feature (--format parquet)")
}
