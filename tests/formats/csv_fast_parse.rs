//! The fast CSV reader (block buffer, in-place fields, `fast-float2`) equals a straightforward
//! one written here — `str::lines`-style splitting, `trim`, `str::parse::<f64>` per field — on
//! random and adversarial files: the same samples bit for bit, the same bad rows on the same
//! lines. Also: a truncated last line is a counted bad row, a complete one without a line end
//! is a row. The sans-IO decoder (`codec::csv::CsvDecoder`) fed in arbitrary pieces — numbers
//! split between pushes, CRLF, exponents, `inf`/`nan`, over-long lines — gives the same rows
//! and accounts for every byte.

use std::path::Path;

use proptest::prelude::*;
use springride::codec::csv::{CsvDecodeError, CsvDecoder, CsvItem, CsvStep};
use springride::event::SourceEvent;
use springride::sources::csv::{parse_f64, CsvError, CsvReader};

/// What a reader yields, reduced to comparable facts.
#[derive(Debug, Clone, PartialEq)]
enum Item {
    /// seq, t_us, az bits, ax bits, ay bits.
    Sample(u64, u64, u64, Option<u64>, Option<u64>),
    /// A bad row on this line.
    Bad(u64),
}

fn fast(path: &Path, rate: Option<f64>) -> Result<Vec<Item>, String> {
    let r = CsvReader::open(path, rate).map_err(|e| kind(&e))?;
    let mut out = Vec::new();
    for ev in r {
        match ev {
            Ok(SourceEvent::Sample(s)) => out.push(Item::Sample(
                s.seq,
                s.daq_time_us.unwrap(),
                s.az_mps2.to_bits(),
                s.ax_mps2.map(f64::to_bits),
                s.ay_mps2.map(f64::to_bits),
            )),
            Ok(_) => {}
            Err(e) if e.is_row_error() => out.push(Item::Bad(e.line().unwrap())),
            Err(e) => return Err(format!("fatal {e}")),
        }
    }
    Ok(out)
}

/// Open errors by kind (the straightforward reader names them the same way).
fn kind(e: &CsvError) -> String {
    match e {
        CsvError::Empty { .. } => "empty".into(),
        CsvError::Header { .. } => "header".into(),
        CsvError::MissingSampleRate { .. } => "rate".into(),
        other => format!("other {other}"),
    }
}

