//! What `springride inspect` reports about one recording (complete or truncated).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use prost::Message as _;
use serde::Serialize;

use super::damage::{open_messages_skipping, scan_damage, ReadDamage};
use super::error::RecordError;
use super::framing::{scan_records, truncation_error};
use super::live_file::TrailerKind;
use super::schema::{AccelSamplePb, DiagnosticPb};
use super::schema::{METADATA_NAME, TOPIC_ACCEL, TOPIC_DIAGNOSTICS};
use crate::event::GapDetector;

/// One channel of a file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelReport {
    pub topic: String,
    /// Schema name (`""` for a schemaless channel).
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub message_count: u64,
}

/// The report of one file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileReport {
    pub path: PathBuf,
    pub file_len: u64,
    /// Footer and closing magic present (every byte up to the footer is framed; see
    /// `closed` and `damage` for whether the recording was finalised and fully readable).
    pub complete: bool,
    /// Finalised by the recorder (final summary with offsets). `complete && !closed`: a
    /// recording that was never closed (killed, power loss), valid up to its last flush.
    pub closed: bool,
    /// `complete`, `not_closed`, `truncated` or `damaged` (a chunk could not be read).
    pub status: String,
    /// What could not be read: truncation, skipped chunks with their lost log-time ranges.
    pub damage: Vec<ReadDamage>,
    /// Byte offset where the readable part ends (= `file_len` when complete).
    pub valid_end: u64,
    /// Why reading stopped early, for a truncated file.
    pub read_error: Option<String>,
    pub channels: Vec<ChannelReport>,
    pub messages: u64,
    pub start_log_time_ns: Option<u64>,
    pub end_log_time_ns: Option<u64>,
    pub duration_s: f64,
    pub sample_count: u64,
    /// Median interval between consecutive samples (DAQ time, else host monotonic time).
    pub median_dt_s: Option<f64>,
    /// 1 / `median_dt_s`.
    pub sample_rate_hz: Option<f64>,
    /// Sequence-number gaps found in the data, and samples missing in them.
    pub seq_gaps: u64,
    pub seq_missing: u64,
    /// `gap` diagnostics recorded by the source, and the samples they say are missing.
    pub gap_diagnostics: u64,
    pub gap_diagnostic_missing: u64,
    /// Diagnostics by kind name.
    pub diagnostics: BTreeMap<String, u64>,
    /// The `springride` metadata record (first one).
    pub metadata: BTreeMap<String, String>,
}

/// Median of a histogram `value -> count`.
fn hist_median(h: &BTreeMap<i64, u64>) -> Option<i64> {
    let n: u64 = h.values().sum();
    if n == 0 {
        return None;
    }
    let half = (n - 1) / 2; // lower median
    let mut acc = 0;
    for (v, c) in h {
        acc += c;
        if acc > half {
            return Some(*v);
        }
    }
    None
}

