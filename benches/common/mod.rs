//! Shared bench input: a 1 kHz road-like accelerometer sample stream (two sines plus a
//! deterministic "noise" term), sample `i`.

use springride::Sample;

pub fn road_like_sample(i: u64) -> Sample {
    let t = i as f64 * 1e-3;
    let noise = ((i.wrapping_mul(2_654_435_761) % 1000) as f64 - 500.0) * 1e-3;
    Sample {
        seq: i,
        daq_time_us: Some(i * 1000),
        host_time_ns: 1_797_120_000_000_000_000 + i as i64 * 1_000_000 + (i % 7) as i64,
        mono_time_ns: 1_000_000_000 + i * 1_000_000,
        az_mps2: 9.81
            + 3.0 * (2.0 * std::f64::consts::PI * 1.3 * t).sin()
            + 0.8 * (2.0 * std::f64::consts::PI * 11.0 * t).sin()
            + noise,
        ax_mps2: None,
        ay_mps2: None,
    }
}
