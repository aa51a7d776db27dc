//! Where the car is, for the evaluator: the input's GPS fixes and vehicle speed through the
//! core's [`Odometer`] (distance driven) and, with a route, its [`RouteTracker`] (which named
//! section the car is in).
//!
//! Times are the events' data times (`host_time_ns`, the samples' clock) in seconds from the
//! input's first position event, so the f64 keeps sub-µs resolution over a day. Per input:
//! [`Position::begin_input`] starts a new odometer and puts the car outside every section (a
//! segment never spans two inputs).

use crate::event::{Fix, Speed};
use crate::geo::LatLon;
use crate::route::{Odometer, OdometerConfig, Route, RouteChange, RouteTracker, TrackerConfig};

/// The longest stretch one fix is taken to cover in [`FixEffect::covered_s`], s: a 1 Hz
/// receiver covers its whole interval, a fix after an outage covers only this much of it.
pub const FIX_COVERS_S: f64 = 1.0;

/// What one fix did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixEffect {
    /// It passed the jump check (a rejected fix is flagged, not used).
    pub accepted: bool,
    /// A visit that expired before this fix (no fix for `max_outage_s` inside a section).
    pub lost: Option<RouteChange>,
    /// The section the car entered or left with this fix (route mode).
    pub change: Option<RouteChange>,
    /// Seconds of the drive this fix vouches for: the time since the previous accepted fix, at
    /// most [`FIX_COVERS_S`] (the sum over a segment, divided by its duration, is its
    /// `gps_fix_fraction`).
    pub covered_s: f64,
}

/// The car's position and distance over one input.
#[derive(Debug, Clone)]
pub struct Position {
    route: Option<Route>,
    tracker_cfg: TrackerConfig,
    tracker: Option<RouteTracker>,
    odometer: Odometer,
    /// Data time of the input's first position event, ns (the origin of the times).
    t0_ns: Option<i64>,
    last_fix_s: Option<f64>,
    /// An accepted fix or a speed reading was seen in this input: distances are known.
    has_distance: bool,
    /// Route mode: the data time (ns) after which a missing fix is an outage; `i64::MAX` when
    /// the car is in no section (one compare per sample).
    outage_deadline_ns: i64,
}

impl Position {
    /// Position tracking with an optional route (route segmentation) whose visits end after
    /// `max_outage_s` without a fix.
    pub fn new(route: Option<Route>, max_outage_s: f64) -> Self {
        let tracker_cfg = TrackerConfig {
            max_outage_s,
            ..TrackerConfig::default()
        };
        let tracker = route.clone().map(|r| RouteTracker::new(r, tracker_cfg));
        Position {
            route,
            tracker_cfg,
            tracker,
            odometer: Odometer::new(OdometerConfig::default()),
            t0_ns: None,
            last_fix_s: None,
            has_distance: false,
            outage_deadline_ns: i64::MAX,
        }
    }

    /// The route's sections, when there is a route.
    pub fn route(&self) -> Option<&Route> {
        self.route.as_ref()
    }

    /// A new input: distance from zero, the car in no section until its first fix.
    pub fn begin_input(&mut self) {
        *self = Position::new(self.route.take(), self.tracker_cfg.max_outage_s);
    }

    fn time_s(&mut self, host_time_ns: i64) -> f64 {
        let t0 = *self.t0_ns.get_or_insert(host_time_ns);
        (host_time_ns.saturating_sub(t0)) as f64 * 1e-9
    }

    /// A GPS fix.
    pub fn fix(&mut self, f: &Fix) -> FixEffect {
        let t = self.time_s(f.host_time_ns);
        let p = LatLon {
            lat_deg: f.lat_deg,
            lon_deg: f.lon_deg,
        };
        let accepted = self.odometer.push_fix(t, p, f.speed_mps, f.hdop);
        let (lost, change) = match self.tracker.as_mut() {
            Some(tr) => {
                let out = tr.push_fix(t, p, f.speed_mps);
                self.outage_deadline_ns = match tr.current() {
                    Some(_) if out.accepted => f
                        .host_time_ns
                        .saturating_add((self.tracker_cfg.max_outage_s * 1e9).ceil() as i64),
                    Some(_) => self.outage_deadline_ns,
                    None => i64::MAX,
                };
                (out.lost, out.change)
            }
            None => (None, None),
        };
        let mut covered_s = 0.0;
        if accepted {
            self.has_distance = true;
            if let Some(last) = self.last_fix_s {
                covered_s = (t - last).clamp(0.0, FIX_COVERS_S);
            }
            self.last_fix_s = Some(t);
        }
        FixEffect {
            accepted,
            lost,
            change,
            covered_s,
        }
    }

