//! CSV decoder throughput (issue 17: ≥ 300 MB/s on one core): `codec::csv::CsvDecoder` alone,
//! no file I/O, on a one-hour 1 kHz file of the shape `springride synth … x.csv` writes
//! (`time_s,accel_mps2`, shortest round-trip decimals, the residential road, seed 1; about
//! 110 MB, like /work/bench/hour.csv) held in memory and pushed into the decoder's 1 MiB
//! buffer as the reader's `read` calls fill it. Criterion reports bytes/s.

use std::fmt::Write;
use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::codec::csv::{CsvDecoder, CsvItem, CsvStep};
use springride::road::{RoadParams, RoadPreset, SyntheticRoad};

/// One hour at 1 kHz, as `synth` writes it (`{:?}` = shortest string that parses back).
fn hour_csv() -> Vec<u8> {
    const RATE_HZ: f64 = 1000.0;
    let mut road = SyntheticRoad::new(&RoadParams::preset(RoadPreset::Residential), RATE_HZ, 1)
        .expect("road");
    let mut s = String::with_capacity(120 << 20);
    s.push_str("time_s,accel_mps2\n");
    for i in 0..3_600_000u64 {
        let t = i as f64 / RATE_HZ;
        let a = road.next_accel_mps2();
        writeln!(s, "{t:?},{a:?}").unwrap();
    }
    s.into_bytes()
}

/// Decodes `input`; returns (samples, bad rows, gaps).
fn decode(input: &[u8]) -> (u64, u64, u64) {
    let mut d = CsvDecoder::new(None).expect("decoder");
    let (mut fed, mut samples, mut bad, mut gaps) = (0, 0u64, 0u64, 0u64);
    loop {
        match d.poll().expect("header") {
            CsvStep::Item(CsvItem::Sample(s)) => {
                black_box(&s);
                samples += 1;
            }
            CsvStep::Item(CsvItem::BadRow(_)) => bad += 1,
            CsvStep::Item(CsvItem::Gap { .. }) => gaps += 1,
            CsvStep::NeedData if fed == input.len() => d.finish(),
            CsvStep::NeedData => fed += d.push(&input[fed..]),
            CsvStep::End => break,
        }
    }
    (samples, bad, gaps)
}

fn bench(c: &mut Criterion) {
    let input = hour_csv();
    assert_eq!(decode(&input), (3_600_000, 0, 0));
    let mut g = c.benchmark_group("csv_parse");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(8))
        .throughput(Throughput::Bytes(input.len() as u64));
    g.bench_function("hour_1khz_decoder", |b| {
        b.iter(|| decode(black_box(&input)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
