//! WGS 84 positions and the planar geometry that route segmentation needs: great-circle
//! distance, a local tangent-plane projection, polygons with holes, a simple-polygon check and
//! the distance and station of a point along a polyline.
//!
//! Hand-written (no `geo` crate): the handful of predicates here are a few dozen lines each,
//! tested against brute-force and closed-form references (and shapely, in the integration
//! tests), and they keep the core free of a large dependency tree.
//!
//! Coordinates are degrees, latitude first in [`LatLon`] (GeoJSON files put longitude first:
//! the file reader swaps them). Lines between two positions are straight in longitude/latitude
//! (RFC 7946 §3.1.1); [`LocalFrame`] is affine in longitude/latitude, so containment computed
//! in it is exactly containment in longitude/latitude, and only distances carry its error.

/// Mean Earth radius R₁ = (2a + b)/3 of WGS 84, 6 371 008.8 m (IUGG, Moritz 2000).
pub const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// A WGS 84 position in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

impl LatLon {
    pub fn new(lat_deg: f64, lon_deg: f64) -> Self {
        LatLon { lat_deg, lon_deg }
    }

    /// Finite, latitude in [−90, 90] and longitude in [−180, 180].
    pub fn is_valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && (-90.0..=90.0).contains(&self.lat_deg)
            && (-180.0..=180.0).contains(&self.lon_deg)
    }
}

/// Great-circle distance on the sphere of radius [`EARTH_RADIUS_M`] (haversine):
/// d = 2R·asin √(sin²(Δφ/2) + cos φ₁ cos φ₂ sin²(Δλ/2)).
///
/// Against the WGS 84 ellipsoid (Vincenty/Karney geodesic) the sphere errs by at most about
/// 0.5 % (it is short along meridians near the poles and long near the equator; on a
/// north–south degree at 50° the error is about 0.1 %); between successive fixes that is far
/// below the fixes' own noise, and distances per segment share it.
pub fn haversine_m(a: LatLon, b: LatLon) -> f64 {
    let (p1, p2) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
    let dp = p2 - p1;
    let dl = (b.lon_deg - a.lon_deg).to_radians();
    let h = (dp * 0.5).sin().powi(2) + p1.cos() * p2.cos() * (dl * 0.5).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

/// A local plane about `origin` (equirectangular): x = R·cos φ₀·Δλ east, y = R·Δφ north, in
/// metres, with Δλ wrapped to [−180°, 180°).
///
/// Being affine in longitude/latitude, it maps the straight edges of RFC 7946 to straight
/// edges, so point-in-polygon answers are exact. Distances are exact north–south; east–west
/// the scale is cos φ₀ where the truth is cos φ, a relative error |cos φ / cos φ₀ − 1| ≈
/// tan φ₀·|Δφ|: at 50° latitude, 5 km north or south of the origin, 0.09 % (a 10 m corridor
/// half-width off by 9 mm); over a 20 km route centred on the origin, ≤ 0.2 %. (Plus the
/// sphere's error, see [`haversine_m`].) Not for routes across a pole or the antimeridian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: LatLon,
    m_per_deg_lat: f64,
    m_per_deg_lon: f64,
}

impl LocalFrame {
    pub fn new(origin: LatLon) -> Self {
        let m_per_deg_lat = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
        LocalFrame {
            origin,
            m_per_deg_lat,
            m_per_deg_lon: m_per_deg_lat * origin.lat_deg.to_radians().cos(),
        }
    }

    pub fn origin(&self) -> LatLon {
        self.origin
    }

    /// (x east, y north) in metres.
    #[inline]
    pub fn to_xy_m(&self, p: LatLon) -> (f64, f64) {
        let mut dl = p.lon_deg - self.origin.lon_deg;
        if dl >= 180.0 {
            dl -= 360.0;
        } else if dl < -180.0 {
            dl += 360.0;
        }
        (
            dl * self.m_per_deg_lon,
            (p.lat_deg - self.origin.lat_deg) * self.m_per_deg_lat,
        )
    }

