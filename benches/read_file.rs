//! Pure read of a one-hour 1 kHz recording (3.6 M samples): all events, summing az; and
//! `inspect` of the same file (`inspect_file`: counts, rate, gaps, damage), side by side.
//!
//! Generates the file in a temp dir (sines + noise), or reads `SPRINGRIDE_READ_FILE` if set
//! (e.g. a `springride synth --road rural --seconds 3600` file). Prints the best of 5 runs.

mod common;

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use springride::event::SourceEvent;
use springride::recording::live_file::{lz4_frame, Lz4Checksums};
use springride::recording::{
    inspect_file, read_events, write_samples_with, ChunkCompression, RecordedEvent,
};
use springride::Sample;

const N: u64 = 3_600_000;

fn sample(i: u64) -> Sample {
    common::road_like_sample(i)
}

/// CPU time of this thread, s (less disturbed than wall time on a shared machine).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: plain clock_gettime into a local timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn read_all(path: &Path) -> (u64, f64) {
    let mut n = 0u64;
    let mut acc = 0.0;
    for ev in read_events(path).unwrap() {
        if let RecordedEvent::Source(SourceEvent::Sample(s)) = ev.unwrap() {
            n += 1;
            acc += s.az_mps2;
        }
    }
    (n, acc)
}

/// The uncompressed record bytes of every chunk of an MCAP file.
fn raw_chunks(bytes: &[u8]) -> Vec<Vec<u8>> {
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap());
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let (op, len) = (bytes[pos], u64_at(pos + 1) as usize);
        let b = pos + 9;
        if op == 0x06 {
            let usize_ = u64_at(b + 16) as usize;
            let cl = u32::from_le_bytes(bytes[b + 28..b + 32].try_into().unwrap()) as usize;
            let comp = &bytes[b + 32..b + 32 + cl];
            let cs = u64_at(b + 32 + cl) as usize;
            let data = &bytes[b + 40 + cl..b + 40 + cl + cs];
            out.push(match comp {
                b"zstd" => zstd::bulk::decompress(data, usize_).unwrap(),
                b"lz4" => {
                    let mut v = vec![0u8; usize_];
                    assert_eq!(lz4_frame_decompress(data, &mut v), usize_);
                    v
                }
                b"" => data.to_vec(),
                _ => panic!("compression {comp:?}"),
            });
        }
        if op == 0x02 {
            break;
        }
        pos = b + len;
    }
    out
}

/// One LZ4 frame decoded straight into `dst`; returns the bytes written.
fn lz4_frame_decompress(src: &[u8], dst: &mut [u8]) -> usize {
    use lz4::liblz4::*;
    let mut ctx = LZ4FDecompressionContext(std::ptr::null_mut());
    // SAFETY: liblz4 frame API on valid slices; the context is freed below.
    unsafe {
        assert_eq!(
            LZ4F_isError(LZ4F_createDecompressionContext(&mut ctx, LZ4F_VERSION)),
            0
        );
        let (mut dn, mut sn) = (dst.len(), src.len());
        let r = LZ4F_decompress(
            ctx,
            dst.as_mut_ptr(),
            &mut dn,
            src.as_ptr(),
            &mut sn,
            std::ptr::null(),
        );
        assert_eq!(LZ4F_isError(r), 0);
        LZ4F_freeDecompressionContext(ctx);
        dn
    }
}

