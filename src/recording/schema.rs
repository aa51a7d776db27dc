//! The recording's names and wire types in one place: topics, schema names and the metadata
//! record's name (imported by the writer, the readers, `inspect` and the live view), the
//! protobuf wire types of the channels and their schema (generated from the `.proto`), and the
//! conversions between events and their messages.
//!
//! Why protobuf and not JSON: a sample is ~40 bytes of protobuf vs ~170 bytes of JSON before
//! compression, encoding is ~2x faster (crate-notes: 1.9 M vs 1.0 M msg/s), `f64` values are
//! carried as IEEE-754 bit patterns (bit-identical replay, NaN and -0.0 included), and
//! Foxglove and the Python `mcap-protobuf-support` decoder read it from the schema alone.
//!
//! The schema is `proto/springride.proto` (proto2, package `springride`), the single source:
//! `build.rs` generates the message types ([`crate::proto`]), the field numbers of the reader's
//! hand decoder and the [`FileDescriptorSet`] stored in every recording.

use prost_types::FileDescriptorSet;

use crate::event::{Diagnostic, DiagnosticKind};

/// Topic of the raw acceleration channel.
pub const TOPIC_ACCEL: &str = "/accel/raw";
/// Topic of the diagnostics channel.
pub const TOPIC_DIAGNOSTICS: &str = "/diagnostics";
/// Topic of the segment markers channel.
pub const TOPIC_MARKERS: &str = "/markers";
/// Topic of the per-segment results channel (JSON text).
pub const TOPIC_RESULTS: &str = "/results";
/// Schema name of the results channel.
pub const RESULT_SCHEMA: &str = "springride.SegmentResult";
/// Topic of the diagnostics as Foxglove `foxglove.Log` (the Log panel).
pub const TOPIC_LOG: &str = "/log";
/// Topic of the segment markers as Foxglove `foxglove.Event`.
pub const TOPIC_EVENTS: &str = "/events";
/// Topic of the operator's notes (`springride ctl note`) as Foxglove `foxglove.Log`.
pub const TOPIC_NOTES: &str = "/notes";
/// The `name` of a note's `foxglove.Log`.
pub const NOTE_LOG_NAME: &str = "ctl";
/// Topic of the running per-variant metrics (JSON, `springride.LiveMetrics`).
pub const TOPIC_METRICS: &str = "/live/metrics";
/// Name of the metadata record repeated at the start of every file.
pub const METADATA_NAME: &str = "springride";
/// Full protobuf name of the sample message (MCAP schema name).
pub const SAMPLE_SCHEMA: &str = "springride.AccelSample";
/// Full protobuf name of the diagnostic message.
pub const DIAGNOSTIC_SCHEMA: &str = "springride.Diagnostic";
/// Full protobuf name of the marker message.
pub const MARKER_SCHEMA: &str = "springride.SegmentMarker";
/// Topic of the position fixes as Foxglove `foxglove.LocationFix` (the Map panel).
pub const TOPIC_GPS: &str = "/gps";
/// Topic of what a fix carries beyond its `LocationFix` (`springride.GpsStatus`).
pub const TOPIC_GPS_STATUS: &str = "/gps/status";
/// Full protobuf name of the fix status message.
pub const GPS_STATUS_SCHEMA: &str = "springride.GpsStatus";
/// Topic of the vehicle speed (`springride.VehicleSpeed`).
pub const TOPIC_SPEED: &str = "/speed";
/// Full protobuf name of the vehicle-speed message.
pub const SPEED_SCHEMA: &str = "springride.VehicleSpeed";
/// Frame id of the `/gps` messages.
pub const GPS_FRAME_ID: &str = "gps";
/// User equivalent range error, m (1 σ), for the `/gps` covariance from HDOP: σ_E = σ_N =
/// HDOP × UERE, σ_U = 2 × HDOP × UERE (the ROS `nmea_navsat_driver` approximation; 5 m is a
/// single-frequency receiver without corrections).
pub const GPS_UERE_M: f64 = 5.0;