/// The straightforward reference: the whole file as bytes, lines split at `\n`, fields at `,`,
/// trimmed, each number by `str::parse::<f64>` (non-UTF-8 is not a number).
fn reference(bytes: &[u8], rate: Option<f64>) -> Result<Vec<Item>, String> {
    fn trim(b: &[u8]) -> &[u8] {
        let ws = |c: &u8| matches!(c, b' ' | b'\t' | b'\r');
        let start = b.iter().position(|c| !ws(c)).unwrap_or(b.len());
        let end = b.iter().rposition(|c| !ws(c)).map_or(start, |i| i + 1);
        &b[start..end.max(start)]
    }
    fn num(b: &[u8]) -> Option<f64> {
        std::str::from_utf8(b).ok()?.parse::<f64>().ok()
    }
    let ends_with_newline = bytes.last() == Some(&b'\n');
    let mut lines: Vec<&[u8]> = bytes.split(|c| *c == b'\n').collect();
    if ends_with_newline || bytes.is_empty() {
        lines.pop();
    }
    let n_lines = lines.len();
    let skip = |l: &[u8]| matches!(trim(l).first(), None | Some(b'#'));
    let mut it = lines.iter().enumerate().filter(|(_, l)| !skip(l));
    let Some((first_i, first)) = it.next() else {
        return Err("empty".into());
    };
    let fields: Vec<&[u8]> = first.split(|c| *c == b',').map(trim).collect();
    let header = fields.iter().any(|f| num(f).is_none());
    // (time, az, ax, ay, count)
    let cols: (Option<usize>, usize, Option<usize>, Option<usize>, usize) = if header {
        let names: Vec<String> = fields
            .iter()
            .map(|f| String::from_utf8_lossy(f).to_ascii_lowercase())
            .collect();
        let find = |alts: &[&str]| names.iter().position(|n| alts.contains(&n.as_str()));
        let known = [
            "time_s",
            "t_s",
            "time",
            "ax_mps2",
            "ax",
            "ay_mps2",
            "ay",
            "accel_mps2",
            "az_mps2",
            "az",
            "accel",
        ];
        if names.iter().any(|n| !known.contains(&n.as_str())) {
            return Err("header".into());
        }
        let slot = |n: &str| {
            known.iter().position(|k| *k == n).map(|i| match i {
                0..=2 => 0,
                3 | 4 => 1,
                5 | 6 => 2,
                _ => 3,
            })
        };
        let mut seen = [0; 4];
        for n in &names {
            if let Some(s) = slot(n) {
                seen[s] += 1;
            }
        }
        if seen.iter().any(|c| *c > 1) {
            return Err("header".into());
        }
        let Some(az) = find(&["accel_mps2", "az_mps2", "az", "accel"]) else {
            return Err("header".into());
        };
        (
            find(&["time_s", "t_s", "time"]),
            az,
            find(&["ax_mps2", "ax"]),
            find(&["ay_mps2", "ay"]),
            names.len(),
        )
    } else {
        match fields.len() {
            1 => (None, 0, None, None, 1),
            2 => (Some(0), 1, None, None, 2),
            4 => (Some(0), 3, Some(1), Some(2), 4),
            _ => return Err("header".into()),
        }
    };
    if cols.0.is_none() && rate.is_none() {
        return Err("rate".into());
    }
    let rows: Vec<(usize, &[u8])> = if header {
        it.map(|(i, l)| (i, *l)).collect()
    } else {
        std::iter::once((first_i, *first))
            .chain(it.map(|(i, l)| (i, *l)))
            .collect()
    };
    let mut out = Vec::new();
    let mut last_t: Option<u64> = None;
    for (seq, (i, line)) in rows.into_iter().enumerate() {
        let seq = seq as u64;
        let line_no = i as u64 + 1;
        let _terminated = i + 1 < n_lines || ends_with_newline;
        let f: Vec<&[u8]> = line.split(|c| *c == b',').map(trim).collect();
        let parsed = (|| {
            if f.len() != cols.4 {
                return None;
            }
            let val = |k: usize| num(f[k]).filter(|v| v.is_finite());
            let t_us = match cols.0 {
                Some(k) => {
                    let t = (val(k)? * 1e6).round();
                    if t < 0.0 || t >= u64::MAX as f64 {
                        return None;
                    }
                    let t = t as u64;
                    if last_t.is_some_and(|l| t <= l) {
                        return None;
                    }
                    t
                }
                None => (seq as f64 * 1e6 / rate.unwrap()).round() as u64,
            };
            let az = val(cols.1)?;
            let ax = match cols.2 {
                Some(k) => Some(val(k)?),
                None => None,
            };
            let ay = match cols.3 {
                Some(k) => Some(val(k)?),
                None => None,
            };
            Some((t_us, az, ax, ay))
        })();
        match parsed {
            Some((t, az, ax, ay)) => {
                last_t = Some(t);
                out.push(Item::Sample(
                    seq,
                    t,
                    az.to_bits(),
                    ax.map(f64::to_bits),
                    ay.map(f64::to_bits),
                ));
            }
            None => out.push(Item::Bad(line_no)),
        }
    }
    Ok(out)
}

/// Number-like text: what a float field may look like, and what it should not.
fn number_text() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v}")),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<f64>().prop_map(|v| format!("{v:E}")),
        (-1e6f64..1e6).prop_map(|v| format!("{v:.3}")),
        (0u64..100_000).prop_map(|v| format!("{}", v as f64 / 1000.0)),
        "[-+]?[0-9]{0,25}(\\.[0-9]{0,25})?([eE][-+]?[0-9]{0,4})?",
        "[-+]?(inf|Inf|INF|infinity|Infinity|nan|NaN|NAN|in|na|infinit)",
        "[-+.eE0-9 _xXa-f,]{0,12}",
        "[0-9]{1,3}(\\.[0-9]{1,3})?[^0-9,\n]{0,2}",
        Just(String::new()),
        "\\PC{0,6}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    /// The field parser accepts exactly what `str::parse::<f64>` accepts, with the same bits.
    #[test]
    fn field_parser_equals_str_parse(s in number_text()) {
        let fast = parse_f64(s.as_bytes());
        let slow = s.parse::<f64>().ok();
        let same = match (fast, slow) {
            (None, None) => true,
            (Some(x), Some(y)) => x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
            _ => false,
        };
        prop_assert!(same, "{:?}: fast {:?}, str::parse {:?}", s, fast, slow);
    }

    /// Arbitrary bytes: no panic, and the same verdict as `str::parse` on valid UTF-8.
    #[test]
    fn field_parser_on_bytes(b in proptest::collection::vec(any::<u8>(), 0..24)) {
        let fast = parse_f64(&b);
        let slow = std::str::from_utf8(&b).ok().and_then(|s| s.parse::<f64>().ok());
        prop_assert_eq!(fast.is_some(), slow.is_some(), "{:?}", b);
        if let (Some(x), Some(y)) = (fast, slow) {
            prop_assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
        }
    }
}

