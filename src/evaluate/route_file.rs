//! The route file: a GeoJSON FeatureCollection (RFC 7946, WGS 84) of named sections.
//!
//! * `Polygon` and `MultiPolygon` features are areas; `LineString` features are roads, the
//!   corridor within `width_m` of the line — a **half-width**, default 10 m — between the
//!   perpendiculars through its first and last vertex (no end caps).
//! * Properties: `name` (required, a non-empty string, unique in the file), `label` (the road
//!   label for Table 2 and the design decision, default: the name), `width_m` (LineString only).
//! * Positions are `[longitude, latitude]` (RFC 7946 §3.1.1, longitude first), an altitude
//!   after them is ignored; rings are closed and simple (see [`Route::new`]).
//!
//! Anything else is refused, naming the file, the feature's index and its name.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};
use springride_core::geo::{LatLon, Polygon};
use springride_core::route::{Route, RouteError, Section, Shape};

/// The default corridor half-width of a `LineString` road, m.
pub const DEFAULT_HALF_WIDTH_M: f64 = 10.0;

/// The geometry types a route file may hold.
const SUPPORTED: &str = "Polygon, MultiPolygon (areas) and LineString (roads)";

#[derive(Debug, thiserror::Error)]
pub enum RouteFileError {
    #[error("route file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not JSON; serde_json's message gives the line and column.
    #[error("route file {}: invalid JSON: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// Not a (non-empty) GeoJSON FeatureCollection.
    #[error("route file {}: {message}", path.display())]
    NotFeatureCollection { path: PathBuf, message: String },
    /// A feature refused: its index, name and why.
    #[error("route file {}: {source}", path.display())]
    Feature {
        path: PathBuf,
        #[source]
        source: RouteError,
    },
}

/// Reads and validates a route file.
pub fn read_route_file(path: &Path) -> Result<Route, RouteFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| RouteFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_route(&text, path)
}

/// Parses and validates a route file's text (`path` names it in errors).
pub fn parse_route(text: &str, path: &Path) -> Result<Route, RouteFileError> {
    let root: Value = serde_json::from_str(text).map_err(|source| RouteFileError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    let not_fc = |message: String| RouteFileError::NotFeatureCollection {
        path: path.to_path_buf(),
        message,
    };
    let kind = root.get("type").and_then(Value::as_str);
    if kind != Some("FeatureCollection") {
        return Err(not_fc(format!(
            "not a GeoJSON FeatureCollection (its \"type\" is {}); a route is a FeatureCollection of {SUPPORTED} features",
            kind.map_or("missing".to_string(), |k| format!("\"{k}\""))
        )));
    }
    let features = root
        .get("features")
        .and_then(Value::as_array)
        .ok_or_else(|| not_fc("the FeatureCollection has no \"features\" array".into()))?;
    if features.is_empty() {
        return Err(not_fc(
            "the FeatureCollection is empty (a route needs at least one section)".into(),
        ));
    }
    let sections = features
        .iter()
        .enumerate()
        .map(|(i, f)| section(i, f))
        .collect::<Result<Vec<_>, _>>();
    sections
        .and_then(Route::new)
        .map_err(|source| RouteFileError::Feature {
            path: path.to_path_buf(),
            source,
        })
}

fn section(index: usize, f: &Value) -> Result<Section, RouteError> {
    let fail = |name: Option<&str>, message: String| RouteError {
        index,
        name: name.map(str::to_string),
        message,
    };
    let Some(obj) = f.as_object() else {
        return Err(fail(None, "not a JSON object".into()));
    };
    let props = obj.get("properties").and_then(Value::as_object);
    let name = props.and_then(|p| p.get("name"));
    let name = match name {
        Some(Value::String(s)) if !s.trim().is_empty() => s.as_str(),
        Some(Value::String(_)) => return Err(fail(None, "the \"name\" property is empty".into())),
        Some(v) => {
            return Err(fail(
                None,
                format!("the \"name\" property must be a string, not {v}"),
            ))
        }
        None => {
            return Err(fail(
                None,
                "no \"name\" property (each section needs a unique, non-empty name)".into(),
            ))
        }
    };
    let fail = |message: String| fail(Some(name), message);
    if obj.get("type").and_then(Value::as_str) != Some("Feature") {
        return Err(fail(
            "not a GeoJSON Feature (its \"type\" must be \"Feature\")".into(),
        ));
    }
    let props = props.expect("a name came from it");
    let label = match props.get("label") {
        None | Some(Value::Null) => name.to_string(),
        Some(Value::String(s)) if !s.trim().is_empty() => s.clone(),
        Some(v) => {
            return Err(fail(format!(
                "the \"label\" property must be a non-empty string, not {v}"
            )))
        }
    };
    let geometry = match obj.get("geometry") {
        Some(Value::Object(g)) => g,
        _ => return Err(fail(format!("no geometry (supported: {SUPPORTED})"))),
    };
    let kind = geometry.get("type").and_then(Value::as_str).unwrap_or("");
    let coords = geometry.get("coordinates");
    let shape = match kind {
        "Polygon" | "MultiPolygon" => {
            if props.get("width_m").is_some_and(|v| !v.is_null()) {
                return Err(fail(
                    "\"width_m\" (a corridor half-width) applies to LineString roads only, not to areas".into(),
                ));
            }
            let polys = if kind == "Polygon" {
                vec![polygon(coords, "").map_err(fail)?]
            } else {
                array(coords, "coordinates")
                    .map_err(fail)?
                    .iter()
                    .enumerate()
                    .map(|(k, p)| polygon(Some(p), &format!("polygon {k}: ")))
                    .collect::<Result<_, _>>()
                    .map_err(fail)?
            };
            Shape::Area(polys)
        }
        "LineString" => {
            let half_width_m = half_width(props).map_err(fail)?;
            let line = positions(coords, "").map_err(fail)?;
            Shape::Road { line, half_width_m }
        }
        "" => {
            return Err(fail(format!(
                "the geometry has no \"type\" (supported: {SUPPORTED})"
            )))
        }
        other => {
            return Err(fail(format!(
                "unsupported geometry type \"{other}\" (supported: {SUPPORTED})"
            )))
        }
    };
    Ok(Section {
        name: name.to_string(),
        label,
        shape,
    })
}

fn half_width(props: &Map<String, Value>) -> Result<f64, String> {
    match props.get("width_m") {
        None | Some(Value::Null) => Ok(DEFAULT_HALF_WIDTH_M),
        Some(v) => match v.as_f64() {
            Some(w) if w.is_finite() && w > 0.0 => Ok(w),
            _ => Err(format!(
                "\"width_m\" is the corridor half-width in metres (the distance either side of the line) and must be a number > 0, not {v}"
            )),
        },
    }
}

fn array<'a>(v: Option<&'a Value>, what: &str) -> Result<&'a Vec<Value>, String> {
    v.and_then(Value::as_array)
        .ok_or_else(|| format!("{what} must be an array"))
}

