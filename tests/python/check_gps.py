#!/usr/bin/env python3
"""A recording's /gps read by an independent reader: the Python `mcap` reader with
mcap-protobuf-support, decoding foxglove.LocationFix from the descriptor embedded in the file.

usage: check_gps.py FILE.mcap TRACK.geojson ROAD SPEED_KMH COUNT

Checks: COUNT messages on /gps, /gps/status and /speed; /gps is foxglove.LocationFix with frame
"gps", non-decreasing log times, the first fix exactly the first vertex of the track's ROAD
line; /gps/status quality "gps"; every /speed exactly SPEED_KMH / 3.6.
"""
import json
import sys

try:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
except ImportError as e:  # the Rust test turns this into a failure with this hint
    print(f"missing Python module ({e}): bash .ci/test setup (its venv, target/pyenv/tests, first on PATH)", file=sys.stderr)
    sys.exit(3)


def main(path, track_path, road, speed_kmh, count):
    track = json.load(open(track_path))
    line = next(f for f in track["features"] if f["properties"]["road"] == road)
    lon0, lat0 = line["geometry"]["coordinates"][0]
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = list(r.iter_decoded_messages(topics=["/gps", "/gps/status", "/speed"]))
    gps = [(m.log_time, d) for s, c, m, d in msgs if c.topic == "/gps"]
    schemas = {s.name for s, c, m, d in msgs if c.topic == "/gps"}
    assert schemas == {"foxglove.LocationFix"}, schemas
    assert len(gps) == count, len(gps)
    assert (gps[0][1].latitude, gps[0][1].longitude) == (lat0, lon0), gps[0][1]
    assert all(d.frame_id == "gps" for _, d in gps)
    assert [t for t, _ in gps] == sorted(t for t, _ in gps)
    status = [d for s, c, m, d in msgs if c.topic == "/gps/status"]
    assert len(status) == count and all(s.quality == "gps" for s in status)
    speeds = [d.speed_mps for s, c, m, d in msgs if c.topic == "/speed"]
    assert len(speeds) == count and all(v == speed_kmh / 3.6 for v in speeds), speeds[:3]
    print(f"OK {path}: {count} foxglove.LocationFix on /gps from ({lat0}, {lon0})")


if __name__ == "__main__":
    a = sys.argv[1:]
    main(a[0], a[1], a[2], float(a[3]), int(a[4]))
