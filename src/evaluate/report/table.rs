//! The long results table: one row per segment × stiffness variant, as Arrow columns named as
//! the JSON fields of `analyze --format json`, flattened (`input.rms_mps2` → `input_rms_mps2`,
//! a variant's fields without prefix; a segment field named as a variant field gets the prefix
//! `segment_`). Written as Parquet (`--format parquet`) and handed to
//! Python as an Arrow IPC stream (the `springride` Python package).
//!
//! Values are taken from the same serialisation as the JSON (`serde_json::to_value` of the
//! report, no text round trip), so every number is bit for bit the one the JSON prints.
//! Column types: `u64` → UInt64, negative integers → Int64, other numbers → Float64 (`null`
//! where the JSON has `null`, e.g. a non-finite value), strings → Utf8, booleans → Boolean,
//! arrays of numbers or strings → List of Float64 or Utf8, deeper objects → their JSON text.
//! A segment that was not evaluated (too short) gives one row with null variant columns.
//! The `qa` checks are also flat typed columns (`qa_<check>_count`, `qa_<check>_value`,
//! `qa_failed`, `qa_replaced_samples`).

use std::sync::Arc;

use arrow_array::builder::{
    BooleanBuilder, Float64Builder, Int64Builder, ListBuilder, StringBuilder, UInt64Builder,
};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{ArrowError, Field, Schema};
use serde::de::{Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::Value;

use super::segment_json;
use crate::evaluate::evaluator::SegmentReport;
use crate::evaluate::qa::{SegmentQa, QA_FAILED};

/// Errors writing the table.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("building the Arrow table: {0}")]
    Arrow(#[from] ArrowError),
    #[cfg(feature = "parquet")]
    #[error("writing Parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
}

/// The keys of a JSON text in their order (serde_json's `Value` sorts them), nested; an
/// array's are those of its first element that has any.
#[derive(Default)]
struct Keys {
    object: bool,
    keys: Vec<(String, Keys)>,
}

impl<'de> Deserialize<'de> for Keys {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Keys;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("any JSON value")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Keys, A::Error> {
                let mut keys = Vec::new();
                while let Some(k) = m.next_key::<String>()? {
                    keys.push((k, m.next_value::<Keys>()?));
                }
                Ok(Keys { object: true, keys })
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<Keys, A::Error> {
                let mut first = Keys::default();
                while let Some(k) = s.next_element::<Keys>()? {
                    if first.keys.is_empty() {
                        first.keys = k.keys;
                    }
                }
                Ok(first)
            }
            fn visit_bool<E>(self, _: bool) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_i64<E>(self, _: i64) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_u64<E>(self, _: u64) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_f64<E>(self, _: f64) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_str<E>(self, _: &str) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_unit<E>(self) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_none<E>(self) -> Result<Keys, E> {
                Ok(Keys::default())
            }
            fn visit_some<D2: Deserializer<'de>>(self, d: D2) -> Result<Keys, D2::Error> {
                Keys::deserialize(d)
            }
        }
        d.deserialize_any(V)
    }
}

impl Keys {
    /// Merge in keys not seen yet (a later segment may have fields an earlier one lacks).
    fn merge(&mut self, other: Keys) {
        self.object |= other.object;
        for (k, sub) in other.keys {
            match self.keys.iter_mut().find(|(name, _)| *name == k) {
                Some((_, mine)) => mine.merge(sub),
                None => self.keys.push((k, sub)),
            }
        }
    }
}

/// One column: its name, the JSON path to it, and one value per row (`None` = null).
struct Column<'a> {
    name: String,
    values: Vec<Option<&'a Value>>,
}

/// Flattened column names and paths of an object: `key` or `key_subkey` (one level).
fn column_paths(keys: &Keys, skip: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    for (k, sub) in &keys.keys {
        if k == skip {
            continue;
        }
        if sub.object {
            for (k2, _) in &sub.keys {
                out.push((format!("{k}_{k2}"), vec![k.clone(), k2.clone()]));
            }
        } else {
            out.push((k.clone(), vec![k.clone()]));
        }
    }
    out
}

fn lookup<'a>(v: &'a Value, path: &[String]) -> Option<&'a Value> {
    let mut v = v;
    for p in path {
        v = v.as_object()?.get(p)?;
    }
    Some(v).filter(|v| !v.is_null())
}