fn polygon(v: Option<&Value>, ctx: &str) -> Result<Polygon, String> {
    let rings = array(v, &format!("{ctx}the coordinates"))?;
    let mut rings = rings.iter().enumerate().map(|(r, ring)| {
        let what = if r == 0 {
            format!("{ctx}outer ring: ")
        } else {
            format!("{ctx}hole {}: ", r - 1)
        };
        positions(Some(ring), &what)
    });
    let exterior = rings
        .next()
        .ok_or_else(|| format!("{ctx}a polygon needs an outer ring"))??;
    Ok(Polygon {
        exterior,
        holes: rings.collect::<Result<_, _>>()?,
    })
}

/// A list of RFC 7946 positions, `[longitude, latitude, (altitude)]`.
fn positions(v: Option<&Value>, ctx: &str) -> Result<Vec<LatLon>, String> {
    let list = array(v, &format!("{ctx}the coordinates"))?;
    list.iter()
        .enumerate()
        .map(|(k, p)| {
            let nums: Option<Vec<f64>> = p.as_array().map(|a| a.iter().filter_map(Value::as_f64).collect());
            let n = p.as_array().map_or(0, Vec::len);
            let (lon, lat) = match nums.as_deref() {
                Some([lon, lat, ..]) if nums.as_ref().map(Vec::len) == Some(n) && n <= 3 => (*lon, *lat),
                _ => {
                    return Err(format!(
                        "{ctx}position {k} is {p}, not [longitude, latitude] or [longitude, latitude, altitude] numbers"
                    ))
                }
            };
            let ok = |lon: f64, lat: f64| (-180.0..=180.0).contains(&lon) && (-90.0..=90.0).contains(&lat);
            if !ok(lon, lat) {
                let hint = if ok(lat, lon) { " — longitude and latitude swapped?" } else { "" };
                return Err(format!(
                    "{ctx}position {k} [{lon}, {lat}] is out of range: RFC 7946 positions are [longitude, latitude], longitude in [-180, 180], latitude in [-90, 90]{hint}"
                ));
            }
            Ok(LatLon::new(lat, lon))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path() -> &'static Path {
        Path::new("routes/test.geojson")
    }

    const SQUARE: &str =
        "[[[11.0, 48.0], [11.001, 48.0], [11.001, 48.001], [11.0, 48.001], [11.0, 48.0]]]";

    fn fc(features: &[String]) -> String {
        format!(
            "{{\"type\": \"FeatureCollection\", \"features\": [{}]}}",
            features.join(",")
        )
    }

    fn feature(props: &str, geometry: &str) -> String {
        format!("{{\"type\": \"Feature\", \"properties\": {props}, \"geometry\": {geometry}}}")
    }

    fn poly(name: &str) -> String {
        feature(
            &format!("{{\"name\": \"{name}\"}}"),
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {SQUARE}}}"),
        )
    }

    fn refused(text: &str) -> String {
        let e = parse_route(text, path()).unwrap_err();
        let m = e.to_string();
        assert!(m.starts_with("route file routes/test.geojson: "), "{m}");
        m
    }

    #[test]
    fn reads_areas_and_roads() {
        let road = feature(
            "{\"name\": \"rural\", \"label\": \"country road\", \"width_m\": 4}",
            "{\"type\": \"LineString\", \"coordinates\": [[11.002, 48.0, 500], [11.004, 48.0]]}",
        );
        let multi = feature(
            "{\"name\": \"pave\"}",
            &format!("{{\"type\": \"MultiPolygon\", \"coordinates\": [{SQUARE}, [[[11.01, 48.0], [11.011, 48.0], [11.011, 48.001], [11.01, 48.0]]]]}}"),
        );
        let r = parse_route(&fc(&[poly("town"), road, multi]), path()).unwrap();
        let s = r.sections();
        assert_eq!((s[0].name.as_str(), s[0].label.as_str()), ("town", "town"));
        assert_eq!(s[1].label, "country road");
        assert_eq!(
            s[1].shape,
            Shape::Road {
                line: vec![LatLon::new(48.0, 11.002), LatLon::new(48.0, 11.004)],
                half_width_m: 4.0
            }
        );
        assert!(matches!(&s[2].shape, Shape::Area(p) if p.len() == 2));
        assert_eq!(r.locate(LatLon::new(48.0005, 11.0005)), Some(0));
        assert_eq!(r.locate(LatLon::new(48.00003, 11.003)), Some(1)); // 3.3 m off the line
        assert_eq!(r.locate(LatLon::new(48.00004, 11.003)), None); // 4.4 m
        assert_eq!(r.locate(LatLon::new(48.0002, 11.0108)), Some(2));
        // Default half-width 10 m.
        let road = feature(
            "{\"name\": \"r\"}",
            "{\"type\": \"LineString\", \"coordinates\": [[11.0, 48.0], [11.01, 48.0]]}",
        );
        let r = parse_route(&fc(&[road]), path()).unwrap();
        assert!(
            matches!(r.sections()[0].shape, Shape::Road { half_width_m, .. } if half_width_m == DEFAULT_HALF_WIDTH_M)
        );
    }

    #[test]
    fn refuses_not_a_feature_collection() {
        let m = refused("{\"type\": \"Feature\", \"properties\": {}, \"geometry\": null}");
        assert!(
            m.contains("not a GeoJSON FeatureCollection") && m.contains("\"Feature\""),
            "{m}"
        );
        let m = refused("[1, 2]");
        assert!(m.contains("not a GeoJSON FeatureCollection"), "{m}");
    }

    #[test]
    fn refuses_invalid_json_with_line_and_column() {
        let m = refused("{\"type\": \"FeatureCollection\",\n \"features\": [\n  {\"type\": }]}");
        assert!(
            m.contains("invalid JSON") && m.contains("line 3 column"),
            "{m}"
        );
    }

    #[test]
    fn refuses_empty_collection() {
        let m = refused(&fc(&[]));
        assert!(m.contains("empty"), "{m}");
    }

    #[test]
    fn refuses_a_feature_without_name() {
        let f = feature(
            "{\"label\": \"x\"}",
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {SQUARE}}}"),
        );
        let m = refused(&fc(&[poly("a"), f]));
        assert!(m.contains("feature 1: no \"name\" property"), "{m}");
        let f = feature(
            "null",
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {SQUARE}}}"),
        );
        assert!(refused(&fc(&[f])).contains("feature 0: no \"name\""));
        let f = feature(
            "{\"name\": 7}",
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {SQUARE}}}"),
        );
        assert!(refused(&fc(&[f])).contains("feature 0: the \"name\" property must be a string"));
    }

    #[test]
    fn refuses_duplicate_names() {
        let m = refused(&fc(&[poly("a"), poly("b"), poly("a")]));
        assert!(
            m.contains("feature 2 (a): duplicate name (feature 0 has it too)"),
            "{m}"
        );
    }

    #[test]
    fn refuses_a_self_intersecting_polygon() {
        let bow =
            "[[[11.0, 48.0], [11.001, 48.001], [11.001, 48.0], [11.0, 48.001], [11.0, 48.0]]]";
        let f = feature(
            "{\"name\": \"bow\"}",
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {bow}}}"),
        );
        let m = refused(&fc(&[poly("a"), f]));
        assert!(
            m.contains("feature 1 (bow): polygon 0's outer ring intersects itself"),
            "{m}"
        );
    }

    #[test]
    fn refuses_coordinates_out_of_range() {
        // Latitude first by mistake (lat 48, lon 200 is not; [48, 11] would be valid but
        // [11, 95] is not).
        let f = feature("{\"name\": \"swap\"}", "{\"type\": \"LineString\", \"coordinates\": [[11.0, 48.0], [95.0, 11.0], [11.0, 95.0]]}");
        let m = refused(&fc(&[f]));
        assert!(
            m.contains("feature 0 (swap): position 2 [11, 95] is out of range")
                && m.contains("swapped"),
            "{m}"
        );
        let f = feature(
            "{\"name\": \"far\"}",
            "{\"type\": \"LineString\", \"coordinates\": [[11.0, 48.0], [200.0, 100.0]]}",
        );
        let m = refused(&fc(&[f]));
        assert!(
            m.contains("feature 0 (far): position 1 [200, 100] is out of range")
                && !m.contains("swapped"),
            "{m}"
        );
    }

    #[test]
    fn refuses_unsupported_geometry() {
        for kind in ["Point", "MultiLineString", "GeometryCollection", "Circle"] {
            let f = feature(
                "{\"name\": \"p\"}",
                &format!("{{\"type\": \"{kind}\", \"coordinates\": [11.0, 48.0]}}"),
            );
            let m = refused(&fc(&[poly("a"), f]));
            assert!(
                m.contains(&format!("feature 1 (p): unsupported geometry type \"{kind}\" (supported: Polygon, MultiPolygon (areas) and LineString (roads))")),
                "{m}"
            );
        }
        let f = feature("{\"name\": \"n\"}", "null");
        assert!(refused(&fc(&[f])).contains("feature 0 (n): no geometry"));
    }

    #[test]
    fn refuses_bad_half_width_and_shapes() {
        for w in ["0", "-3", "\"wide\""] {
            let f = feature(
                &format!("{{\"name\": \"r\", \"width_m\": {w}}}"),
                "{\"type\": \"LineString\", \"coordinates\": [[11.0, 48.0], [11.01, 48.0]]}",
            );
            let m = refused(&fc(&[f]));
            assert!(
                m.contains("feature 0 (r): \"width_m\" is the corridor half-width"),
                "{m}"
            );
        }
        let f = feature(
            "{\"name\": \"a\", \"width_m\": 3}",
            &format!("{{\"type\": \"Polygon\", \"coordinates\": {SQUARE}}}"),
        );
        assert!(refused(&fc(&[f]))
            .contains("feature 0 (a): \"width_m\" (a corridor half-width) applies to LineString"));
        let f = feature("{\"name\": \"open\"}", "{\"type\": \"Polygon\", \"coordinates\": [[[11.0, 48.0], [11.001, 48.0], [11.001, 48.001], [11.0, 48.001]]]}");
        assert!(
            refused(&fc(&[f])).contains("feature 0 (open): polygon 0's outer ring is not closed")
        );
        let f = feature(
            "{\"name\": \"dot\"}",
            "{\"type\": \"LineString\", \"coordinates\": [[11.0, 48.0], [11.0, 48.0]]}",
        );
        assert!(refused(&fc(&[f]))
            .contains("feature 0 (dot): a road line needs at least 2 distinct positions"));
        let f = feature(
            "{\"name\": \"bad\"}",
            "{\"type\": \"LineString\", \"coordinates\": [[11.0, \"48\"], [11.0, 48.0]]}",
        );
        assert!(refused(&fc(&[f])).contains("feature 0 (bad): position 0 is [11.0,\"48\"]"));
    }

    #[test]
    fn read_route_file_names_a_missing_file() {
        let e = read_route_file(Path::new("/nonexistent/route.geojson")).unwrap_err();
        assert!(matches!(e, RouteFileError::Io { .. }));
        assert!(
            e.to_string()
                .starts_with("route file /nonexistent/route.geojson: "),
            "{e}"
        );
    }
}
