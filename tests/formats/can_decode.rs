//! CAN signal extraction, DBC decoding, config validation and candump replay — no vcan needed.
//!
//! References: a brute-force bit-by-bit walk of the DBC bit numbering written here (Intel:
//! LSB at `start_bit`, upwards; Motorola: MSB at `start_bit`, `b-1` or `b+15` at a byte
//! boundary), hand-computed vectors, and the fixture files' own construction
//! (fixtures/can/accel_fl.log was written from known values).

use std::path::Path;

use proptest::prelude::*;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, EmbeddedFrame, ExtendedId, StandardId,
};
use springride::codec::signal::{BitField, ByteOrder, FrameId, SignalDecoder};
use springride::event::{DiagnosticKind, SourceEvent};
use springride::sources::can::{
    CanConfig, CanDecoder, CanStats, CounterRef, FrameTime, InlineCounter, InlineSignal, SignalRef,
};
use springride::sources::candump::{CandumpError, CandumpReader};

use crate::common::dbc_can_config;

const G: f64 = 9.80665;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/can")
        .join(name)
}

/// Payload bit positions of a DBC signal, LSB first, by walking the DBC numbering bit by bit.
fn ref_positions(start_bit: u32, length: u32, order: ByteOrder) -> Vec<u32> {
    match order {
        ByteOrder::LittleEndian => (0..length).map(|i| start_bit + i).collect(),
        ByteOrder::BigEndian => {
            let mut pos = start_bit;
            let mut msb_first = vec![pos];
            for _ in 1..length {
                pos = if pos % 8 == 0 { pos + 15 } else { pos - 1 };
                msb_first.push(pos);
            }
            msb_first.reverse();
            msb_first
        }
    }
}

fn ref_extract(data: &[u8], positions: &[u32]) -> u64 {
    positions.iter().enumerate().fold(0u64, |acc, (i, &p)| {
        let bit = (data[(p / 8) as usize] >> (p % 8)) & 1;
        acc | (u64::from(bit) << i)
    })
}

fn ref_insert(data: &mut [u8], positions: &[u32], raw: u64) {
    for (i, &p) in positions.iter().enumerate() {
        let byte = &mut data[(p / 8) as usize];
        if (raw >> i) & 1 == 1 {
            *byte |= 1 << (p % 8);
        } else {
            *byte &= !(1 << (p % 8));
        }
    }
}

fn ref_signed(raw: u64, length: u32) -> i64 {
    if length < 64 && raw & (1 << (length - 1)) != 0 {
        (i128::from(raw) - (1i128 << length)) as i64
    } else {
        raw as i64
    }
}

