#!/usr/bin/env python3
"""Read a `springride export --to mdf4` file with asammdf and check it against the MCAP inputs.

usage: check_mdf4.py OUT.mf4 IN.mcap [IN.mcap ...]

Checks, per input (in order): a channel group named `accel_raw <file stem>` whose master channel
`time` [s] equals the MCAP samples' time (daq_time_us * 1e-6, else mono_time_ns * 1e-9) bit for
bit, `accel_z` [m/s²] equals az_mps2 bit for bit, `seq` equals seq; then a `segment_results`
group with the documented channel names, units and types (u64 or f64). Prints the segment results as JSON lines
(floats as IEEE-754 bit patterns, so the Rust test compares them exactly) on stdout.
"""
import json
import os
import struct
import sys

try:
    import numpy as np
    from asammdf import MDF
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
except ImportError as e:  # the Rust test turns this into a failure with this hint
    print(f"missing Python module ({e}): bash .ci/test setup (its venv, target/pyenv/tests, first on PATH)",
          file=sys.stderr)
    sys.exit(3)

RESULT_CHANNELS = [
    ("time", "s"), ("end_time", "s"), ("segment", ""), ("stiffness_n_per_mm", "N/mm"),
    ("damping_ns_per_m", "N·s/m"), ("natural_frequency_hz", "Hz"), ("damping_ratio", ""),
    ("aw_mps2", "m/s²"), ("vdv_mps175", "m/s^1.75"), ("mtvv_mps2", "m/s²"), ("cycles", ""),
    ("damage", ""), ("blocks_to_failure", "blocks"), ("static_sag_mm", "mm"),
    ("deflection_min_mm", "mm"), ("deflection_max_mm", "mm"), ("deflection_rms_mm", "mm"),
    ("bump_stop_contacts", ""), ("lap", ""), ("distance_m", "m"), ("mean_speed_kmh", "km/h"),
    ("damage_per_km", "1/km"), ("km_to_failure", "km"),
]
# Stored as u64 (printed as integers); the others are f64 (printed as their bit patterns).
INTEGER_CHANNELS = {"segment", "bump_stop_contacts", "lap"}


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def mcap_samples(path):
    t, a, seq = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, pb in reader.iter_decoded_messages(topics=["/accel/raw"]):
            if pb.HasField("daq_time_us"):
                t.append(pb.daq_time_us * 1e-6)
            else:
                t.append(pb.mono_time_ns * 1e-9)
            a.append(pb.az_mps2)
            seq.append(pb.seq)
    return np.array(t, dtype="<f8"), np.array(a, dtype="<f8"), np.array(seq, dtype="<u8")


def bits(x):
    return np.ascontiguousarray(x, dtype="<f8").view("<u8")


def main():
    out, inputs = sys.argv[1], sys.argv[2:]
    mdf = MDF(out)
    if not str(mdf.version).startswith("4."):
        fail(f"MDF version {mdf.version}, expected 4.x")
    names = [g.channel_group.acq_name for g in mdf.groups]
    if len(names) != len(inputs) + 1:
        fail(f"{len(names)} channel groups {names}, expected {len(inputs)} raw + segment_results")
    for gi, path in enumerate(inputs):
        stem = os.path.splitext(os.path.basename(path))[0]
        if names[gi] != f"accel_raw {stem}":
            fail(f"group {gi} is named {names[gi]!r}, expected 'accel_raw {stem}'")
        want_t, want_a, want_seq = mcap_samples(path)
        if len(want_t) == 0:
            fail(f"{path}: no samples in the MCAP")
        acc = mdf.get("accel_z", group=gi)
        if acc.unit != "m/s²":
            fail(f"accel_z unit {acc.unit!r}")
        if acc.samples.dtype != np.float64 or acc.timestamps.dtype != np.float64:
            fail(f"dtypes {acc.samples.dtype} / {acc.timestamps.dtype}, expected float64")
        if len(acc.samples) != len(want_a):
            fail(f"{path}: {len(acc.samples)} samples in MDF, {len(want_a)} in MCAP")
        if not np.array_equal(bits(acc.samples), bits(want_a)):
            i = int(np.argmax(bits(acc.samples) != bits(want_a)))
            fail(f"{path}: sample {i}: {acc.samples[i]!r} != {want_a[i]!r}")
        if not np.array_equal(bits(acc.timestamps), bits(want_t)):
            i = int(np.argmax(bits(acc.timestamps) != bits(want_t)))
            fail(f"{path}: timestamp {i}: {acc.timestamps[i]!r} != {want_t[i]!r}")
        master = mdf.get_master(gi)
        if not np.array_equal(bits(master), bits(want_t)):
            fail(f"{path}: master channel differs from the MCAP times")
        time_ch = mdf.get("time", group=gi)
        if time_ch.unit != "s":
            fail(f"time unit {time_ch.unit!r}")
        seq = mdf.get("seq", group=gi)
        if not np.array_equal(seq.samples.astype("<u8"), want_seq):
            fail(f"{path}: seq differs")
        print(f"# {path}: {len(want_a)} samples equal", file=sys.stderr)
    gi = len(inputs)
    if names[gi] != "segment_results":
        fail(f"last group is {names[gi]!r}, expected 'segment_results'")
    cols = {}
    for name, unit in RESULT_CHANNELS:
        sig = mdf.get(name, group=gi)
        if sig.unit != unit:
            fail(f"segment_results.{name}: unit {sig.unit!r}, expected {unit!r}")
        kind = "u" if name in INTEGER_CHANNELS else "f"
        if sig.samples.dtype.kind != kind or sig.samples.dtype.itemsize != 8:
            fail(f"segment_results.{name}: dtype {sig.samples.dtype}, expected {kind}8")
        cols[name] = sig.samples
    n = len(cols["aw_mps2"])
    for i in range(n):
        row = {}
        for name, _ in RESULT_CHANNELS:
            v = cols[name][i]
            row[name] = int(v) if name in INTEGER_CHANNELS else struct.unpack("<Q", struct.pack("<d", float(v)))[0]
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
