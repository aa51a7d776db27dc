//! CSV replay reader: fixtures decode to the values written in them, gaps are reported,
//! bad rows give errors naming file, line and column.

use std::path::PathBuf;

use springride::event::{DiagnosticKind, SourceEvent};
use springride::sources::csv::{CsvError, CsvReader};
use springride::Sample;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/csv")
        .join(name)
}

fn samples(events: &[SourceEvent]) -> Vec<Sample> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Sample(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn gaps(events: &[SourceEvent]) -> Vec<(u64, u64)> {
    events
        .iter()
        .filter_map(|e| match e {
            SourceEvent::Diagnostic(d) => match d.kind {
                DiagnosticKind::Gap { after_seq, missing } => Some((after_seq, missing)),
                _ => None,
            },
            _ => None,
        })
        .collect()
}

#[test]
fn header_file_values_and_time_gap() {
    let events: Vec<SourceEvent> = CsvReader::open(fixture("header_gap.csv"), None)
        .expect("opens")
        .collect::<Result<_, _>>()
        .expect("no bad rows");
    let s = samples(&events);
    let expect = [
        (0, 0, 9.81),
        (1, 1000, 9.90),
        (2, 2000, -1.25),
        (3, 3000, 0.5),
        (4, 6000, 2.0),
        (5, 7000, 3.0),
    ];
    assert_eq!(s.len(), expect.len());
    for (s, (seq, t_us, az)) in s.iter().zip(expect) {
        assert_eq!((s.seq, s.daq_time_us, s.az_mps2), (seq, Some(t_us), az));
        assert_eq!((s.ax_mps2, s.ay_mps2), (None, None));
    }
    // Nominal 1 ms estimated from the file; 3 ms → 6 ms misses 2 samples, reported before seq 4.
    assert_eq!(gaps(&events), vec![(3, 2)]);
    let gap_pos = events
        .iter()
        .position(|e| matches!(e, SourceEvent::Diagnostic(_)))
        .expect("gap");
    assert!(matches!(
        events[gap_pos + 1],
        SourceEvent::Sample(Sample { seq: 4, .. })
    ));
}

#[test]
fn three_axis_header() {
    let s: Vec<Sample> = samples(
        &CsvReader::open(fixture("three_axis.csv"), Some(1000.0))
            .expect("opens")
            .collect::<Result<Vec<_>, _>>()
            .expect("valid"),
    );
    assert_eq!(s.len(), 3);
    assert_eq!(
        (s[2].ax_mps2, s[2].ay_mps2, s[2].az_mps2),
        (Some(-0.5), Some(0.6), 9.6)
    );
    assert_eq!(s[1].daq_time_us, Some(1000));
}

#[test]
fn single_column_needs_and_uses_rate() {
    let err = CsvReader::open(fixture("single_column.csv"), None).expect_err("needs a rate");
    assert!(matches!(err, CsvError::MissingSampleRate { .. }));
    assert!(err.to_string().contains("single_column.csv"));
    let s = samples(
        &CsvReader::open(fixture("single_column.csv"), Some(500.0))
            .expect("opens")
            .collect::<Result<Vec<_>, _>>()
            .expect("valid"),
    );
    let t: Vec<Option<u64>> = s.iter().map(|s| s.daq_time_us).collect();
    assert_eq!(t, vec![Some(0), Some(2000), Some(4000), Some(6000)]);
    assert_eq!(s[3].az_mps2, 9.84);
    assert!(matches!(
        CsvReader::open(fixture("single_column.csv"), Some(20_000.0)),
        Err(CsvError::BadSampleRate { .. })
    ));
}

#[test]
fn no_header_two_columns_with_given_rate() {
    let events: Vec<SourceEvent> = CsvReader::open(fixture("no_header.csv"), Some(500.0))
        .expect("opens")
        .collect::<Result<_, _>>()
        .expect("valid");
    let s = samples(&events);
    assert_eq!(s.len(), 3, "the first row is data, not a header");
    assert_eq!((s[0].daq_time_us, s[0].az_mps2), (Some(0), 1.5));
    assert_eq!(gaps(&events), vec![], "2 ms spacing at 500 Hz is nominal");
    // At 1 kHz the same file misses one sample per interval.
    let events: Vec<SourceEvent> = CsvReader::open(fixture("no_header.csv"), Some(1000.0))
        .expect("opens")
        .collect::<Result<_, _>>()
        .expect("valid");
    assert_eq!(gaps(&events), vec![(0, 1), (1, 1)]);
}

#[test]
fn bad_rows_are_errors_naming_line_and_column_and_reading_continues() {
    let mut ok = Vec::new();
    let mut errs = Vec::new();
    for r in CsvReader::open(fixture("bad_rows.csv"), Some(1000.0)).expect("opens") {
        match r {
            Ok(e) => ok.push(e),
            Err(e) => errs.push(e),
        }
    }
    let s = samples(&ok);
    let got: Vec<(u64, Option<u64>, f64)> = s
        .iter()
        .map(|s| (s.seq, s.daq_time_us, s.az_mps2))
        .collect();
    assert_eq!(
        got,
        vec![
            (0, Some(0), 1.0),
            (2, Some(2000), 3.0),
            (6, Some(5000), 7.0)
        ]
    );
    assert_eq!(gaps(&ok), vec![(0, 1), (2, 2)]);
    let described: Vec<(u64, Option<usize>)> = errs
        .iter()
        .map(|e| match e {
            CsvError::Field { line, column, .. } => (*line, Some(*column)),
            CsvError::FieldCount { line, .. } => (*line, None),
            other => panic!("unexpected {other}"),
        })
        .collect();
    assert_eq!(
        described,
        vec![(4, Some(2)), (6, None), (7, Some(2)), (8, Some(1))]
    );
    let msg = errs[0].to_string();
    assert!(
        msg.contains("bad_rows.csv")
            && msg.contains("line 4")
            && msg.contains("column 2")
            && msg.contains("abc"),
        "{msg}"
    );
    assert!(errs[3].to_string().contains("time does not increase"));
}

#[test]
fn header_errors_and_missing_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("weird.csv");
    std::fs::write(&p, "time_s,speed_kmh\n0,1\n").expect("write");
    let e = CsvReader::open(&p, None).expect_err("unknown column");
    let msg = e.to_string();
    assert!(
        msg.contains("weird.csv")
            && msg.contains("line 1")
            && msg.contains("column 2")
            && msg.contains("speed_kmh"),
        "{msg}"
    );
    let p3 = dir.path().join("three.csv");
    std::fs::write(&p3, "0,1,2\n").expect("write");
    assert!(matches!(
        CsvReader::open(&p3, None),
        Err(CsvError::Header { .. })
    ));
    let missing = dir.path().join("absent.csv");
    let e = CsvReader::open(&missing, None).expect_err("absent");
    assert!(matches!(e, CsvError::Open { .. }) && e.to_string().contains("absent.csv"));
    let empty = dir.path().join("empty.csv");
    std::fs::write(&empty, "").expect("write");
    assert!(matches!(
        CsvReader::open(&empty, None),
        Err(CsvError::Empty { .. })
    ));
}