fn order_strategy() -> impl Strategy<Value = ByteOrder> {
    prop_oneof![Just(ByteOrder::LittleEndian), Just(ByteOrder::BigEndian)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Extraction (and the fits/doesn't-fit decision) matches the bit-by-bit reference for
    /// any start bit, length, order and sign, in classic and FD payloads.
    #[test]
    fn extraction_matches_bitwise_reference(
        fd in any::<bool>(),
        start_bit in 0u32..512,
        length in 1u32..=64,
        order in order_strategy(),
        signed in any::<bool>(),
        payload in proptest::collection::vec(any::<u8>(), 64),
    ) {
        let max_bytes = if fd { 64 } else { 8 };
        let data = &payload[..max_bytes];
        let positions = ref_positions(start_bit, length, order);
        let fits = start_bit < 8 * max_bytes as u32
            && positions.iter().all(|&p| p < 8 * max_bytes as u32);
        let field = BitField::new(start_bit, length, order, signed, max_bytes);
        prop_assert_eq!(field.is_ok(), fits, "start {} len {} {:?}", start_bit, length, order);
        if let Ok(field) = field {
            let raw = ref_extract(data, &positions);
            prop_assert_eq!(field.extract_bits(data), Some(raw));
            let want = if signed { ref_signed(raw, length) as f64 } else { raw as f64 };
            prop_assert_eq!(field.extract_f64(data), Some(want));
            let need = positions.iter().max().unwrap() / 8 + 1;
            prop_assert_eq!(field.min_len(), need as usize);
            // One byte short of the last touched byte: absent, not garbage.
            prop_assert_eq!(field.extract_bits(&data[..need as usize - 1]), None);
        }
    }

    /// Encode a value with the reference, decode through SignalDecoder: phys = raw*scale+offset.
    #[test]
    fn scaled_signal_round_trip(
        start_bit in 0u32..64,
        length in 2u32..=32,
        order in order_strategy(),
        value in any::<i64>(),
        scale in prop_oneof![Just(0.001), Just(0.01), Just(1.0), Just(-0.5)],
        offset in -100.0f64..100.0,
    ) {
        let positions = ref_positions(start_bit, length, order);
        prop_assume!(positions.iter().all(|&p| p < 64));
        let raw = (value as u64) & ((1u64 << length) - 1);
        let mut data = [0u8; 8];
        ref_insert(&mut data, &positions, raw);
        let field = BitField::new(start_bit, length, order, true, 8).unwrap();
        let dec = SignalDecoder::new(FrameId { id: 1, extended: false }, field, scale, offset, G).unwrap();
        let want = (ref_signed(raw, length) as f64 * scale + offset) * G;
        let got = dec.decode(&data).unwrap();
        prop_assert!((got - want).abs() <= 1e-9 * want.abs().max(1.0), "{} vs {}", got, want);
    }
}

#[test]
fn hand_computed_vectors() {
    // Intel 12-bit at bit 4: bytes 0xAB 0xCD -> (0xCDAB >> 4) & 0xFFF = 0xCDA.
    let f = BitField::new(4, 12, ByteOrder::LittleEndian, false, 8).unwrap();
    assert_eq!(f.extract_bits(&[0xAB, 0xCD]), Some(0xCDA));
    // Motorola "7|16@0" is the big-endian u16 of bytes 0..2.
    let f = BitField::new(7, 16, ByteOrder::BigEndian, true, 8).unwrap();
    assert_eq!(f.extract_f64(&[0xFF, 0x38]), Some(-200.0));
    // Motorola "39|16@0": bytes 4..6 big endian.
    let f = BitField::new(39, 16, ByteOrder::BigEndian, false, 8).unwrap();
    assert_eq!(
        f.extract_bits(&[0, 0, 0, 0, 0x12, 0x34, 0, 0]),
        Some(0x1234)
    );
    // 64-bit Intel across the whole classic payload.
    let f = BitField::new(0, 64, ByteOrder::LittleEndian, false, 8).unwrap();
    assert_eq!(
        f.extract_bits(&0x0123_4567_89AB_CDEFu64.to_le_bytes()),
        Some(0x0123_4567_89AB_CDEF)
    );
}

fn t(ms: u64) -> FrameTime {
    FrameTime {
        host_time_ns: 1_700_000_000_000_000_000 + (ms * 1_000_000) as i64,
        mono_time_ns: ms * 1_000_000,
        daq_time_us: None,
    }
}

fn dbc_config(message: &str, signal: &str, counter: Option<&str>, fd: bool) -> CanConfig {
    let mut cfg = dbc_can_config(fixture("accel.dbc"), message, signal);
    cfg.counter = counter.map(|c| CounterRef::Dbc(c.to_owned()));
    cfg.fd = fd;
    cfg
}

fn samples(events: &[SourceEvent]) -> Vec<(u64, f64)> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some((s.seq, s.az_mps2)),
            _ => None,
        })
        .collect()
}

fn assert_close(got: f64, want: f64) {
    assert!((got - want).abs() < 1e-9, "got {got}, want {want}");
}

#[test]
fn dbc_little_endian_signed_in_g() {
    let mut dec = CanDecoder::from_config(&dbc_config("AccelFL", "AccelZ", None, false)).unwrap();
    assert_eq!(
        dec.config().signal.frame_id,
        FrameId {
            id: 0x123,
            extended: false
        }
    );
    let mut out = Vec::new();
    let id = StandardId::new(0x123).unwrap();
    // raw -1234 -> -1.234 g.
    let frame = CanDataFrame::new(id, &[0x2E, 0xFB, 0, 0, 0, 0, 0, 0]).unwrap();
    dec.decode(&CanAnyFrame::Normal(frame), t(0), &mut out);
    let s = samples(&out);
    assert_eq!(s.len(), 1);
    assert_close(s[0].1, -1.234 * G);
}

#[test]
fn dbc_big_endian_scaled_with_offset() {
    let mut dec =
        CanDecoder::from_config(&dbc_config("AccelFL", "AccelZ_BE", None, false)).unwrap();
    let mut out = Vec::new();
    let id = StandardId::new(0x123).unwrap();
    // 39|16@0- (0.01,-0.5): raw 0xFC18 = -1000 -> -10.0 - 0.5 m/s².
    let frame = CanDataFrame::new(id, &[0, 0, 0, 0, 0xFC, 0x18, 0, 0]).unwrap();
    dec.decode(&CanAnyFrame::Normal(frame), t(0), &mut out);
    assert_close(samples(&out)[0].1, -10.5);
}

