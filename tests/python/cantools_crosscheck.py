#!/usr/bin/env python3
"""cantools reference for springride's CAN decoding (tests/formats/can_cantools.rs runs this).

    python3 tests/python/cantools_crosscheck.py OUT_DIR

Loads the DBC files of tests/can/ with cantools (its default DBC encoding, cp1252), encodes
frames with known random values for every message -- every multiplexer value in turn,
including values that select other signals or none, a share of values outside the signal's
[min|max], unused bits padded with 0 or 1 -- and writes them as one candump `-l` log
(OUT_DIR/crosscheck.log). It then decodes that log with cantools, frame by frame, and writes
what cantools reads (OUT_DIR/expected.json):

  cases["Message.Signal"] = {values: [...], bits: [f64 bit patterns of the values],
                             out_of_range: n, message_frames: frames of the message,
                             is_float, frame_id, extended, fd, unit, dbc}

`out_of_range` counts decoded values outside [min|max] by cantools' own tolerance (the one its
strict encoder uses: |scale| * 1e-6). `j1939` cases decode the same log with a database loaded
with frame_id_mask = 0x03FFFF00 (priority and source address ignored; PDU2 PGNs).
Nothing here is compared to springride: the Rust test does that.
"""

import json
import logging
import random
import struct
import sys
from pathlib import Path

import cantools

HERE = Path(__file__).resolve().parent
DBC_DIR = HERE.parent / "can"
T0_US = 1_765_630_000_000_000
J1939_MASK = 0x03FFFF00


def raw_range(sig):
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def random_raw(rng, sig, out_of_range):
    """A raw value for `sig`: inside [min|max] unless `out_of_range`."""
    if sig.is_float:
        lo, hi = sig.minimum, sig.maximum
        scale, offset = sig.scale, sig.offset
        if out_of_range:
            phys = rng.choice([-1, 1]) * rng.uniform(1.5, 3.0) * max(abs(lo), abs(hi))
        else:
            phys = rng.uniform(lo, hi)
        raw = (phys - offset) / scale
        if sig.length == 32:
            raw = struct.unpack("<f", struct.pack("<f", raw))[0]
        return raw
    rlo, rhi = raw_range(sig)
    if out_of_range or sig.minimum is None:
        return rng.randint(rlo, rhi)
    # Raw values whose physical value is inside [min|max].
    a = (sig.minimum - sig.offset) / sig.scale
    b = (sig.maximum - sig.offset) / sig.scale
    a, b = min(a, b), max(a, b)
    lo = max(rlo, int(a) + (1 if a > int(a) else 0))
    hi = min(rhi, int(b) - (1 if b < int(b) else 0))
    return rng.randint(lo, hi)


def active_signals(msg, values):
    """Signals present for the multiplexer values chosen so far (cantools' codec tree)."""
    return msg.decode(msg.encode(values, scaling=False, strict=False),
                      decode_choices=False, scaling=False).keys()


def frame_values(rng, msg, mux_choice, oor_share):
    """Raw values of one frame of `msg`; multiplexers set from `mux_choice` (name -> value)."""
    values = {}
    for sig in msg.signals:
        if sig.is_multiplexer:
            values[sig.name] = mux_choice.get(sig.name, 0)
    for sig in msg.signals:
        if not sig.is_multiplexer:
            values[sig.name] = random_raw(rng, sig, rng.random() < oor_share)
    # Keep only what this multiplexer selection carries (encode rejects nothing else, but the
    # expected values must be what is really in the frame).
    present = active_signals(msg, values)
    return {k: v for k, v in values.items() if k in present}