pub use crate::proto::{
    AccelSample as AccelSamplePb, Diagnostic as DiagnosticPb, GpsStatus as GpsStatusPb,
    SegmentMarker as SegmentMarkerPb, VehicleSpeed as VehicleSpeedPb,
};

/// A fix as its Foxglove `foxglove.LocationFix` at `time_ns`: position, altitude (0 without
/// one), frame [`GPS_FRAME_ID`], heading from the track (rad), and the ENU covariance from
/// HDOP ([`GPS_UERE_M`], type `APPROXIMATED`; `UNKNOWN` and empty without HDOP).
pub fn fix_location(f: &crate::event::Fix, time_ns: u64) -> foxglove::messages::LocationFix {
    use foxglove::messages::location_fix::PositionCovarianceType as C;
    let (position_covariance, cov_type) = match f.hdop {
        Some(h) if h.is_finite() && h > 0.0 => {
            let var_h = (h * GPS_UERE_M).powi(2);
            let var_u = (2.0 * h * GPS_UERE_M).powi(2);
            (
                vec![var_h, 0.0, 0.0, 0.0, var_h, 0.0, 0.0, 0.0, var_u],
                C::Approximated,
            )
        }
        _ => (Vec::new(), C::Unknown),
    };
    foxglove::messages::LocationFix {
        timestamp: Some(foxglove_timestamp(time_ns)),
        frame_id: GPS_FRAME_ID.to_string(),
        latitude: f.lat_deg,
        longitude: f.lon_deg,
        altitude: f.alt_m.unwrap_or(0.0),
        position_covariance,
        position_covariance_type: cov_type as i32,
        heading: f.track_deg.map(f64::to_radians),
        velocity: None,
        color: None,
        metadata: Vec::new(),
    }
}

/// What a fix carries beyond its `LocationFix` (`/gps/status`), written at `log_time`: the
/// data time only when it is not the log time.
pub fn fix_status_pb(f: &crate::event::Fix, log_time: u64) -> GpsStatusPb {
    GpsStatusPb {
        quality: f.quality.name().to_string(),
        satellites: f.satellites,
        hdop: f.hdop,
        speed_mps: f.speed_mps,
        track_deg: f.track_deg,
        gps_time_ns: f.gps_time_ns,
        alt_m: f.alt_m,
        host_time_ns: (f.host_time_ns < 0 || f.host_time_ns as u64 != log_time)
            .then_some(f.host_time_ns),
    }
}

/// A fix from its `LocationFix` at `log_time` and, when there is one, its status: exact for
/// what was written. Without a status (a file from another writer) the quality is `Gps`, the
/// altitude the `LocationFix`'s, and the rest absent; `None` for an unknown quality name.
pub fn fix_from_pb(
    loc: &foxglove::messages::LocationFix,
    status: Option<GpsStatusPb>,
    log_time: u64,
) -> Option<crate::event::Fix> {
    let log_ns = log_time.min(i64::MAX as u64) as i64;
    let mut fix = crate::event::Fix {
        alt_m: Some(loc.altitude),
        ..crate::event::Fix::position(log_ns, loc.latitude, loc.longitude)
    };
    if let Some(st) = status {
        fix.quality = crate::event::FixQuality::from_name(&st.quality)?;
        fix.host_time_ns = st.host_time_ns.unwrap_or(log_ns);
        fix.gps_time_ns = st.gps_time_ns;
        fix.alt_m = st.alt_m;
        fix.speed_mps = st.speed_mps;
        fix.track_deg = st.track_deg;
        fix.satellites = st.satellites;
        fix.hdop = st.hdop;
    }
    Some(fix)
}

/// A vehicle speed as its `springride.VehicleSpeed` at `log_time` (the data time in the
/// payload only when it is not the log time).
pub fn speed_pb(s: &crate::event::Speed, log_time: u64) -> VehicleSpeedPb {
    VehicleSpeedPb {
        speed_mps: s.speed_mps,
        host_time_ns: (s.host_time_ns < 0 || s.host_time_ns as u64 != log_time)
            .then_some(s.host_time_ns),
    }
}