#[test]
fn dbc_extended_id_motorola_12_bit() {
    let mut dec = CanDecoder::from_config(&dbc_config("AccelExt", "AccelZ", None, false)).unwrap();
    assert_eq!(
        dec.config().signal.frame_id,
        FrameId {
            id: 0x18FF_1234,
            extended: true
        }
    );
    let mut out = Vec::new();
    // 7|12@0- (0.05,0): byte0 = 0x80, byte1 high nibble 0x1 -> raw 0x801 = -2047 -> -102.35.
    let ext = ExtendedId::new(0x18FF_1234).unwrap();
    let frame = CanDataFrame::new(ext, &[0x80, 0x1F, 0, 0, 0, 0, 0, 0]).unwrap();
    dec.decode(&CanAnyFrame::Normal(frame), t(0), &mut out);
    assert_close(samples(&out)[0].1, -2047.0 * 0.05);
    // The same payload on the *standard* ID 0x234 is not the signal.
    let std_frame = CanDataFrame::new(StandardId::new(0x234).unwrap(), &[0x80, 0x1F]).unwrap();
    out.clear();
    dec.decode(&CanAnyFrame::Normal(std_frame), t(1), &mut out);
    assert!(out.is_empty());
    assert_eq!(dec.stats().ignored, 1);
}

#[test]
fn dbc_fd_signal_with_counter_needs_fd() {
    let err = dbc_config("AccelFD", "AccelZ", Some("Counter"), false)
        .validate()
        .unwrap_err();
    assert_eq!(err.field, "source.can.fd");
    let mut dec =
        CanDecoder::from_config(&dbc_config("AccelFD", "AccelZ", Some("Counter"), true)).unwrap();
    let mut out = Vec::new();
    let mut payload = [0u8; 64];
    // 400|24@1-: bytes 50..53 little endian, raw -123456 -> -12.3456 m/s²; counter byte 63.
    payload[50..53].copy_from_slice(&(-123_456i32).to_le_bytes()[..3]);
    payload[63] = 42;
    let frame = CanFdFrame::new(StandardId::new(0x200).unwrap(), &payload).unwrap();
    dec.decode(&CanAnyFrame::Fd(frame), t(0), &mut out);
    let s = samples(&out);
    assert_eq!(s[0].0, 42);
    assert_close(s[0].1, -12.3456);
    // A 48-byte FD frame is too short for the signal: counted, skipped, diagnosed.
    out.clear();
    let short = CanFdFrame::new(StandardId::new(0x200).unwrap(), &payload[..48]).unwrap();
    dec.decode(&CanAnyFrame::Fd(short), t(1), &mut out);
    assert_eq!(dec.stats().malformed, 1);
    assert!(
        matches!(&out[..], [SourceEvent::Diagnostic(d)] if d.kind == DiagnosticKind::FramingError)
    );
}

#[test]
fn dbc_errors_name_the_field() {
    let e = dbc_config("NoSuch", "AccelZ", None, false)
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "source.can.message");
    assert!(e.message.contains("NoSuch"), "{}", e.message);
    let e = dbc_config("AccelFL", "Nope", None, false)
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "source.can.signal");
    let e = dbc_config("AccelFL", "AccelZ", Some("Nope"), false)
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "source.can.counter");
    // Counter has unit "" which is fine for a counter; as the signal it has no m/s² conversion.
    let e = dbc_config("AccelFL", "Counter", None, false)
        .validate()
        .unwrap_err();
    assert_eq!(e.field, "source.can.mps2_per_unit");
    let mut cfg = dbc_config("AccelFL", "AccelZ", None, false);
    cfg.dbc_file = Some(fixture("missing.dbc"));
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "source.can.dbc_file");
    assert!(e.message.contains("missing.dbc"));
}

fn inline_sig() -> InlineSignal {
    InlineSignal {
        id: 0x123,
        extended: false,
        start_bit: 0,
        length: 16,
        byte_order: ByteOrder::LittleEndian,
        signed: true,
        scale: 0.001,
        offset: 0.0,
    }
}

type Mutation = Box<dyn Fn(&mut CanConfig)>;

