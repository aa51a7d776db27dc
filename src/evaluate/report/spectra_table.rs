//! `spectra.parquet`: the load spectra as a long table, one row per non-empty bin, segment
//! (−1 for the whole drive) and variant ([`crate::evaluate::spectra::SpectrumRow`]), written a
//! segment at a time.

use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, StringBuilder};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};

use super::table::TableError;
use crate::evaluate::spectra::SpectrumRow;

/// The table's columns.
pub fn schema() -> SchemaRef {
    let f = |name: &str, t: DataType, null: bool| Field::new(name, t, null);
    Arc::new(Schema::new(vec![
        f("segment", DataType::Int64, false),
        f("stiffness_n_per_mm", DataType::Float64, false),
        f("damping_ns_per_m", DataType::Float64, false),
        f("kind", DataType::Utf8, false),
        f("from_n", DataType::Float64, true),
        f("to_n", DataType::Float64, true),
        f("range_n", DataType::Float64, true),
        f("mean_n", DataType::Float64, true),
        f("level_n", DataType::Float64, true),
        f("count", DataType::Float64, true),
        f("time_s", DataType::Float64, true),
    ]))
}

/// `rows` as one batch of [`schema`].
pub fn batch(rows: &[SpectrumRow]) -> Result<RecordBatch, TableError> {
    let float = |g: &dyn Fn(&SpectrumRow) -> Option<f64>| -> ArrayRef {
        let mut b = Float64Builder::with_capacity(rows.len());
        rows.iter().for_each(|r| b.append_option(g(r)));
        Arc::new(b.finish())
    };
    let mut seg = Int64Builder::with_capacity(rows.len());
    let mut kind = StringBuilder::new();
    for r in rows {
        seg.append_value(r.segment);
        kind.append_value(r.kind);
    }
    let cols: Vec<ArrayRef> = vec![
        Arc::new(seg.finish()),
        float(&|r| Some(r.stiffness_n_per_mm)),
        float(&|r| Some(r.damping_ns_per_m)),
        Arc::new(kind.finish()),
        float(&|r| r.from_n),
        float(&|r| r.to_n),
        float(&|r| r.range_n),
        float(&|r| r.mean_n),
        float(&|r| r.level_n),
        float(&|r| r.count),
        float(&|r| r.time_s),
    ];
    Ok(RecordBatch::try_new(schema(), cols)?)
}

/// The file being written: a row group per [`SpectraFile::write`].
#[cfg(feature = "parquet")]
pub struct SpectraFile<W: std::io::Write + Send> {
    writer: parquet::arrow::ArrowWriter<W>,
}

#[cfg(feature = "parquet")]
impl<W: std::io::Write + Send> SpectraFile<W> {
    /// Starts the file (Snappy-compressed pages).
    pub fn new(w: W) -> Result<Self, TableError> {
        let props = parquet::file::properties::WriterProperties::builder()
            .set_compression(parquet::basic::Compression::SNAPPY)
            .build();
        Ok(SpectraFile {
            writer: parquet::arrow::ArrowWriter::try_new(w, schema(), Some(props))?,
        })
    }

    /// Appends `rows`.
    pub fn write(&mut self, rows: &[SpectrumRow]) -> Result<(), TableError> {
        if !rows.is_empty() {
            self.writer.write(&batch(rows)?)?;
        }
        Ok(())
    }

    /// Writes the footer.
    pub fn close(self) -> Result<(), TableError> {
        self.writer.close()?;
        Ok(())
    }
}