    /// The inverse of [`to_xy_m`](Self::to_xy_m) (longitude not wrapped).
    pub fn to_lat_lon(&self, x_m: f64, y_m: f64) -> LatLon {
        LatLon {
            lat_deg: self.origin.lat_deg + y_m / self.m_per_deg_lat,
            lon_deg: self.origin.lon_deg + x_m / self.m_per_deg_lon,
        }
    }
}

/// A polygon in longitude/latitude: an outer ring and its holes, each ring closed (first
/// position = last).
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub exterior: Vec<LatLon>,
    pub holes: Vec<Vec<LatLon>>,
}

/// A point in a plane, metres.
pub type Xy = (f64, f64);

/// Is `p` inside the rings (outer ring and holes, each closed), by the even–odd rule: a ray
/// from `p` towards +x crosses the rings' edges an odd number of times. For a valid polygon
/// (holes inside the outer ring, rings not crossing) that is "inside the outer ring and in no
/// hole". Edges are half-open in y (an edge counts when one end is strictly above `p.y` and the
/// other not), so a point exactly on an edge may fall either side, but a point on the common
/// edge of two polygons is in exactly one of them.
pub fn point_in_rings(p: Xy, rings: &[Vec<Xy>]) -> bool {
    let mut inside = false;
    for ring in rings {
        for w in ring.windows(2) {
            let ((x1, y1), (x2, y2)) = (w[0], w[1]);
            if (y1 > p.1) != (y2 > p.1) {
                let x = x1 + (p.1 - y1) * (x2 - x1) / (y2 - y1);
                if p.0 < x {
                    inside = !inside;
                }
            }
        }
    }
    inside
}