/// Sparse `lat_deg`/`lon_deg`/`speed_mps` columns (a 1–20 Hz GPS beside 1 kHz samples): a
/// fix and a speed just before their row's sample, at the data time a replay gives it; a row
/// with a latitude and no longitude is a bad row naming line and column; the samples are those
/// of the acceleration columns alone.
#[test]
fn sparse_gps_columns_give_fixes_and_speeds_before_their_rows() {
    use springride::event::DEFAULT_START_NS;
    let mut ok = Vec::new();
    let mut errs = Vec::new();
    for r in CsvReader::open(fixture("gps_sparse.csv"), Some(1000.0)).expect("opens") {
        match r {
            Ok(e) => ok.push(e),
            Err(e) => errs.push(e.to_string()),
        }
    }
    let kinds: Vec<String> = ok
        .iter()
        .filter(|e| !matches!(e, SourceEvent::Diagnostic(_)))
        .map(|e| match e {
            SourceEvent::Sample(s) => format!("s{}", s.seq),
            SourceEvent::Fix(f) => format!(
                "fix {:?},{:?}@{} {}",
                f.lat_deg,
                f.lon_deg,
                f.host_time_ns - DEFAULT_START_NS,
                f.quality.name()
            ),
            SourceEvent::Speed(v) => {
                format!(
                    "speed {:?}@{}",
                    v.speed_mps,
                    v.host_time_ns - DEFAULT_START_NS
                )
            }
            other => format!("{other:?}"),
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "fix 52.25,10.52066103@0 gps",
            "speed 8.333333333333334@0",
            "s0",
            "s1",
            "s2",
            "fix 52.250000123,10.520661@3000000 gps",
            "speed 8.5@3000000",
            "s3",
            "s5",
        ]
    );
    assert_eq!(errs.len(), 1, "{errs:?}");
    assert!(errs[0].contains("line 6, column 4 (`lon_deg`)"), "{errs:?}");
}
