//! Decoder throughput: binary frames and ASCII lines, bytes/s (criterion reports MB/s) and
//! frames/s (run with elements throughput), on a 1 MB-ish stream fed in 4 KiB reads as the
//! serial source does.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use springride::codec::serial::{
    encode_ascii_sample, encode_sample_into, AxisValues, FrameDecoder, LineDecoder,
    DEFAULT_INT16_SCALE_MPS2_PER_LSB,
};

const N_FRAMES: u64 = 40_000;

fn binary_stream(f32_axes: bool, garbage: bool) -> Vec<u8> {
    let mut v = Vec::new();
    for i in 0..N_FRAMES {
        let axes = if f32_axes {
            AxisValues::F32 {
                ax: Some(0.1),
                ay: Some(-0.2),
                az: i as f32 * 1e-3,
            }
        } else {
            AxisValues::I16 {
                ax: Some(12),
                ay: Some(-7),
                az: i as i16,
            }
        };
        encode_sample_into(&mut v, i as u32, i * 1000, axes);
        if garbage && i % 100 == 0 {
            v.extend_from_slice(&[0xA5, 0x00, 0x13, 0x37, 0xA5, 0x5A, 0xEE]);
        }
    }
    v
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("protocol");
    for (name, bytes) in [
        ("binary_i16_3axis", binary_stream(false, false)),
        ("binary_f32_3axis", binary_stream(true, false)),
        ("binary_i16_3axis_1pct_garbage", binary_stream(false, true)),
    ] {
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(format!("{name}_bytes"), |b| {
            b.iter(|| {
                let mut d = FrameDecoder::new(DEFAULT_INT16_SCALE_MPS2_PER_LSB);
                let mut acc = 0.0f64;
                for chunk in bytes.chunks(4096) {
                    d.push_bytes(black_box(chunk), &mut |x| {
                        if let springride::codec::serial::Decoded::Sample(s) = x {
                            acc += s.az_mps2;
                        }
                    });
                }
                black_box((acc, d.stats()))
            })
        });
        g.throughput(Throughput::Elements(N_FRAMES));
        g.bench_function(format!("{name}_frames"), |b| {
            b.iter(|| {
                let mut d = FrameDecoder::new(DEFAULT_INT16_SCALE_MPS2_PER_LSB);
                let mut n = 0u64;
                for chunk in bytes.chunks(4096) {
                    d.push_bytes(black_box(chunk), &mut |_| n += 1);
                }
                black_box(n)
            })
        });
    }
    let mut text = String::new();
    for i in 0..N_FRAMES {
        text.push_str(&encode_ascii_sample(
            i * 1000,
            Some(0.125),
            Some(-0.25),
            9.80665 + i as f64 * 1e-4,
        ));
    }
    let text = text.into_bytes();
    g.throughput(Throughput::Bytes(text.len() as u64));
    g.bench_function("ascii_3axis_bytes", |b| {
        b.iter(|| {
            let mut d = LineDecoder::new();
            let mut n = 0u64;
            for chunk in text.chunks(4096) {
                d.push_bytes(black_box(chunk), &mut |_| n += 1);
            }
            black_box(n)
        })
    });
    g.throughput(Throughput::Elements(N_FRAMES));
    g.bench_function("ascii_3axis_frames", |b| {
        b.iter(|| {
            let mut d = LineDecoder::new();
            let mut n = 0u64;
            for chunk in text.chunks(4096) {
                d.push_bytes(black_box(chunk), &mut |_| n += 1);
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench
}
criterion_main!(benches);
