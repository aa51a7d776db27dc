//! Protobuf wire types of the recording channels and their schema, built in code.
//!
//! Why protobuf and not JSON: a sample is ~40 bytes of protobuf vs ~170 bytes of JSON before
//! compression, encoding is ~2x faster (crate-notes: 1.9 M vs 1.0 M msg/s), `f64` values are
//! carried as IEEE-754 bit patterns (bit-identical replay, NaN and -0.0 included), and
//! Foxglove and the Python `mcap-protobuf-support` decoder read it from the schema alone.
//!
//! The schema is proto2 (`springride.proto`, package `springride`) so that optional fields
//! (`daq_time_us`, `ax_mps2`, `ay_mps2`) have explicit presence without proto3 synthetic
//! oneofs; the always-present fields are `required` so that `0.0`/`-0.0` are always written.
//! The [`FileDescriptorSet`](prost_types::FileDescriptorSet) is built by hand (no `protoc`)
//! and mirrors the `prost` derives below field by field (a test decodes with both).

use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// Full protobuf name of the sample message (MCAP schema name).
pub const SAMPLE_SCHEMA: &str = "springride.AccelSample";
/// Full protobuf name of the diagnostic message.
pub const DIAGNOSTIC_SCHEMA: &str = "springride.Diagnostic";
/// Full protobuf name of the marker message.
pub const MARKER_SCHEMA: &str = "springride.SegmentMarker";

/// One raw accelerometer sample (one MCAP message per sample).
#[derive(Clone, PartialEq, prost::Message)]
pub struct AccelSamplePb {
    #[prost(uint64, required, tag = "1")]
    pub seq: u64,
    #[prost(uint64, optional, tag = "2")]
    pub daq_time_us: Option<u64>,
    #[prost(int64, required, tag = "3")]
    pub host_time_ns: i64,
    #[prost(uint64, required, tag = "4")]
    pub mono_time_ns: u64,
    #[prost(double, required, tag = "5")]
    pub az_mps2: f64,
    #[prost(double, optional, tag = "6")]
    pub ax_mps2: Option<f64>,
    #[prost(double, optional, tag = "7")]
    pub ay_mps2: Option<f64>,
}

impl From<&crate::event::Sample> for AccelSamplePb {
    fn from(s: &crate::event::Sample) -> Self {
        AccelSamplePb {
            seq: s.seq,
            daq_time_us: s.daq_time_us,
            host_time_ns: s.host_time_ns,
            mono_time_ns: s.mono_time_ns,
            az_mps2: s.az_mps2,
            ax_mps2: s.ax_mps2,
            ay_mps2: s.ay_mps2,
        }
    }
}

/// A diagnostic: kind name, the kind's counts, free-text detail.
#[derive(Clone, PartialEq, prost::Message)]
pub struct DiagnosticPb {
    #[prost(uint64, required, tag = "1")]
    pub mono_time_ns: u64,
    #[prost(string, required, tag = "2")]
    pub kind: String,
    #[prost(string, required, tag = "3")]
    pub detail: String,
    #[prost(uint64, optional, tag = "4")]
    pub after_seq: Option<u64>,
    #[prost(uint64, optional, tag = "5")]
    pub missing: Option<u64>,
    #[prost(uint64, optional, tag = "6")]
    pub downtime_ms: Option<u64>,
    #[prost(string, optional, tag = "7")]
    pub class: Option<String>,
    #[prost(uint64, optional, tag = "8")]
    pub count: Option<u64>,
    #[prost(uint64, optional, tag = "9")]
    pub free_bytes: Option<u64>,
}

/// A road-segment marker.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SegmentMarkerPb {
    #[prost(double, required, tag = "1")]
    pub time_s: f64,
    #[prost(string, required, tag = "2")]
    pub label: String,
}

fn field(name: &str, number: i32, ty: Type, label: Label) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(label as i32),
        r#type: Some(ty as i32),
        json_name: Some(name.to_string()),
        ..Default::default()
    }
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.to_string()),
        field: fields,
        ..Default::default()
    }
}

/// The `FileDescriptorSet` describing all three messages (one file, `springride.proto`).
pub fn file_descriptor_set() -> FileDescriptorSet {
    use Label::{Optional as Opt, Required as Req};
    let sample = message(
        "AccelSample",
        vec![
            field("seq", 1, Type::Uint64, Req),
            field("daq_time_us", 2, Type::Uint64, Opt),
            field("host_time_ns", 3, Type::Int64, Req),
            field("mono_time_ns", 4, Type::Uint64, Req),
            field("az_mps2", 5, Type::Double, Req),
            field("ax_mps2", 6, Type::Double, Opt),
            field("ay_mps2", 7, Type::Double, Opt),
        ],
    );
    let diagnostic = message(
        "Diagnostic",
        vec![
            field("mono_time_ns", 1, Type::Uint64, Req),
            field("kind", 2, Type::String, Req),
            field("detail", 3, Type::String, Req),
            field("after_seq", 4, Type::Uint64, Opt),
            field("missing", 5, Type::Uint64, Opt),
            field("downtime_ms", 6, Type::Uint64, Opt),
            field("class", 7, Type::String, Opt),
            field("count", 8, Type::Uint64, Opt),
            field("free_bytes", 9, Type::Uint64, Opt),
        ],
    );
    let marker = message(
        "SegmentMarker",
        vec![
            field("time_s", 1, Type::Double, Req),
            field("label", 2, Type::String, Req),
        ],
    );
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("springride.proto".to_string()),
            package: Some("springride".to_string()),
            message_type: vec![sample, diagnostic, marker],
            syntax: Some("proto2".to_string()),
            ..Default::default()
        }],
    }
}

/// The serialized descriptor set: the MCAP schema data of every protobuf channel.
pub fn schema_bytes() -> Vec<u8> {
    prost::Message::encode_to_vec(&file_descriptor_set())
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    /// Decode a message by walking the descriptor (an independent reading of the wire format)
    /// and check every field number/wire type the derive wrote is declared with that type.
    #[test]
    fn descriptor_matches_derived_wire_format() {
        let set = file_descriptor_set();
        let sample_desc = &set.file[0].message_type[0];
        let pb = AccelSamplePb {
            seq: 7,
            daq_time_us: Some(1000),
            host_time_ns: -5,
            mono_time_ns: 9,
            az_mps2: -0.0,
            ax_mps2: Some(1.5),
            ay_mps2: None,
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
}