/// Inverse of [`speed_pb`], the data time being `log_time` unless the payload has one.
pub fn speed_from_pb(pb: VehicleSpeedPb, log_time: u64) -> crate::event::Speed {
    crate::event::Speed {
        host_time_ns: pb
            .host_time_ns
            .unwrap_or(log_time.min(i64::MAX as u64) as i64),
        speed_mps: pb.speed_mps,
    }
}

impl From<&crate::event::Sample> for AccelSamplePb {
    /// Every field in the payload (live view, full recordings).
    fn from(s: &crate::event::Sample) -> Self {
        AccelSamplePb {
            seq: s.seq,
            daq_time_us: s.daq_time_us,
            host_time_ns: Some(s.host_time_ns),
            mono_time_ns: s.mono_time_ns,
            az_mps2: s.az_mps2,
            ax_mps2: s.ax_mps2,
            ay_mps2: s.ay_mps2,
            daq_time_in_publish_time: None,
        }
    }
}

/// The MCAP `log_time` of a sample: its host time (ns), clamped at 0.
pub fn sample_log_time(s: &crate::event::Sample) -> u64 {
    s.host_time_ns.max(0) as u64
}

/// The MCAP `publish_time` of a sample: its DAQ time in ns when it has one (and it fits), else
/// the log time.
pub fn sample_publish_time(s: &crate::event::Sample) -> u64 {
    s.daq_time_us
        .map(|us| us.saturating_mul(1000))
        .unwrap_or_else(|| sample_log_time(s))
}

/// A sample without what the MCAP message header already carries (lean recordings): no
/// `host_time_ns` when it is the log time, and the DAQ time as the publish time
/// (`daq_time_in_publish_time`) when `daq_time_us * 1000` fits in a u64. [`sample_from_lean`]
/// restores the sample exactly.
pub fn lean_sample_pb(s: &crate::event::Sample) -> AccelSamplePb {
    let daq_in_header = s
        .daq_time_us
        .is_some_and(|us| us.checked_mul(1000).is_some());
    AccelSamplePb {
        seq: s.seq,
        daq_time_us: if daq_in_header { None } else { s.daq_time_us },
        host_time_ns: (s.host_time_ns < 0).then_some(s.host_time_ns),
        mono_time_ns: s.mono_time_ns,
        az_mps2: s.az_mps2,
        ax_mps2: s.ax_mps2,
        ay_mps2: s.ay_mps2,
        daq_time_in_publish_time: daq_in_header.then_some(true),
    }
}

/// Fill in a decoded sample's times from its message header: an absent `host_time_ns` is the
/// `log_time`; `daq_time_in_publish_time` means the DAQ time is `publish_time / 1000`. Samples of
/// full recordings (every older file) carry their times and are left as they are.
pub fn sample_from_lean(
    s: &mut crate::event::Sample,
    host_time_absent: bool,
    daq_in_publish_time: bool,
    log_time: u64,
    publish_time: u64,
) {
    if host_time_absent {
        s.host_time_ns = log_time.min(i64::MAX as u64) as i64;
    }
    if daq_in_publish_time && s.daq_time_us.is_none() {
        s.daq_time_us = Some(publish_time / 1000);
    }
}

