//! Sources: everything that yields [`SourceEvent`]s — live DAQs (serial, SocketCAN),
//! replayed files (MCAP, CSV, candump) and the synthetic road.
//!
//! Live sources are async tasks that send events into a bounded channel; replay readers are
//! plain synchronous iterators (so `analyze` runs at full speed without tokio), wrapped by an
//! async pacer for `run`.

pub mod can;
pub mod candump;
pub mod csv;
pub mod protocol;
pub mod replay;
pub mod serial;
pub mod synthetic;

pub use crate::sample::Sample;

/// What a source emits: samples, segment markers and diagnostics, in arrival order.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceEvent {
    Sample(Sample),
    Marker(Marker),
    Diagnostic(Diagnostic),
}

/// A road-segment marker (marker frame on serial, marker CAN ID, marker channel in MCAP).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Time of the marker on the same clock as [`Sample::time_s`].
    pub time_s: f64,
    /// Free-text label, e.g. `residential`; empty when the device sends none.
    pub label: String,
}

/// A counted, timestamped anomaly. Never papered over: gaps, CRC errors, reconnects, drops.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Host monotonic time, ns.
    pub mono_time_ns: u64,
    pub kind: DiagnosticKind,
    /// Human-readable detail (device path, byte offset, ...).
    pub detail: String,
}

/// The kinds of diagnostics every source and the recorder can report.
#[derive(Debug, Clone, PartialEq)]
pub enum DiagnosticKind {
    /// Missing sequence numbers (or a timestamp jump): `missing` samples after `after_seq`.
    Gap { after_seq: u64, missing: u64 },
    /// A frame whose CRC did not match.
    CrcError,
    /// Bytes that did not form a frame (bad sync, bad length, unparsable line).
    FramingError,
    /// The device was opened (first open; later opens are `Reconnected`).
    Connected,
    /// The device went away (read returned 0 / failed, interface down).
    Disconnected,
    /// The device is back after `downtime_ms`.
    Reconnected { downtime_ms: u64 },
    /// A CAN error frame, by class (e.g. `bus-off`, `controller`, `protocol`).
    CanError { class: String },
    /// Samples dropped because a bounded queue was full.
    QueueDrop { count: u64 },
    /// Recording stopped: free disk space below the configured floor.
    DiskFloor { free_bytes: u64 },
    /// A decoded value outside its declared range (CAN: the DBC `[min|max]`); the sample is
    /// recorded.
    OutOfRange,
    /// Anything else worth keeping in the recording.
    Other,
}

impl DiagnosticKind {
    /// Stable short name used in MCAP diagnostics and reports.
    pub fn name(&self) -> &'static str {
        match self {
            DiagnosticKind::Gap { .. } => "gap",
            DiagnosticKind::CrcError => "crc_error",
            DiagnosticKind::FramingError => "framing_error",
            DiagnosticKind::Connected => "connected",
            DiagnosticKind::Disconnected => "disconnected",
            DiagnosticKind::Reconnected { .. } => "reconnected",
            DiagnosticKind::CanError { .. } => "can_error",
            DiagnosticKind::QueueDrop { .. } => "queue_drop",
            DiagnosticKind::DiskFloor { .. } => "disk_floor",
            DiagnosticKind::OutOfRange => "out_of_range",
            DiagnosticKind::Other => "other",
        }
    }
}

/// Tracks sequence numbers and reports gaps; shared by every source so gap logic is one piece.
#[derive(Debug, Default, Clone)]
pub struct GapDetector {
    last_seq: Option<u64>,
}

impl GapDetector {
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed the next sequence number; returns `Some(Gap)` if numbers were skipped.
    /// A sequence number that goes backwards (device restart) resets the detector.
    pub fn check(&mut self, seq: u64) -> Option<DiagnosticKind> {
        let gap = match self.last_seq {
            Some(last) if seq > last + 1 => Some(DiagnosticKind::Gap {
                after_seq: last,
                missing: seq - last - 1,
            }),
            _ => None,
        };
        self.last_seq = Some(seq);
        gap
    }

    /// Last sequence number seen.
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }
}

/// Monotonic time now, ns (CLOCK_MONOTONIC).
pub fn mono_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Wall-clock time now, ns since the UNIX epoch.
pub fn wall_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_detector_reports_missing_numbers() {
        let mut g = GapDetector::new();
        assert_eq!(g.check(5), None);
        assert_eq!(g.check(6), None);
        assert_eq!(
            g.check(9),
            Some(DiagnosticKind::Gap {
                after_seq: 6,
                missing: 2
            })
        );
        assert_eq!(g.check(2), None, "restart resets");
        assert_eq!(g.last_seq(), Some(2));
    }
}
