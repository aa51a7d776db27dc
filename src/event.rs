//! Events: the one vocabulary every layer speaks — [`Sample`], [`Marker`], [`Diagnostic`],
//! the car's position [`Fix`] and vehicle [`Speed`] (wrapped in a [`SourceEvent`]) and the gap
//! detectors every source shares.
//!
//! Bottom layer: imports only the generated schema ([`crate::proto`]) for the kinds' names.

use crate::proto::DiagnosticKindName;

/// Default data-time origin of files with no clock of their own — `synth` recordings
/// (`--start`) and replayed CSV files: 2026-01-01T00:00:00Z, in ns since the Unix epoch. Fixed
/// so that files stay reproducible; non-zero so that Foxglove places them on a real date.
pub const DEFAULT_START_NS: i64 = 1_767_225_600_000_000_000;

/// One accelerometer reading from the lower control arm.
///
/// Times: `daq_time_us` is the DAQ's own clock when the device sends one
/// (serial binary/ASCII frames carry it; CAN frames usually do not);
/// `host_time_ns` is host wall-clock (UNIX epoch, ns) at reception — the sample's *data time*,
/// its MCAP `log_time` (`synth`: start epoch + sample time; replays keep the recording's);
/// `mono_time_ns` is host monotonic time (ns since an arbitrary origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sequence number: from the device where it sends one, else counted by the source.
    pub seq: u64,
    /// DAQ timestamp in µs, where the device sends one.
    pub daq_time_us: Option<u64>,
    /// Host wall clock at reception, ns since the UNIX epoch.
    pub host_time_ns: i64,
    /// Host monotonic clock at reception, ns.
    pub mono_time_ns: u64,
    /// Vertical acceleration, m/s².
    pub az_mps2: f64,
    /// Longitudinal acceleration, m/s², if the sensor has the axis.
    pub ax_mps2: Option<f64>,
    /// Lateral acceleration, m/s², if the sensor has the axis.
    pub ay_mps2: Option<f64>,
}

impl Sample {
    /// A vertical-only sample with the given sequence number and DAQ time.
    pub fn vertical(seq: u64, daq_time_us: Option<u64>, az_mps2: f64) -> Self {
        Sample {
            seq,
            daq_time_us,
            host_time_ns: 0,
            mono_time_ns: 0,
            az_mps2,
            ax_mps2: None,
            ay_mps2: None,
        }
    }

    /// Best time of the sample in seconds: DAQ time if present, else host monotonic time.
    pub fn time_s(&self) -> f64 {
        match self.daq_time_us {
            Some(t) => t as f64 * 1e-6,
            None => self.mono_time_ns as f64 * 1e-9,
        }
    }
}

/// What a source emits: samples, segment markers and diagnostics, in arrival order.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceEvent {
    Sample(Sample),
    Marker(Marker),
    Diagnostic(Diagnostic),
    /// A position fix (boxed: a few per second beside a thousand samples, so the hot path's
    /// event stays the size of a sample).
    Fix(Box<Fix>),
    /// A vehicle-speed reading (CAN wheel speed).
    Speed(Speed),
}

/// A position fix from a GNSS receiver (gpsd `TPV`, NMEA `RMC`/`GGA`, a CSV replay's
/// `lat_deg`/`lon_deg` columns), WGS 84.
///
/// `host_time_ns` is the fix's *data time* on the samples' clock (the host wall clock at
/// reception, as [`Sample::host_time_ns`]; a replay keeps the recording's): its MCAP
/// `log_time`, and what orders it among the samples. A receiver without a fix sends no `Fix`
/// but a [`DiagnosticKind::NoFix`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    /// Data time: host wall clock at reception, ns since the UNIX epoch.
    pub host_time_ns: i64,
    /// The receiver's own UTC time of the fix, ns since the UNIX epoch, where it sends one.
    pub gps_time_ns: Option<i64>,
    /// Latitude, degrees north (WGS 84).
    pub lat_deg: f64,
    /// Longitude, degrees east (WGS 84).
    pub lon_deg: f64,
    /// Altitude above mean sea level, m (3-D fixes).
    pub alt_m: Option<f64>,
    /// Speed over ground from the receiver, m/s.
    pub speed_mps: Option<f64>,
    /// Course over ground, degrees clockwise from true north.
    pub track_deg: Option<f64>,
    pub quality: FixQuality,
    /// Satellites used in the fix.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
}

