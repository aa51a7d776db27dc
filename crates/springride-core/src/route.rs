//! A route of named sections (areas and road corridors), the tracker that turns GPS fixes into
//! entering and leaving them, and the odometer.
//!
//! Geometry is in a [`LocalFrame`] about the centre of the route's bounding box (see its error
//! bound); containment in an area is exact in longitude/latitude, corridor widths carry the
//! frame's metric error (≤ 0.2 % over 20 km).

use crate::geo::{
    haversine_m, in_corridor, point_in_rings, ring_self_intersection, rings_intersect, BoundingBox,
    LatLon, LocalFrame, Polygon, Xy,
};

/// A named section of the route.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// Unique in the route.
    pub name: String,
    /// The road label (Table 2, the design decision); several sections may share one.
    pub label: String,
    pub shape: Shape,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Polygon / MultiPolygon: each polygon an outer ring plus holes (lat/lon rings).
    Area(Vec<Polygon>),
    /// A road: the corridor within `half_width_m` of the line, between the perpendiculars at
    /// the projections of its first and last vertex (no end caps).
    Road {
        line: Vec<LatLon>,
        half_width_m: f64,
    },
}

/// A route refused: which section (index in the list, as in the file) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct RouteError {
    pub index: usize,
    pub name: Option<String>,
    pub message: String,
}

impl std::fmt::Display for RouteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.name {
            Some(n) => write!(f, "feature {} ({n}): {}", self.index, self.message),
            None => write!(f, "feature {}: {}", self.index, self.message),
        }
    }
}

/// A section projected into the route's frame, for [`Route::locate`].
#[derive(Debug, Clone)]
enum Planar {
    /// Polygons, each its rings (outer first) and its box.
    Area(Vec<(Vec<Vec<Xy>>, BoundingBox)>),
    Road {
        line: Vec<Xy>,
        half_width_m: f64,
    },
}

/// Validated sections, with their planar shapes.
#[derive(Debug, Clone)]
pub struct Route {
    sections: Vec<Section>,
    frame: LocalFrame,
    planar: Vec<(Planar, BoundingBox)>,
}

fn err(index: usize, s: &Section, message: impl Into<String>) -> RouteError {
    RouteError {
        index,
        name: (!s.name.is_empty()).then(|| s.name.clone()),
        message: message.into(),
    }
}

fn check_ring(index: usize, s: &Section, what: &str, ring: &[LatLon]) -> Result<(), RouteError> {
    if ring.len() < 4 {
        return Err(err(
            index,
            s,
            format!(
                "{what} has {} positions (a closed ring needs ≥ 4)",
                ring.len()
            ),
        ));
    }
    if ring.first() != ring.last() {
        return Err(err(
            index,
            s,
            format!("{what} is not closed (its first and last positions differ)"),
        ));
    }
    Ok(())
}

fn coords(s: &Section) -> Vec<LatLon> {
    match &s.shape {
        Shape::Area(polys) => polys
            .iter()
            .flat_map(|p| p.exterior.iter().chain(p.holes.iter().flatten()))
            .copied()
            .collect(),
        Shape::Road { line, .. } => line.clone(),
    }
}

