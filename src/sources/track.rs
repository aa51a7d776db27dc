//! A drive's centre line for `synth`: a closed WGS 84 polyline (a GeoJSON `LineString`), the
//! car's position at a distance along it, and the haversine distance that measures it.
//!
//! The built-in tracks are `fixtures/route/track.geojson` (one loop per road preset, property
//! `road`); the named sections of the same made-up town are `fixtures/route/route.geojson`.

use crate::event::{Fix, FixQuality};
use crate::geo::LatLon;
#[cfg(test)]
use crate::geo::EARTH_RADIUS_M;

/// The bundled tracks (`fixtures/route/track.geojson`).
pub const BUILTIN_TRACKS: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/route/track.geojson"
));

/// Great-circle distance between two WGS 84 points (degrees), m: the core's
/// [`crate::geo::haversine_m`] (the odometer's) on coordinate pairs.
pub fn haversine_m(lat1_deg: f64, lon1_deg: f64, lat2_deg: f64, lon2_deg: f64) -> f64 {
    crate::geo::haversine_m(
        LatLon::new(lat1_deg, lon1_deg),
        LatLon::new(lat2_deg, lon2_deg),
    )
}

/// A track that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("not GeoJSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("{0}")]
    Invalid(String),
}

/// A closed centre line: vertices (lat, lon in degrees) and the haversine distance from the
/// first vertex to each, m.
#[derive(Debug, Clone)]
pub struct Track {
    lat_lon_deg: Vec<(f64, f64)>,
    cum_m: Vec<f64>,
}

impl Track {
    /// The track for `road` in a GeoJSON `FeatureCollection`, `Feature` or bare `LineString`
    /// (RFC 7946: `[lon, lat]`): the `LineString` feature whose property `road` is `road`, else
    /// the only one. It must be closed (last vertex = first) so that the car can lap it.
    pub fn from_geojson(text: &str, road: &str) -> Result<Track, TrackError> {
        let doc: serde_json::Value = serde_json::from_str(text)?;
        let mut lines = Vec::new();
        collect_lines(&doc, &mut lines);
        let line = match lines.iter().find(|(r, _)| r.as_deref() == Some(road)) {
            Some((_, l)) => l,
            None if lines.len() == 1 => &lines[0].1,
            None => {
                return Err(TrackError::Invalid(format!(
                    "{} LineString features and none with property road = {road:?}",
                    lines.len()
                )))
            }
        };
        let mut pts = Vec::with_capacity(line.len());
        for (i, c) in line.iter().enumerate() {
            let p = c.as_array().filter(|a| a.len() >= 2);
            let (lon, lat) = match p.map(|a| (a[0].as_f64(), a[1].as_f64())) {
                Some((Some(lon), Some(lat))) => (lon, lat),
                _ => {
                    return Err(TrackError::Invalid(format!(
                        "coordinate {i}: expected [lon, lat]"
                    )))
                }
            };
            if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                return Err(TrackError::Invalid(format!(
                    "coordinate {i}: [{lon}, {lat}] out of range"
                )));
            }
            pts.push((lat, lon));
        }
        Track::new(pts)
    }

    /// A track through `lat_lon_deg` (closed, at least 3 distinct vertices).
    pub fn new(lat_lon_deg: Vec<(f64, f64)>) -> Result<Track, TrackError> {
        if lat_lon_deg.len() < 4 || lat_lon_deg.first() != lat_lon_deg.last() {
            return Err(TrackError::Invalid(
                "the centre line must be closed (last vertex = first, at least 4 vertices) so that the car can lap it".into(),
            ));
        }
        let mut cum_m = vec![0.0];
        for w in lat_lon_deg.windows(2) {
            let d = haversine_m(w[0].0, w[0].1, w[1].0, w[1].1);
            cum_m.push(cum_m.last().copied().unwrap_or(0.0) + d);
        }
        if cum_m.last().copied().unwrap_or(0.0) < 1.0 {
            return Err(TrackError::Invalid(
                "the centre line is shorter than 1 m".into(),
            ));
        }
        Ok(Track { lat_lon_deg, cum_m })
    }

    /// The built-in track of a road preset (`residential`, `rural`).
    pub fn builtin(road: &str) -> Result<Track, TrackError> {
        Track::from_geojson(BUILTIN_TRACKS, road)
    }

    /// Length of one lap, m (haversine sum over the vertices).
    pub fn length_m(&self) -> f64 {
        self.cum_m.last().copied().unwrap_or(0.0)
    }

    /// The vertices (lat, lon), degrees.
    pub fn vertices(&self) -> &[(f64, f64)] {
        &self.lat_lon_deg
    }

    /// Position (lat, lon, degrees) and course (degrees from north, clockwise) at distance
    /// `s_m` from the start, lapping: linear between the two vertices around `s_m mod length`.
    pub fn at(&self, s_m: f64) -> (f64, f64, f64) {
        let s = s_m.rem_euclid(self.length_m());
        let i = self
            .cum_m
            .partition_point(|&c| c <= s)
            .clamp(1, self.cum_m.len() - 1);
        let (a, b) = (self.lat_lon_deg[i - 1], self.lat_lon_deg[i]);
        let seg = self.cum_m[i] - self.cum_m[i - 1];
        let f = if seg > 0.0 {
            (s - self.cum_m[i - 1]) / seg
        } else {
            0.0
        };
        let lat = a.0 + f * (b.0 - a.0);
        let lon = a.1 + f * (b.1 - a.1);
        let de = (b.1 - a.1).to_radians() * a.0.to_radians().cos();
        let dn = (b.0 - a.0).to_radians();
        let course = de.atan2(dn).to_degrees().rem_euclid(360.0);
        (lat, lon, course)
    }

    /// The fix of a car `s_m` along the track at data time `host_time_ns` driving at
    /// `speed_mps`: quality `Gps`, no satellites or HDOP (a synthetic receiver).
    pub fn fix_at(&self, s_m: f64, host_time_ns: i64, speed_mps: f64) -> Fix {
        let (lat_deg, lon_deg, track_deg) = self.at(s_m);
        Fix {
            host_time_ns,
            gps_time_ns: Some(host_time_ns),
            lat_deg,
            lon_deg,
            alt_m: None,
            speed_mps: Some(speed_mps),
            track_deg: Some(track_deg),
            quality: FixQuality::Gps,
            satellites: None,
            hdop: None,
        }
    }
}