#[test]
fn inline_config_validation_names_fields() {
    let ok = CanConfig::inline("vcan0", inline_sig());
    ok.validate().unwrap();
    let cases: Vec<(Mutation, &str)> = vec![
        (
            Box::new(|c| c.interface = String::new()),
            "source.can.interface",
        ),
        (
            Box::new(|c| c.interface = "a-very-long-ifname".into()),
            "source.can.interface",
        ),
        (
            Box::new(|c| c.backoff_initial_ms = 0),
            "source.can.backoff_initial_ms",
        ),
        (
            Box::new(|c| c.backoff_max_ms = 1),
            "source.can.backoff_max_ms",
        ),
        (
            Box::new(|c| c.mps2_per_unit = Some(-1.0)),
            "source.can.mps2_per_unit",
        ),
        (
            Box::new(|c| c.marker_id = Some(0x123)),
            "source.can.marker_id",
        ),
        (
            Box::new(|c| c.marker_id = Some(0x800)),
            "source.can.marker_id",
        ),
        (
            Box::new(|c| c.message = Some("AccelFL".into())),
            "source.can.message",
        ),
        (
            Box::new(|c| {
                if let SignalRef::Inline(s) = &mut c.signal {
                    s.id = 0x800;
                }
            }),
            "source.can.signal.id",
        ),
        (
            Box::new(|c| {
                if let SignalRef::Inline(s) = &mut c.signal {
                    s.start_bit = 56;
                }
            }),
            "source.can.signal",
        ),
        (
            Box::new(|c| {
                if let SignalRef::Inline(s) = &mut c.signal {
                    s.scale = 0.0;
                }
            }),
            "source.can.signal",
        ),
        (
            Box::new(|c| {
                c.counter = Some(CounterRef::Inline(InlineCounter {
                    start_bit: 60,
                    length: 8,
                    byte_order: ByteOrder::LittleEndian,
                }))
            }),
            "source.can.counter",
        ),
    ];
    for (i, (mutate, field)) in cases.iter().enumerate() {
        let mut c = ok.clone();
        mutate(&mut c);
        let e = c.validate().expect_err(&format!("case {i} should fail"));
        assert_eq!(e.field, *field, "case {i}: {}", e.message);
    }
}

/// The documented example config parses, and its `[source.can]` validates.
#[test]
fn example_config_file_parses_and_validates() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/can.toml"))
            .unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    assert_eq!(doc["source"]["kind"].as_str(), Some("can"));
    let can: CanConfig = doc["source"]["can"].clone().try_into().unwrap();
    assert_eq!(can.interface, "can0");
    assert!(matches!(can.signal, SignalRef::Inline(ref s) if s.id == 0x123 && s.signed));
    can.validate().unwrap();
    assert!(doc["recorder"]["output_dir"].as_str().is_some());
}

#[test]
fn toml_signal_name_or_table_and_unknown_fields() {
    let named: CanConfig = toml::from_str(
        r#"interface = "vcan0"
           dbc_file = "fixtures/can/accel.dbc"
           message = "AccelFL"
           signal = "AccelZ"
           counter = "Counter""#,
    )
    .unwrap();
    assert_eq!(named.signal, SignalRef::Dbc("AccelZ".into()));
    assert_eq!(named.counter, Some(CounterRef::Dbc("Counter".into())));
    let inline: CanConfig = toml::from_str(
        r#"[signal]
           id = 0x123
           start_bit = 7
           length = 16
           byte_order = "big_endian""#,
    )
    .unwrap();
    assert_eq!(inline.interface, "can0");
    match &inline.signal {
        SignalRef::Inline(s) => {
            assert_eq!(s.byte_order, ByteOrder::BigEndian);
            assert_eq!((s.scale, s.offset, s.signed), (1.0, 0.0, false));
        }
        other => panic!("{other:?}"),
    }
    let typo = toml::from_str::<CanConfig>(
        r#"[signal]
           id = 0x123
           start_bit = 0
           lenght = 16"#,
    )
    .unwrap_err();
    assert!(typo.to_string().contains("lenght"), "{typo}");
    let top = toml::from_str::<CanConfig>(
        r#"bitrate = 500000
           signal = "X""#,
    )
    .unwrap_err();
    assert!(top.to_string().contains("bitrate"), "{top}");
}