/// The long table of `segments` (no columns when there are none).
pub fn segments_batch(segments: &[SegmentReport]) -> Result<RecordBatch, TableError> {
    let mut seg_keys = Keys::default();
    let mut var_keys = Keys::default();
    let mut values = Vec::with_capacity(segments.len());
    for s in segments {
        let text = segment_json(s);
        let keys: Keys = serde_json::from_str(&text).expect("the JSON we just wrote parses");
        seg_keys.merge(keys);
        values.push(serde_json::to_value(s).expect("segment reports serialise"));
    }
    if let Some(pos) = seg_keys.keys.iter().position(|(k, _)| k == "variants") {
        var_keys = std::mem::take(&mut seg_keys.keys[pos].1);
        var_keys.object = true;
    }
    let mut seg_cols = column_paths(&seg_keys, "variants");
    let var_cols = column_paths(&var_keys, "");
    // A segment field named as a variant field (`damage`: the read damage of a damaged file,
    // beside each variant's Miner damage) is `segment_<name>`, so a variant's columns are
    // named the same in every file.
    for (name, _) in &mut seg_cols {
        if var_cols.iter().any(|(n, _)| n == name) {
            *name = format!("segment_{name}");
        }
    }
    let mut columns: Vec<Column> = seg_cols
        .iter()
        .chain(&var_cols)
        .map(|(name, _)| Column {
            name: name.clone(),
            values: Vec::new(),
        })
        .collect();
    let no_variants = Vec::new();
    for v in &values {
        let variants = v
            .get("variants")
            .and_then(Value::as_array)
            .unwrap_or(&no_variants);
        let rows: Vec<Option<&Value>> = if variants.is_empty() {
            vec![None]
        } else {
            variants.iter().map(Some).collect()
        };
        for var in rows {
            for (col, (_, path)) in columns.iter_mut().zip(&seg_cols) {
                col.values.push(lookup(v, path));
            }
            for (col, (_, path)) in columns[seg_cols.len()..].iter_mut().zip(&var_cols) {
                col.values.push(var.and_then(|var| lookup(var, path)));
            }
        }
    }
    let mut fields = Vec::with_capacity(columns.len());
    let mut arrays = Vec::with_capacity(columns.len());
    for c in &columns {
        let array = column_array(&c.values);
        fields.push(Field::new(&c.name, array.data_type().clone(), true));
        arrays.push(array);
    }
    if arrays.is_empty() {
        return Ok(RecordBatch::new_empty(Arc::new(Schema::empty())));
    }
    for (name, array) in qa_columns(segments) {
        if let Some(i) = fields.iter().position(|f| f.name() == name.as_str()) {
            fields.remove(i);
            arrays.remove(i);
        }
        fields.push(Field::new(name, array.data_type().clone(), true));
        arrays.push(array);
    }
    Ok(RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays)?)
}

/// The `qa` object's checks flat, beside its JSON text columns (`qa_spikes`, …), typed
/// whatever the rows hold: per check `qa_<check>_count` (UInt64) and `qa_<check>_value`
/// (Float64: the offset's mean, the drift's slope, the noise floor; null for the checks without
/// a measured value and a noise floor not yet measured), `qa_failed` (Boolean: the quality
/// flag) and `qa_replaced_samples` (UInt64, null in `report` mode); all null for a segment
/// evaluated with `--qa off`. One value per row, as the segment's other columns.
fn qa_columns(segments: &[SegmentReport]) -> Vec<(String, ArrayRef)> {
    let rows = |s: &SegmentReport| s.variants.len().max(1);
    let mut out: Vec<(String, ArrayRef)> = Vec::new();
    let names = SegmentQa::default().checks().map(|(name, _)| name);
    for (i, name) in names.iter().enumerate() {
        let (mut count, mut value) = (UInt64Builder::new(), Float64Builder::new());
        for s in segments {
            // `--qa off`: nothing checked, null.
            let c = s.qa.checked().then(|| s.qa.checks()[i].1.count);
            let v = match *name {
                "offset" => Some(s.qa.offset.mean_mps2),
                "drift" => Some(s.qa.drift.slope_mps2_per_min),
                "noise" => s.qa.noise.rms_mps2,
                _ => None,
            }
            .filter(|v| v.is_finite() && c.is_some());
            for _ in 0..rows(s) {
                count.append_option(c);
                value.append_option(v);
            }
        }
        out.push((format!("qa_{name}_count"), Arc::new(count.finish())));
        out.push((format!("qa_{name}_value"), Arc::new(value.finish())));
    }
    let (mut failed, mut replaced) = (BooleanBuilder::new(), UInt64Builder::new());
    for s in segments {
        let f = s.quality.iter().any(|q| q == QA_FAILED);
        for _ in 0..rows(s) {
            failed.append_option(s.qa.checked().then_some(f));
            replaced.append_option(s.qa_replaced_samples);
        }
    }
    out.push(("qa_failed".into(), Arc::new(failed.finish())));
    out.push(("qa_replaced_samples".into(), Arc::new(replaced.finish())));
    out
}

