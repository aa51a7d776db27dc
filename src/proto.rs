//! The recording schema's generated code, from `proto/springride.proto` (the single source) by
//! `build.rs`: the message types, their field numbers and the encoded `FileDescriptorSet`.
//!
//! Bottom layer: generated, imports nothing of the crate.

#[allow(clippy::all, clippy::pedantic, missing_docs)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/springride.rs"));
}

pub use self::generated::{
    AccelSample, Diagnostic, DiagnosticKindName, GpsStatus, SegmentMarker, VehicleSpeed,
};

/// Field numbers of every message, one module per message (`field::accel_sample::SEQ`).
pub mod field {
    include!(concat!(env!("OUT_DIR"), "/springride_fields.rs"));
}

/// The encoded `FileDescriptorSet` of `springride.proto` (without source info): the MCAP schema
/// data of every protobuf channel.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/springride.fds.bin"));