impl Route {
    /// Validates: ≥ 1 section; names non-empty and unique; every position in range (latitude
    /// [−90, 90], longitude [−180, 180]); rings closed with ≥ 4 positions, simple (no
    /// self-intersection), the rings of one polygon not touching each other, each hole inside
    /// the outer ring and in no other hole; lines with ≥ 2 distinct vertices; `half_width_m`
    /// finite and > 0. The polygons of one area may overlap (their union is the area).
    pub fn new(sections: Vec<Section>) -> Result<Route, RouteError> {
        if sections.is_empty() {
            return Err(RouteError {
                index: 0,
                name: None,
                message: "the route has no sections".into(),
            });
        }
        let mut all = Vec::new();
        for (i, s) in sections.iter().enumerate() {
            if s.name.trim().is_empty() {
                return Err(err(i, s, "the name is empty"));
            }
            if let Some(j) = sections[..i].iter().position(|o| o.name == s.name) {
                return Err(err(
                    i,
                    s,
                    format!("duplicate name (feature {j} has it too)"),
                ));
            }
            let c = coords(s);
            if let Some(p) = c.iter().find(|p| !p.is_valid()) {
                return Err(err(
                    i,
                    s,
                    format!(
                        "position out of range: latitude {} longitude {} (latitude must be in [-90, 90], longitude in [-180, 180])",
                        p.lat_deg, p.lon_deg
                    ),
                ));
            }
            match &s.shape {
                Shape::Area(polys) => {
                    if polys.is_empty() {
                        return Err(err(i, s, "the area has no polygon"));
                    }
                    for (k, p) in polys.iter().enumerate() {
                        check_ring(i, s, &format!("polygon {k}'s outer ring"), &p.exterior)?;
                        for (h, r) in p.holes.iter().enumerate() {
                            check_ring(i, s, &format!("polygon {k}'s hole {h}"), r)?;
                        }
                    }
                }
                Shape::Road { line, half_width_m } => {
                    if !(half_width_m.is_finite() && *half_width_m > 0.0) {
                        return Err(err(i, s, format!("the corridor half-width must be finite and > 0 m, not {half_width_m}")));
                    }
                    if line.len() < 2 || line.iter().all(|p| *p == line[0]) {
                        return Err(err(i, s, "a road line needs at least 2 distinct positions"));
                    }
                }
            }
            all.extend(c);
        }
        let (lo, hi) = all.iter().fold(
            (
                LatLon::new(f64::INFINITY, f64::INFINITY),
                LatLon::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
            ),
            |(lo, hi), p| {
                (
                    LatLon::new(lo.lat_deg.min(p.lat_deg), lo.lon_deg.min(p.lon_deg)),
                    LatLon::new(hi.lat_deg.max(p.lat_deg), hi.lon_deg.max(p.lon_deg)),
                )
            },
        );
        let frame = LocalFrame::new(LatLon::new(
            0.5 * (lo.lat_deg + hi.lat_deg),
            0.5 * (lo.lon_deg + hi.lon_deg),
        ));
        let xy = |r: &[LatLon]| -> Vec<Xy> { r.iter().map(|&p| frame.to_xy_m(p)).collect() };
        let mut planar = Vec::with_capacity(sections.len());
        for (i, s) in sections.iter().enumerate() {
            let shape = match &s.shape {
                Shape::Area(polys) => {
                    let mut out = Vec::with_capacity(polys.len());
                    for (k, p) in polys.iter().enumerate() {
                        let mut rings = vec![xy(&p.exterior)];
                        rings.extend(p.holes.iter().map(|h| xy(h)));
                        for (h, r) in rings.iter().enumerate() {
                            if let Some((a, b)) = ring_self_intersection(r) {
                                let what = if h == 0 {
                                    "outer ring".to_string()
                                } else {
                                    format!("hole {}", h - 1)
                                };
                                return Err(err(i, s, format!("polygon {k}'s {what} intersects itself (edges {a} and {b}, or fewer than 3 distinct positions)")));
                            }
                        }
                        for a in 0..rings.len() {
                            for b in a + 1..rings.len() {
                                if rings_intersect(&rings[a], &rings[b]) {
                                    return Err(err(i, s, format!("polygon {k}: rings {a} and {b} (0 = outer) cross or touch")));
                                }
                            }
                        }
                        // Rings do not touch, so one vertex tells inside from outside.
                        for h in 1..rings.len() {
                            let v = rings[h][0];
                            if !point_in_rings(v, &rings[..1]) {
                                return Err(err(
                                    i,
                                    s,
                                    format!(
                                        "polygon {k}'s hole {} is not inside its outer ring",
                                        h - 1
                                    ),
                                ));
                            }
                            if let Some(o) = (1..rings.len())
                                .find(|&o| o != h && point_in_rings(v, &rings[o..=o]))
                            {
                                return Err(err(
                                    i,
                                    s,
                                    format!(
                                        "polygon {k}'s hole {} lies inside its hole {}",
                                        h - 1,
                                        o - 1
                                    ),
                                ));
                            }
                        }
                        let bb =
                            BoundingBox::of(rings[0].iter().copied(), 0.0).expect("≥ 4 positions");
                        out.push((rings, bb));
                    }
                    let bb = BoundingBox::of(out.iter().flat_map(|(_, b)| [b.min, b.max]), 0.0)
                        .expect("≥ 1 polygon");
                    (Planar::Area(out), bb)
                }
                Shape::Road { line, half_width_m } => {
                    let mut l: Vec<Xy> = Vec::with_capacity(line.len());
                    for p in xy(line) {
                        if l.last() != Some(&p) {
                            l.push(p);
                        }
                    }
                    let bb =
                        BoundingBox::of(l.iter().copied(), *half_width_m).expect("≥ 2 positions");
                    (
                        Planar::Road {
                            line: l,
                            half_width_m: *half_width_m,
                        },
                        bb,
                    )
                }
            };
            planar.push(shape);
        }
        Ok(Route {
            sections,
            frame,
            planar,
        })
    }

    pub fn sections(&self) -> &[Section] {
        &self.sections
    }

    /// The plane the route's geometry is tested in.
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// Is `p` in section `index`?
    pub fn contains(&self, index: usize, p: LatLon) -> bool {
        self.contains_xy(index, self.frame.to_xy_m(p))
    }

    fn contains_xy(&self, index: usize, q: Xy) -> bool {
        let (shape, bb) = &self.planar[index];
        if !bb.contains(q) {
            return false;
        }
        match shape {
            Planar::Area(polys) => polys
                .iter()
                .any(|(rings, b)| b.contains(q) && point_in_rings(q, rings)),
            Planar::Road { line, half_width_m } => in_corridor(q, line, *half_width_m),
        }
    }