/// One line of a random file.
fn line() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (0u32..4, number_text()).prop_map(|(_, v)| v),
        10 => ((0u64..50_000), number_text()).prop_map(|(t, v)| format!("{},{v}", t as f64 / 1000.0)),
        4 => ((0u64..50_000), -100.0f64..100.0).prop_map(|(t, v)| format!("{} , {v}\r", t as f64 / 1000.0)),
        2 => (number_text(), number_text(), number_text(), number_text())
            .prop_map(|(a, b, c, d)| format!("{a},{b},{c},{d}")),
        1 => Just(String::new()),
        1 => Just("   \t".to_string()),
        1 => "#[ -~]{0,10}",
        1 => Just("time_s,accel_mps2".to_string()),
        1 => Just("ax,ay,az,time".to_string()),
        1 => "[ -~]{0,16}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    /// Whole files: the same samples, bad rows and open errors as the straightforward reader.
    #[test]
    fn fast_reader_equals_straightforward_reader(
        lines in proptest::collection::vec(line(), 0..40),
        header in prop_oneof![Just(None), Just(Some("time_s,accel_mps2")), Just(Some("accel_mps2")),
                              Just(Some("time_s,ax_mps2,ay_mps2,accel_mps2"))],
        final_newline in any::<bool>(),
        rate in prop_oneof![Just(None), Just(Some(1000.0)), Just(Some(500.0))],
    ) {
        let mut text = String::new();
        if let Some(h) = header {
            text.push_str(h);
            text.push('\n');
        }
        text.push_str(&lines.join("\n"));
        if final_newline && !lines.is_empty() {
            text.push('\n');
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.csv");
        std::fs::write(&p, &text).unwrap();
        let got = fast(&p, rate);
        let want = reference(text.as_bytes(), rate);
        prop_assert_eq!(got, want, "file {:?}", text);
    }
}

#[test]
fn long_random_file_equals_reference_across_block_boundaries() {
    // Several MiB, so lines straddle the 1 MiB read blocks, with adversarial rows mixed in.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut text = String::from("time_s,accel_mps2\n");
    let mut t = 0u64;
    while text.len() < 3 << 20 {
        t += 1;
        let r: f64 = rng.random();
        let v: f64 = rng.random_range(-50.0..50.0);
        let row = match (r * 100.0) as u32 {
            0 => format!("{},abc", t as f64 / 1e3),
            1 => format!("{},{v},9", t as f64 / 1e3),
            2 => "# note".to_string(),
            3 => String::new(),
            4 => format!("{},{:e}\r", t as f64 / 1e3, v * 1e200),
            5 => format!("{}", t as f64 / 1e3),
            _ => format!("{},{v}", t as f64 / 1e3),
        };
        text.push_str(&row);
        text.push('\n');
    }
    text.push_str("99999.5,1.2"); // no line end: a complete row
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("long.csv");
    std::fs::write(&p, &text).unwrap();
    let got = fast(&p, None).unwrap();
    assert_eq!(got, reference(text.as_bytes(), None).unwrap());
    assert!(got.iter().filter(|i| matches!(i, Item::Bad(_))).count() > 100);
    assert!(matches!(
        got.last(),
        Some(Item::Sample(_, 99_999_500_000, _, _, _))
    ));
}

#[test]
fn truncated_last_line_is_a_counted_bad_row() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.csv");
    std::fs::write(&p, "time_s,accel_mps2\n0.000,1.0\n0.001,2.0\n0.00").unwrap();
    let mut samples = 0;
    let mut errs = Vec::new();
    for ev in CsvReader::open(&p, None).unwrap() {
        match ev {
            Ok(SourceEvent::Sample(_)) => samples += 1,
            Ok(_) => {}
            Err(e) => errs.push(e),
        }
    }
    assert_eq!(samples, 2);
    assert_eq!(errs.len(), 1);
    assert!(errs[0].is_row_error());
    let msg = errs[0].to_string();
    assert!(
        msg.contains("line 4") && msg.contains("truncated last line"),
        "{msg}"
    );

    // A line over the 1 MiB block is one bad row; reading goes on after it.
    let long = dir.path().join("long.csv");
    let mut t = String::from("time_s,accel_mps2\n0.000,1.0\n");
    t.push_str(&"9".repeat(3 << 20));
    t.push_str("\n0.002,3.0\n");
    std::fs::write(&long, t).unwrap();
    let items = fast(&long, None).unwrap();
    assert_eq!(items.len(), 3);
    assert_eq!(items[1], Item::Bad(3));
    assert!(matches!(items[2], Item::Sample(2, 2000, _, _, _)));
}

