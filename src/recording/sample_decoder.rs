//! The hand-written decoder of `springride.AccelSample` (the read path's hot loop: no
//! allocation, one compare per field in the order prost writes them), with prost's decoding as
//! the authoritative fallback. Pure: bytes in, a [`Sample`] out.

use prost::Message as _;

use super::schema::AccelSamplePb;
use crate::event::Sample;
use crate::proto::field::accel_sample;

/// [`decode_sample_prost_in`] without header times.
#[cfg(test)]
pub(super) fn decode_sample_prost(data: &[u8]) -> Option<Sample> {
    decode_sample_prost_in(data, 0, 0)
}

/// prost's decoding of a sample, its times completed from the message header
/// ([`super::schema::sample_from_lean`]).
pub(crate) fn decode_sample_prost_in(
    data: &[u8],
    log_time: u64,
    publish_time: u64,
) -> Option<Sample> {
    let pb = AccelSamplePb::decode(data).ok()?;
    let mut s = Sample {
        seq: pb.seq,
        daq_time_us: pb.daq_time_us,
        host_time_ns: pb.host_time_ns.unwrap_or(0),
        mono_time_ns: pb.mono_time_ns,
        az_mps2: pb.az_mps2,
        ax_mps2: pb.ax_mps2,
        ay_mps2: pb.ay_mps2,
    };
    super::schema::sample_from_lean(
        &mut s,
        pb.host_time_ns.is_none(),
        pb.daq_time_in_publish_time == Some(true),
        log_time,
        publish_time,
    );
    Some(s)
}

#[inline(always)]
fn varint(b: &[u8], i: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    let mut shift = 0u32;
    loop {
        let byte = *b.get(*i)?;
        *i += 1;
        if shift == 63 && byte > 1 {
            return None;
        }
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Some(v);
        }
        shift += 7;
        if shift > 63 {
            return None;
        }
    }
}

#[inline(always)]
fn fixed64(b: &[u8], i: &mut usize) -> Option<f64> {
    let v: [u8; 8] = b.get(*i..*i + 8)?.try_into().ok()?;
    *i += 8;
    Some(f64::from_le_bytes(v))
}

/// Wire type of varint fields (protobuf encoding spec, "Message Structure").
const WIRE_VARINT: u32 = 0;
/// Wire type of 64-bit fields.
const WIRE_I64: u32 = 1;

/// A field's one-byte key `field_number << 3 | wire_type`.
const fn key(field: u32, wire: u32) -> u8 {
    assert!(field < 16, "a one-byte key needs a field number below 16");
    ((field << 3) | wire) as u8
}

// Keys of `springride.AccelSample`, from the field numbers generated from the `.proto`.
pub(super) const KEY_SEQ: u8 = key(accel_sample::SEQ, WIRE_VARINT);
pub(super) const KEY_DAQ_TIME_US: u8 = key(accel_sample::DAQ_TIME_US, WIRE_VARINT);
pub(super) const KEY_HOST_TIME_NS: u8 = key(accel_sample::HOST_TIME_NS, WIRE_VARINT);
pub(super) const KEY_MONO_TIME_NS: u8 = key(accel_sample::MONO_TIME_NS, WIRE_VARINT);
pub(super) const KEY_AZ_MPS2: u8 = key(accel_sample::AZ_MPS2, WIRE_I64);
pub(super) const KEY_AX_MPS2: u8 = key(accel_sample::AX_MPS2, WIRE_I64);
pub(super) const KEY_AY_MPS2: u8 = key(accel_sample::AY_MPS2, WIRE_I64);
pub(super) const KEY_DAQ_IN_PUBLISH: u8 = key(accel_sample::DAQ_TIME_IN_PUBLISH_TIME, WIRE_VARINT);

/// Hand decoder of `springride.AccelSample` (what prost's generated code does for the fields
/// the recorder writes, without allocating). `None` on anything else (unknown field, bad
/// varint, truncation): the caller then falls back to prost, which is authoritative.
pub fn decode_sample(b: &[u8]) -> Option<Sample> {
    decode_sample_in(b, 0, 0)
}