/// Twice the signed area of the triangle (a, b, c): > 0 when counter-clockwise.
#[inline]
fn orient(a: Xy, b: Xy, c: Xy) -> f64 {
    (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
}

fn on_segment(a: Xy, b: Xy, p: Xy) -> bool {
    p.0 >= a.0.min(b.0) && p.0 <= a.0.max(b.0) && p.1 >= a.1.min(b.1) && p.1 <= a.1.max(b.1)
}

/// Do the closed segments ab and cd share a point (crossing, touching or overlapping)?
pub fn segments_intersect(a: Xy, b: Xy, c: Xy, d: Xy) -> bool {
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// A ring's vertices without consecutive repeats (closed: first = last kept).
fn dedup(ring: &[Xy]) -> Vec<Xy> {
    let mut out: Vec<Xy> = Vec::with_capacity(ring.len());
    for &p in ring {
        if out.last() != Some(&p) {
            out.push(p);
        }
    }
    out
}

/// Where a closed ring is not simple: the first pair of edges (indices into the ring with
/// consecutive repeated vertices removed) that share a point other than the vertex joining
/// neighbours, or `None` when simple. A ring that doubles back on itself (a spike) or has
/// fewer than three distinct vertices is not simple either (reported as `Some((0, 0))`).
/// Brute force, O(n²) in the vertex count: done once, when a route is loaded.
pub fn ring_self_intersection(ring: &[Xy]) -> Option<(usize, usize)> {
    let r = dedup(ring);
    let n = r.len().saturating_sub(1); // edges
    if n < 3 {
        return Some((0, 0));
    }
    for i in 0..n {
        for j in i + 1..n {
            let (a, b, c, d) = (r[i], r[i + 1], r[j], r[j + 1]);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                // Neighbours share one vertex; they may not overlap beyond it.
                let (shared, p, q) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                if orient(p, shared, q) == 0.0 {
                    let back =
                        (p.0 - shared.0) * (q.0 - shared.0) + (p.1 - shared.1) * (q.1 - shared.1);
                    if back > 0.0 {
                        return Some((i, j));
                    }
                }
                continue;
            }
            if segments_intersect(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

/// Do two closed rings share any point (edges crossing or touching)? O(n·m).
pub fn rings_intersect(a: &[Xy], b: &[Xy]) -> bool {
    a.windows(2).any(|e| {
        b.windows(2)
            .any(|f| segments_intersect(e[0], e[1], f[0], f[1]))
    })
}

/// The nearest point of a polyline to a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProjection {
    /// Distance from the point to the polyline, m.
    pub distance_m: f64,
    /// Length along the polyline from its first vertex to the nearest point, m.
    pub station_m: f64,
    /// The segment (vertices `segment`, `segment + 1`) holding the nearest point.
    pub segment: usize,
}

/// The nearest point of the polyline `line` (≥ 2 vertices) to `p`, by projecting `p` on each
/// segment (clamped to its ends); ties go to the first segment. `None` for fewer than two
/// vertices.
pub fn project_on_polyline(p: Xy, line: &[Xy]) -> Option<LineProjection> {
    if line.len() < 2 {
        return None;
    }
    let mut best: Option<LineProjection> = None;
    let mut start_m = 0.0;
    for (i, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let len = len2.sqrt();
        let t = if len2 > 0.0 {
            (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (qx, qy) = (a.0 + t * dx, a.1 + t * dy);
        let d = (p.0 - qx).hypot(p.1 - qy);
        if best.is_none_or(|b| d < b.distance_m) {
            best = Some(LineProjection {
                distance_m: d,
                station_m: start_m + t * len,
                segment: i,
            });
        }
        start_m += len;
    }
    best
}

/// Is `p` within `half_width_m` of the polyline `line`, without end caps: the union of the
/// rectangles of half-width `half_width_m` about each segment and of the discs of that radius
/// about the interior vertices (round joins) — shapely's
/// `line.buffer(half_width_m, cap_style="flat")`. The corridor ends at the perpendiculars through
/// the first and last vertex. `line` must have no consecutive repeated vertices (a zero-length
/// first segment would turn its disc into a round cap).
pub fn in_corridor(p: Xy, line: &[Xy], half_width_m: f64) -> bool {
    let w2 = half_width_m * half_width_m;
    for (i, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (px, py) = (p.0 - a.0, p.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let dot = px * dx + py * dy;
        if dot >= 0.0 && dot <= len2 {
            let cross = px * dy - py * dx;
            if cross * cross <= w2 * len2 {
                return true;
            }
        }
        if i > 0 && px * px + py * py <= w2 {
            return true;
        }
    }
    false
}

/// Axis-aligned bounding box in the local plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    pub min: Xy,
    pub max: Xy,
}

impl BoundingBox {
    /// The box of `points`, grown by `margin_m` on every side; `None` when empty.
    pub fn of(points: impl IntoIterator<Item = Xy>, margin_m: f64) -> Option<Self> {
        let mut it = points.into_iter();
        let first = it.next()?;
        let (mut min, mut max) = (first, first);
        for p in it {
            min = (min.0.min(p.0), min.1.min(p.1));
            max = (max.0.max(p.0), max.1.max(p.1));
        }
        Some(BoundingBox {
            min: (min.0 - margin_m, min.1 - margin_m),
            max: (max.0 + margin_m, max.1 + margin_m),
        })
    }

    #[inline]
    pub fn contains(&self, p: Xy) -> bool {
        p.0 >= self.min.0 && p.0 <= self.max.0 && p.1 >= self.min.1 && p.1 <= self.max.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn haversine_closed_forms() {
        // A degree of latitude along a meridian: π·R/180.
        let d = haversine_m(LatLon::new(10.0, 7.0), LatLon::new(11.0, 7.0));
        assert!((d - PI * EARTH_RADIUS_M / 180.0).abs() < 1e-6, "{d}");
        // A quarter of the equator: π·R/2.
        let d = haversine_m(LatLon::new(0.0, 0.0), LatLon::new(0.0, 90.0));
        assert!((d - PI * EARTH_RADIUS_M / 2.0).abs() < 1e-6, "{d}");
        // Pole to equator, and antipodes (the asin clamp).
        let d = haversine_m(LatLon::new(90.0, 0.0), LatLon::new(0.0, 123.0));
        assert!((d - PI * EARTH_RADIUS_M / 2.0).abs() < 1e-6, "{d}");
        let d = haversine_m(LatLon::new(0.0, 0.0), LatLon::new(0.0, 180.0));
        assert!((d - PI * EARTH_RADIUS_M).abs() < 1e-6, "{d}");
        // Along a parallel at 60°, a short east step: R·cos 60°·Δλ.
        let d = haversine_m(LatLon::new(60.0, 0.0), LatLon::new(60.0, 0.001));
        assert!(
            (d - EARTH_RADIUS_M * 0.5 * 0.001f64.to_radians()).abs() < 1e-6,
            "{d}"
        );
    }

    #[test]
    fn local_frame_against_haversine_over_km() {
        let o = LatLon::new(48.7, 9.1);
        let f = LocalFrame::new(o);
        // Points up to ~3 km from the origin in all directions; relative error bound
        // tan φ₀·|Δφ| (+ the curvature of a few km, ~(d/R)², negligible).
        for k in 0..36 {
            let a = (k as f64 * 10.0).to_radians();
            for r in [100.0, 1000.0, 3000.0] {
                let p = f.to_lat_lon(r * a.cos(), r * a.sin());
                let (x, y) = f.to_xy_m(p);
                assert!((x - r * a.cos()).abs() < 1e-6 && (y - r * a.sin()).abs() < 1e-6);
                let truth = haversine_m(o, p);
                let plane = x.hypot(y);
                let dphi = (p.lat_deg - o.lat_deg).to_radians().abs();
                let bound = o.lat_deg.to_radians().tan() * dphi + 1e-6;
                assert!(
                    ((plane - truth) / truth).abs() <= bound,
                    "{k} {r}: {plane} vs {truth}"
                );
            }
        }
        // 1 km due east or north: within 1 mm.
        let e = f.to_lat_lon(1000.0, 0.0);
        assert!((haversine_m(o, e) - 1000.0).abs() < 1e-3);
        let n = f.to_lat_lon(0.0, 1000.0);
        assert!((haversine_m(o, n) - 1000.0).abs() < 1e-6);
        // Longitude wraps.
        let g = LocalFrame::new(LatLon::new(0.0, 179.9));
        let (x, _) = g.to_xy_m(LatLon::new(0.0, -179.9));
        assert!((x - 0.2f64.to_radians() * EARTH_RADIUS_M).abs() < 1e-6);
    }

    fn square(x0: f64, y0: f64, s: f64) -> Vec<Xy> {
        vec![
            (x0, y0),
            (x0 + s, y0),
            (x0 + s, y0 + s),
            (x0, y0 + s),
            (x0, y0),
        ]
    }

    #[test]
    fn point_in_polygon_with_hole() {
        let rings = vec![square(0.0, 0.0, 10.0), square(3.0, 3.0, 4.0)];
        assert!(point_in_rings((1.0, 1.0), &rings));
        assert!(!point_in_rings((5.0, 5.0), &rings)); // in the hole
        assert!(point_in_rings((8.0, 5.0), &rings));
        assert!(!point_in_rings((11.0, 5.0), &rings));
        assert!(!point_in_rings((-1.0, 5.0), &rings));
        // A concave (U-shaped) ring against a brute-force grid of unit cells.
        let u = vec![
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 3.0),
            (2.0, 3.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 3.0),
            (0.0, 3.0),
            (0.0, 0.0),
        ];
        for i in 0..30 {
            for j in 0..30 {
                let p = (i as f64 * 0.1 + 0.05, j as f64 * 0.1 + 0.05);
                let truth = p.1 < 1.0 || p.0 < 1.0 || p.0 > 2.0;
                assert_eq!(point_in_rings(p, std::slice::from_ref(&u)), truth, "{p:?}");
            }
        }
    }

    #[test]
    fn simple_and_self_intersecting_rings() {
        assert_eq!(ring_self_intersection(&square(0.0, 0.0, 1.0)), None);
        // A bow tie.
        let bow = vec![(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0), (0.0, 0.0)];
        assert!(ring_self_intersection(&bow).is_some());
        // A spike doubling back along an edge.
        let spike = vec![(0.0, 0.0), (2.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 0.0)];
        assert!(ring_self_intersection(&spike).is_some());
        // A ring touching itself at a vertex.
        let touch = vec![
            (0.0, 0.0),
            (2.0, 0.0),
            (1.0, 1.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.0),
            (0.0, 0.0),
        ];
        assert!(ring_self_intersection(&touch).is_some());
        // Repeated vertices are not intersections; too few distinct vertices is not a ring.
        let rep = vec![(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 0.0)];
        assert_eq!(ring_self_intersection(&rep), None);
        assert!(ring_self_intersection(&[(0.0, 0.0), (1.0, 0.0), (0.0, 0.0)]).is_some());
        assert!(rings_intersect(
            &square(0.0, 0.0, 2.0),
            &square(1.0, 1.0, 2.0)
        ));
        assert!(!rings_intersect(
            &square(0.0, 0.0, 4.0),
            &square(1.0, 1.0, 2.0)
        ));
    }

    #[test]
    fn projection_and_corridor_against_brute_force() {
        let line = vec![(0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (160.0, 130.0)];
        // Brute force: sample each segment densely.
        let mut dense = Vec::new();
        let mut station = 0.0;
        for w in line.windows(2) {
            let (a, b): (Xy, Xy) = (w[0], w[1]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            for k in 0..=20_000 {
                let t = k as f64 / 20_000.0;
                dense.push((
                    (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)),
                    station + t * len,
                ));
            }
            station += len;
        }
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let p = (next() * 220.0 - 30.0, next() * 200.0 - 30.0);
            let (d, s) = dense
                .iter()
                .map(|&(q, s)| ((p.0 - q.0).hypot(p.1 - q.1), s))
                .fold((f64::INFINITY, 0.0), |b, x| if x.0 < b.0 { x } else { b });
            let pr = project_on_polyline(p, &line).unwrap();
            assert!(
                (pr.distance_m - d).abs() < 0.01,
                "{p:?}: {} vs {d}",
                pr.distance_m
            );
            if pr.distance_m > 1.0 {
                assert!(
                    (pr.station_m - s).abs() < 0.5,
                    "{p:?}: {} vs {s}",
                    pr.station_m
                );
            }
            // Corridor of 12 m: inside iff the nearest point is not an end of the line with the
            // point beyond that end's perpendicular (brute force over the dense samples: some
            // interior sample (not an end) within 12 m, or a foot of perpendicular).
            let w = 12.0;
            let inside_dense = dense
                .iter()
                .skip(1)
                .take(dense.len() - 2)
                .any(|&(q, _)| (p.0 - q.0).hypot(p.1 - q.1) <= w);
            let beyond_start = p.0 < 0.0;
            let beyond_end = {
                let (a, b) = (line[2], line[3]);
                (p.0 - b.0) * (b.0 - a.0) + (p.1 - b.1) * (b.1 - a.1) > 0.0
            };
            let near_boundary = (pr.distance_m - w).abs() < 0.02 || p.0.abs() < 0.02;
            if !(near_boundary || beyond_start || beyond_end) {
                assert_eq!(in_corridor(p, &line, w), inside_dense, "{p:?}");
            }
            if beyond_start && p.1.abs() < 100.0 && p.0 < -0.02 && (p.0 - 100.0).hypot(p.1) > w {
                assert!(!in_corridor(p, &line, w), "{p:?} is behind the start");
            }
        }
    }
}
