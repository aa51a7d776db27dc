//! Protobuf wire types of the recording channels and their schema (generated from the `.proto`).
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

/// Full protobuf name of the sample message (MCAP schema name).
pub const SAMPLE_SCHEMA: &str = "springride.AccelSample";
/// Full protobuf name of the diagnostic message.
pub const DIAGNOSTIC_SCHEMA: &str = "springride.Diagnostic";
/// Full protobuf name of the marker message.
pub const MARKER_SCHEMA: &str = "springride.SegmentMarker";

pub use crate::proto::{
    AccelSample as AccelSamplePb, Diagnostic as DiagnosticPb, SegmentMarker as SegmentMarkerPb,
};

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

/// The `FileDescriptorSet` describing all messages (one file, `springride.proto`).
pub fn file_descriptor_set() -> FileDescriptorSet {
    prost::Message::decode(crate::proto::FILE_DESCRIPTOR_SET)
        .expect("build.rs encoded a valid FileDescriptorSet")
}

/// The serialized descriptor set: the MCAP schema data of every protobuf channel.
pub fn schema_bytes() -> Vec<u8> {
    crate::proto::FILE_DESCRIPTOR_SET.to_vec()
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

    /// The schema names the recorder writes are the generated types' full names.
    #[test]
    fn schema_names_are_the_generated_full_names() {
        use prost::Name;
        assert_eq!(SAMPLE_SCHEMA, AccelSamplePb::full_name());
        assert_eq!(DIAGNOSTIC_SCHEMA, DiagnosticPb::full_name());
        assert_eq!(MARKER_SCHEMA, SegmentMarkerPb::full_name());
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
}
