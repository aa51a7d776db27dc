//! The sans-IO candump line parser (`codec::candump::parse_line`) equals socketcan's own
//! `dump::Reader` (the reference it follows) on valid, near-valid and random lines: the same
//! timestamp, frame and direction, or the same error.

use proptest::prelude::*;
use springride::codec::candump::parse_line;

/// socketcan's verdict on one line (with its line end): `Ok((t_us, frame, direction))` or the error's text.
fn reference(line: &str) -> Result<String, String> {
    let text = format!("{line}\n");
    let mut r = socketcan::dump::Reader::from_reader(text.as_bytes());
    match r.next_record() {
        Ok(Some(rec)) => Ok(format!("{} {:?} {:?}", rec.t_us, rec.frame, rec.direction)),
        Ok(None) => Err("no record".into()),
        Err(e) => Err(e.to_string()),
    }
}

fn ours(line: &str) -> Result<String, String> {
    match parse_line(line) {
        Ok(p) => Ok(format!("{} {:?} {:?}", p.t_us, p.frame, p.direction)),
        Err(e) => Err(e.to_string()),
    }
}

/// Lines near the grammar: each part valid or slightly wrong.
fn near_line() -> impl Strategy<Value = String> {
    let ts = prop_oneof![
        (0u64..2_000_000_000, 0u32..1_000_000).prop_map(|(s, u)| format!("({s}.{u:06})")),
        "\\([+0-9]{0,11}\\.[+0-9]{5,7}\\)",
        "[(]?[0-9.]{0,8}[)]?",
    ];
    let iface = prop_oneof![
        Just("can0".to_string()),
        Just(String::new()),
        "[a-z0-9]{1,6}"
    ];
    let id = prop_oneof![
        "[0-7][0-9A-Fa-f]{2}",
        "[0-9A-F]{3}",
        "[01][0-9A-F]{7}",
        "2[0-9A-F]{7}",
        "[0-9A-Fa-f+]{1,9}",
    ];
    let body = prop_oneof![
        "#([0-9A-Fa-f]{2}){0,9}",
        "#[0-9A-Fa-f]{0,5}",
        "##[0-9A-F+]([0-9A-F]{2}){0,9}",
        "##[0-9A-F]([0-9A-F]{2}){12,13}",
        "#R[0-9A-F+]{0,2}",
        "#[^ \n]{0,4}",
        Just(String::new()),
    ];
    let tail = prop_oneof![
        Just(String::new()),
        Just(" R".to_string()),
        Just(" T".to_string()),
        Just(" t".to_string()),
        Just(" X".to_string()),
        Just(" R extra".to_string()),
        Just("\r".to_string()),
        Just("  ".to_string()),
    ];
    (
        prop_oneof![Just(""), Just(" "), Just("\u{a0}")],
        ts,
        prop_oneof![Just(" "), Just("  ")],
        iface,
        id,
        body,
        tail,
    )
        .prop_map(|(lead, ts, sep, i, id, b, t)| format!("{lead}{ts}{sep}{i} {id}{b}{t}"))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn parse_line_equals_socketcan_reader(line in near_line()) {
        prop_assert_eq!(ours(&line), reference(&line), "{:?}", line);
    }

    #[test]
    fn parse_line_equals_socketcan_reader_on_random_text(line in "[ -~\u{a0}]{0,40}") {
        prop_assert_eq!(ours(&line), reference(&line), "{:?}", line);
    }
}

#[test]
fn bundled_fixture_lines_parse_as_socketcan_reads_them() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/can/accel_fl.log"
    ))
    .unwrap();
    let mut n = 0;
    for line in text.lines() {
        assert_eq!(ours(line), reference(line), "{line:?}");
        n += 1;
    }
    assert!(n > 10);
}