/// Every `LineString` in a GeoJSON value, with its feature's `road` property.
fn collect_lines<'a>(
    v: &'a serde_json::Value,
    out: &mut Vec<(Option<String>, &'a Vec<serde_json::Value>)>,
) {
    match v.get("type").and_then(|t| t.as_str()) {
        Some("FeatureCollection") => {
            for f in v
                .get("features")
                .and_then(|f| f.as_array())
                .into_iter()
                .flatten()
            {
                collect_lines(f, out);
            }
        }
        Some("Feature") => {
            let road = v
                .get("properties")
                .and_then(|p| p.get("road"))
                .and_then(|r| r.as_str())
                .map(str::to_string);
            if let Some(g) = v.get("geometry") {
                let before = out.len();
                collect_lines(g, out);
                for l in &mut out[before..] {
                    l.0 = road.clone();
                }
            }
        }
        Some("LineString") => {
            if let Some(c) = v.get("coordinates").and_then(|c| c.as_array()) {
                out.push((None, c));
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Local east/north metres of a point relative to `o` (equirectangular, fine at < 1 km).
    fn en_m(o: (f64, f64), p: (f64, f64)) -> (f64, f64) {
        let n = (p.0 - o.0).to_radians() * EARTH_RADIUS_M;
        let e = (p.1 - o.1).to_radians() * EARTH_RADIUS_M * o.0.to_radians().cos();
        (e, n)
    }

    /// Distance of `p` from segment `a`-`b` in local metres.
    fn dist_to_segment_m(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
        let (bx, by) = en_m(a, b);
        let (px, py) = en_m(a, p);
        let l2 = bx * bx + by * by;
        let t = if l2 > 0.0 {
            ((px * bx + py * by) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ((px - t * bx).powi(2) + (py - t * by).powi(2)).sqrt()
    }

    /// Both built-in tracks: the fixes of a car at the preset's speed for 120 s at 10 Hz are
    /// on the centre line (within 1 mm), and their haversine sum equals speed × duration
    /// (within 0.1 %: chords cut the 12-vertex corners by less than that).
    #[test]
    fn fixes_lie_on_the_line_and_their_distance_is_speed_times_time() {
        for (road, v) in [("residential", 30.0 / 3.6), ("rural", 70.0 / 3.6)] {
            let t = Track::builtin(road).unwrap();
            let (dur_s, rate_hz) = (120.0, 10.0);
            let n = (dur_s * rate_hz) as usize;
            let fixes: Vec<_> = (0..=n)
                .map(|k| t.fix_at(v * k as f64 / rate_hz, 0, v))
                .collect();
            let mut sum = 0.0;
            for w in fixes.windows(2) {
                sum += haversine_m(w[0].lat_deg, w[0].lon_deg, w[1].lat_deg, w[1].lon_deg);
            }
            let expect = v * dur_s;
            assert!(
                (sum - expect).abs() / expect < 1e-3,
                "{road}: {sum} vs {expect}"
            );
            assert!(expect > t.length_m(), "{road}: laps the loop");
            for f in &fixes {
                let p = (f.lat_deg, f.lon_deg);
                let d = t
                    .vertices()
                    .windows(2)
                    .map(|w| dist_to_segment_m(w[0], w[1], p))
                    .fold(f64::INFINITY, f64::min);
                assert!(d < 1e-3, "{road}: {p:?} is {d} m off the line");
            }
        }
    }

    #[test]
    fn open_or_bad_tracks_are_refused() {
        let open = r#"{"type":"LineString","coordinates":[[10,52],[10.001,52],[10.001,52.001]]}"#;
        assert!(Track::from_geojson(open, "x")
            .unwrap_err()
            .to_string()
            .contains("closed"));
        let bad =
            r#"{"type":"LineString","coordinates":[[10,95],[10.001,52],[10.001,52.001],[10,95]]}"#;
        assert!(Track::from_geojson(bad, "x")
            .unwrap_err()
            .to_string()
            .contains("out of range"));
    }
}
