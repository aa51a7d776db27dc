//! One timing of the CSV reader alone (no evaluation): MB/s and lines/s on one core.
//!
//! `cargo run --release --example csv_parse_rate -- FILE.csv` (e.g. the one-hour file of
//! `springride synth --road rural --seconds 3600 --seed 9 /tmp/hour.csv`).

use springride::event::SourceEvent;
use springride::sources::csv::CsvReader;

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: csv_parse_rate FILE.csv");
        std::process::exit(2);
    };
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let started = std::time::Instant::now();
    let cpu0 = cpu_s();
    let (mut samples, mut bad, mut sum) = (0u64, 0u64, 0.0f64);
    for ev in CsvReader::open(&path, None).expect("opens") {
        match ev {
            Ok(SourceEvent::Sample(s)) => {
                samples += 1;
                sum += s.az_mps2;
            }
            Ok(_) => {}
            Err(_) => bad += 1,
        }
    }
    let wall = started.elapsed().as_secs_f64();
    // CPU time of this (single-threaded) process: the rate of one core even on a busy machine.
    let secs = cpu_s() - cpu0;
    println!(
        "{path}: {bytes} bytes, {samples} samples, {bad} bad rows in {secs:.3} s CPU \
         ({wall:.3} s wall): {:.0} MB/s, {:.2} M lines/s per core (checksum {sum:.3})",
        bytes as f64 / secs / 1e6,
        samples as f64 / secs / 1e6
    );
}

fn cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}
