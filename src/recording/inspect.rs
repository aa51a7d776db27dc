//! What `springride inspect` reports about one recording (complete or truncated).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use prost::Message as _;
use serde::Serialize;

use mcap::read::ChannelAccumulator;

use super::damage::ReadDamage;
use super::error::RecordError;
use super::events::MessageTap;
use super::framing::scan_records;
use super::live_file::TrailerKind;
use super::reader::read_events;
use super::sample_decoder::{decode_sample_in, decode_sample_prost_in};
use super::schema::DiagnosticPb;
use super::schema::{METADATA_NAME, TOPIC_ACCEL, TOPIC_DIAGNOSTICS};
use crate::event::{DiagnosticKind, GapDetector, Sample};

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
    /// Sequence numbers of the first and the last sample (null without samples). With
    /// `seq_gaps` 0 and `sample_count` = `last_seq - first_seq + 1` the file holds every
    /// number in between exactly once (a repeat or a step back would make the count larger);
    /// files of one recording continue where the previous one ended (`first_seq` = its
    /// `last_seq + 1`).
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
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

/// `(dt_ns / 1000.0).round() as i64` (half away from zero), in integers where that is the
/// same: below 2^40 ns the quotient's rounding error is far from a half (libm's `round` is a
/// call, per sample).
#[inline]
fn round_ns_to_us(dt_ns: i128) -> i64 {
    const EXACT: i128 = 1 << 40;
    if dt_ns.abs() < EXACT {
        // In i64: an i128 division is a call (`__divti3`), an i64 one by a constant a multiply.
        let d = dt_ns as i64;
        let (q, r) = (d / 1000, d % 1000);
        if r >= 500 {
            q + 1
        } else if r <= -500 {
            q - 1
        } else {
            q
        }
    } else {
        (dt_ns as f64 / 1000.0).round() as i64
    }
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

/// What a channel's messages are to `inspect` (`Unseen`: no message on it yet).
#[derive(Clone, Copy, PartialEq)]
enum Role {
    Unseen,
    Accel,
    Diagnostic,
    Other,
}

/// The per-message part of a [`FileReport`], filled by the event reader's tap (one pass
/// over the file, the same that finds the damage).
struct Tally {
    /// Channel id -> its report, from its first message (its `message_count` is filled in
    /// from `slots` at the end).
    channels: Vec<Option<ChannelReport>>,
    /// Channel id -> its role and message count: the per-message lookup, 16 bytes.
    slots: Vec<(Role, u64)>,
    messages: u64,
    /// Least and greatest log time (meaningful once `messages > 0`).
    min_log_time_ns: u64,
    max_log_time_ns: u64,
    sample_count: u64,
    first_seq: Option<u64>,
    gaps: GapDetector,
    seq_gaps: u64,
    seq_missing: u64,
    /// Distinct µs intervals between samples -> count; the current run of equal intervals
    /// (`run_dt_us`, `run_len`) is added when it ends (one map update per run, not per sample).
    dt_hist_us: BTreeMap<i64, u64>,
    run_dt_us: i64,
    run_len: u64,
    last_t_ns: Option<i128>,
    gap_diagnostics: u64,
    gap_diagnostic_missing: u64,
    diagnostics: BTreeMap<String, u64>,
}

impl Tally {
    fn new() -> Tally {
        Tally {
            channels: Vec::new(),
            slots: Vec::new(),
            messages: 0,
            min_log_time_ns: u64::MAX,
            max_log_time_ns: 0,
            sample_count: 0,
            first_seq: None,
            gaps: GapDetector::new(),
            seq_gaps: 0,
            seq_missing: 0,
            dt_hist_us: BTreeMap::new(),
            run_dt_us: 0,
            run_len: 0,
            last_t_ns: None,
            gap_diagnostics: 0,
            gap_diagnostic_missing: 0,
            diagnostics: BTreeMap::new(),
        }
    }

    /// The first message on channel `id`: its report, from the channel record.
    #[cold]
    fn first_on(&mut self, channels: &ChannelAccumulator<'static>, id: u16) {
        let Some(c) = channels.get(id) else { return };
        let report = ChannelReport {
            topic: c.topic.clone(),
            schema: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            schema_encoding: c
                .schema
                .as_ref()
                .map(|s| s.encoding.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            message_count: 0,
        };
        let role = match c.topic.as_str() {
            TOPIC_ACCEL => Role::Accel,
            TOPIC_DIAGNOSTICS => Role::Diagnostic,
            _ => Role::Other,
        };
        let i = id as usize;
        if self.channels.len() <= i {
            self.channels.resize(i + 1, None);
            self.slots.resize(i + 1, (Role::Unseen, 0));
        }
        self.channels[i] = Some(report);
        self.slots[i] = (role, 0);
    }

    /// The channels with messages, in channel id order, with their counts.
    fn take_channels(&mut self) -> Vec<ChannelReport> {
        std::mem::take(&mut self.channels)
            .into_iter()
            .zip(std::mem::take(&mut self.slots))
            .filter_map(|(c, (_, n))| {
                c.map(|c| ChannelReport {
                    message_count: n,
                    ..c
                })
            })
            .collect()
    }

    #[inline]
    fn sample(&mut self, s: &Sample) {
        self.sample_count += 1;
        if self.first_seq.is_none() {
            self.first_seq = Some(s.seq);
        }
        if let Some(DiagnosticKind::Gap { missing, .. }) = self.gaps.check(s.seq) {
            self.seq_gaps += 1;
            self.seq_missing += missing;
        }
        // Lean samples carry their DAQ time as the publish time (filled in by the decoder).
        let t_ns: i128 = match s.daq_time_us {
            Some(us) => us as i128 * 1000,
            None => s.mono_time_ns as i128,
        };
        if let Some(prev) = self.last_t_ns {
            let dt_us = round_ns_to_us(t_ns - prev);
            if dt_us > 0 {
                if dt_us != self.run_dt_us {
                    self.end_run();
                    self.run_dt_us = dt_us;
                }
                self.run_len += 1;
            }
        }
        self.last_t_ns = Some(t_ns);
    }

    fn end_run(&mut self) {
        if self.run_len > 0 {
            *self.dt_hist_us.entry(self.run_dt_us).or_insert(0) += self.run_len;
            self.run_len = 0;
        }
    }

    #[cold]
    fn diagnostic(&mut self, data: &[u8]) {
        let Ok(d) = DiagnosticPb::decode(data) else {
            return;
        };
        if d.kind == "gap" {
            self.gap_diagnostics += 1;
            self.gap_diagnostic_missing += d.missing.unwrap_or(0);
        }
        *self.diagnostics.entry(d.kind).or_insert(0) += 1;
    }
}

impl MessageTap for Tally {
    #[inline(always)]
    fn message(
        &mut self,
        channels: &ChannelAccumulator<'static>,
        id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) {
        self.messages += 1;
        self.min_log_time_ns = self.min_log_time_ns.min(log_time);
        self.max_log_time_ns = self.max_log_time_ns.max(log_time);
        let i = id as usize;
        if !matches!(self.slots.get(i), Some((r, _)) if *r != Role::Unseen) {
            self.first_on(channels, id);
        }
        // Still unseen: no channel record for it (counted in `messages` only).
        let Some((role, count)) = self.slots.get_mut(i) else {
            return;
        };
        if *role == Role::Unseen {
            return;
        }
        *count += 1;
        match *role {
            Role::Accel => {
                if let Some(s) = decode_sample_in(data, log_time, publish_time)
                    .or_else(|| decode_sample_prost_in(data, log_time, publish_time))
                {
                    self.sample(&s);
                }
            }
            Role::Diagnostic => self.diagnostic(data),
            Role::Other | Role::Unseen => {}
        }
    }

    fn into_any(self: Box<Self>) -> Box<dyn std::any::Any> {
        self
    }
}

/// Read the whole file once (bounded memory: the dt histogram holds distinct µs intervals):
/// the event reader finds the damage and hands every message to a tally; the record
/// walker ([`scan_records`], no decompression) gives the footer and the metadata.
pub fn inspect_file(path: &Path) -> Result<FileReport, RecordError> {
    let scan = scan_records(path)?;
    let mut reader = read_events(path)?.with_tap(Box::new(Tally::new()));
    // Events are only the damage diagnostics: the reader logs the damage, kept below.
    for item in reader.by_ref() {
        item?;
    }
    let damage = reader.damage().to_vec();
    let mut t = *reader
        .take_tap()
        .expect("the tap set above")
        .into_any()
        .downcast::<Tally>()
        .expect("a Tally");
    t.end_run();
    let (start_log_time_ns, end_log_time_ns) = match t.messages {
        0 => (None, None),
        _ => (Some(t.min_log_time_ns), Some(t.max_log_time_ns)),
    };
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
    let duration_s = match (start_log_time_ns, end_log_time_ns) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    let median = hist_median(&t.dt_hist_us);
    let channels = t.take_channels();
    Ok(FileReport {
        path: path.to_path_buf(),
        file_len: scan.file_len,
        complete: scan.complete,
        closed,
        status: status.to_string(),
        damage,
        valid_end,
        read_error: None,
        channels,
        messages: t.messages,
        start_log_time_ns,
        end_log_time_ns,
        duration_s,
        sample_count: t.sample_count,
        median_dt_s: median.map(|m| m as f64 * 1e-6),
        sample_rate_hz: median.map(|m| 1e6 / m as f64),
        first_seq: t.first_seq,
        last_seq: t.gaps.last_seq(),
        seq_gaps: t.seq_gaps,
        seq_missing: t.seq_missing,
        gap_diagnostics: t.gap_diagnostics,
        gap_diagnostic_missing: t.gap_diagnostic_missing,
        diagnostics: t.diagnostics,
        metadata: scan
            .metadata
            .iter()
            .find(|m| m.name == METADATA_NAME)
            .map(|m| m.metadata.clone())
            .unwrap_or_default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_rounding_matches_the_float_rounding() {
        let float = |d: i128| (d as f64 / 1000.0).round() as i64;
        let mut x = 1u64;
        let mut cases: Vec<i128> = vec![0, 499, 500, 501, -499, -500, -501, 999_500, 1_000_000];
        cases.extend([(1 << 40) - 1, (1 << 40) - 500, -(1 << 40) + 500, 1 << 41]);
        for _ in 0..100_000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let d = (x >> 24) as i128 - (1 << 39);
            cases.extend([d, d / 1000 * 1000 + 500, d / 1000 * 1000 - 500]);
        }
        for d in cases {
            assert_eq!(round_ns_to_us(d), float(d), "{d}");
        }
    }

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