/// A diagnostic as its `springride.Diagnostic` message.
pub(crate) fn diagnostic_to_pb(d: &Diagnostic) -> DiagnosticPb {
    let mut pb = DiagnosticPb {
        mono_time_ns: d.mono_time_ns,
        kind: d.kind.name().to_string(),
        detail: d.detail.clone(),
        ..Default::default()
    };
    match &d.kind {
        DiagnosticKind::Gap { after_seq, missing } => {
            pb.after_seq = Some(*after_seq);
            pb.missing = Some(*missing);
        }
        DiagnosticKind::Reconnected { downtime_ms } => pb.downtime_ms = Some(*downtime_ms),
        DiagnosticKind::CanError { class } => pb.class = Some(class.clone()),
        DiagnosticKind::QueueDrop { count } => pb.count = Some(*count),
        DiagnosticKind::DiskFloor { free_bytes } => pb.free_bytes = Some(*free_bytes),
        DiagnosticKind::Truncated {
            valid_end,
            file_len,
        } => {
            pb.byte_offset = Some(*valid_end);
            pb.file_len = Some(*file_len);
        }
        DiagnosticKind::CorruptChunk {
            offset,
            start_ns,
            end_ns,
        } => {
            pb.byte_offset = Some(*offset);
            pb.start_ns = Some(*start_ns);
            pb.end_ns = Some(*end_ns);
        }
        DiagnosticKind::Qa(q) => {
            pb.count = Some(q.count);
            pb.check = Some(q.check.clone());
            pb.value = q.value;
            pb.times_s = q.times_s.clone();
        }
        DiagnosticKind::CrcError
        | DiagnosticKind::FramingError
        | DiagnosticKind::Connected
        | DiagnosticKind::Disconnected
        | DiagnosticKind::BadRow
        | DiagnosticKind::OutOfRange
        | DiagnosticKind::NoFix
        | DiagnosticKind::FixRejected
        | DiagnosticKind::NotClosed
        | DiagnosticKind::Other => {}
    }
    pb
}

/// Inverse of [`diagnostic_to_pb`]; `None` for an unknown kind name.
pub(crate) fn diagnostic_from_pb(pb: DiagnosticPb) -> Option<Diagnostic> {
    use crate::proto::DiagnosticKindName as N;
    let kind = match N::from_str_name(&pb.kind)? {
        N::Gap => DiagnosticKind::Gap {
            after_seq: pb.after_seq.unwrap_or(0),
            missing: pb.missing.unwrap_or(0),
        },
        N::CrcError => DiagnosticKind::CrcError,
        N::FramingError => DiagnosticKind::FramingError,
        N::Connected => DiagnosticKind::Connected,
        N::Disconnected => DiagnosticKind::Disconnected,
        N::Reconnected => DiagnosticKind::Reconnected {
            downtime_ms: pb.downtime_ms.unwrap_or(0),
        },
        N::CanError => DiagnosticKind::CanError {
            class: pb.class.unwrap_or_default(),
        },
        N::QueueDrop => DiagnosticKind::QueueDrop {
            count: pb.count.unwrap_or(0),
        },
        N::DiskFloor => DiagnosticKind::DiskFloor {
            free_bytes: pb.free_bytes.unwrap_or(0),
        },
        N::Truncated => DiagnosticKind::Truncated {
            valid_end: pb.byte_offset.unwrap_or(0),
            file_len: pb.file_len.unwrap_or(0),
        },
        N::CorruptChunk => DiagnosticKind::CorruptChunk {
            offset: pb.byte_offset.unwrap_or(0),
            start_ns: pb.start_ns.unwrap_or(0),
            end_ns: pb.end_ns.unwrap_or(0),
        },
        N::Other => DiagnosticKind::Other,
        N::BadRow => DiagnosticKind::BadRow,
        N::OutOfRange => DiagnosticKind::OutOfRange,
        N::NoFix => DiagnosticKind::NoFix,
        N::FixRejected => DiagnosticKind::FixRejected,
        N::NotClosed => DiagnosticKind::NotClosed,
        N::Qa => DiagnosticKind::Qa(Box::new(crate::event::QaFlag {
            check: pb.check.unwrap_or_default(),
            count: pb.count.unwrap_or(0),
            times_s: pb.times_s,
            value: pb.value,
        })),
    };
    Some(Diagnostic {
        mono_time_ns: pb.mono_time_ns,
        kind,
        detail: pb.detail,
    })
}

