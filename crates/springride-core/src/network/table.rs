//! Reading the training table, detected by header:
//!
//! * paper shape (`fixtures/paper_table2.csv`, the paper's Table 2):
//!   `natural_frequency_hz,road,aw_mps2,blocks_to_failure`;
//! * the long CSV `analyze` writes: at least `natural_frequency_hz,label,aw_mps2,blocks_to_failure`
//!   (other columns are ignored; `label` is the road label).
//!
//! Rows with a missing, non-numeric or non-finite value, f_n ≤ 0, a_w < 0 or N ≤ 0 are counted
//! and skipped, each with its line number and field; a missing column is an error.
//!
//! Sans-IO: [`parse_table`] reads any [`Read`] (a `&[u8]` of text, say); opening the file is the
//! shell's (`springride::model_file::read_table`).

use super::NetworkError;
use serde::{Deserialize, Serialize};
use std::io::Read;

/// One (f_n, road, a_w, N) point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Suspension natural frequency f_n = (1/2π)·√(k/m) (paper Eq. 6), Hz.
    pub natural_frequency_hz: f64,
    /// Road label.
    pub road: String,
    /// ISO 2631-1 weighted RMS vertical acceleration a_w, m/s².
    pub aw_mps2: f64,
    /// Spring fatigue life, blocks to failure.
    pub blocks_to_failure: f64,
}

/// Which header was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// `natural_frequency_hz,road,aw_mps2,blocks_to_failure`.
    Paper,
    /// `analyze` output (has `label`).
    Analyze,
}

/// A row that was skipped, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedRow {
    /// 1-based line number in the file (the header is line 1).
    pub line: u64,
    /// Reason naming the field.
    pub reason: String,
}

/// The usable observations and the skipped rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Detected header format.
    pub format: TableFormat,
    /// Usable rows, in file order.
    pub observations: Vec<Observation>,
    /// Skipped rows, in file order.
    pub skipped: Vec<SkippedRow>,
}

/// Parses a table from any reader (see the module docs); `source_name` names it in errors.
pub fn parse_table<R: Read>(reader: R, source_name: &str) -> Result<Table, NetworkError> {
    let csv_err = |source| NetworkError::Csv {
        source_name: source_name.to_string(),
        source,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(reader);
    let header = rdr.headers().map_err(csv_err)?.clone();
    let find = |name: &str| header.iter().position(|h| h == name);
    let header_text = header.iter().collect::<Vec<_>>().join(",");
    let missing = |column: &'static str| NetworkError::MissingColumn {
        source_name: source_name.to_string(),
        column,
        header: header_text.clone(),
    };
    let (road_col, format) = match (find("label"), find("road")) {
        (Some(c), _) => (c, TableFormat::Analyze),
        (None, Some(c)) => (c, TableFormat::Paper),
        (None, None) => return Err(missing("road` or `label")),
    };
    let fn_col = find("natural_frequency_hz").ok_or_else(|| missing("natural_frequency_hz"))?;
    let aw_col = find("aw_mps2").ok_or_else(|| missing("aw_mps2"))?;
    let life_col = find("blocks_to_failure").ok_or_else(|| missing("blocks_to_failure"))?;

    let mut observations = Vec::new();
    let mut skipped = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let fallback_line = i as u64 + 2;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                let line = e.position().map_or(fallback_line, |p| p.line());
                skipped.push(SkippedRow {
                    line,
                    reason: format!("unreadable row: {e}"),
                });
                continue;
            }
        };
        let line = rec.position().map_or(fallback_line, |p| p.line());
        let parsed = parse_row(&rec, [fn_col, road_col, aw_col, life_col]);
        match parsed {
            Ok(o) => observations.push(o),
            Err(reason) => skipped.push(SkippedRow { line, reason }),
        }
    }
    Ok(Table {
        format,
        observations,
        skipped,
    })
}

/// One data row; `cols` = [f_n, road, a_w, N] column indices. Err names the bad field.
fn parse_row(rec: &csv::StringRecord, cols: [usize; 4]) -> Result<Observation, String> {
    let [fn_col, road_col, aw_col, life_col] = cols;
    let num = |col: usize, name: &str| -> Result<f64, String> {
        let s = rec
            .get(col)
            .ok_or_else(|| format!("field `{name}` is missing"))?;
        let v: f64 = s
            .parse()
            .map_err(|_| format!("field `{name}` = {s:?} is not a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("field `{name}` = {s:?} is not finite"))
        }
    };
    let f = num(fn_col, "natural_frequency_hz")?;
    let aw = num(aw_col, "aw_mps2")?;
    let n = num(life_col, "blocks_to_failure")?;
    if f <= 0.0 {
        return Err(format!("field `natural_frequency_hz` = {f} is not > 0"));
    }
    if aw < 0.0 {
        return Err(format!("field `aw_mps2` = {aw} is negative"));
    }
    if n <= 0.0 {
        return Err(format!("field `blocks_to_failure` = {n} is not > 0"));
    }
    Ok(Observation {
        natural_frequency_hz: f,
        road: rec.get(road_col).unwrap_or("").to_string(),
        aw_mps2: aw,
        blocks_to_failure: n,
    })
}
