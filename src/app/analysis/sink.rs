//! Where the per-segment results go as each segment ends: the run's text output and the files
//! of the output directory (nothing is held, except for the HTML report, which plots every
//! segment, and the Parquet table).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{Outputs, TextFormat};
use crate::evaluate::evaluator::{DriveSummary, SegmentReport};
use crate::evaluate::report;
use crate::evaluate::spectra::{self, SpectrumRow};

/// `DIR/spectra.parquet` being written, a segment at a time.
#[cfg(feature = "parquet")]
type SpectraOut = report::spectra_table::SpectraFile<std::io::BufWriter<std::fs::File>>;
#[cfg(not(feature = "parquet"))]
type SpectraOut = ();

pub(super) struct Sink<'w> {
    format: TextFormat,
    pub(super) out: &'w mut dyn Write,
    pub(super) jsonl: Option<std::io::BufWriter<std::fs::File>>,
    pub(super) csv: Option<std::io::BufWriter<std::fs::File>>,
    /// Kept for the HTML report and the Parquet table only.
    pub(super) held: Option<Vec<SegmentReport>>,
    text: String,
    /// `spectra.parquet` (with an output directory and the spectra on), its path and the
    /// sample interval (s) that turns sample counts into time-at-level.
    spectra: Option<(SpectraOut, PathBuf, f64)>,
    rows: Vec<SpectrumRow>,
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
            spectra: None,
            rows: Vec::new(),
        })
    }

    /// Also `dir/spectra.parquet` (built with the `parquet` feature), time-at-level from the
    /// sample interval `dt_s`.
    #[cfg_attr(not(feature = "parquet"), allow(unused_mut))]
    pub(super) fn with_spectra(mut self, dir: &Path, dt_s: f64) -> anyhow::Result<Self> {
        let p = dir.join("spectra.parquet");
        #[cfg(feature = "parquet")]
        {
            let f =
                std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
            let w = report::spectra_table::SpectraFile::new(std::io::BufWriter::new(f))
                .with_context(|| format!("writing {}", p.display()))?;
            self.spectra = Some((w, p, dt_s));
        }
        #[cfg(not(feature = "parquet"))]
        let _ = (p, dt_s);
        Ok(self)
    }

    /// The rows of `variants`' spectra as `segment`, into `spectra.parquet`; an error when a
    /// fixed grid could not hold one.
    fn write_spectra<'a>(
        &mut self,
        segment: Option<u64>,
        variants: impl Iterator<Item = (f64, f64, f64, f64, Option<&'a spectra::VariantSpectra>)>,
    ) -> anyhow::Result<()> {
        self.rows.clear();
        let dt_s = self.spectra.as_ref().map(|s| s.2);
        for (k, c, fmin, fmax, s) in variants {
            let Some(s) = s else { continue };
            if s.out_of_range() > 0.0 {
                if let Some(e) =
                    spectra::out_of_range_error(s.cycles.bins(), segment, k, fmin, fmax)
                {
                    return Err(e.into());
                }
            }
            if let Some(dt) = dt_s {
                let seg = segment.map_or(-1, |s| s as i64);
                spectra::rows(seg, k, c, s, dt, &mut self.rows);
            }
        }
        #[cfg(feature = "parquet")]
        if let Some((w, p, _)) = self.spectra.as_mut() {
            w.write(&self.rows)
                .with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }

    /// The drive's spectra (segment −1), then closes `spectra.parquet`.
    pub(super) fn finish_spectra(&mut self, summary: &DriveSummary) -> anyhow::Result<()> {
        let drive = summary.drive.iter().map(|d| {
            let s = d.spectra.as_deref();
            (
                d.stiffness_n_per_mm,
                d.damping_ns_per_m,
                f64::NAN,
                f64::NAN,
                s,
            )
        });
        self.write_spectra(None, drive)?;
        #[cfg(feature = "parquet")]
        if let Some((w, p, _)) = self.spectra.take() {
            w.close()
                .with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }

    pub(super) fn emit(&mut self, seg: SegmentReport) -> anyhow::Result<()> {
        let variants = seg.variants.iter().map(|v| {
            (
                v.stiffness_n_per_mm,
                v.damping_ns_per_m,
                v.spring_force_min_n,
                v.spring_force_max_n,
                v.spectra.as_deref(),
            )
        });
        self.write_spectra(Some(seg.segment), variants)?;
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
