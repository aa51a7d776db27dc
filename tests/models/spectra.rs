//! Load spectra against independent references: the from–to matrix against the `rainflow`
//! package's cycles (PyPI, ASTM E1049-85), binned here the same way; the fixed bins' error.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use springride::fatigue::{FatigueParams, SpringFatigue};
use springride::rainflow::ResidueMode;
use springride::spectra::{SpectraParams, SpectrumBins};

/// A reproducible random force signal, N: a noisy walk around a preload.
fn signal(n: usize) -> Vec<f64> {
    let mut s = 11u64;
    let mut x = 3400.0;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            x = 3400.0 + 0.9 * (x - 3400.0) + (u - 0.5) * 900.0;
            x
        })
        .collect()
}

#[test]
fn the_from_to_matrix_is_the_rainflow_package_s_cycles_binned() {
    let x = signal(20_000);
    let w = 50.0;
    let p = SpectraParams {
        bins: SpectrumBins::open(w),
        reset_band_n: 0.0,
        del_slope: 12.5,
        del_cycles: 1e6,
    };
    // No hysteresis gate: the package counts every reversal.
    let fp = FatigueParams {
        hysteresis_n: 0.0,
        ..FatigueParams::default()
    };
    let mut f = SpringFatigue::new(&fp).unwrap().with_spectra(&p);
    x.iter().for_each(|&v| f.push(v));
    let got = f.finish(ResidueMode::Half);
    let sp = got.spectra.unwrap();
    let ours: BTreeMap<(i64, i64), f64> = sp.from_to.iter().map(|(k, c)| (k, c.count)).collect();

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("signal.json");
    std::fs::write(&path, serde_json::to_string(&x).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/rainflow_crosscheck.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "rainflow reference failed (run `bash .ci/test setup`: the venv target/pyenv/tests first on PATH):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["rainflow"], "3.2.0");
    // Bin k = [k·w, (k+1)·w): the key is k + OPEN_LIMIT.
    let key = |v: f64| (v / w).floor() as i64 + SpectrumBins::OPEN_LIMIT;
    let mut theirs: BTreeMap<(i64, i64), f64> = BTreeMap::new();
    let mut total = 0.0;
    for c in r["cycles"].as_array().unwrap() {
        let (from, to, n) = (
            c[0].as_f64().unwrap(),
            c[1].as_f64().unwrap(),
            c[2].as_f64().unwrap(),
        );
        *theirs.entry((key(from), key(to))).or_default() += n;
        total += n;
    }
    assert!(total > 1000.0, "{total} cycles");
    assert_eq!(ours, theirs);
    assert_eq!(got.cycles, total);
}