/// [`decode_sample`] of a message with header times `log_time` and `publish_time`, which
/// complete a lean sample: an absent `host_time_ns` is the log time, `daq_time_in_publish_time`
/// puts the DAQ time at `publish_time / 1000` ([`super::schema::lean_sample_pb`]).
#[inline(always)]
pub fn decode_sample_in(b: &[u8], log_time: u64, publish_time: u64) -> Option<Sample> {
    let mut daq_in_publish_time = false;
    let mut s = Sample {
        seq: 0,
        daq_time_us: None,
        // Absent (lean recordings): the log time.
        host_time_ns: log_time.min(i64::MAX as u64) as i64,
        mono_time_ns: 0,
        az_mps2: 0.0,
        ax_mps2: None,
        ay_mps2: None,
    };
    let mut i = 0;
    // Fast path: the fields in field-number order, each at most once, as prost (and so the
    // recorder) writes them — one predictable compare per field instead of the key dispatch
    // (an indirect jump per field). It makes exactly the assignments the loop below makes for
    // the same bytes; the loop then goes on from where it stopped (anything else: another
    // order, a repeated or unknown field), so the result is the loop's from the start.
    if b.get(i) == Some(&KEY_SEQ) {
        i += 1;
        s.seq = varint(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_DAQ_TIME_US) {
        i += 1;
        s.daq_time_us = Some(varint(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_HOST_TIME_NS) {
        i += 1;
        s.host_time_ns = varint(b, &mut i)? as i64;
    }
    if b.get(i) == Some(&KEY_MONO_TIME_NS) {
        i += 1;
        s.mono_time_ns = varint(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_AZ_MPS2) {
        i += 1;
        s.az_mps2 = fixed64(b, &mut i)?;
    }
    if b.get(i) == Some(&KEY_AX_MPS2) {
        i += 1;
        s.ax_mps2 = Some(fixed64(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_AY_MPS2) {
        i += 1;
        s.ay_mps2 = Some(fixed64(b, &mut i)?);
    }
    if b.get(i) == Some(&KEY_DAQ_IN_PUBLISH) {
        i += 1;
        daq_in_publish_time = varint(b, &mut i)? != 0;
    }
    while i < b.len() {
        let key = b[i];
        i += 1;
        match key {
            KEY_SEQ => s.seq = varint(b, &mut i)?,
            KEY_DAQ_TIME_US => s.daq_time_us = Some(varint(b, &mut i)?),
            KEY_HOST_TIME_NS => s.host_time_ns = varint(b, &mut i)? as i64,
            KEY_MONO_TIME_NS => s.mono_time_ns = varint(b, &mut i)?,
            KEY_AZ_MPS2 => s.az_mps2 = fixed64(b, &mut i)?,
            KEY_AX_MPS2 => s.ax_mps2 = Some(fixed64(b, &mut i)?),
            KEY_AY_MPS2 => s.ay_mps2 = Some(fixed64(b, &mut i)?),
            KEY_DAQ_IN_PUBLISH => daq_in_publish_time = varint(b, &mut i)? != 0,
            _ => return None,
        }
    }
    if daq_in_publish_time && s.daq_time_us.is_none() {
        s.daq_time_us = Some(publish_time / 1000);
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use prost::Message as _;

    use super::*;

    fn bits(s: &Sample) -> (u64, Option<u64>, i64, u64, u64, Option<u64>, Option<u64>) {
        (
            s.seq,
            s.daq_time_us,
            s.host_time_ns,
            s.mono_time_ns,
            s.az_mps2.to_bits(),
            s.ax_mps2.map(f64::to_bits),
            s.ay_mps2.map(f64::to_bits),
        )
    }

    proptest! {
        /// Every sample prost encodes decodes bit for bit by hand.
        #[test]
        fn hand_decoder_matches_prost(
            seq in any::<u64>(), daq in any::<Option<u64>>(), host in any::<i64>(),
            mono in any::<u64>(), az in any::<u64>(), ax in any::<Option<u64>>(),
            ay in any::<Option<u64>>(),
        ) {
            let s = Sample {
                seq, daq_time_us: daq, host_time_ns: host, mono_time_ns: mono,
                az_mps2: f64::from_bits(az), ax_mps2: ax.map(f64::from_bits),
                ay_mps2: ay.map(f64::from_bits),
            };
            let bytes = AccelSamplePb::from(&s).encode_to_vec();
            let hand = decode_sample(&bytes).expect("hand decoder takes what prost writes");
            prop_assert_eq!(bits(&hand), bits(&s));
            prop_assert_eq!(bits(&hand), bits(&decode_sample_prost(&bytes).unwrap()));
        }

        /// On arbitrary bytes the hand decoder either agrees with prost or declines.
        #[test]
        fn hand_decoder_never_disagrees_with_prost(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            if let Some(hand) = decode_sample(&bytes) {
                let pb = decode_sample_prost(&bytes);
                prop_assert!(pb.is_some(), "prost rejects what the hand decoder took");
                prop_assert_eq!(bits(&hand), bits(&pb.unwrap()));
            }
        }
    }

    /// Fields out of field-number order, repeated (the last counts) or after the in-order run
    /// decode as prost does (the straight-line fast path hands over to the key loop).
    #[test]
    fn hand_decoder_out_of_order_and_repeated_fields() {
        let s = Sample {
            seq: 300,
            daq_time_us: Some(7),
            host_time_ns: -5,
            mono_time_ns: 1 << 40,
            az_mps2: 1.5,
            ax_mps2: Some(-2.0),
            ay_mps2: None,
        };
        let varint_field = |key: u8, v: u64| {
            let mut f = vec![key];
            prost::encoding::encode_varint(v, &mut f);
            f
        };
        let double_field = |key: u8, v: f64| [&[key][..], &v.to_le_bytes()].concat();
        let fields = [
            varint_field(KEY_SEQ, s.seq),
            varint_field(KEY_DAQ_TIME_US, 7),
            varint_field(KEY_HOST_TIME_NS, s.host_time_ns as u64),
            varint_field(KEY_MONO_TIME_NS, s.mono_time_ns),
            double_field(KEY_AZ_MPS2, s.az_mps2),
            double_field(KEY_AX_MPS2, -2.0),
        ];
        // Reversed; then in order with `seq` again at the end.
        let reversed: Vec<u8> = fields.iter().rev().flatten().copied().collect();
        let mut repeated: Vec<u8> = fields.iter().flatten().copied().collect();
        repeated.extend(varint_field(KEY_SEQ, 9));
        for bytes in [reversed, repeated] {
            let hand = decode_sample(&bytes).expect("known fields");
            let pb = decode_sample_prost(&bytes).expect("prost decodes it");
            assert_eq!(bits(&hand), bits(&pb));
        }
        let hand = decode_sample(&fields.concat()).unwrap();
        assert_eq!(bits(&hand), bits(&s));
    }

    /// Keys the recorder writes, and overlong/ten-byte varints, decode as prost does.
    #[test]
    fn hand_decoder_edge_cases() {
        let max = [
            0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01,
        ];
        assert_eq!(decode_sample(&max).unwrap().seq, u64::MAX);
        assert_eq!(decode_sample_prost(&max).unwrap().seq, u64::MAX);
        let overflow = [
            0x08, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x02,
        ];
        assert!(decode_sample(&overflow).is_none());
        assert!(decode_sample(&[0x29, 0, 0]).is_none(), "truncated double");
        assert!(
            decode_sample(&[0x48, 1]).is_none(),
            "unknown field: prost decides"
        );
        assert_eq!(
            bits(&decode_sample(&[]).unwrap()),
            bits(&decode_sample_prost(&[]).unwrap())
        );
    }
}