#[test]
fn source_counts_seq_without_counter_and_classifies_errors() {
    let mut dec = CanDecoder::from_config(&CanConfig::inline("vcan0", inline_sig())).unwrap();
    let mut out = Vec::new();
    let id = StandardId::new(0x123).unwrap();
    for i in 0..5u64 {
        let v = (i as i16 * 100).to_le_bytes();
        let f = CanDataFrame::new(id, &[v[0], v[1]]).unwrap();
        dec.decode(&CanAnyFrame::Normal(f), t(i), &mut out);
    }
    let s = samples(&out);
    assert_eq!(
        s.iter().map(|x| x.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3, 4]
    );
    assert_close(s[3].1, 0.3);
    // Error frame: CAN_ERR_CRTL (0x4) + CAN_ERR_BUSOFF (0x40) -> two classes.
    out.clear();
    let e = CanErrorFrame::new_error(0x4 | 0x40, &[0, 0x04, 0, 0, 0, 0, 0, 0]).unwrap();
    dec.decode(&CanAnyFrame::Error(e), t(5), &mut out);
    let classes: Vec<_> = out
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => match &d.kind {
                DiagnosticKind::CanError { class } => Some(class.clone()),
                _ => None,
            },
            _ => None,
        })
        .collect();
    assert_eq!(classes, vec!["controller", "bus-off"]);
    let st: &CanStats = dec.stats();
    assert_eq!((st.error_frames, st.errors_by_class["bus-off"]), (1, 1));
    // Downtime of 10 ms at the 1 ms period seen -> 10 estimated missing, seq skips 10.
    out.clear();
    dec.note_downtime(10_000_000, 15_000_000, &mut out);
    assert!(matches!(
        &out[..],
        [SourceEvent::Diagnostic(d)] if d.kind == DiagnosticKind::Gap { after_seq: 4, missing: 10 }
    ));
    out.clear();
    let f = CanDataFrame::new(id, &[0, 0]).unwrap();
    dec.decode(&CanAnyFrame::Normal(f), t(16), &mut out);
    assert_eq!(samples(&out), vec![(15, 0.0)]);
}

#[test]
fn candump_fixture_replays_with_counter_gaps_markers_errors() {
    let mut cfg = dbc_config("AccelFL", "AccelZ", Some("Counter"), false);
    cfg.marker_id = Some(0x400);
    let mut reader = CandumpReader::open(fixture("accel_fl.log"), &cfg).unwrap();
    let mut events = Vec::new();
    let mut errors = Vec::new();
    for item in reader.by_ref() {
        match item {
            Ok(ev) => events.push(ev),
            Err(e) => errors.push(e),
        }
    }
    // The fixture was written from these raw values (0.001 g) and counters.
    let raw = [0i64, 1000, -1000, 2500, -32768, 32767, 123, -456, 789, -1];
    let counters = [250u64, 251, 252, 253, 254, 255, 256, 257, 259, 260];
    let s: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some(*s),
            _ => None,
        })
        .collect();
    assert_eq!(s.len(), 10);
    for (i, smp) in s.iter().enumerate() {
        assert_eq!(smp.seq, counters[i], "sample {i}");
        assert_close(smp.az_mps2, raw[i] as f64 * 0.001 * G);
        assert_eq!(
            smp.daq_time_us,
            Some(1_765_630_000_000_000 + i as u64 * 1000)
        );
    }
    // Counter 257 -> 259 (wrap 255 -> 0 was not a gap).
    let gaps: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => match d.kind {
                DiagnosticKind::Gap { after_seq, missing } => Some((after_seq, missing)),
                _ => None,
            },
            _ => None,
        })
        .collect();
    assert_eq!(gaps, vec![(257, 1)]);
    let markers: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Marker(m) => Some(m.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(markers.len(), 1);
    assert_eq!(markers[0].label, "resident");
    assert!((markers[0].time_s - 1_765_630_000.004_5).abs() < 1e-6);
    let st = reader.stats();
    assert_eq!(st.errors_by_class.get("controller"), Some(&1));
    assert_eq!(st.malformed, 1);
    assert_eq!(st.ignored, 1);
    assert_eq!(reader.malformed_lines(), 1);
    assert_eq!(errors.len(), 1);
    match &errors[0] {
        CandumpError::Parse { path, line, .. } => {
            assert_eq!(*line, 12);
            assert!(path.ends_with("accel_fl.log"));
        }
        other => panic!("{other}"),
    }
    assert!(errors[0].to_string().contains("line 12"));
}

#[test]
fn candump_missing_file_names_it() {
    let cfg = CanConfig::inline("vcan0", inline_sig());
    let e = CandumpReader::open(fixture("nope.log"), &cfg)
        .err()
        .unwrap();
    assert!(e.to_string().contains("nope.log"), "{e}");
}

