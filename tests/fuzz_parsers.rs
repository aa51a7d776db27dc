//! Structured fuzzing of every parser that takes outside bytes: the serial binary and ASCII
//! decoders, CSV, candump, DBC, NMEA, gpsd's JSON, the control socket's requests, the config, the MCAP reader (and `inspect`),
//! GeoJSON routes. Inputs are valid
//! seeds (fixtures, encoder output) put through random mutations — byte flips, insertions,
//! deletions, truncations, duplicated ranges, splices of two seeds — plus raw random bytes.
//! Every input must give a result or an error: no panic, bounded buffers, every byte counted.
//!
//! Runs under `cargo test` with a small budget (a few seconds); `.ci/test` sets
//! `SPRINGRIDE_FUZZ_SCALE=10` for a bounded longer run (about a minute), and a long campaign is
//! `SPRINGRIDE_FUZZ_SCALE=1000 cargo test --release --test fuzz_parsers` (see fuzz/README.md). Failing inputs found by proptest are kept in
//! `tests/fuzz_parsers.proptest-regressions`; inputs worth keeping as files go into
//! `fuzz/corpus/<target>/`, which [`corpus_regressions`] replays on every run.
//!
//! Why not cargo-fuzz / cargo-afl: both need a nightly compiler (sanitizer coverage) or a
//! separately installed tool; CI builds with the stable toolchain only, so the fuzzer here is
//! structured (proptest) rather than coverage-guided.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use springride::codec::serial::{
    encode_ascii_marker, encode_ascii_sample, encode_marker, encode_sample, AxisValues,
    FrameDecoder, LineDecoder,
};
use springride::event::SourceEvent;
use springride::recording::reader::{ReadItem, SAMPLE_RUN};
use springride::recording::RecordedEvent;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Cases per target: its default times `SPRINGRIDE_FUZZ_SCALE` (default 1).
fn cases(default: u32) -> u32 {
    let scale: u32 = std::env::var("SPRINGRIDE_FUZZ_SCALE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    default.saturating_mul(scale.max(1))
}

/// One mutation of a byte string.
#[derive(Debug, Clone)]
enum Op {
    Flip(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
    Duplicate(usize, usize),
    SetByte(usize, u8),
}

fn op() -> impl Strategy<Value = Op> {
    let pos = any::<usize>();
    prop_oneof![
        (pos, 1u8..=255).prop_map(|(p, b)| Op::Flip(p, b)),
        (pos, proptest::collection::vec(any::<u8>(), 1..16)).prop_map(|(p, v)| Op::Insert(p, v)),
        (pos, 1usize..64).prop_map(|(p, n)| Op::Delete(p, n)),
        pos.prop_map(Op::Truncate),
        (pos, 1usize..256).prop_map(|(p, n)| Op::Duplicate(p, n)),
        (
            pos,
            prop_oneof![
                Just(0u8),
                Just(0xff),
                Just(b'\n'),
                Just(b','),
                Just(b'#'),
                Just(b'"'),
                Just(b'='),
                Just(b'['),
                Just(0x80)
            ]
        )
            .prop_map(|(p, b)| Op::SetByte(p, b)),
    ]
}

fn mutate(seed: &[u8], ops: &[Op]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for op in ops {
        let n = v.len();
        let at = |p: usize| if n == 0 { 0 } else { p % (n + 1) };
        match op {
            Op::Flip(p, b) if n > 0 => v[p % n] ^= b,
            Op::SetByte(p, b) if n > 0 => v[p % n] = *b,
            Op::Insert(p, bytes) => {
                let i = at(*p);
                v.splice(i..i, bytes.iter().copied());
            }
            Op::Delete(p, len) if n > 0 => {
                let i = p % n;
                v.drain(i..(i + len).min(n));
            }
            Op::Truncate(p) => v.truncate(at(*p)),
            Op::Duplicate(p, len) if n > 0 => {
                let i = p % n;
                let chunk: Vec<u8> = v[i..(i + len).min(n)].to_vec();
                v.splice(i..i, chunk);
            }
            _ => {}
        }
    }
    v
}

/// An input: one of the seeds mutated, two seeds spliced, or raw bytes.
fn input(seeds: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let n = seeds.len();
    let s1 = seeds.clone();
    let s2 = seeds;
    prop_oneof![
        6 => (0..n, proptest::collection::vec(op(), 0..8))
            .prop_map(move |(i, ops)| mutate(&s1[i], &ops)),
        2 => (0..n, 0..n, any::<usize>(), any::<usize>()).prop_map(move |(a, b, p, q)| {
            let (a, b) = (&s2[a], &s2[b]);
            let mut v = a[..p % (a.len() + 1)].to_vec();
            v.extend_from_slice(&b[q % (b.len() + 1)..]);
            v
        }),
        1 => proptest::collection::vec(any::<u8>(), 0..512),
    ]
}

fn read(p: &str) -> Vec<u8> {
    std::fs::read(root().join(p)).unwrap()
}

// ---- targets (also used by the corpus replay) -------------------------------------------------

fn serial_binary(bytes: &[u8]) {
    let mut d = FrameDecoder::new(0.01);
    let mut n = 0u64;
    // Fed in uneven pieces, as a serial port delivers them.
    for piece in bytes.chunks(7) {
        d.push_bytes(piece, &mut |_| n += 1);
        assert!(
            d.buffered() <= 4 * springride::codec::serial::MAX_FRAME,
            "buffer grew to {}",
            d.buffered()
        );
    }
    d.finish(&mut |_| n += 1);
    let s = d.stats();
    assert_eq!(s.bytes_in, bytes.len() as u64);
    assert!(s.bytes_skipped <= s.bytes_in);
    assert!(s.samples + s.markers <= n);
}

fn serial_ascii(bytes: &[u8]) {
    let mut d = LineDecoder::new();
    let mut n = 0u64;
    for piece in bytes.chunks(5) {
        d.push_bytes(piece, &mut |_| n += 1);
    }
    d.finish(&mut |_| n += 1);
    let s = d.stats();
    assert_eq!(s.bytes_in, bytes.len() as u64);
    assert!(s.bytes_skipped <= s.bytes_in);
}

fn nmea(bytes: &[u8]) {
    let mut d = springride::codec::nmea::NmeaDecoder::new();
    let mut fed = 0;
    let mut fixes = 0u64;
    loop {
        match d.poll() {
            springride::codec::nmea::NmeaStep::Fix(f) => {
                assert!(f.lat_deg.abs() <= 90.0 && f.lon_deg.abs() <= 180.0, "{f:?}");
                fixes += 1;
            }
            springride::codec::nmea::NmeaStep::NeedData if fed == bytes.len() => d.finish(),
            springride::codec::nmea::NmeaStep::NeedData => {
                fed += d.push(&bytes[fed..(fed + 7).min(bytes.len())]);
            }
            springride::codec::nmea::NmeaStep::End => break,
            _ => {}
        }
    }
    assert_eq!(d.counts().fixes, fixes);
    assert_eq!(
        d.byte_counts().total(),
        bytes.len() as u64,
        "every byte counted"
    );
}

fn gpsd(bytes: &[u8]) {
    let mut d = springride::codec::gpsd::GpsdDecoder::new();
    let mut fed = 0;
    // A cut connection half-way, as a reconnect does.
    let cut = bytes.len() / 2;
    loop {
        match d.poll() {
            springride::codec::gpsd::GpsdStep::NeedData if fed == bytes.len() => d.finish(),
            springride::codec::gpsd::GpsdStep::NeedData => {
                if fed == cut && cut > 0 {
                    d.reset();
                }
                let end = if fed < cut { cut } else { bytes.len() };
                fed += d.push(&bytes[fed..(fed + 5).min(end)]);
            }
            springride::codec::gpsd::GpsdStep::End => break,
            _ => {}
        }
    }
    assert_eq!(
        d.byte_counts().total(),
        bytes.len() as u64,
        "every byte counted"
    );
}

/// The control socket's request parser, fed in 7-byte pieces: every request parses back to the
/// same request, every byte is counted, and an over-long line is the only fatal error.
fn control(bytes: &[u8]) {
    use springride::codec::control::{RequestDecoder, RequestStep};
    let mut d = RequestDecoder::new();
    let mut fed = 0;
    loop {
        match d.poll() {
            RequestStep::NeedData if fed == bytes.len() => d.finish(),
            RequestStep::NeedData => fed += d.push(&bytes[fed..(fed + 7).min(bytes.len())]),
            RequestStep::Request(r) => {
                let line = r.to_line();
                if line.len() > springride::codec::control::MAX_LINE_BYTES {
                    continue;
                }
                let mut again = RequestDecoder::new();
                again.push(line.as_bytes());
                let RequestStep::Request(back) = again.poll() else {
                    panic!("{line:?} does not parse back");
                };
                // Numbers may come back an ulp apart (serde_json's default float parsing).
                assert_eq!((back.id, &back.token), (r.id, &r.token), "{line:?}");
                assert_eq!(back.command.name(), r.command.name(), "{line:?}");
                if !matches!(
                    r.command,
                    springride::codec::control::Command::Snapshot { .. }
                ) {
                    assert_eq!(back.command, r.command, "{line:?}");
                }
            }
            RequestStep::Error(e) => {
                let _ = e.to_string();
            }
            RequestStep::End => break,
        }
    }
    assert_eq!(d.counts().total(), bytes.len() as u64, "every byte counted");
    assert_eq!(d.counts().buffered, 0);
    // The same bytes as a live-view service call's payload (`parse_service_request`): a
    // request of the service's command, or an error; never a panic.
    for cmd in ["mark", "status", "snapshot", "nope"] {
        match springride::codec::control::parse_service_request(cmd, bytes) {
            Ok(r) => assert_eq!(r.command.name(), cmd),
            Err(e) => {
                let _ = e.to_string();
            }
        }
    }
}

fn control_seeds() -> Vec<Vec<u8>> {
    vec![
        b"{\"id\":7,\"cmd\":\"mark\",\"label\":\"pave\"}\n{\"cmd\":\"status\"}\n".to_vec(),
        b"{\"cmd\":\"note\",\"text\":\"pothole \\u00e9\",\"token\":\"abc\"}\r\n{\"cmd\":\"end\"}".to_vec(),
        b"{\"cmd\":\"snapshot\",\"before_s\":2.5,\"after_s\":1e1}\n\n{\"cmd\":\"split\",\"id\":1}\n"
            .to_vec(),
        b"{\"label\":\"pave\",\"token\":\"abc\"}".to_vec(),
        b"{\"before_s\":2.5}".to_vec(),
    ]
}

fn with_file<R>(name: &str, bytes: &[u8], f: impl FnOnce(&Path) -> R) -> R {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    f(&p)
}

fn csv(bytes: &[u8]) {
    for rate in [None, Some(1000.0)] {
        with_file("in.csv", bytes, |p| {
            if let Ok(r) = springride::sources::csv::CsvReader::open(p, rate) {
                let mut items = 0usize;
                for ev in r {
                    if let Err(e) = &ev {
                        // Every row error names its line.
                        assert!(!e.is_row_error() || e.line().is_some());
                    }
                    items += 1;
                    assert!(items <= 2 * bytes.len() + 2, "more events than bytes");
                }
            }
        });
    }
}

fn can_config() -> springride::sources::can::CanConfig {
    let text = std::fs::read_to_string(root().join("config/can.toml")).unwrap();
    let cfg = springride::config::Config::from_toml(&text, Path::new("can.toml")).unwrap();
    cfg.source.can().cloned().unwrap()
}

fn candump(bytes: &[u8]) {
    let cfg = can_config();
    with_file("in.log", bytes, |p| {
        if let Ok(r) = springride::sources::candump::CandumpReader::open(p, &cfg) {
            let mut items = 0usize;
            for _ in r {
                items += 1;
                assert!(items <= 200 * bytes.len() + 2, "more events than bytes");
            }
        }
    });
}

fn dbc(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    let _ = springride::codec::dbc::DbcFile::parse(Path::new("fuzz.dbc"), &text);
}

fn config(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    if let Ok(cfg) = springride::config::Config::from_toml(&text, Path::new("fuzz.toml")) {
        // A config that loads is valid: validating it again cannot fail.
        cfg.validate().expect("a loaded config validates");
    }
}

fn geojson(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    match springride::evaluate::route_file::parse_route(&text, Path::new("fuzz.geojson")) {
        Ok(route) => {
            assert!(!route.sections().is_empty());
            for s in 0..route.sections().len() {
                let _ = route.contains(s, springride::geo::LatLon::new(48.78, 9.18));
            }
            let _ = route.locate(route.frame().origin());
        }
        Err(e) => assert!(e.to_string().starts_with("route file fuzz.geojson: ")),
    }
}

fn mcap(bytes: &[u8]) {
    with_file("in.mcap", bytes, |p| {
        if let Ok(mut r) = springride::recording::read_events(p) {
            let mut n = 0usize;
            for _ in r.by_ref() {
                n += 1;
                assert!(n <= bytes.len() + 1, "more events than bytes");
            }
        }
        // `analyze`'s path (samples in runs) gives exactly the events, and the end, of
        // `for_each_event`.
        let by_event = springride::recording::read_events(p).map(|mut r| {
            let mut evs = Vec::new();
            let end = r.for_each_event(|ev| evs.push(format!("{ev:?}")));
            (evs, end.map_err(|e| e.to_string()))
        });
        let by_run = springride::recording::read_events(p).map(|mut r| {
            let mut evs = Vec::new();
            let end =
                r.for_each_run(|item| match item {
                    ReadItem::Samples(run) => {
                        assert!(
                            !run.is_empty() && run.len() <= SAMPLE_RUN,
                            "run of {}",
                            run.len()
                        );
                        evs.extend(run.iter().map(|s| {
                            format!("{:?}", RecordedEvent::Source(SourceEvent::Sample(*s)))
                        }));
                    }
                    ReadItem::Event(ev) => evs.push(format!("{ev:?}")),
                });
            (evs, end.map_err(|e| e.to_string()))
        });
        if let (Ok(a), Ok(b)) = (by_event, by_run) {
            assert_eq!(a, b, "for_each_run against for_each_event");
        }
        let _ = springride::recording::inspect_file(p);
    });
}

// ---- seeds -------------------------------------------------------------------------------------

fn binary_seeds() -> Vec<Vec<u8>> {
    let mut a = Vec::new();
    for i in 0..6u32 {
        a.extend(encode_sample(
            i,
            u64::from(i) * 1000,
            AxisValues::I16 {
                ax: Some(3),
                ay: None,
                az: -981 + i as i16,
            },
        ));
    }
    a.extend(encode_marker(7000, "rural"));
    let mut b = Vec::new();
    for i in 0..4u32 {
        b.extend(encode_sample(
            i,
            u64::from(i) * 1000,
            AxisValues::F32 {
                ax: Some(0.5),
                ay: Some(-0.5),
                az: 9.81,
            },
        ));
    }
    vec![a, b]
}

fn ascii_seeds() -> Vec<Vec<u8>> {
    let mut a = String::new();
    for i in 0..6u64 {
        a.push_str(&encode_ascii_sample(i * 1000, Some(0.1), Some(0.2), 9.8));
    }
    a.push_str(&encode_ascii_marker(6000, "residential"));
    vec![a.into_bytes(), b"# comment\n\n0,1.0\n".to_vec()]
}

fn csv_seeds() -> Vec<Vec<u8>> {
    [
        "bad_rows.csv",
        "header_gap.csv",
        "no_header.csv",
        "single_column.csv",
        "three_axis.csv",
    ]
    .iter()
    .map(|f| read(&format!("fixtures/csv/{f}")))
    .collect()
}

fn config_seeds() -> Vec<Vec<u8>> {
    ["can", "gps", "replay", "serial", "synthetic"]
        .iter()
        .map(|f| read(&format!("config/{f}.toml")))
        .collect()
}

/// A small MCAP written by the recorder (2 s of the synthetic road).
fn mcap_seeds() -> Vec<Vec<u8>> {
    use assert_cmd::prelude::*;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.mcap");
    std::process::Command::cargo_bin("springride")
        .unwrap()
        .args([
            "synth",
            "--road",
            "rural",
            "--seconds",
            "0.3",
            "--seed",
            "4",
        ])
        .arg(&p)
        .assert()
        .success();
    vec![std::fs::read(p).unwrap()]
}

macro_rules! fuzz_target {
    ($name:ident, $seeds:expr, $target:ident, $default:expr) => {
        #[test]
        fn $name() {
            let seeds = $seeds;
            let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
                cases: cases($default),
                // tests/fuzz_parsers.proptest-regressions (`proptest!` sets `source_file` itself; a
                // runner made by hand persists nothing without it)
                source_file: Some(file!()),
                failure_persistence: Some(Box::new(
                    proptest::test_runner::FileFailurePersistence::WithSource(
                        "proptest-regressions",
                    ),
                )),
                ..ProptestConfig::default()
            });
            for s in &seeds {
                $target(s);
            }
            let result = runner.run(&input(seeds), |bytes| {
                $target(&bytes);
                Ok(())
            });
            if let Err(e) = result {
                panic!("{}: {e}", stringify!($target));
            }
        }
    };
}