    /// The section containing `p`. Sections may overlap (a corridor through an area, a junction
    /// of two roads): the first in file order wins, so put the more specific section first.
    /// Cost: one projection, then per section a bounding-box test and, inside the box, an
    /// O(vertices) point-in-polygon or corridor test.
    pub fn locate(&self, p: LatLon) -> Option<usize> {
        let q = self.frame.to_xy_m(p);
        (0..self.planar.len()).find(|&i| self.contains_xy(i, q))
    }
}

/// Plausibility limits of the [`RouteTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Longest gap between accepted fixes inside a section that the last fix bridges, s (5).
    pub max_outage_s: f64,
    /// Fastest plausible motion, m/s (83.4 = 300 km/h).
    pub max_speed_mps: f64,
    /// Added to the distance a fix may move (GPS noise), m (30).
    pub jump_tolerance_m: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            max_outage_s: 5.0,
            max_speed_mps: 83.4,
            jump_tolerance_m: 30.0,
        }
    }
}

/// Rejects fixes that moved further than the car can: a fix at t is accepted when its distance
/// from the last accepted fix (at t₀) is ≤ max(v_max·(t − t₀), v·(t − t₀)) + tolerance, with v
/// the receiver's speed when it reports one. Time going backwards, non-finite or out-of-range
/// positions are rejected too; the first valid fix is accepted. As the allowance grows with
/// the time since the last accepted fix, a wrong first fix is outgrown in
/// (error − tolerance)/v_max seconds (1 km: 12 s).
#[derive(Debug, Clone, PartialEq)]
pub struct JumpFilter {
    max_speed_mps: f64,
    tolerance_m: f64,
    last: Option<(f64, LatLon)>,
}

impl JumpFilter {
    pub fn new(max_speed_mps: f64, tolerance_m: f64) -> Self {
        JumpFilter {
            max_speed_mps,
            tolerance_m,
            last: None,
        }
    }

    /// Accept (and remember) or reject the fix.
    pub fn accept(&mut self, t_s: f64, p: LatLon, speed_mps: Option<f64>) -> bool {
        if !t_s.is_finite() || !p.is_valid() {
            return false;
        }
        if let Some((t0, p0)) = self.last {
            let dt = t_s - t0;
            if dt < 0.0 {
                return false;
            }
            let v = speed_mps.filter(|v| v.is_finite()).map_or(0.0, f64::abs);
            let allowed = self.max_speed_mps.max(v) * dt + self.tolerance_m;
            if haversine_m(p0, p) > allowed {
                return false;
            }
        }
        self.last = Some((t_s, p));
        true
    }

    /// The last accepted fix (time, position).
    pub fn last(&self) -> Option<(f64, LatLon)> {
        self.last
    }
}

/// What a fix or an outage did to the section the car is in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RouteChange {
    /// The car entered `section` (from outside, from another section, or back after a
    /// [`Lost`](RouteChange::Lost)); `lap` counts its visits, from 1.
    Enter { section: usize, lap: u32 },
    /// The car left its section for outside every section.
    Leave,
    /// No accepted fix for more than `max_outage_s` while in `section`; the visit ends at the
    /// last accepted fix, at `since_s`.
    Lost { section: usize, since_s: f64 },
}

/// The result of [`RouteTracker::push_fix`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixOutcome {
    /// Whether the fix passed the jump check (a rejected fix changes nothing).
    pub accepted: bool,
    pub change: Option<RouteChange>,
    /// A [`Lost`](RouteChange::Lost) that expired before this fix when
    /// [`RouteTracker::check_outage`] was not called in between (it comes before `change`).
    pub lost: Option<RouteChange>,
}

/// Follows the car through the route's sections, fix by fix.
///
/// * A visit opens at the first accepted fix inside a section ([`RouteChange::Enter`]) and
///   closes at the first accepted fix outside it ([`RouteChange::Leave`], or `Enter` of the
///   next section when the car goes straight from one into another): a crossing is detected at
///   the first fix beyond the boundary, so its time resolution is one fix interval.
/// * Each visit is its own lap, counted per section across the drive (1, 2, …).
/// * A gap in the accepted fixes of at most `max_outage_s` inside a section keeps the car there
///   (the last fix bridges it); a longer one ends the visit ([`RouteChange::Lost`]), and the next
///   accepted fix inside a section is an `Enter` with a new lap: the cut visit is not continued,
///   so no segment spans a stretch whose position is unknown.
/// * A rejected fix ([`JumpFilter`]) changes nothing.
#[derive(Debug, Clone)]
pub struct RouteTracker {
    route: Route,
    cfg: TrackerConfig,
    jumps: JumpFilter,
    current: Option<usize>,
    laps: Vec<u32>,
    /// Time of the last accepted fix + `max_outage_s` while in a section, else +∞.
    deadline_s: f64,
    last_fix_s: f64,
}

