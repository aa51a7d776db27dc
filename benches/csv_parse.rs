//! CSV decoder throughput (issue 17: ≥ 300 MB/s on one core): `codec::csv::CsvDecoder` alone,
//! no file I/O, on a one-hour 1 kHz file of the shape `springride synth … x.csv` writes
//! (`time_s,accel_mps2`, shortest round-trip decimals, the residential road, seed 1; about
//! 110 MB, like /work/bench/hour.csv) held in memory and pushed into the decoder's 1 MiB
//! buffer as the reader's `read` calls fill it. Criterion reports bytes/s, twice: per wall
//! time (`csv_parse`) and per CPU time of the benchmark thread (`csv_parse_cpu`,
//! `CLOCK_THREAD_CPUTIME_ID`), which other processes on a loaded machine do not inflate.

use std::fmt::Write;
use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
use springride::codec::csv::{CsvDecoder, CsvItem, CsvStep};
use springride::road::{RoadParams, RoadPreset, SyntheticRoad};

/// One hour at 1 kHz, as `synth` writes it (`{:?}` = shortest string that parses back).
fn hour_csv() -> Vec<u8> {
    const RATE_HZ: f64 = 1000.0;
    let mut road =
        SyntheticRoad::new(&RoadParams::preset(RoadPreset::Residential), RATE_HZ, 1).expect("road");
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
            CsvStep::Item(CsvItem::Fix { .. } | CsvItem::Speed { .. }) => {}
            CsvStep::NeedData if fed == input.len() => d.finish(),
            CsvStep::NeedData => fed += d.push(&input[fed..]),
            CsvStep::End => break,
        }
    }
    (samples, bad, gaps)
}

/// CPU time of the calling thread, in ns (reported with criterion's wall-time formatter).
struct ThreadCpuTime;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

static WALL: WallTime = WallTime;

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = Duration;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, start: u64) -> Duration {
        Duration::from_nanos(thread_cpu_ns() - start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn run<M: Measurement>(mut g: BenchmarkGroup<'_, M>, input: &[u8]) {
    g.sample_size(10)
        .measurement_time(Duration::from_secs(8))
        .throughput(Throughput::Bytes(input.len() as u64));
    g.bench_function("hour_1khz_decoder", |b| b.iter(|| decode(black_box(input))));
    g.finish();
}

fn bench(c: &mut Criterion) {
    let input = hour_csv();
    assert_eq!(decode(&input), (3_600_000, 0, 0));
    run(c.benchmark_group("csv_parse"), &input);
}

fn bench_cpu(c: &mut Criterion<ThreadCpuTime>) {
    let input = hour_csv();
    run(c.benchmark_group("csv_parse_cpu"), &input);
}

criterion_group!(benches, bench);
criterion_group! {
    name = benches_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = bench_cpu
}
criterion_main!(benches, benches_cpu);
