//! Wire protocol: the worked hex example of docs/protocol.md, and property tests — intact frames
//! mixed with garbage and corrupted frames are all decoded in order, every byte is accounted for,
//! arbitrary bytes never panic.

use proptest::prelude::*;
use springride::codec::serial::{
    encode_ascii_marker, encode_ascii_sample, encode_marker, encode_sample, AxisValues, Decoded,
    FrameDecoder, LineDecoder, CRC16, DEFAULT_INT16_SCALE_MPS2_PER_LSB, MAX_FRAME,
};
use springride::event::Marker;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).expect("hex"))
        .collect()
}

fn decode(bytes: &[u8], chunk: usize) -> (Vec<Decoded>, springride::codec::serial::DecoderStats) {
    let mut d = FrameDecoder::new(DEFAULT_INT16_SCALE_MPS2_PER_LSB);
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        d.push_bytes(c, &mut |x| out.push(x));
        assert!(d.buffered() <= 4 * MAX_FRAME);
    }
    d.finish(&mut |x| out.push(x));
    (out, d.stats())
}

#[test]
fn worked_example_from_protocol_md() {
    // docs/protocol.md, first example: seq 1, t_us 1000, az = 2048 counts.
    let frame = hex("a5 5a 01 0f 01 00 00 00 e8 03 00 00 00 00 00 00 04 00 08 64 29");
    // CRC-16/CCITT-FALSE over type..payload, computed independently by the crc crate's catalogue.
    assert_eq!(CRC16.checksum(&frame[2..19]), 0x2964);
    assert_eq!(
        frame,
        encode_sample(
            1,
            1000,
            AxisValues::I16 {
                ax: None,
                ay: None,
                az: 2048
            }
        )
    );
    let (out, st) = decode(&frame, 64);
    assert_eq!(st.frames_ok, 1);
    match &out[..] {
        [Decoded::Sample(s)] => {
            assert_eq!((s.seq, s.daq_time_us), (1, Some(1000)));
            assert!(
                (s.az_mps2 - 9.80665).abs() < 1e-12,
                "2048 counts at ±16 g = 1 g"
            );
        }
        other => panic!("{other:?}"),
    }
    let three = hex("a5 5a 01 13 02 00 00 00 d0 07 00 00 00 00 00 00 07 9c ff 32 00 00 08 04 fd");
    assert_eq!(
        three,
        encode_sample(
            2,
            2000,
            AxisValues::I16 {
                ax: Some(-100),
                ay: Some(50),
                az: 2048
            }
        )
    );
    let marker = hex("a5 5a 02 0e 60 e3 16 00 00 00 00 00 67 72 61 76 65 6c 89 8e");
    assert_eq!(marker, encode_marker(1_500_000, "gravel"));
    let (out, _) = decode(&marker, 3);
    assert_eq!(
        out,
        vec![Decoded::Marker(Marker {
            time_s: 1.5,
            label: "gravel".into()
        })]
    );
}

#[derive(Debug, Clone)]
enum Piece {
    Frame {
        seq: u32,
        t_us: u64,
        axes: AxisValues,
    },
    Marker {
        t_us: u64,
        label: String,
    },
    Garbage(Vec<u8>),
    /// A frame with one byte changed (at `pos % len`, xor `flip`, flip ≠ 0).
    Corrupted {
        seq: u32,
        pos: usize,
        flip: u8,
    },
}