impl RouteTracker {
    pub fn new(route: Route, cfg: TrackerConfig) -> Self {
        let laps = vec![0; route.sections().len()];
        RouteTracker {
            route,
            cfg,
            jumps: JumpFilter::new(cfg.max_speed_mps, cfg.jump_tolerance_m),
            current: None,
            laps,
            deadline_s: f64::INFINITY,
            last_fix_s: f64::NAN,
        }
    }

    pub fn route(&self) -> &Route {
        &self.route
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// A fix at t_s (seconds on one monotonic clock, the caller's). Rejects a jump: further from the last accepted fix than max(max_speed_mps·dt, speed-based bound)+jump_tolerance_m.
    pub fn push_fix(&mut self, t_s: f64, p: LatLon, speed_mps: Option<f64>) -> FixOutcome {
        if !self.jumps.accept(t_s, p, speed_mps) {
            return FixOutcome {
                accepted: false,
                change: None,
                lost: None,
            };
        }
        let lost = self.check_outage(t_s);
        self.last_fix_s = t_s;
        let here = self.route.locate(p);
        let change = if here == self.current {
            None
        } else {
            self.current = here;
            match here {
                Some(s) => {
                    self.laps[s] += 1;
                    Some(RouteChange::Enter {
                        section: s,
                        lap: self.laps[s],
                    })
                }
                None => Some(RouteChange::Leave),
            }
        };
        self.deadline_s = if self.current.is_some() {
            t_s + self.cfg.max_outage_s
        } else {
            f64::INFINITY
        };
        FixOutcome {
            accepted: true,
            change,
            lost,
        }
    }

    /// Called by the evaluator on every sample (must be an f64 compare in the common case, no allocation): reports Lost when no accepted fix came for more than max_outage_s while inside a section.
    #[inline]
    pub fn check_outage(&mut self, t_s: f64) -> Option<RouteChange> {
        if t_s <= self.deadline_s {
            return None;
        }
        self.lost()
    }

    #[cold]
    fn lost(&mut self) -> Option<RouteChange> {
        self.deadline_s = f64::INFINITY;
        let section = self.current.take()?;
        Some(RouteChange::Lost {
            section,
            since_s: self.last_fix_s,
        })
    }

    /// The section the car is in.
    pub fn current(&self) -> Option<usize> {
        self.current
    }

    /// Visits of each section so far.
    pub fn laps(&self) -> &[u32] {
        &self.laps
    }
}

/// Limits of the [`Odometer`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometerConfig {
    /// A vehicle-speed reading at most this old drives the distance, s (1).
    pub speed_fresh_s: f64,
    /// A fix whose receiver speed is below this is stationary, m/s (0.5).
    pub min_speed_mps: f64,
    /// Without receiver speed: the least move from the anchor that counts, m (3) …
    pub min_step_m: f64,
    /// … or this times the HDOP, m (2.5), whichever is larger.
    pub hdop_step_m: f64,
    /// Jump check, as in [`TrackerConfig`] (83.4 m/s, 30 m).
    pub max_speed_mps: f64,
    pub jump_tolerance_m: f64,
}

impl Default for OdometerConfig {
    fn default() -> Self {
        let t = TrackerConfig::default();
        OdometerConfig {
            speed_fresh_s: 1.0,
            min_speed_mps: 0.5,
            min_step_m: 3.0,
            hdop_step_m: 2.5,
            max_speed_mps: t.max_speed_mps,
            jump_tolerance_m: t.jump_tolerance_m,
        }
    }
}

/// Distance driven, from vehicle speed or GPS fixes. The jitter filter:
///
/// * While a vehicle-speed reading is fresh (≤ `speed_fresh_s` old) the distance is the
///   trapezoidal integral of that speed, ½(v₀ + v₁)(t₁ − t₀) between successive readings at most
///   `speed_fresh_s` apart (|v|: reversing adds distance), and fixes add nothing (they only move
///   the anchor).
/// * Otherwise each fix accepted by the [`JumpFilter`] adds the haversine distance from the
///   anchor (the last fix that counted) and becomes the anchor, when it moved: its receiver
///   speed is ≥ `min_speed_mps`, or, where the receiver reports no speed, it lies more than
///   max(`min_step_m`, `hdop_step_m`·HDOP) from the anchor. A stationary car's jitter never
///   moves the anchor, so it adds nothing; creeping below the threshold is counted as the
///   straight line when the car moves again.
///
/// White position noise of σ per fix adds about σ²/step to each step (a bias, not averaged
/// away): real receivers' noise at 1–20 Hz is strongly correlated between fixes and adds far
/// less.
#[derive(Debug, Clone)]
pub struct Odometer {
    cfg: OdometerConfig,
    jumps: JumpFilter,
    distance_m: f64,
    speed: Option<(f64, f64)>,
    anchor: Option<LatLon>,
}