    /// A vehicle-speed reading.
    pub fn speed(&mut self, s: &Speed) {
        let t = self.time_s(s.host_time_ns);
        self.odometer.push_speed(t, s.speed_mps);
        self.has_distance = true;
    }

    /// Distance driven in this input so far, m; `None` while no fix or speed came.
    pub fn distance_m(&self) -> Option<f64> {
        self.has_distance.then(|| self.odometer.distance_m())
    }

    /// Whether any accepted fix came in this input.
    pub fn has_fix(&self) -> bool {
        self.last_fix_s.is_some()
    }

    /// Route mode, per sample: whether the car is in a section, so that an outage can end its
    /// visit (the common case outside route mode: one compare, `false`).
    #[inline(always)]
    pub fn outage_armed(&self) -> bool {
        self.outage_deadline_ns != i64::MAX
    }

    /// Whether the outage check is due at this data time.
    #[inline(always)]
    pub fn outage_due(&self, host_time_ns: i64) -> bool {
        host_time_ns > self.outage_deadline_ns
    }

    /// The visit that ended for want of fixes ([`RouteChange::Lost`]), once it is due.
    #[cold]
    pub fn check_outage(&mut self, host_time_ns: i64) -> Option<RouteChange> {
        self.outage_deadline_ns = i64::MAX;
        let t = self.time_s(host_time_ns);
        self.tracker.as_mut()?.check_outage(t)
    }

    /// Name and road label of section `index` of the route.
    pub fn section(&self, index: usize) -> Option<(&str, &str)> {
        let s = self.route.as_ref()?.sections().get(index)?;
        Some((s.name.as_str(), s.label.as_str()))
    }
}

/// A segment's GPS track for the report's map, bounded: at most [`Track::MAX_POINTS`]
/// positions, evenly thinned (every fix while it fits; then every 2nd, 4th, … fix), and the
/// segment's last fix always kept.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    points: Vec<(f64, f64)>,
    stride: usize,
    seen: usize,
    last: Option<(f64, f64)>,
}

impl Track {
    /// Points kept per segment at most.
    pub const MAX_POINTS: usize = 512;

    /// An accepted fix (latitude, longitude in degrees).
    pub fn push(&mut self, lat_deg: f64, lon_deg: f64) {
        let stride = self.stride.max(1);
        if self.seen % stride == 0 {
            if self.points.len() == Self::MAX_POINTS {
                // Keep every other point (fix 0, 2·stride, 4·stride, …) and thin twice as much.
                let kept: Vec<_> = self.points.iter().copied().step_by(2).collect();
                self.points = kept;
                self.stride = stride * 2;
            }
            if self.seen % self.stride.max(1) == 0 {
                self.points.push((lat_deg, lon_deg));
            }
        }
        self.seen += 1;
        self.last = Some((lat_deg, lon_deg));
    }

    /// The kept positions in order, the last fix included.
    pub fn points(&self) -> Vec<(f64, f64)> {
        let mut p = self.points.clone();
        if let Some(l) = self.last {
            if p.last() != Some(&l) {
                p.push(l);
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_is_bounded_evenly_thinned_and_keeps_its_ends() {
        for n in [1usize, 10, 512, 513, 5000, 100_000] {
            let mut t = Track::default();
            for i in 0..n {
                t.push(i as f64, 0.0);
            }
            let p = t.points();
            assert!(p.len() <= Track::MAX_POINTS + 1, "{n}: {}", p.len());
            assert_eq!(p[0].0, 0.0);
            assert_eq!(p.last().unwrap().0, (n - 1) as f64);
            // Even steps between the kept fixes (but the last).
            let steps: Vec<f64> = p.windows(2).map(|w| w[1].0 - w[0].0).collect();
            if steps.len() > 2 {
                let s0 = steps[0];
                assert!(steps[..steps.len() - 1].iter().all(|&s| s == s0), "{n}");
                assert!(p.len() > Track::MAX_POINTS / 2 || n <= Track::MAX_POINTS);
            }
        }
    }
}
