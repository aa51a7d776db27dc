//! Recorder benchmarks: write speed (samples/s), bytes per sample on disk, read speed.

mod common;

use std::collections::BTreeMap;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::event::SourceEvent;
use springride::recording::{read_events, write_samples, RecordedEvent, Recorder, RecorderConfig};
use springride::Sample;

const N: u64 = 100_000;

fn samples() -> Vec<Sample> {
    (0..N).map(common::road_like_sample).collect()
}

fn bench(c: &mut Criterion) {
    let data = samples();
    let dir = tempfile::tempdir().unwrap();
    let meta = BTreeMap::from([("vehicle".to_string(), "bench".to_string())]);

    // Bytes per sample on disk (printed once).
    let path = dir.path().join("size.mcap");
    write_samples(&path, &meta, data.iter().copied()).unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    println!(
        "record: {N} samples -> {len} bytes = {:.2} bytes/sample on disk (default lz4 chunks)",
        len as f64 / N as f64
    );

    let mut g = c.benchmark_group("record");
    g.throughput(Throughput::Elements(N));
    g.sample_size(10);
    g.bench_function("write_samples_100k", |b| {
        b.iter(|| {
            let p = dir.path().join("w.mcap");
            black_box(write_samples(&p, &meta, data.iter().copied()).unwrap())
        })
    });
    g.bench_function("recorder_write_event_100k", |b| {
        b.iter(|| {
            let d = tempfile::tempdir_in(dir.path()).unwrap();
            let cfg = RecorderConfig {
                output_dir: d.path().to_path_buf(),
                vehicle: "bench".into(),
                min_free_bytes: 0,
                ..RecorderConfig::default()
            };
            let mut rec = Recorder::create(&cfg, &meta).unwrap();
            for s in &data {
                rec.write_event(&SourceEvent::Sample(*s)).unwrap();
            }
            black_box(rec.finish().unwrap())
        })
    });
    g.bench_function("read_events_100k", |b| {
        b.iter(|| {
            let mut n = 0u64;
            let mut acc = 0.0;
            for ev in read_events(&path).unwrap() {
                if let Ok(RecordedEvent::Source(SourceEvent::Sample(s))) = ev {
                    n += 1;
                    acc += s.az_mps2;
                }
            }
            assert_eq!(n, N);
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