fn axes() -> impl Strategy<Value = AxisValues> {
    prop_oneof![
        (
            proptest::option::of(any::<i16>()),
            proptest::option::of(any::<i16>()),
            any::<i16>()
        )
            .prop_map(|(ax, ay, az)| AxisValues::I16 { ax, ay, az }),
        (
            proptest::option::of(-200.0f32..200.0),
            proptest::option::of(-200.0f32..200.0),
            -200.0f32..200.0
        )
            .prop_map(|(ax, ay, az)| AxisValues::F32 { ax, ay, az }),
    ]
}

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        6 => (any::<u32>(), any::<u64>(), axes()).prop_map(|(seq, t_us, axes)| Piece::Frame { seq, t_us, axes }),
        1 => (any::<u64>(), "[a-z _-]{0,40}").prop_map(|(t_us, label)| Piece::Marker { t_us, label }),
        // Garbage biased towards sync bytes so false headers are common.
        2 => proptest::collection::vec(prop_oneof![any::<u8>(), Just(0xA5u8), Just(0x5Au8), Just(0x01u8)], 0..80)
            .prop_map(Piece::Garbage),
        2 => (any::<u32>(), any::<usize>(), 1u8..=255).prop_map(|(seq, pos, flip)| Piece::Corrupted { seq, pos, flip }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn intact_frames_survive_garbage_and_corruption(pieces in proptest::collection::vec(piece(), 0..40), chunk in 1usize..300) {
        let mut bytes = Vec::new();
        let mut expected = Vec::new();
        let mut intact_bytes = 0usize;
        let mut damaged = 0usize;
        for p in &pieces {
            match p {
                Piece::Frame { seq, t_us, axes } => {
                    let f = encode_sample(*seq, *t_us, *axes);
                    intact_bytes += f.len();
                    bytes.extend(f);
                    expected.push(Some((*seq, *t_us)));
                }
                Piece::Marker { t_us, label } => {
                    let f = encode_marker(*t_us, label);
                    intact_bytes += f.len();
                    bytes.extend(f);
                    expected.push(None);
                }
                Piece::Garbage(g) => { bytes.extend(g); if !g.is_empty() { damaged += 1; } }
                Piece::Corrupted { seq, pos, flip } => {
                    let mut f = encode_sample(*seq, 77, AxisValues::I16 { ax: None, ay: None, az: 1 });
                    let n = f.len();
                    f[pos % n] ^= flip;
                    bytes.extend(f);
                    damaged += 1;
                }
            }
        }
        let (out, st) = decode(&bytes, chunk);
        let got: Vec<Option<(u32, u64)>> = out.iter().filter_map(|d| match d {
            Decoded::Sample(s) => Some(Some((s.seq as u32, s.daq_time_us.unwrap_or(u64::MAX)))),
            Decoded::Marker(_) => Some(None),
            _ => None,
        }).collect();
        prop_assert_eq!(&got, &expected);
        // Every byte is in an accepted frame or skipped.
        prop_assert_eq!(st.bytes_skipped as usize + intact_bytes, bytes.len());
        prop_assert_eq!(st.frames_ok as usize, expected.len());
        if damaged > 0 {
            prop_assert!(st.crc_errors + st.framing_errors >= 1);
        } else {
            prop_assert_eq!(st.crc_errors + st.framing_errors, 0);
        }
        // Same result regardless of chunking.
        let (out1, st1) = decode(&bytes, bytes.len().max(1));
        prop_assert_eq!(out1, out);
        prop_assert_eq!(st1, st);
    }

    #[test]
    fn random_bytes_never_panic_binary(bytes in proptest::collection::vec(any::<u8>(), 0..4000), chunk in 1usize..600) {
        let (_, st) = decode(&bytes, chunk);
        prop_assert_eq!(st.bytes_in as usize, bytes.len());
        prop_assert!(st.bytes_skipped as usize <= bytes.len());
    }

    #[test]
    fn random_bytes_never_panic_ascii(bytes in proptest::collection::vec(prop_oneof![any::<u8>(), Just(b'\n'), Just(b','), Just(b'1')], 0..4000), chunk in 1usize..600) {
        let mut d = LineDecoder::new();
        let mut n = 0usize;
        for c in bytes.chunks(chunk) {
            d.push_bytes(c, &mut |_| n += 1);
        }
        d.finish(&mut |_| n += 1);
        let st = d.stats();
        prop_assert_eq!(st.bytes_in as usize, bytes.len());
        prop_assert!(st.bytes_skipped as usize <= bytes.len());
        prop_assert_eq!(n as u64, st.frames_ok + st.framing_errors);
    }

    #[test]
    fn ascii_lines_survive_garbage_lines(rows in proptest::collection::vec((any::<u32>(), -100.0f64..100.0, any::<bool>(), proptest::collection::vec(any::<u8>(), 1..30)), 0..60), chunk in 1usize..200) {
        let mut text = Vec::new();
        let mut expected = Vec::new();
        for (t, az, garbage_after, junk) in &rows {
            text.extend(encode_ascii_sample(u64::from(*t), None, None, *az).into_bytes());
            expected.push((u64::from(*t), *az));
            if *garbage_after {
                // A garbage line: junk without newlines, then a newline; never a valid record.
                let mut j: Vec<u8> = junk.iter().map(|b| if *b == b'\n' { b'x' } else { *b }).collect();
                j.insert(0, b'!');
                text.extend(j);
                text.push(b'\n');
            }
        }
        text.extend(encode_ascii_marker(5, "end").into_bytes());
        let mut d = LineDecoder::new();
        let mut out = Vec::new();
        for c in text.chunks(chunk) {
            d.push_bytes(c, &mut |x| out.push(x));
        }
        d.finish(&mut |x| out.push(x));
        let got: Vec<(u64, f64)> = out.iter().filter_map(|x| match x {
            Decoded::Sample(s) => Some((s.daq_time_us.unwrap_or(u64::MAX), s.az_mps2)),
            _ => None,
        }).collect();
        prop_assert_eq!(got, expected);
        prop_assert_eq!(d.stats().framing_errors as usize, rows.iter().filter(|r| r.2).count());
        prop_assert!(matches!(out.last(), Some(Decoded::Marker(m)) if m.label == "end"));
    }
}