#[test]
fn float_signals_both_byte_orders_hand_vectors() {
    use springride::codec::signal::ValueType;
    let id = FrameId {
        id: 1,
        extended: false,
    };
    // float32 9.81 = 0x411CF5C3: Intel at bit 0 is the LE bytes; Motorola "7|32@0" the BE bytes.
    let le = BitField::new(0, 32, ByteOrder::LittleEndian, true, 8).unwrap();
    let be = BitField::new(7, 32, ByteOrder::BigEndian, true, 8).unwrap();
    for (field, bytes) in [(le, 9.81f32.to_le_bytes()), (be, 9.81f32.to_be_bytes())] {
        let d = SignalDecoder::new(id, field, 2.0, 1.0, 1.0)
            .unwrap()
            .with_value_type(ValueType::Float32)
            .unwrap();
        let mut data = [0u8; 8];
        data[..4].copy_from_slice(&bytes);
        assert_eq!(d.decode(&data), Some(f64::from(9.81f32) * 2.0 + 1.0));
    }
    // float64 across a whole classic payload, Motorola.
    let be64 = BitField::new(7, 64, ByteOrder::BigEndian, false, 8).unwrap();
    let d = SignalDecoder::new(id, be64, 1.0, 0.0, 1.0)
        .unwrap()
        .with_value_type(ValueType::Float64)
        .unwrap();
    assert_eq!(d.decode(&(-123.456f64).to_be_bytes()), Some(-123.456));
    // A float needs exactly 32 / 64 bits.
    let f16 = BitField::new(0, 16, ByteOrder::LittleEndian, false, 8).unwrap();
    assert!(SignalDecoder::new(id, f16, 1.0, 0.0, 1.0)
        .unwrap()
        .with_value_type(ValueType::Float32)
        .is_err());
}

#[test]
fn nan_float_is_malformed_and_out_of_range_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.dbc");
    std::fs::write(
        &path,
        "BO_ 291 F: 8 A\n SG_ V : 0|32@1- (1,0) [-10|10] \"m/s^2\" A\nSIG_VALTYPE_ 291 V : 1;\n",
    )
    .unwrap();
    let mut cfg = dbc_config("F", "V", None, false);
    cfg.dbc_file = Some(path);
    let mut dec = CanDecoder::from_config(&cfg).unwrap();
    let id = StandardId::new(0x123).unwrap();
    let mut out = Vec::new();
    for v in [1.5f32, f32::NAN, 20.0, f32::INFINITY, -10.0] {
        let mut data = [0u8; 8];
        data[..4].copy_from_slice(&v.to_le_bytes());
        dec.decode(
            &CanAnyFrame::Normal(CanDataFrame::new(id, &data).unwrap()),
            t(0),
            &mut out,
        );
    }
    assert_eq!(samples(&out), vec![(0, 1.5), (1, 20.0), (2, -10.0)]);
    let st = dec.stats();
    assert_eq!((st.malformed, st.out_of_range), (2, 1));
    assert!(out.iter().any(|e| matches!(e,
        SourceEvent::Diagnostic(d) if d.kind == DiagnosticKind::OutOfRange && d.detail.contains("20"))));
}

#[test]
fn j1939_pgn_mask_pdu1_and_pdu2() {
    use springride::sources::can::{j1939_match, j1939_pgn_mask};
    let ext = |id| FrameId { id, extended: true };
    // PDU2 (PF 0xFF >= 240): PS is part of the PGN; priority and SA are not.
    assert_eq!(j1939_pgn_mask(0x18FF_1234), 0x03FF_FF00);
    assert!(j1939_match(ext(0x18FF_1234), ext(0x0CFF_12FE)));
    assert!(!j1939_match(ext(0x18FF_1234), ext(0x18FF_1334)));
    // PDU1 (PF 0xEF < 240): PS is the destination address, not part of the PGN.
    assert_eq!(j1939_pgn_mask(0x18EF_2031), 0x03FF_0000);
    assert!(j1939_match(ext(0x18EF_2031), ext(0x14EF_FF00)));
    // Data page differs: another PGN.
    assert!(!j1939_match(ext(0x18EF_2031), ext(0x19EF_2031)));
    assert!(!j1939_match(
        ext(0x18FF_1234),
        FrameId {
            id: 0x7FF,
            extended: false
        }
    ));
}