impl Fix {
    /// A fix that carries only a position (autonomous GNSS, nothing else known), as a CSV
    /// track's rows give it; set other fields with `Fix { speed_mps: .., ..Fix::position(..) }`.
    pub fn position(host_time_ns: i64, lat_deg: f64, lon_deg: f64) -> Fix {
        Fix {
            host_time_ns,
            gps_time_ns: None,
            lat_deg,
            lon_deg,
            alt_m: None,
            speed_mps: None,
            track_deg: None,
            quality: FixQuality::Gps,
            satellites: None,
            hdop: None,
        }
    }
}

/// How a fix was obtained (NMEA GGA quality 1/2/4/5/6; gpsd TPV `status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixQuality {
    /// Autonomous GNSS (GGA 1; gpsd status 1).
    Gps,
    /// Differential: SBAS, DGPS (GGA 2; gpsd status 2).
    Dgps,
    /// RTK with fixed integers (GGA 4; gpsd status 3).
    RtkFixed,
    /// RTK float (GGA 5; gpsd status 4).
    RtkFloat,
    /// Dead reckoning / estimated (GGA 6; gpsd status 5 or 6).
    Estimated,
}

impl FixQuality {
    /// Stable short name, as recorded (`gps`, `dgps`, `rtk_fixed`, `rtk_float`, `estimated`).
    pub fn name(self) -> &'static str {
        match self {
            FixQuality::Gps => "gps",
            FixQuality::Dgps => "dgps",
            FixQuality::RtkFixed => "rtk_fixed",
            FixQuality::RtkFloat => "rtk_float",
            FixQuality::Estimated => "estimated",
        }
    }

    /// The inverse of [`FixQuality::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [
            FixQuality::Gps,
            FixQuality::Dgps,
            FixQuality::RtkFixed,
            FixQuality::RtkFloat,
            FixQuality::Estimated,
        ]
        .into_iter()
        .find(|q| q.name() == name)
    }
}

/// Vehicle speed from the car's bus (a wheel-speed or vehicle-speed CAN signal), m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Speed {
    /// Data time: host wall clock at reception, ns since the UNIX epoch (as [`Fix::host_time_ns`]).
    pub host_time_ns: i64,
    /// Speed, m/s (the source converts the signal's `km/h`).
    pub speed_mps: f64,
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
    /// A replayed file ends early: readable up to byte `valid_end` of `file_len`.
    Truncated { valid_end: u64, file_len: u64 },
    /// A replayed recording that was never closed (the recorder was killed, or the power cut):
    /// every message up to its last flush is there, what came after it is not.
    NotClosed,
    /// A chunk of a replayed file (at byte `offset`) failed its CRC or did not decompress:
    /// its messages, log time `start_ns..=end_ns` (0 when unknown), are lost.
    CorruptChunk {
        offset: u64,
        start_ns: u64,
        end_ns: u64,
    },
    /// A replayed text row (CSV) or line (candump) that did not parse: counted and skipped.
    BadRow,
    /// A decoded value outside its declared range (CAN: the DBC `[min|max]`); the sample is
    /// recorded.
    OutOfRange,
    /// The position receiver is connected but has no fix (gpsd TPV mode 1, NMEA status `V` /
    /// GGA quality 0).
    NoFix,
    /// A position fix ignored: it jumps further than the speed allows, or lies outside WGS 84.
    FixRejected,
    /// A segment's load-data quality check that flagged something (level warning), or the
    /// segment's `qa_failed` flag (`check` = [`QaFlag::FAILED`], level error).
    Qa(Box<QaFlag>),
    /// Anything else worth keeping in the recording.
    Other,
}

/// A [`DiagnosticKind::Qa`]: one check of a segment's `qa` object (boxed: the event stays small).
#[derive(Debug, Clone, PartialEq)]
pub struct QaFlag {
    /// The check's name in the `qa` object (`spikes`, `flat`, …) or [`QaFlag::FAILED`].
    pub check: String,
    /// The check's count (flagged samples or runs, 1 for a segment-wide check); for
    /// `qa_failed` the flagged samples.
    pub count: u64,
    /// The first flagged times, s from the input's start (the check's `times_s`).
    pub times_s: Vec<f64>,
    /// The check's measured value (offset, drift, noise floor; the flagged share for
    /// `qa_failed`), where it has one.
    pub value: Option<f64>,
}

impl QaFlag {
    /// The check name of the segment's `qa_failed` flag.
    pub const FAILED: &'static str = "qa_failed";