def mux_choices(msg, i):
    """The multiplexer values of frame i: every combination in turn."""
    names = [s.name for s in msg.signals if s.is_multiplexer]
    if msg.name == "MuxSimple":
        return {"Mux": i % 4}  # 3 carries no signal
    if msg.name == "MuxExt":
        return {"Sel0": i % 4, "Sel1": (i // 4) % 4}  # Sel1 = 3 selects nothing
    if msg.name == "FdAccel":
        return {"FdMux": [1, 5, 7][i % 3]}  # 7 selects nothing
    assert not names, msg.name
    return {}


def candump_line(t_us, frame_id, extended, fd, data):
    ident = f"{frame_id:08X}" if extended else f"{frame_id:03X}"
    sep = "##1" if fd else "#"  # FD: flags nibble (BRS)
    return f"({t_us // 1_000_000}.{t_us % 1_000_000:06d}) can0 {ident}{sep}{data.hex().upper()}"


def out_of_range(sig, value):
    tol = abs(sig.scale) * 1e-6
    return (sig.minimum is not None and value < sig.minimum - tol) or (
        sig.maximum is not None and value > sig.maximum + tol)


def main():
    out_dir = Path(sys.argv[1])
    out_dir.mkdir(parents=True, exist_ok=True)
    # frame_id_mask makes cantools log that masked IDs collide (0x300..0x302): expected.
    logging.getLogger("cantools").setLevel(logging.ERROR)
    rng = random.Random(20261215)
    dbs = {
        "crosscheck.dbc": cantools.database.load_file(DBC_DIR / "crosscheck.dbc"),
        "cp1252.dbc": cantools.database.load_file(DBC_DIR / "cp1252.dbc"),
    }
    j1939_db = cantools.database.load_file(DBC_DIR / "crosscheck.dbc", frame_id_mask=J1939_MASK)
    frames = []  # (frame_id, extended, fd, data)
    n_per_message = 48
    for i in range(n_per_message):
        for db in dbs.values():
            for msg in db.messages:
                if msg.name == "SegmentMarker":
                    continue
                values = frame_values(rng, msg, mux_choices(msg, i), oor_share=0.1)
                data = msg.encode(values, scaling=False, padding=(i % 2 == 1), strict=False)
                frames.append((msg.frame_id, msg.is_extended_frame, msg.is_fd, data))
                if msg.name == "ExtAccel" and i % 3 == 0:
                    # Same PGN 0xFF12, other priority and source address: only J1939 matching
                    # takes these.
                    for other in (0x0CFF1201, 0x1CFF12FE):
                        frames.append((other, True, False, data))
                if msg.is_extended_frame and msg.frame_id <= 0x7FF and i % 4 == 0:
                    # The same number as a standard ID: another frame.
                    frames.append((msg.frame_id, False, False, bytes(8)))
    # A standard-ID frame of unrelated traffic.
    frames.append((0x7FF, False, False, b"\x01\x02"))

    log = out_dir / "crosscheck.log"
    with open(log, "w", encoding="ascii") as f:
        for k, (fid, ext, fd, data) in enumerate(frames):
            f.write(candump_line(T0_US + 1000 * k, fid, ext, fd, data) + "\n")

    cases = {}

    def case(key, dbc, msg, sig):
        return cases.setdefault(key, {
            "dbc": dbc, "message": msg.name, "signal": sig.name,
            "frame_id": msg.frame_id, "extended": msg.is_extended_frame, "fd": msg.is_fd,
            "is_float": sig.is_float, "unit": sig.unit or "", "values": [], "bits": [],
            "out_of_range": 0, "message_frames": 0,
        })

    for dbc, db in dbs.items():
        by_id = {(m.frame_id, m.is_extended_frame): m for m in db.messages}
        for msg in db.messages:
            for sig in msg.signals:
                case(f"{msg.name}.{sig.name}", dbc, msg, sig)
        for fid, ext, fd, data in frames:
            msg = by_id.get((fid, ext))
            if msg is None:
                continue
            decoded = msg.decode(data, decode_choices=False, scaling=True)
            for sig in msg.signals:
                case(f"{msg.name}.{sig.name}", dbc, msg, sig)["message_frames"] += 1
            for name, value in decoded.items():
                sig = msg.get_signal_by_name(name)
                c = case(f"{msg.name}.{name}", dbc, msg, sig)
                c["values"].append(value)
                c["bits"].append(struct.unpack("<Q", struct.pack("<d", float(value)))[0])
                c["out_of_range"] += int(out_of_range(sig, value))

    # J1939: ExtAccel by PGN.
    jmsg = j1939_db.get_message_by_name("ExtAccel")
    for sig in jmsg.signals:
        c = case(f"j1939:ExtAccel.{sig.name}", "crosscheck.dbc", jmsg, sig)
        for fid, ext, fd, data in frames:
            if ext and (fid & J1939_MASK) == (jmsg.frame_id & J1939_MASK):
                assert j1939_db.get_message_by_frame_id(fid).name == "ExtAccel"
                value = jmsg.decode(data, decode_choices=False)[sig.name]
                c["message_frames"] += 1
                c["values"].append(value)
                c["bits"].append(struct.unpack("<Q", struct.pack("<d", float(value)))[0])
                c["out_of_range"] += int(out_of_range(sig, value))

    # What cantools reads from the CP1252 file's strings, and how it refuses a 29-bit ID
    # without the extended flag.
    q = dbs["cp1252.dbc"].get_message_by_name("Querlenker")
    strings = {"message_comment": q.comment,
               "units": {s.name: s.unit or "" for s in q.signals},
               "comments": {s.name: s.comment or "" for s in q.signals}}
    try:
        cantools.database.load_file(DBC_DIR / "bad_std_id.dbc")
        bad_id_error = None
    except Exception as e:  # noqa: BLE001 -- the message is the reference
        bad_id_error = str(e)

    for c in cases.values():
        assert c["values"] or c["signal"] in ("Label",), c
    (out_dir / "expected.json").write_text(json.dumps({
        "cantools_version": cantools.__version__,
        "log": str(log),
        "frames": len(frames),
        "cases": cases,
        "cp1252": strings,
        "bad_std_id_error": bad_id_error,
    }, indent=1, ensure_ascii=False), encoding="utf-8")


if __name__ == "__main__":
    main()
