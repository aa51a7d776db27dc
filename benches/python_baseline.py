#!/usr/bin/env python3
"""Python/scipy baseline for `springride analyze` on a CSV (issue 17's 20x CSV goal).

The same evaluation as `springride analyze FILE.csv` with its defaults (60 s segments, springs
14:32:2 N/mm, damper 1556.4 N*s/m, 350 kg, preload m*g, Wahl d = 12 mm / D = 100 mm, SAE 5160,
SWT + Neuber, half-cycle residue), written the way a numpy/scipy user would:

* CSV load: pandas (`pd.read_csv`, C engine) into numpy arrays.
* Quarter car (base-excited 1-DOF, relative displacement z, paper Sec. 2):
  `Z/A = -1/(s^2 + c/m s + k/m)`, sprung-mass acceleration `(c/m s + k/m)/(s^2 + c/m s + k/m)`,
  discretised with `scipy.signal.cont2discrete(..., method="foh")` and run with
  `scipy.signal.lfilter`; spring force `k z + m g`.
* ISO 2631-1 Wk weighting (Annex A: band limiting 0.4-100 Hz, a-v transition, upward step),
  bilinear (`scipy.signal.bilinear_zpk`) as second-order sections with `sosfilt`; a_w (6.1),
  VDV (6.3.2), MTVV (6.3.1, 1 s running r.m.s.); the one-third-octave band method (Eq. 1 of the
  paper: 0.5-80 Hz bands, `butter(..., output="sos")`, weighted by the Wk gain at the centre).
* Fatigue: the `rainflow` package (ASTM E1049-85) on the spring force (cycles below the
  20 N hysteresis gate dropped), a vectorised Neuber +
  SWT solve (Newton on all cycles at once) and the Miner sum; blocks to failure `1 / D`.

It is a timing baseline, not a reference: its numbers are close to springride's (same models,
independent discretisation and solvers) but not bit for bit. Not run in CI. Run:

    python3 -m venv /tmp/pybase && /tmp/pybase/bin/pip install -r benches/python_requirements.txt
    springride synth --road rural --seconds 3600 --seed 9 /tmp/hour.csv
    /tmp/pybase/bin/python benches/python_baseline.py /tmp/hour.csv          # prints its time
    time springride analyze /tmp/hour.csv --format json > /dev/null          # the ratio
"""

import argparse
import sys
import time

import numpy as np
import pandas as pd
import rainflow
from scipy import signal

G = 9.80665
# springride's rainflow hysteresis gate (N), applied here as a minimum cycle range.
HYSTERESIS_N = 20.0
# SAE 5160 (springride's Material::sae5160).
E, SF, B, EF, C, KP, NP = 207_000.0, 2063.0, -0.08, 9.56, -1.05, 1940.0, 0.05


def wahl_mpa_per_n(d=12.0, dm=100.0):
    c = dm / d
    kw = (4 * c - 1) / (4 * c - 4) + 0.615 / c
    return np.sqrt(3.0) * kw * 8.0 * dm / (np.pi * d**3)


def wk_sos(fs):
    """ISO 2631-1 Annex A Wk as an analog zpk product, bilinear to SOS."""
    w = lambda f: 2 * np.pi * f  # noqa: E731
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91
    sections = []
    # high pass, low pass (Butterworth, Q = 1/sqrt 2)
    sections.append(([1, 0, 0], [1, w(f1) * np.sqrt(2), w(f1) ** 2]))
    sections.append(([0, 0, w(f2) ** 2], [1, w(f2) * np.sqrt(2), w(f2) ** 2]))
    # a-v transition
    sections.append(([0, w(f4) ** 2 / w(f3), w(f4) ** 2], [1, w(f4) / q4, w(f4) ** 2]))
    # upward step
    sections.append(
        (
            [1, w(f5) / q5, w(f5) ** 2],
            [1, w(f6) / q6, w(f6) ** 2],
        )
    )
    sos = []
    for b, a in sections:
        bz, az = signal.bilinear(b, a, fs)
        sos.append(np.concatenate([bz, az]) / az[0])
    return np.array(sos)


def wk_gain(f):
    s = 2j * np.pi * f
    w = lambda f: 2 * np.pi * f  # noqa: E731
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91
    h = s**2 / (s**2 + s * w(f1) * np.sqrt(2) + w(f1) ** 2)
    h *= w(f2) ** 2 / (s**2 + s * w(f2) * np.sqrt(2) + w(f2) ** 2)
    h *= (s * w(f4) ** 2 / w(f3) + w(f4) ** 2) / (s**2 + s * w(f4) / q4 + w(f4) ** 2)
    h *= (s**2 + s * w(f5) / q5 + w(f5) ** 2) / (
        s**2 + s * w(f6) / q6 + w(f6) ** 2
    )
    return abs(h)


def band_bank(fs):
    centres = 1000.0 * 10 ** (np.arange(-33, -10) / 10.0)  # 0.5 .. 80 Hz
    bank = []
    for fc in centres:
        lo, hi = fc * 10 ** (-1 / 20), fc * 10 ** (1 / 20)
        bank.append((signal.butter(3, [lo, hi], btype="bandpass", fs=fs, output="sos"), wk_gain(fc)))
    return bank