fuzz_target!(fuzz_serial_binary, binary_seeds(), serial_binary, 2000);
fuzz_target!(fuzz_serial_ascii, ascii_seeds(), serial_ascii, 2000);
fuzz_target!(fuzz_csv, csv_seeds(), csv, 400);
fuzz_target!(
    fuzz_candump,
    vec![read("fixtures/can/accel_fl.log")],
    candump,
    400
);
fuzz_target!(fuzz_dbc, vec![read("fixtures/can/accel.dbc")], dbc, 400);
fuzz_target!(fuzz_config, config_seeds(), config, 400);
fuzz_target!(fuzz_nmea, vec![read("fixtures/gps/route.nmea")], nmea, 400);
fuzz_target!(
    fuzz_gpsd,
    vec![read("fixtures/gps/gpsd_session.jsonl")],
    gpsd,
    400
);
fuzz_target!(fuzz_mcap, mcap_seeds(), mcap, 150);
fuzz_target!(fuzz_control, control_seeds(), control, 2000);
fuzz_target!(
    fuzz_geojson,
    vec![read("fuzz/corpus/geojson/route.geojson")],
    geojson,
    400
);

/// Every file kept in `fuzz/corpus/<target>/` goes through its target again.
#[test]
fn corpus_regressions() {
    let dir = root().join("fuzz/corpus");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let target_dir = entry.unwrap().path();
        let target = target_dir
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let f: fn(&[u8]) = match target.as_str() {
            "serial_binary" => serial_binary,
            "serial_ascii" => serial_ascii,
            "csv" => csv,
            "candump" => candump,
            "dbc" => dbc,
            "config" => config,
            "gpsd" => gpsd,
            "mcap" => mcap,
            "nmea" => nmea,
            "geojson" => geojson,
            "control" => control,
            other => panic!("fuzz/corpus/{other}: unknown target"),
        };
        for file in std::fs::read_dir(&target_dir).unwrap() {
            let p = file.unwrap().path();
            if p.extension().is_some_and(|e| e == "md") {
                continue;
            }
            f(&std::fs::read(&p).unwrap());
            n += 1;
        }
    }
    assert!(n > 0, "no corpus files under {}", dir.display());
}