impl Odometer {
    pub fn new(cfg: OdometerConfig) -> Self {
        Odometer {
            cfg,
            jumps: JumpFilter::new(cfg.max_speed_mps, cfg.jump_tolerance_m),
            distance_m: 0.0,
            speed: None,
            anchor: None,
        }
    }

    /// A GPS fix; returns whether the jump check accepted it (as the tracker's, for the same
    /// fixes and limits).
    pub fn push_fix(
        &mut self,
        t_s: f64,
        p: LatLon,
        speed_mps: Option<f64>,
        hdop: Option<f64>,
    ) -> bool {
        if !self.jumps.accept(t_s, p, speed_mps) {
            return false;
        }
        let fresh = self
            .speed
            .is_some_and(|(t0, _)| t_s - t0 <= self.cfg.speed_fresh_s);
        let Some(anchor) = self.anchor.filter(|_| !fresh) else {
            self.anchor = Some(p);
            return true;
        };
        let d = haversine_m(anchor, p);
        let moved = match speed_mps.filter(|v| v.is_finite()) {
            Some(v) => v.abs() >= self.cfg.min_speed_mps,
            None => {
                let h = hdop.filter(|h| h.is_finite() && *h > 0.0).unwrap_or(0.0);
                d > self.cfg.min_step_m.max(self.cfg.hdop_step_m * h)
            }
        };
        if moved {
            self.distance_m += d;
            self.anchor = Some(p);
        }
        true
    }

    /// A vehicle-speed reading (CAN), m/s.
    pub fn push_speed(&mut self, t_s: f64, speed_mps: f64) {
        if !t_s.is_finite() || !speed_mps.is_finite() {
            return;
        }
        let v = speed_mps.abs();
        if let Some((t0, v0)) = self.speed {
            let dt = t_s - t0;
            if dt < 0.0 {
                return;
            }
            if dt <= self.cfg.speed_fresh_s {
                self.distance_m += 0.5 * (v0 + v) * dt;
            }
        }
        self.speed = Some((t_s, v));
    }

    /// Total distance so far, m (never decreases).
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }
}

