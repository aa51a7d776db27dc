#!/usr/bin/env python3
"""Read springride MCAP files with the official Python `mcap` reader, two ways, and count.

usage: read_mcap.py FILE...

For each file prints one JSON line {"file", "default": R, "nonseeking": R} where R is
{"ok", "error", "accel", "first_seq", "last_seq", "consecutive"}:
- default: `make_reader(f)` on the seekable file with default options (it reads the footer
  first, uses the summary's chunk indexes when there are some, and yields in log-time order);
- nonseeking: `NonSeekingReader(f).iter_messages(log_time_order=False)`, a stream reader that
  yields every message up to where the file stops being readable.
`seq` is decoded from the protobuf payload with `mcap-protobuf-support` (schema from the file).
The Rust tests decide what is expected.
"""
import json
import sys

try:
    from mcap.reader import make_reader, NonSeekingReader
    from mcap_protobuf.decoder import DecoderFactory
except ImportError as e:
    print(f"missing Python module ({e}): bash .ci/test setup (its venv, target/pyenv/tests, first on PATH)", file=sys.stderr)
    sys.exit(3)


def count(it):
    r = {"ok": False, "error": None, "accel": 0, "first_seq": None, "last_seq": None,
         "consecutive": True}
    try:
        for _schema, _channel, _message, pb in it:
            if r["last_seq"] is not None and pb.seq != r["last_seq"] + 1:
                r["consecutive"] = False
            if r["first_seq"] is None:
                r["first_seq"] = pb.seq
            r["last_seq"] = pb.seq
            r["accel"] += 1
        r["ok"] = True
    except Exception as e:  # reported, judged by the caller
        r["error"] = repr(e)
    return r


def main():
    for path in sys.argv[1:]:
        out = {"file": path}
        with open(path, "rb") as f:
            try:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                out["default"] = count(reader.iter_decoded_messages(topics=["/accel/raw"]))
            except Exception as e:
                out["default"] = {"ok": False, "error": repr(e), "accel": 0}
        with open(path, "rb") as f:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            out["nonseeking"] = count(
                reader.iter_decoded_messages(topics=["/accel/raw"], log_time_order=False))
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