    /// Whether this is the `qa_failed` flag (an error) rather than a check (a warning).
    pub fn failed(&self) -> bool {
        self.check == Self::FAILED
    }
}

impl DiagnosticKind {
    /// Stable short name used in MCAP diagnostics and reports: the value name of the schema's
    /// `DiagnosticKindName` (`proto/springride.proto`).
    pub fn name(&self) -> &'static str {
        self.schema_name().as_str_name()
    }

    /// The schema's name of this kind.
    pub fn schema_name(&self) -> DiagnosticKindName {
        match self {
            DiagnosticKind::Gap { .. } => DiagnosticKindName::Gap,
            DiagnosticKind::CrcError => DiagnosticKindName::CrcError,
            DiagnosticKind::FramingError => DiagnosticKindName::FramingError,
            DiagnosticKind::Connected => DiagnosticKindName::Connected,
            DiagnosticKind::Disconnected => DiagnosticKindName::Disconnected,
            DiagnosticKind::Reconnected { .. } => DiagnosticKindName::Reconnected,
            DiagnosticKind::CanError { .. } => DiagnosticKindName::CanError,
            DiagnosticKind::QueueDrop { .. } => DiagnosticKindName::QueueDrop,
            DiagnosticKind::DiskFloor { .. } => DiagnosticKindName::DiskFloor,
            DiagnosticKind::Truncated { .. } => DiagnosticKindName::Truncated,
            DiagnosticKind::NotClosed => DiagnosticKindName::NotClosed,
            DiagnosticKind::CorruptChunk { .. } => DiagnosticKindName::CorruptChunk,
            DiagnosticKind::BadRow => DiagnosticKindName::BadRow,
            DiagnosticKind::OutOfRange => DiagnosticKindName::OutOfRange,
            DiagnosticKind::NoFix => DiagnosticKindName::NoFix,
            DiagnosticKind::FixRejected => DiagnosticKindName::FixRejected,
            DiagnosticKind::Qa(_) => DiagnosticKindName::Qa,
            DiagnosticKind::Other => DiagnosticKindName::Other,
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

/// Detects gaps in a timestamp series with a known nominal interval: an interval
/// `dt > 1.5 × nominal` is a gap of `round(dt / nominal) − 1` missing samples.
/// A timestamp that does not increase resets the detector (device restart / file splice).
#[derive(Debug, Clone)]
pub struct TimeGapDetector {
    nominal_dt_us: f64,
    last: Option<(u64, u64)>,
}

impl TimeGapDetector {
    /// `nominal_dt_us` must be positive and finite (callers validate the sample rate).
    pub fn new(nominal_dt_us: f64) -> Self {
        TimeGapDetector {
            nominal_dt_us,
            last: None,
        }
    }

    /// The nominal interval, µs.
    pub fn nominal_dt_us(&self) -> f64 {
        self.nominal_dt_us
    }

    /// Feeds the next sample's sequence number and time; returns a `Gap` if samples are missing
    /// before it (`after_seq` is the previous sample's sequence number).
    pub fn check(&mut self, seq: u64, t_us: u64) -> Option<DiagnosticKind> {
        let gap = match self.last {
            Some((last_seq, last_t)) if t_us > last_t => {
                let dt = (t_us - last_t) as f64;
                if dt > 1.5 * self.nominal_dt_us {
                    let missing = ((dt / self.nominal_dt_us).round() as u64)
                        .saturating_sub(1)
                        .max(1);
                    Some(DiagnosticKind::Gap {
                        after_seq: last_seq,
                        missing,
                    })
                } else {
                    None
                }
            }
            _ => None,
        };
        self.last = Some((seq, t_us));
        gap
    }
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

    #[test]
    fn time_gap_detector_counts_missing() {
        let mut g = TimeGapDetector::new(1000.0);
        assert_eq!(g.check(0, 0), None);
        assert_eq!(g.check(1, 1000), None);
        assert_eq!(g.check(2, 2400), None, "1.4 × nominal is jitter");
        assert_eq!(
            g.check(3, 6400),
            Some(DiagnosticKind::Gap {
                after_seq: 2,
                missing: 3
            })
        );
        assert_eq!(g.check(4, 100), None, "backwards resets");
        assert_eq!(
            g.check(5, 1700),
            Some(DiagnosticKind::Gap {
                after_seq: 4,
                missing: 1
            })
        );
    }
}