impl Default for Odometer {
    fn default() -> Self {
        Odometer::new(OdometerConfig::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const O: LatLon = LatLon {
        lat_deg: 48.0,
        lon_deg: 11.0,
    };

    fn frame() -> LocalFrame {
        LocalFrame::new(O)
    }

    fn ll(x: f64, y: f64) -> LatLon {
        frame().to_lat_lon(x, y)
    }

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<LatLon> {
        vec![ll(x0, y0), ll(x1, y0), ll(x1, y1), ll(x0, y1), ll(x0, y0)]
    }

    fn area(name: &str, ring: Vec<LatLon>) -> Section {
        Section {
            name: name.into(),
            label: name.into(),
            shape: Shape::Area(vec![Polygon {
                exterior: ring,
                holes: vec![],
            }]),
        }
    }

    /// Three sections along the x axis: A [0, 100] (an area), B a road from x = 100 to 200
    /// (half-width 10), a gap, C [300, 400] with a hole [330, 370]².
    fn route() -> Route {
        let c = Section {
            name: "C".into(),
            label: "pave".into(),
            shape: Shape::Area(vec![Polygon {
                exterior: rect(300.0, -50.0, 400.0, 50.0),
                holes: vec![rect(330.0, -20.0, 370.0, 20.0)],
            }]),
        };
        let b = Section {
            name: "B".into(),
            label: "rural".into(),
            shape: Shape::Road {
                line: vec![ll(100.0, 0.0), ll(200.0, 0.0)],
                half_width_m: 10.0,
            },
        };
        Route::new(vec![area("A", rect(0.0, -50.0, 100.0, 50.0)), b, c]).unwrap()
    }

    /// Independent reference: which section holds (x, y), from the rectangles above.
    fn truth(x: f64, y: f64) -> Option<usize> {
        if (0.0..=100.0).contains(&x) && y.abs() <= 50.0 {
            Some(0)
        } else if (100.0..=200.0).contains(&x) && y.abs() <= 10.0 {
            Some(1)
        } else if (300.0..=400.0).contains(&x)
            && y.abs() <= 50.0
            && !((330.0..=370.0).contains(&x) && y.abs() <= 20.0)
        {
            Some(2)
        } else {
            None
        }
    }

    #[test]
    fn validation() {
        let e = Route::new(vec![]).unwrap_err();
        assert!(e.to_string().contains("no sections"), "{e}");
        let e = Route::new(vec![
            area("A", rect(0.0, 0.0, 1.0, 1.0)),
            area("A", rect(5.0, 0.0, 6.0, 1.0)),
        ])
        .unwrap_err();
        assert_eq!((e.index, e.name.as_deref()), (1, Some("A")));
        assert!(
            e.to_string().starts_with("feature 1 (A): duplicate name"),
            "{e}"
        );
        let e = Route::new(vec![area("", rect(0.0, 0.0, 1.0, 1.0))]).unwrap_err();
        assert_eq!(e.to_string(), "feature 0: the name is empty");
        let mut r = rect(0.0, 0.0, 1.0, 1.0);
        r[1].lat_deg = 91.0;
        assert!(Route::new(vec![area("x", r)])
            .unwrap_err()
            .message
            .contains("out of range"));
        let mut r = rect(0.0, 0.0, 1.0, 1.0);
        r.pop();
        assert!(Route::new(vec![area("x", r)])
            .unwrap_err()
            .message
            .contains("not closed"));
        let holed = |hole: Vec<LatLon>| Section {
            name: "h".into(),
            label: "h".into(),
            shape: Shape::Area(vec![Polygon {
                exterior: rect(0.0, 0.0, 10.0, 10.0),
                holes: vec![hole, rect(1.0, 1.0, 2.0, 2.0)],
            }]),
        };
        assert!(Route::new(vec![holed(rect(4.0, 4.0, 6.0, 6.0))]).is_ok());
        let e = Route::new(vec![holed(rect(20.0, 4.0, 26.0, 6.0))]).unwrap_err();
        assert!(
            e.message.contains("hole 0 is not inside its outer ring"),
            "{e}"
        );
        let e = Route::new(vec![holed(rect(0.5, 0.5, 3.0, 3.0))]).unwrap_err();
        assert!(e.message.contains("hole 1 lies inside its hole 0"), "{e}");
        let e = Route::new(vec![holed(rect(1.5, 1.5, 3.0, 3.0))]).unwrap_err();
        assert!(
            e.message
                .contains("rings 1 and 2 (0 = outer) cross or touch"),
            "{e}"
        );
        let bow = vec![
            ll(0.0, 0.0),
            ll(10.0, 10.0),
            ll(10.0, 0.0),
            ll(0.0, 10.0),
            ll(0.0, 0.0),
        ];
        assert!(Route::new(vec![area("x", bow)])
            .unwrap_err()
            .message
            .contains("intersects itself"));
        let road = |line: Vec<LatLon>, w: f64| Section {
            name: "r".into(),
            label: "r".into(),
            shape: Shape::Road {
                line,
                half_width_m: w,
            },
        };
        assert!(
            Route::new(vec![road(vec![ll(0.0, 0.0), ll(0.0, 0.0)], 5.0)])
                .unwrap_err()
                .message
                .contains("2 distinct")
        );
        for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(Route::new(vec![road(vec![ll(0.0, 0.0), ll(9.0, 0.0)], w)])
                .unwrap_err()
                .message
                .contains("half-width"));
        }
    }

    #[test]
    fn locate_against_reference_and_overlap_rule() {
        let r = route();
        let f = *r.frame();
        for i in 0..=500 {
            for j in -70..=70 {
                let (x, y) = (i as f64 - 50.0 + 0.37, j as f64 + 0.29);
                // r's frame is not `frame()`: go through lat/lon.
                let p = ll(x, y);
                let near = [0.0, 100.0, 200.0, 300.0, 330.0, 370.0, 400.0]
                    .iter()
                    .any(|b| (x - b).abs() < 0.01)
                    || [10.0, 20.0, 50.0]
                        .iter()
                        .any(|b| (y.abs() - b).abs() < 0.01);
                if !near {
                    assert_eq!(r.locate(p), truth(x, y), "({x}, {y}) {:?}", f.to_xy_m(p));
                }
            }
        }
        // Overlap: a road through an area belongs to whichever comes first.
        let a = area("A", rect(0.0, -50.0, 100.0, 50.0));
        let b = Section {
            name: "B".into(),
            label: "B".into(),
            shape: Shape::Road {
                line: vec![ll(-50.0, 0.0), ll(150.0, 0.0)],
                half_width_m: 5.0,
            },
        };
        let ab = Route::new(vec![a.clone(), b.clone()]).unwrap();
        let ba = Route::new(vec![b, a]).unwrap();
        assert_eq!(ab.locate(ll(50.0, 1.0)), Some(0));
        assert_eq!(ba.locate(ll(50.0, 1.0)), Some(0));
        assert_eq!(ab.locate(ll(120.0, 1.0)), Some(1));
        assert_eq!(ba.locate(ll(50.0, 30.0)), Some(1));
    }

    /// Drive the x axis back and forth at 10 Hz, 15 m/s: every change the tracker reports is
    /// where the reference `truth` changes between successive fixes, laps counted per section.
    #[test]
    fn tracker_crossings_and_laps_against_reference() {
        let mut t = RouteTracker::new(route(), TrackerConfig::default());
        let (mut expected, mut got) = (Vec::new(), Vec::new());
        let mut laps = [0u32; 3];
        let mut prev = None;
        for k in 0..2000 {
            let ts = k as f64 * 0.1;
            // a triangle wave between x = −20 and 420 (15 m/s), y = 3 m (in B's corridor).
            let s = (ts * 15.0) % 880.0;
            let x = -20.0 + if s < 440.0 { s } else { 880.0 - s } + 0.013;
            let here = truth(x, 3.0);
            if here != prev {
                expected.push(match here {
                    Some(i) => {
                        laps[i] += 1;
                        RouteChange::Enter {
                            section: i,
                            lap: laps[i],
                        }
                    }
                    None => RouteChange::Leave,
                });
                prev = here;
            }
            assert_eq!(t.check_outage(ts), None);
            let out = t.push_fix(ts, ll(x, 3.0), Some(15.0));
            assert!(out.accepted && out.lost.is_none());
            got.extend(out.change);
            assert_eq!(t.current(), here);
        }
        assert_eq!(got, expected);
        // The hole in C splits it: A B C C per pass (and back), about 4.5 passes in 200 s.
        assert!(laps[2] >= 8 && laps[0] >= 4, "{laps:?}");
        assert_eq!(t.laps(), &laps);
    }

    #[test]
    fn outage_bridged_or_lost_and_jumps_rejected() {
        let cfg = TrackerConfig::default();
        let mut t = RouteTracker::new(route(), cfg);
        assert_eq!(
            t.push_fix(0.0, ll(10.0, 0.0), None).change,
            Some(RouteChange::Enter { section: 0, lap: 1 })
        );
        // 4.9 s without a fix, samples every ms: bridged.
        for k in 1..=4900 {
            assert_eq!(t.check_outage(k as f64 * 1e-3), None);
        }
        let o = t.push_fix(4.9, ll(20.0, 0.0), None);
        assert_eq!((o.accepted, o.change), (true, None));
        // 5.1 s: Lost at the first sample past 5 s, once.
        let mut lost = Vec::new();
        for k in 4901..=10_000 {
            lost.extend(t.check_outage(k as f64 * 1e-3));
        }
        assert_eq!(
            lost,
            vec![RouteChange::Lost {
                section: 0,
                since_s: 4.9
            }]
        );
        assert_eq!(t.current(), None);
        // Back: a new lap of the same section.
        assert_eq!(
            t.push_fix(10.0, ll(30.0, 0.0), None).change,
            Some(RouteChange::Enter { section: 0, lap: 2 })
        );
        // A jump 1 km away 0.1 s later: rejected, nothing changes (8.34 + 30 m allowed).
        let o = t.push_fix(10.1, ll(30.0, 1000.0), None);
        assert_eq!((o.accepted, o.change, t.current()), (false, None, Some(0)));
        // A fix within the allowance is taken: 35 m in 0.1 s (≤ 38.34 m).
        assert!(t.push_fix(10.1, ll(65.0, 0.0), None).accepted);
        // A receiver speed above v_max widens the allowance: 100 m in 1 s at 120 m/s.
        assert!(!t.clone().push_fix(11.1, ll(65.0, 120.0), None).accepted);
        assert!(
            t.clone()
                .push_fix(11.1, ll(65.0, 120.0), Some(120.0))
                .accepted
        );
        // Time going backwards, non-finite or out-of-range positions: rejected.
        assert!(!t.push_fix(9.0, ll(65.0, 0.0), None).accepted);
        assert!(!t.push_fix(12.0, LatLon::new(f64::NAN, 0.0), None).accepted);
        assert!(!t.push_fix(12.0, LatLon::new(95.0, 0.0), None).accepted);
        // A long gap without check_outage: the Lost comes with the next fix.
        let o = t.push_fix(30.0, ll(70.0, 0.0), None);
        assert_eq!(
            o.lost,
            Some(RouteChange::Lost {
                section: 0,
                since_s: 10.1
            })
        );
        assert_eq!(o.change, Some(RouteChange::Enter { section: 0, lap: 3 }));
        // Outside: no deadline.
        assert_eq!(
            t.push_fix(31.0, ll(70.0, 80.0), None).change,
            Some(RouteChange::Leave)
        );
        assert_eq!(t.check_outage(1e9), None);
    }

    /// A deterministic N(0, 1) stream (Box–Muller over a 64-bit LCG).
    struct Gauss(u64);
    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    #[test]
    fn odometer_circle_of_known_length() {
        // Three laps of a circle of radius 200 m at 12 m/s, 10 Hz, receiver speed reported;
        // noise: a slow AR(1) wander (σ 1 m, τ 20 s, as GPS errors are correlated) plus 2 cm white.
        let (r, v) = (200.0, 12.0);
        let length = 3.0 * 2.0 * std::f64::consts::PI * r;
        let n = (length / v * 10.0).round() as usize;
        let mut g = Gauss(7);
        let (mut ex, mut ey) = (0.0, 0.0);
        let a = (-0.1f64 / 20.0).exp();
        let s = (1.0 - a * a).sqrt();
        let mut odo = Odometer::default();
        for k in 0..=n {
            let th = k as f64 * 0.1 * v / r;
            ex = a * ex + s * g.next();
            ey = a * ey + s * g.next();
            let (x, y) = (
                r * th.cos() + ex + 0.02 * g.next(),
                r * th.sin() + ey + 0.02 * g.next(),
            );
            assert!(odo.push_fix(k as f64 * 0.1, ll(x, y), Some(v), Some(0.9)));
        }
        let rel = (odo.distance_m() - length) / length;
        assert!(
            rel.abs() < 0.005,
            "{} m vs {length} m ({rel:+.4})",
            odo.distance_m()
        );
        // Without receiver speed (the min-step rule), exact positions: chords of ≥ 3 m, within 0.1 %.
        let mut odo = Odometer::default();
        for k in 0..=n {
            let th = k as f64 * 0.1 * v / r;
            odo.push_fix(
                k as f64 * 0.1,
                ll(r * th.cos(), r * th.sin()),
                None,
                Some(0.8),
            );
        }
        assert!(
            ((odo.distance_m() - length) / length).abs() < 0.001,
            "{}",
            odo.distance_m()
        );
    }

    #[test]
    fn odometer_stationary_and_jumps() {
        // 10 min parked at 10 Hz. White jitter σ 1.5 m with receiver speed ~0.1 m/s: nothing.
        // Without speed, HDOP 1, σ 0.6 m per axis: only moves beyond max(3, 2.5) m from the
        // anchor count (a 0.2 % chance per fix from a central anchor): ≤ 20 m in 10 min, under
        // 1 % of the jitter's raw path (about 4.5 km).
        let mut g = Gauss(3);
        let (mut with_speed, mut without) = (Odometer::default(), Odometer::default());
        let (mut raw, mut prev) = (0.0, None);
        for k in 0..6000 {
            let p = ll(1.5 * g.next(), 1.5 * g.next());
            with_speed.push_fix(k as f64 * 0.1, p, Some(0.1 * g.next().abs()), Some(1.0));
            let p = ll(0.6 * g.next(), 0.6 * g.next());
            without.push_fix(k as f64 * 0.1, p, None, Some(1.0));
            raw += prev.map_or(0.0, |q| haversine_m(q, p));
            prev = Some(p);
        }
        assert_eq!(with_speed.distance_m(), 0.0);
        assert!(
            without.distance_m() < 20.0 && without.distance_m() < 0.01 * raw,
            "{} of {raw}",
            without.distance_m()
        );
        // A straight 1004 m at 20 m/s with a 500 m jump every 7th fix: the jumps are not counted.
        let mut odo = Odometer::default();
        let mut rejected = 0;
        for k in 0..=502 {
            let x = k as f64 * 2.0;
            let y = if k % 7 == 3 { 500.0 } else { 0.0 };
            if !odo.push_fix(k as f64 * 0.1, ll(x, y), Some(20.0), None) {
                rejected += 1;
            }
        }
        assert_eq!(rejected, (0..=502).filter(|k| k % 7 == 3).count());
        assert!(
            (odo.distance_m() - 1004.0).abs() < 0.01,
            "{}",
            odo.distance_m()
        );
    }

    #[test]
    fn odometer_speed_integration() {
        // v(t) = 10 + 5 sin(0.5 t) at 100 Hz for 60 s: ∫ = 600 + 10 (1 − cos 30); trapezoid error
        // ≤ T·h²·max|v''|/12 = 60·1e-4·1.25/12 < 1e-3 m. Fixes meanwhile (far off) add nothing.
        let mut odo = Odometer::default();
        for k in 0..=6000 {
            let t = k as f64 * 0.01;
            odo.push_speed(t, 10.0 + 5.0 * (0.5 * t).sin());
            if k % 10 == 5 {
                odo.push_fix(t, ll(t * 3.0, 0.0), Some(3.0), None);
            }
        }
        let exact = 600.0 + 10.0 * (1.0 - 30f64.cos());
        assert!(
            (odo.distance_m() - exact).abs() < 1e-3,
            "{} vs {exact}",
            odo.distance_m()
        );
        // The speed stops: fixes take over from the last one seen.
        let d0 = odo.distance_m();
        for k in 1..=20 {
            let t = 60.0 + k as f64 * 0.1;
            odo.push_fix(t, ll(180.0 + k as f64 * 1.0, 0.0), Some(10.0), None);
        }
        // Fixes 60.1 … 61.0 are within 1 s of the last reading (t = 60): nothing; 61.1 … 62.0
        // count from the anchor at 61.0: 10 m.
        assert!(
            (odo.distance_m() - d0 - 10.0).abs() < 1e-6,
            "{}",
            odo.distance_m() - d0
        );
    }
}