/// Read the whole file once (bounded memory: the dt histogram holds distinct µs intervals).
pub fn inspect_file(path: &Path) -> Result<FileReport, RecordError> {
    let scan = scan_records(path)?;
    let damage = scan_damage(path)?;
    let mut reader = open_messages_skipping(path, &damage, None)?;
    let closed = scan.complete
        && scan
            .footer
            .is_some_and(|f| TrailerKind::of_footer(&f) == TrailerKind::Final);
    let status = if damage
        .iter()
        .any(|d| matches!(d, ReadDamage::CorruptChunk { .. }))
    {
        "damaged"
    } else if !scan.complete || !damage.is_empty() {
        "truncated"
    } else if !closed {
        "not_closed"
    } else {
        "complete"
    };
    let valid_end = damage
        .iter()
        .find_map(|d| match d {
            ReadDamage::Truncated { valid_end, .. } => Some(*valid_end),
            _ => None,
        })
        .unwrap_or(scan.valid_end);
    let mut channels: BTreeMap<u16, ChannelReport> = BTreeMap::new();
    let mut rep = FileReport {
        path: path.to_path_buf(),
        file_len: scan.file_len,
        complete: scan.complete,
        closed,
        status: status.to_string(),
        damage: damage.clone(),
        valid_end,
        read_error: None,
        channels: Vec::new(),
        messages: 0,
        start_log_time_ns: None,
        end_log_time_ns: None,
        duration_s: 0.0,
        sample_count: 0,
        median_dt_s: None,
        sample_rate_hz: None,
        seq_gaps: 0,
        seq_missing: 0,
        gap_diagnostics: 0,
        gap_diagnostic_missing: 0,
        diagnostics: BTreeMap::new(),
        metadata: scan
            .metadata
            .iter()
            .find(|m| m.name == METADATA_NAME)
            .map(|m| m.metadata.clone())
            .unwrap_or_default(),
    };
    let mut gaps = GapDetector::new();
    let mut dt_hist_us: BTreeMap<i64, u64> = BTreeMap::new();
    let mut last_t_ns: Option<i128> = None;
    for item in reader.by_ref() {
        let msg = match item {
            Ok(m) => m,
            Err(e) => {
                let err = truncation_error(path, e.to_string());
                rep.read_error = Some(err.to_string());
                if let RecordError::Truncated { valid_end, .. } = err {
                    rep.valid_end = valid_end;
                }
                break;
            }
        };
        rep.messages += 1;
        rep.start_log_time_ns = Some(
            rep.start_log_time_ns
                .map_or(msg.log_time, |t| t.min(msg.log_time)),
        );
        rep.end_log_time_ns = Some(
            rep.end_log_time_ns
                .map_or(msg.log_time, |t| t.max(msg.log_time)),
        );
        let ch = channels
            .entry(msg.channel.id)
            .or_insert_with(|| ChannelReport {
                topic: msg.channel.topic.clone(),
                schema: msg
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                schema_encoding: msg
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.encoding.clone())
                    .unwrap_or_default(),
                message_encoding: msg.channel.message_encoding.clone(),
                message_count: 0,
            });
        ch.message_count += 1;
        match msg.channel.topic.as_str() {
            TOPIC_ACCEL => {
                let Ok(s) = AccelSamplePb::decode(&*msg.data) else {
                    continue;
                };
                rep.sample_count += 1;
                if let Some(crate::event::DiagnosticKind::Gap { missing, .. }) = gaps.check(s.seq) {
                    rep.seq_gaps += 1;
                    rep.seq_missing += missing;
                }
                // Lean samples carry their DAQ time as the publish time.
                let daq_us = match s.daq_time_us {
                    Some(us) => Some(us),
                    None if s.daq_time_in_publish_time == Some(true) => {
                        Some(msg.publish_time / 1000)
                    }
                    None => None,
                };
                let t_ns: i128 = match daq_us {
                    Some(us) => us as i128 * 1000,
                    None => s.mono_time_ns as i128,
                };
                if let Some(prev) = last_t_ns {
                    let dt_us = ((t_ns - prev) as f64 / 1000.0).round() as i64;
                    if dt_us > 0 {
                        *dt_hist_us.entry(dt_us).or_insert(0) += 1;
                    }
                }
                last_t_ns = Some(t_ns);
            }
            TOPIC_DIAGNOSTICS => {
                let Ok(d) = DiagnosticPb::decode(&*msg.data) else {
                    continue;
                };
                if d.kind == "gap" {
                    rep.gap_diagnostics += 1;
                    rep.gap_diagnostic_missing += d.missing.unwrap_or(0);
                }
                *rep.diagnostics.entry(d.kind).or_insert(0) += 1;
            }
            _ => {}
        }
    }
    rep.channels = channels.into_values().collect();
    if let (Some(a), Some(b)) = (rep.start_log_time_ns, rep.end_log_time_ns) {
        rep.duration_s = (b - a) as f64 * 1e-9;
    }
    if let Some(m) = hist_median(&dt_hist_us) {
        rep.median_dt_s = Some(m as f64 * 1e-6);
        rep.sample_rate_hz = Some(1e6 / m as f64);
    }
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_median_matches_sorted_median() {
        let values = [5i64, 1, 3, 3, 9, 1000, 3, 2];
        let mut h = BTreeMap::new();
        for v in values {
            *h.entry(v).or_insert(0) += 1;
        }
        let mut sorted = values.to_vec();
        sorted.sort();
        assert_eq!(hist_median(&h), Some(sorted[(sorted.len() - 1) / 2]));
        assert_eq!(hist_median(&BTreeMap::new()), None);
    }
}