/// The decoder alone, `text` pushed in pieces of the given sizes (cycled); also checks that
/// every byte is counted.
fn decoder_items(text: &[u8], rate: Option<f64>, pieces: &[usize]) -> Result<Vec<Item>, String> {
    let mut d = CsvDecoder::new(rate).map_err(|e| format!("fatal {e}"))?;
    let mut out = Vec::new();
    let (mut fed, mut k) = (0, 0);
    loop {
        let step = d.poll().map_err(|e| match e {
            CsvDecodeError::Empty => "empty".to_string(),
            CsvDecodeError::Header { .. } => "header".to_string(),
            CsvDecodeError::MissingSampleRate => "rate".to_string(),
            other => format!("other {other}"),
        })?;
        match step {
            CsvStep::Item(CsvItem::Sample(s)) => out.push(Item::Sample(
                s.seq,
                s.daq_time_us.unwrap(),
                s.az_mps2.to_bits(),
                s.ax_mps2.map(f64::to_bits),
                s.ay_mps2.map(f64::to_bits),
            )),
            CsvStep::Item(CsvItem::Gap { .. } | CsvItem::Fix { .. } | CsvItem::Speed { .. }) => {}
            CsvStep::Item(CsvItem::BadRow(e)) => {
                assert!(e.is_row_error());
                let line = match e {
                    CsvDecodeError::Field { line, .. }
                    | CsvDecodeError::FieldCount { line, .. }
                    | CsvDecodeError::TruncatedLastLine { line, .. }
                    | CsvDecodeError::LineTooLong { line, .. } => line,
                    other => panic!("{other}"),
                };
                out.push(Item::Bad(line));
            }
            CsvStep::NeedData if fed == text.len() => d.finish(),
            CsvStep::NeedData => {
                let n = pieces[k % pieces.len()].max(1);
                k += 1;
                fed += d.push(&text[fed..(fed + n).min(text.len())]);
            }
            CsvStep::End => break,
        }
    }
    assert_eq!(
        d.byte_counts().total(),
        text.len() as u64,
        "bytes unaccounted"
    );
    Ok(out)
}

/// A row whose numbers stress the parser: exponents, signs, long mantissas, `inf`/`nan`,
/// blanks around fields, CRLF.
fn tricky_row() -> impl Strategy<Value = String> {
    (
        0u64..50_000,
        number_text(),
        prop_oneof![Just(""), Just(" "), Just("\t")],
        prop_oneof![Just(""), Just("\r")],
    )
        .prop_map(|(t, v, pad, cr)| format!("{t}e-3,{pad}{v}{pad}{cr}"))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// The decoder fed in random pieces (numbers cut between pushes) equals the reference.
    #[test]
    fn decoder_in_pieces_equals_reference(
        lines in proptest::collection::vec(prop_oneof![3 => tricky_row(), 2 => line()], 0..40),
        final_newline in any::<bool>(),
        pieces in proptest::collection::vec(1usize..40, 1..6),
    ) {
        let mut text = String::from("time_s,accel_mps2\n");
        text.push_str(&lines.join("\n"));
        if final_newline && !lines.is_empty() {
            text.push('\n');
        }
        let want = reference(text.as_bytes(), None);
        prop_assert_eq!(decoder_items(text.as_bytes(), None, &pieces), want, "file {:?}", text);
    }
}

#[test]
fn decoder_over_long_line_and_block_boundaries() {
    // Rows straddling the 1 MiB buffer, an over-long line (one bad row, numbering kept), then
    // more rows, pushed in odd pieces.
    let mut text = String::from("time_s,accel_mps2\n");
    let mut t = 0u64;
    while text.len() < (1 << 20) + 300 {
        t += 1;
        text.push_str(&format!(
            "{},{:?}\r\n",
            t as f64 / 1e3,
            (t as f64).sqrt() * -1e-7
        ));
    }
    text.push_str(&"1".repeat((1 << 20) + 5));
    text.push('\n');
    for k in 1..50u64 {
        text.push_str(&format!("{},{}E+2\n", (t + k) as f64 / 1e3, k));
    }
    let want = reference(text.as_bytes(), None).unwrap();
    assert!(want.contains(&Item::Bad(t + 2)));
    for pieces in [&[4096][..], &[7, 65_536, 3], &[1 << 20]] {
        assert_eq!(
            decoder_items(text.as_bytes(), None, pieces).unwrap(),
            want,
            "{pieces:?}"
        );
    }
}