def quarter_car(k_n_per_m, c_ns_per_m, m_kg, fs):
    num_z = [-1.0]
    num_acc = [c_ns_per_m / m_kg, k_n_per_m / m_kg]
    den = [1.0, c_ns_per_m / m_kg, k_n_per_m / m_kg]
    out = []
    for num in (num_z, num_acc):
        bz, az, _ = signal.cont2discrete((num, den), 1.0 / fs, method="foh")
        out.append((np.ravel(bz), np.ravel(az)))
    return out


def neuber_swt_damage(s_range, s_mean, counts):
    """Vectorised: Neuber max point on the cyclic curve, Masing amplitude, SWT life, Miner."""
    s_max = s_mean + s_range / 2
    # Neuber, max point: sigma*eps = S^2/E with eps = sigma/E + (sigma/K')^(1/n')
    target = s_max * np.abs(s_max) / E
    sig = np.clip(s_max, -KP, KP)
    for _ in range(30):
        a = np.abs(sig)
        eps = sig / E + np.sign(sig) * (a / KP) ** (1 / NP)
        f = sig * eps - target
        df = eps + sig * (1 / E + (a / KP) ** (1 / NP - 1) / (NP * KP))
        sig = sig - f / np.where(df == 0, 1.0, df)
    # Neuber, range (Masing doubling): dsig*deps = dS^2/E, deps/2 = dsig/2E + (dsig/2K')^(1/n')
    t2 = s_range**2 / E
    ds = np.minimum(s_range, 2 * KP)
    for _ in range(30):
        de = ds / E + 2 * (ds / (2 * KP)) ** (1 / NP)
        f = ds * de - t2
        df = de + ds * (1 / E + (ds / (2 * KP)) ** (1 / NP - 1) / (NP * KP))
        ds = ds - f / df
    eps_a = (ds / E + 2 * (ds / (2 * KP)) ** (1 / NP)) / 2
    swt = np.maximum(sig, 0) * eps_a
    # SWT: swt = SF^2/E (2N)^(2b) + SF EF (2N)^(b+c), Newton on x = ln(2N)
    x = np.full_like(swt, 10.0)
    live = swt > 0
    for _ in range(40):
        a1, a2 = SF**2 / E * np.exp(2 * B * x), SF * EF * np.exp((B + C) * x)
        f = np.log(a1 + a2) - np.log(np.where(live, swt, 1.0))
        df = (2 * B * a1 + (B + C) * a2) / (a1 + a2)
        x = x - f / df
    n = np.exp(x) / 2
    return float(np.sum(np.where(live, counts / n, 0.0))), float(np.sum(counts))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("csv")
    ap.add_argument("--segment-s", type=float, default=60.0)
    ap.add_argument("--no-bands", action="store_true", help="leave out the band method")
    args = ap.parse_args()
    t0 = time.perf_counter()
    df = pd.read_csv(args.csv, comment="#")
    t = df["time_s"].to_numpy()
    acc = df["accel_mps2"].to_numpy()
    t_load = time.perf_counter() - t0
    fs = 1.0 / np.median(np.diff(t[: 10_000]))
    m, c, slope = 350.0, 1556.4, wahl_mpa_per_n()
    ks = np.arange(14, 33, 2) * 1000.0
    wk = wk_sos(fs)
    bank = [] if args.no_bands else band_bank(fs)
    n_seg = int(np.ceil(len(acc) / (args.segment_s * fs)))
    seg_len = int(args.segment_s * fs)
    mtvv_win = int(fs)
    rows = []
    for k in ks:
        (bz, az), (ba, aa) = quarter_car(k, c, m, fs)
        for i in range(n_seg):
            a = acc[i * seg_len : (i + 1) * seg_len]
            if len(a) < 5 * fs:
                continue
            z = signal.lfilter(bz, az, a)
            sprung = signal.lfilter(ba, aa, a)
            aw_t = signal.sosfilt(wk, sprung)
            aw = np.sqrt(np.mean(aw_t**2))
            vdv = (np.sum(aw_t**4) / fs) ** 0.25
            mtvv = np.sqrt(np.max(np.convolve(aw_t**2, np.ones(mtvv_win) / mtvv_win, "valid")))
            band = np.sqrt(sum((g * g) * np.mean(signal.sosfilt(sos, sprung) ** 2) for sos, g in bank))
            force = k * z + m * G
            cyc = np.array(list(rainflow.extract_cycles(force)))
            if len(cyc):
                cyc = cyc[cyc[:, 0] >= HYSTERESIS_N]
            if len(cyc):
                rng, mean, cnt = cyc[:, 0] * slope, cyc[:, 1] * slope, cyc[:, 2]
                damage, cycles = neuber_swt_damage(rng, mean, cnt)
            else:
                damage, cycles = 0.0, 0.0
            rows.append((k / 1000, i, aw, band, vdv, mtvv, cycles, damage))
    total = time.perf_counter() - t0
    print(f"{len(acc)} samples, {n_seg} segments x {len(ks)} variants")
    for k in ks[:: max(1, len(ks) // 3)]:
        r = [x for x in rows if x[0] == k / 1000][:1]
        for x in r:
            print(
                f"  k={x[0]:.0f} N/mm seg {x[1]}: a_w {x[2]:.4f}, band {x[3]:.4f}, VDV {x[4]:.3f}, "
                f"MTVV {x[5]:.4f}, cycles {x[6]:.1f}, damage {x[7]:.3e}"
            )
    print(f"load {t_load:.2f} s, total {total:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