/// The `FileDescriptorSet` describing all messages (one file, `springride.proto`).
pub fn file_descriptor_set() -> FileDescriptorSet {
    prost::Message::decode(crate::proto::FILE_DESCRIPTOR_SET)
        .expect("build.rs encoded a valid FileDescriptorSet")
}

/// The serialized descriptor set: the MCAP schema data of every protobuf channel.
pub fn schema_bytes() -> Vec<u8> {
    crate::proto::FILE_DESCRIPTOR_SET.to_vec()
}

/// JSON Schema of the `/results` messages (`springride.SegmentResult`, draft-07): every
/// property typed, units in the descriptions. Shipped as `docs/foxglove/segment-result.schema.json`.
pub const RESULT_JSON_SCHEMA: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/docs/foxglove/segment-result.schema.json"
));
/// Schema name of the running-metrics channel.
pub const METRICS_SCHEMA: &str = "springride.LiveMetrics";
/// JSON Schema of the `/live/metrics` messages (`docs/foxglove/live-metrics.schema.json`).
pub const METRICS_JSON_SCHEMA: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/docs/foxglove/live-metrics.schema.json"
));

/// A Unix-epoch time in ns as a Foxglove `Timestamp`.
pub fn foxglove_timestamp(time_ns: u64) -> foxglove::messages::Timestamp {
    let sec = u32::try_from(time_ns / 1_000_000_000).unwrap_or(u32::MAX);
    foxglove::messages::Timestamp::new(sec, (time_ns % 1_000_000_000) as u32)
}

/// A diagnostic as a Foxglove well-known `foxglove.Log` (shown by the Log panel): the kind
/// decides the level (`connected`/`other` info; gaps, CRC/framing errors, reconnects and drops
/// warnings; disconnects, CAN errors and the disk floor errors), the message is
/// `kind: detail` with the kind's counts.
pub fn diagnostic_log(d: &crate::event::Diagnostic, time_ns: u64) -> foxglove::messages::Log {
    use crate::event::DiagnosticKind as K;
    use foxglove::messages::log::Level;
    let (level, counts) = match &d.kind {
        K::Connected | K::Other => (Level::Info, String::new()),
        K::Gap { after_seq, missing } => (
            Level::Warning,
            format!(" ({missing} samples missing after seq {after_seq})"),
        ),
        K::CrcError | K::FramingError | K::BadRow | K::OutOfRange | K::NoFix | K::FixRejected => {
            (Level::Warning, String::new())
        }
        K::Reconnected { downtime_ms } => (Level::Warning, format!(" (down {downtime_ms} ms)")),
        K::QueueDrop { count } => (Level::Warning, format!(" ({count} events dropped)")),
        K::Disconnected => (Level::Error, String::new()),
        K::NotClosed => (Level::Warning, String::new()),
        K::Qa(q) => (
            if q.failed() {
                Level::Error
            } else {
                Level::Warning
            },
            format!(
                " (qa/{}: count {}{}{})",
                q.check,
                q.count,
                q.times_s
                    .first()
                    .map_or(String::new(), |t| format!(", first at {t:.3} s")),
                q.value.map_or(String::new(), |v| format!(", value {v}"))
            ),
        ),
        K::CanError { class } => (Level::Error, format!(" ({class})")),
        K::DiskFloor { free_bytes } => (Level::Error, format!(" ({free_bytes} bytes free)")),
        K::Truncated {
            valid_end,
            file_len,
        } => (
            Level::Error,
            format!(" (readable to byte {valid_end} of {file_len})"),
        ),
        K::CorruptChunk {
            offset,
            start_ns,
            end_ns,
        } => (
            Level::Error,
            format!(" (chunk at byte {offset}, log time {start_ns}..={end_ns} ns lost)"),
        ),
    };
    foxglove::messages::Log {
        timestamp: Some(foxglove_timestamp(time_ns)),
        level: level as i32,
        message: format!("{}: {}{counts}", d.kind.name(), d.detail),
        name: "springride".to_string(),
        file: String::new(),
        line: 0,
    }
}