/// `SPRINGRIDE_CODECS=1`: recompress the file's chunks with other codecs/levels and time
/// decompression (bytes per sample of the chunk data only; the message index adds 16 B/sample).
fn codecs(path: &Path, n: u64) {
    let chunks = raw_chunks(&std::fs::read(path).unwrap());
    let raw: usize = chunks.iter().map(Vec::len).sum();
    println!(
        "codecs: {} chunks, {raw} bytes uncompressed = {:.2} B/sample",
        chunks.len(),
        raw as f64 / n as f64
    );
    let time = |f: &mut dyn FnMut()| {
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64());
        }
        best
    };
    for level in [1, 3, 6, 9, 15, 19] {
        let comp: Vec<Vec<u8>> = chunks
            .iter()
            .map(|c| zstd::bulk::compress(c, level).unwrap())
            .collect();
        let size: usize = comp.iter().map(Vec::len).sum();
        let mut out = Vec::with_capacity(chunks.iter().map(Vec::len).max().unwrap());
        let mut d = zstd::bulk::Decompressor::new().unwrap();
        let dt = time(&mut || {
            for c in &comp {
                out.clear();
                d.decompress_to_buffer(c, &mut out).unwrap();
            }
        });
        println!(
            "codecs: zstd {level:2}: {:.2} B/sample, decompress {:.1} ms/hour ({:.1} ns/sample)",
            size as f64 / n as f64,
            dt * 1e3 * 3.6e6 / n as f64,
            dt * 1e9 / n as f64
        );
    }
    for (level, checksum) in [(0, true), (0, false), (9, false)] {
        let comp: Vec<Vec<u8>> = chunks
            .iter()
            .map(|c| {
                let checksums = Lz4Checksums {
                    block: false,
                    content: checksum,
                };
                lz4_frame(c, level, checksums, Vec::new()).unwrap()
            })
            .collect();
        let size: usize = comp.iter().map(Vec::len).sum();
        let mut out = vec![0u8; chunks.iter().map(Vec::len).max().unwrap()];
        let dt = time(&mut || {
            for (c, raw) in comp.iter().zip(&chunks) {
                black_box(lz4_frame_decompress(c, &mut out[..raw.len()]));
            }
        });
        for (c, raw) in comp.iter().zip(&chunks) {
            assert_eq!(lz4_frame_decompress(c, &mut out[..raw.len()]), raw.len());
            assert_eq!(&out[..raw.len()], &raw[..]);
        }
        println!("codecs: lz4 {level} (content checksum {checksum}): {:.2} B/sample, decompress {:.1} ms/hour ({:.1} ns/sample)", size as f64 / n as f64, dt * 1e3 * 3.6e6 / n as f64, dt * 1e9 / n as f64);
    }
    let dt = time(&mut || {
        for c in &chunks {
            black_box(crc32fast::hash(c));
        }
    });
    println!(
        "codecs: crc32 of the chunk data: {:.1} ms/hour",
        dt * 1e3 * 3.6e6 / n as f64
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that does not match this bench skips it.
    let filter = std::env::args().skip(1).find(|a| !a.starts_with("--"));
    if filter.is_some_and(|f| !"read_file".contains(&f) && !f.contains("read_file")) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let paths: Vec<std::path::PathBuf> = match std::env::var_os("SPRINGRIDE_READ_FILE") {
        Some(p) => vec![p.into()],
        None => [ChunkCompression::Lz4, ChunkCompression::Zstd]
            .into_iter()
            .map(|c| {
                let p = dir.path().join(format!("hour-{c:?}.mcap"));
                let meta = BTreeMap::from([("vehicle".to_string(), "bench".to_string())]);
                write_samples_with(&p, &meta, (0..N).map(sample), c).unwrap();
                p
            })
            .collect(),
    };
    if std::env::var_os("SPRINGRIDE_CODECS").is_some() {
        codecs(&paths[0], read_all(&paths[0]).0);
    }
    // Interleaved runs, so a busy machine disturbs every file alike.
    let mut best = vec![(f64::INFINITY, f64::INFINITY, 0u64); paths.len()];
    let mut inspect_best = vec![(f64::INFINITY, f64::INFINITY, 0u64); paths.len()];
    for _ in 0..5 {
        for ((path, b), ib) in paths
            .iter()
            .zip(best.iter_mut())
            .zip(inspect_best.iter_mut())
        {
            let (t, c) = (Instant::now(), thread_cpu_s());
            let (k, acc) = read_all(path);
            b.1 = b.1.min(thread_cpu_s() - c);
            b.0 = b.0.min(t.elapsed().as_secs_f64());
            b.2 = k;
            black_box(acc);
            let (t, c) = (Instant::now(), thread_cpu_s());
            let r = inspect_file(path).unwrap();
            ib.1 = ib.1.min(thread_cpu_s() - c);
            ib.0 = ib.0.min(t.elapsed().as_secs_f64());
            ib.2 = r.sample_count;
        }
    }
    for (path, &(wall, cpu, n)) in paths.iter().zip(&inspect_best) {
        println!(
            "read_file: inspect {}: {n} samples, best of 5: {wall:.3} s wall, {cpu:.3} s CPU ({:.1} ns/sample)",
            path.file_name().unwrap().to_string_lossy(),
            cpu * 1e9 / n.max(1) as f64,
        );
    }
    for (path, &(wall, cpu, n)) in paths.iter().zip(&best) {
        let len = std::fs::metadata(path).unwrap().len();
        let n_f = n.max(1) as f64;
        println!(
            "read_file: {} ({len} bytes, {:.2} B/sample): {n} samples, best of 5: {wall:.3} s wall = {:.2} M samples/s ({:.1} ns/sample); {cpu:.3} s CPU = {:.2} M samples/s ({:.1} ns/sample)",
            path.file_name().unwrap().to_string_lossy(),
            len as f64 / n_f,
            n_f / wall / 1e6,
            wall * 1e9 / n_f,
            n_f / cpu / 1e6,
            cpu * 1e9 / n_f,
        );
    }
}
