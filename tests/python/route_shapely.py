"""Independent reference for route containment (tests/formats/route_shapely.rs): which of a
route file's features contains each point, by shapely (GEOS).

usage: python3 route_shapely.py ROUTE.geojson POINTS.json > out.json
POINTS.json: {"origin": [lat, lon], "points": [[lon, lat], ...]}. Areas are tested as they are
(containment is the same in longitude/latitude as in any affine plane); roads are buffered with
flat caps and round joins (512 segments per quarter circle: ≤ 0.05 mm from the true arc at
15 m) in the equirectangular plane about `origin` (x = R cos φ0 Δλ, y = R Δφ), where the route
defines its corridor widths. Output: per feature the indices of the points it covers and of the
points within 1 mm of its boundary (where an answer may go either way)."""
import json
import math
import sys

import numpy as np
import shapely
from shapely.geometry import shape
from shapely.ops import transform

R = 6371008.8
route = json.load(open(sys.argv[1]))
pts = json.load(open(sys.argv[2]))
lat0, lon0 = pts["origin"]
m_lat = R * math.pi / 180.0
m_lon = m_lat * math.cos(math.radians(lat0))
ll = np.array(pts["points"], dtype=float)
xs, ys = (ll[:, 0] - lon0) * m_lon, (ll[:, 1] - lat0) * m_lat
points = shapely.points(xs, ys)

features = []
for f in route["features"]:
    g = transform(lambda x, y, z=None: ((x - lon0) * m_lon, (y - lat0) * m_lat), shape(f["geometry"]))
    if g.geom_type == "LineString":
        g = g.buffer(f["properties"].get("width_m", 10.0), quad_segs=512, cap_style="flat", join_style="round")
    assert g.is_valid, f["properties"]["name"]
    inside = shapely.covers(g, points)
    near = shapely.distance(g.boundary, points) < 1e-3
    features.append({
        "name": f["properties"]["name"],
        "area_m2": g.area,
        "inside": np.flatnonzero(inside).tolist(),
        "near": np.flatnonzero(near).tolist(),
    })
json.dump({"shapely": shapely.__version__, "features": features}, sys.stdout)
