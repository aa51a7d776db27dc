"""The bundled fixtures' /gps read by an independent reader: the Python `mcap` reader with
mcap-protobuf-support, decoding foxglove.LocationFix from the descriptor embedded in the file;
the first fix is the built-in track's first vertex, the fixes are 10 Hz, and /speed is the
preset's speed."""
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("road,speed_kmh", [("residential", 30.0), ("rural", 70.0)])
def test_fixture_gps_is_foxglove_location_fix(road, speed_kmh):
    track = json.loads((ROOT / "fixtures/route/track.geojson").read_text())
    line = next(f for f in track["features"] if f["properties"]["road"] == road)
    lon0, lat0 = line["geometry"]["coordinates"][0]
    with open(ROOT / f"fixtures/{road}.mcap", "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = list(r.iter_decoded_messages(topics=["/gps", "/gps/status", "/speed"]))
    gps = [(m.log_time, d) for s, c, m, d in msgs if c.topic == "/gps"]
    assert {s.name for s, c, m, d in msgs if c.topic == "/gps"} == {"foxglove.LocationFix"}
    assert len(gps) == 600
    assert (gps[0][1].latitude, gps[0][1].longitude) == (lat0, lon0)
    assert all(d.frame_id == "gps" for _, d in gps)
    assert [t for t, _ in gps] == sorted(t for t, _ in gps)
    status = [d for s, c, m, d in msgs if c.topic == "/gps/status"]
    assert len(status) == 600 and status[0].quality == "gps"
    speeds = [d.speed_mps for s, c, m, d in msgs if c.topic == "/speed"]
    assert len(speeds) == 600 and all(v == speed_kmh / 3.6 for v in speeds)