/// An operator's note (`springride ctl note`) as a `foxglove.Log` at `time_ns`: level INFO,
/// name [`NOTE_LOG_NAME`].
pub fn note_log(text: &str, time_ns: u64) -> foxglove::messages::Log {
    foxglove::messages::Log {
        timestamp: Some(foxglove_timestamp(time_ns)),
        level: foxglove::messages::log::Level::Info as i32,
        message: text.to_string(),
        name: NOTE_LOG_NAME.to_string(),
        file: String::new(),
        line: 0,
    }
}

/// A segment marker as a Foxglove well-known `foxglove.Event` (an instant: start = end), with
/// the label and the marker's own time in the metadata.
pub fn marker_event(m: &crate::event::Marker, time_ns: u64) -> foxglove::messages::Event {
    use foxglove::messages::KeyValuePair;
    let t = Some(foxglove_timestamp(time_ns));
    foxglove::messages::Event {
        start_time: t,
        end_time: t,
        metadata: vec![
            KeyValuePair {
                key: "kind".into(),
                value: "segment_marker".into(),
            },
            KeyValuePair {
                key: "label".into(),
                value: m.label.clone(),
            },
            KeyValuePair {
                key: "time_s".into(),
                value: format!("{:?}", m.time_s),
            },
        ],
    }
}