/// One Arrow array from a column's JSON values (see the module doc for the types).
fn column_array(values: &[Option<&Value>]) -> ArrayRef {
    let present = || values.iter().flatten();
    let all = |f: fn(&Value) -> bool| present().all(|v| f(v));
    if present().next().is_none() {
        // All null: a Float64 column of nulls (numbers are the usual nullable fields).
        let mut b = Float64Builder::new();
        values.iter().for_each(|_| b.append_null());
        return Arc::new(b.finish());
    }
    if all(Value::is_u64) {
        let mut b = UInt64Builder::new();
        values
            .iter()
            .for_each(|v| b.append_option(v.and_then(|v| v.as_u64())));
        Arc::new(b.finish())
    } else if all(Value::is_i64) {
        let mut b = Int64Builder::new();
        values
            .iter()
            .for_each(|v| b.append_option(v.and_then(|v| v.as_i64())));
        Arc::new(b.finish())
    } else if all(Value::is_number) {
        let mut b = Float64Builder::new();
        values
            .iter()
            .for_each(|v| b.append_option(v.and_then(|v| v.as_f64())));
        Arc::new(b.finish())
    } else if all(Value::is_boolean) {
        let mut b = BooleanBuilder::new();
        values
            .iter()
            .for_each(|v| b.append_option(v.and_then(|v| v.as_bool())));
        Arc::new(b.finish())
    } else if all(Value::is_string) {
        let mut b = StringBuilder::new();
        values
            .iter()
            .for_each(|v| b.append_option(v.and_then(|v| v.as_str())));
        Arc::new(b.finish())
    } else if all(|v| v.as_array().is_some_and(|a| a.iter().all(Value::is_string))) {
        let mut b = ListBuilder::new(StringBuilder::new());
        for v in values {
            match v.and_then(|v| v.as_array()) {
                Some(a) => {
                    a.iter().for_each(|x| b.values().append_option(x.as_str()));
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    } else if all(|v| {
        v.as_array()
            .is_some_and(|a| a.iter().all(|x| x.is_number() || x.is_null()))
    }) {
        let mut b = ListBuilder::new(Float64Builder::new());
        for v in values {
            match v.and_then(|v| v.as_array()) {
                Some(a) => {
                    a.iter().for_each(|x| b.values().append_option(x.as_f64()));
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    } else {
        // Mixed or deeper structures: their JSON text.
        let mut b = StringBuilder::new();
        for v in values {
            b.append_option(v.map(|v| v.to_string()));
        }
        Arc::new(b.finish())
    }
}

/// Write `batch` as one Parquet file (Snappy-compressed pages).
#[cfg(feature = "parquet")]
pub fn write_parquet(w: impl std::io::Write + Send, batch: &RecordBatch) -> Result<(), TableError> {
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::SNAPPY)
        .build();
    let mut writer = parquet::arrow::ArrowWriter::try_new(w, batch.schema(), Some(props))?;
    writer.write(batch)?;
    writer.close()?;
    Ok(())
}

/// `batch` as an Arrow IPC stream (what `pyarrow.ipc.open_stream` reads).
pub fn ipc_stream(batch: &RecordBatch) -> Result<Vec<u8>, TableError> {
    let mut out = Vec::new();
    {
        let mut w = arrow_ipc::writer::StreamWriter::try_new(&mut out, &batch.schema())?;
        w.write(batch)?;
        w.finish()?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Array, Float64Array, ListArray, StringArray, UInt64Array};

    #[test]
    fn keys_keep_the_text_order_and_nesting() {
        let k: Keys =
            serde_json::from_str(r#"{"b":1,"a":{"z":1,"y":[1,2]},"c":[{"q":1,"p":2}]}"#).unwrap();
        let names = |k: &Keys| -> Vec<String> { k.keys.iter().map(|(n, _)| n.clone()).collect() };
        assert_eq!(names(&k), ["b", "a", "c"]);
        assert!(k.keys[1].1.object && !k.keys[2].1.object);
        assert_eq!(names(&k.keys[1].1), ["z", "y"]);
        assert_eq!(names(&k.keys[2].1), ["q", "p"]);
    }

    #[test]
    fn column_types_follow_the_json_values() {
        let (u, f, s, n) = (
            serde_json::json!(3u64),
            serde_json::json!(0.1 + 0.2),
            serde_json::json!("x"),
            serde_json::json!(["gaps", "too_short"]),
        );
        let a = column_array(&[Some(&u), None]);
        let a = a.as_any().downcast_ref::<UInt64Array>().unwrap();
        assert_eq!((a.value(0), a.is_null(1)), (3, true));
        let a = column_array(&[Some(&f), Some(&u)]);
        let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
        assert_eq!(a.value(0).to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(a.value(1), 3.0);
        let a = column_array(&[Some(&s)]);
        assert_eq!(
            a.as_any().downcast_ref::<StringArray>().unwrap().value(0),
            "x"
        );
        let a = column_array(&[Some(&n)]);
        let a = a.as_any().downcast_ref::<ListArray>().unwrap();
        let inner = a.value(0);
        let inner = inner.as_any().downcast_ref::<StringArray>().unwrap();
        assert_eq!((inner.value(0), inner.value(1)), ("gaps", "too_short"));
    }
}