/// Name and serialized `FileDescriptorSet` of a Foxglove well-known protobuf schema.
pub fn foxglove_schema<T: foxglove::Encode>() -> (String, Vec<u8>) {
    let s = T::get_schema().expect("well-known schemas have a schema");
    (s.name, s.data.into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use prost_types::field_descriptor_proto::Type;

    /// Decode a message by walking the descriptor (an independent reading of the wire format)
    /// and check every field number/wire type the derive wrote is declared with that type.
    #[test]
    fn descriptor_matches_derived_wire_format() {
        let set = file_descriptor_set();
        let sample_desc = &set.file[0].message_type[0];
        let pb = AccelSamplePb {
            seq: 7,
            daq_time_us: Some(1000),
            host_time_ns: Some(-5),
            mono_time_ns: 9,
            az_mps2: -0.0,
            ax_mps2: Some(1.5),
            ay_mps2: None,
            daq_time_in_publish_time: None,
        };
        let bytes = pb.encode_to_vec();
        // Walk tags: each key is a varint (field << 3 | wire type).
        let mut i = 0;
        let mut seen = Vec::new();
        while i < bytes.len() {
            let key = bytes[i] as u32; // all our tags are < 16: one-byte keys
            i += 1;
            let (num, wt) = ((key >> 3) as i32, key & 7);
            let f = sample_desc
                .field
                .iter()
                .find(|f| f.number == Some(num))
                .expect("declared field");
            let expect_wt = if f.r#type == Some(Type::Double as i32) {
                1
            } else {
                0
            };
            assert_eq!(wt, expect_wt, "wire type of {:?}", f.name);
            if wt == 1 {
                i += 8;
            } else {
                while bytes[i] & 0x80 != 0 {
                    i += 1;
                }
                i += 1;
            }
            seen.push(num);
        }
        assert_eq!(seen, vec![1, 2, 3, 4, 5, 6], "-0.0 az written, ay absent");
        let back = AccelSamplePb::decode(bytes.as_slice()).expect("decode");
        assert_eq!(back.az_mps2.to_bits(), (-0.0f64).to_bits());
        assert_eq!(back, pb);
        // The set itself round-trips through prost.
        let set2 = FileDescriptorSet::decode(schema_bytes().as_slice()).expect("set");
        assert_eq!(set2, set);
    }

    /// Lean samples come back bit for bit from payload + header (hand decoder and prost), at
    /// the edges: negative host time (kept in the payload), no DAQ time, a DAQ time too large
    /// for ns (kept in the payload); and they are smaller than full ones.
    #[test]
    fn lean_samples_round_trip_through_the_message_header() {
        use crate::event::Sample;
        let base = Sample {
            seq: 41,
            daq_time_us: Some(41_000),
            host_time_ns: 1_797_120_000_123_456_789,
            mono_time_ns: 5_000_000_007,
            az_mps2: -0.0,
            ax_mps2: None,
            ay_mps2: Some(0.25),
        };
        let cases = [
            base,
            Sample {
                host_time_ns: -7,
                ..base
            },
            Sample {
                host_time_ns: 0,
                daq_time_us: None,
                ..base
            },
            Sample {
                daq_time_us: Some(u64::MAX),
                ..base
            },
            Sample {
                daq_time_us: Some(u64::MAX / 1000),
                ..base
            },
        ];
        for s in cases {
            let (log, publish) = (sample_log_time(&s), sample_publish_time(&s));
            let lean = lean_sample_pb(&s).encode_to_vec();
            let full = AccelSamplePb::from(&s).encode_to_vec();
            assert!(lean.len() < full.len(), "{s:?}");
            let hand =
                crate::recording::sample_decoder::decode_sample_in(&lean, log, publish).unwrap();
            assert_eq!(format!("{hand:?}"), format!("{s:?}"));
            let back =
                crate::recording::sample_decoder::decode_sample_prost_in(&lean, log, publish)
                    .unwrap();
            assert_eq!(format!("{back:?}"), format!("{s:?}"));
            // A full payload (every older file) decodes the same whatever the header says.
            let old = crate::recording::sample_decoder::decode_sample_in(&full, 1, 2).unwrap();
            assert_eq!(format!("{old:?}"), format!("{s:?}"));
        }
    }

    /// The schema names the recorder writes are the generated types' full names.
    #[test]
    fn schema_names_are_the_generated_full_names() {
        use prost::Name;
        assert_eq!(SAMPLE_SCHEMA, AccelSamplePb::full_name());
        assert_eq!(DIAGNOSTIC_SCHEMA, DiagnosticPb::full_name());
        assert_eq!(MARKER_SCHEMA, SegmentMarkerPb::full_name());
        assert_eq!(GPS_STATUS_SCHEMA, GpsStatusPb::full_name());
        assert_eq!(SPEED_SCHEMA, VehicleSpeedPb::full_name());
        let set = file_descriptor_set();
        assert_eq!(set.file.len(), 1);
        assert_eq!(set.file[0].name(), "springride.proto");
        assert_eq!(set.file[0].package(), "springride");
        // protox leaves `syntax` unset for proto2, which descriptor.proto defines as proto2.
        assert!(matches!(set.file[0].syntax(), "" | "proto2"));
        assert!(
            set.file[0].source_code_info.is_none(),
            "no comments in recordings"
        );
    }

    #[test]
    fn a_qa_diagnostic_round_trips_and_logs_at_its_level() {
        use crate::event::QaFlag;
        use foxglove::messages::log::Level;
        let d = |check: &str, value| Diagnostic {
            mono_time_ns: 0,
            kind: DiagnosticKind::Qa(Box::new(QaFlag {
                check: check.into(),
                count: 3,
                times_s: vec![1.25, 7.5],
                value,
            })),
            detail: format!("segment 2 (rural): qa/{check}"),
        };
        for (check, value, level) in [
            ("spikes", None, Level::Warning),
            ("offset", Some(0.75), Level::Warning),
            ("qa_failed", Some(0.02), Level::Error),
        ] {
            let d = d(check, value);
            let pb = diagnostic_to_pb(&d);
            assert_eq!(pb.kind, "qa");
            let back = DiagnosticPb::decode(pb.encode_to_vec().as_slice()).unwrap();
            assert_eq!(diagnostic_from_pb(back), Some(d.clone()));
            let log = diagnostic_log(&d, 5);
            assert_eq!(log.level, level as i32, "{check}");
            assert!(log
                .message
                .contains(&format!("qa/{check}: count 3, first at 1.250 s")));
        }
    }
}
