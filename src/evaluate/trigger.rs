//! Triggers (`[[trigger]]`): a signal computed per accelerometer sample, watched by the
//! core's [`Trigger`] (pre/post-time, extension, holdoff; the exact semantics are in
//! [`springride_core::trigger`]). The daemon turns a firing into a snapshot file, an
//! `/events` annotation and, with `alarm = true`, an alarm.
//!
//! Signals (`signal = …`), all on the samples' data time:
//! - `abs_accel_mps2`: `|az|` of the sample as recorded — the dynamic acceleration, gravity
//!   removed (the project's `az` is the lower arm's dynamic acceleration, as the quarter car
//!   takes it: `core::quarter_car`, `core::road`);
//! - `running_aw_mps2`: the 1 s linear running r.m.s. of the Wk-weighted **measured** `az`
//!   (ISO 2631-1 §6.3.1 eq. 2, the quantity whose maximum is the MTVV; the core's
//!   `iso2631::RideEvaluator`). It is the signal at the sensor (the control arm), not the
//!   sprung mass of a variant that the evaluator's a_w and MTVV are of: a trigger watches what
//!   was measured, independent of the variant grid (and costs one Wk filter per sample);
//! - `speed_kmh`: the latest vehicle speed (`[speed]`, else a fix's speed), held between
//!   readings; unknown (never fires) before the first;
//! - `damage_rate_per_s` (with `variant`, the spring stiffness in N/mm, and optionally
//!   `damping_ns_per_m`, default the first damper): the running damage rate of that variant of
//!   the grid (`analysis.stiffness_n_per_mm` × `analysis.damping_ns_per_m`): the Miner damage
//!   of the half cycles counted within the last [`DAMAGE_RATE_WINDOW_S`] of data, divided by
//!   that window, 1/s. A half cycle is the force range between two successive reversals of
//!   the variant's spring force (reversals gated by `analysis.hysteresis_n`, as the rainflow
//!   counter's), its damage `0.5 / N_f` of the evaluator's strain-life curve (the core's
//!   quarter car of the variant → spring force → stress map → strain-life, SWT/Neuber by
//!   default). Half cycles, not rainflow's closed cycles: a running rate must see a decaying
//!   ring-down at once, which rainflow keeps in its residue. Run on the measured `az` for
//!   this trigger alone (one scalar quarter car and a compare per sample, a strain-life
//!   evaluation per reversal; only when such a trigger exists).

use serde::{Deserialize, Serialize};
use springride_core::iso2631::{RideEvaluator, Weighting};
use springride_core::quarter_car::QuarterCar;
use springride_core::rainflow::Cycle;
use springride_core::strain_life::StrainLife;
use springride_core::trigger::{Condition, Trigger, TriggerEdge, TriggerTiming};

use super::analysis::AnalysisConfig;
use crate::event::{Sample, SourceEvent};
use crate::field_error::FieldError;

/// The window of `damage_rate_per_s`, s of data.
pub const DAMAGE_RATE_WINDOW_S: f64 = 1.0;

/// One `[[trigger]]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerConfig {
    /// Unique; names the snapshot files (`<vehicle>_<UTC>_<name>.mcap`): letters, digits,
    /// `-`, `_`.
    pub name: String,
    /// `abs_accel_mps2`, `running_aw_mps2`, `speed_kmh`, `damage_rate_per_s` (with
    /// `variant`).
    pub signal: String,
    /// Fires while `signal > above` (exactly one of `above`, `below`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub above: Option<f64>,
    /// Fires while `signal < below`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub below: Option<f64>,
    /// The snapshot starts this long before the firing, s (≤ `recorder.snapshot_buffer_s`).
    #[serde(default = "default_pre_s")]
    pub pre_s: f64,
    /// The snapshot ends this long after the condition last held, s; extended while it holds
    /// again within it.
    #[serde(default = "default_post_s")]
    pub post_s: f64,
    /// No new firing within this time after a firing's post-time ends, s.
    #[serde(default = "default_holdoff_s")]
    pub holdoff_s: f64,
    /// Also a warning in the log, live, and in the active alarms until the firing ends.
    #[serde(default)]
    pub alarm: bool,
    /// The variant (spring stiffness, N/mm, one of `analysis.stiffness_n_per_mm`) of
    /// `damage_rate_per_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<f64>,
    /// Its damper (one of `analysis.damping_ns_per_m`; default the first), N·s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_ns_per_m: Option<f64>,
}

fn default_pre_s() -> f64 {
    2.0
}
fn default_post_s() -> f64 {
    3.0
}
fn default_holdoff_s() -> f64 {
    10.0
}

/// What a trigger watches (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriggerSignal {
    AbsAccel,
    RunningAw,
    Speed,
    DamageRate,
}

impl TriggerSignal {
    /// The config's name.
    pub fn name(self) -> &'static str {
        match self {
            TriggerSignal::AbsAccel => "abs_accel_mps2",
            TriggerSignal::RunningAw => "running_aw_mps2",
            TriggerSignal::Speed => "speed_kmh",
            TriggerSignal::DamageRate => "damage_rate_per_s",
        }
    }
}

impl TriggerConfig {
    /// Check the table; `at` is its index (errors name `trigger[at].<field>`);
    /// `buffer_s` the ring's span (`recorder.snapshot_buffer_s`).
    pub fn validate(&self, at: usize, buffer_s: f64) -> Result<TriggerSignal, FieldError> {
        let err = |f: &str, m: String| FieldError::new(format!("trigger[{at}].{f}"), m);
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(err(
                "name",
                format!(
                    "{:?}: must be non-empty ASCII letters, digits, '-' or '_' (it names files)",
                    self.name
                ),
            ));
        }
        let signal = match self.signal.as_str() {
            "abs_accel_mps2" => TriggerSignal::AbsAccel,
            "running_aw_mps2" => TriggerSignal::RunningAw,
            "speed_kmh" => TriggerSignal::Speed,
            "damage_rate_per_s" => TriggerSignal::DamageRate,
            other => {
                return Err(err(
                    "signal",
                    format!(
                        "{other:?}: must be abs_accel_mps2, running_aw_mps2, speed_kmh or \
                         damage_rate_per_s"
                    ),
                ))
            }
        };
        if signal == TriggerSignal::DamageRate {
            if self.variant.is_none() {
                return Err(err(
                    "variant",
                    "damage_rate_per_s needs variant = a spring stiffness of \
                     analysis.stiffness_n_per_mm, N/mm"
                        .into(),
                ));
            }
        } else if self.variant.is_some() {
            return Err(err(
                "variant",
                "only for signal = \"damage_rate_per_s\"".into(),
            ));
        } else if self.damping_ns_per_m.is_some() {
            return Err(err(
                "damping_ns_per_m",
                "only for signal = \"damage_rate_per_s\"".into(),
            ));
        }
        match (self.above, self.below) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(err("above", "give exactly one of above, below".into()))
            }
            (Some(x), None) if !x.is_finite() => {
                return Err(err("above", format!("{x} must be finite")))
            }
            (None, Some(x)) if !x.is_finite() => {
                return Err(err("below", format!("{x} must be finite")))
            }
            _ => {}
        }
        for (f, v) in [
            ("pre_s", self.pre_s),
            ("post_s", self.post_s),
            ("holdoff_s", self.holdoff_s),
        ] {
            if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                return Err(err(f, format!("{v} must be in [0, 3600] s")));
            }
        }
        if self.pre_s > buffer_s {
            return Err(err(
                "pre_s",
                format!(
                    "{} s reaches back further than the snapshot ring holds \
                     (recorder.snapshot_buffer_s = {buffer_s} s)",
                    self.pre_s
                ),
            ));
        }
        Ok(signal)
    }

    /// `damage_rate_per_s`: the quarter car of its variant of `analysis`'s grid (errors name
    /// `trigger[at].variant` / `.damping_ns_per_m` when the grid has no such variant).
    fn variant_car(
        &self,
        at: usize,
        analysis: &AnalysisConfig,
    ) -> Result<springride_core::quarter_car::QuarterCarParams, FieldError> {
        let err = |f: &str, m: String| FieldError::new(format!("trigger[{at}].{f}"), m);
        // The grid's own value: a variant is identified by its index, not a float compare.
        let find = |grid: &[f64], v: f64| {
            grid.iter()
                .position(|&g| (g - v).abs() <= 1e-9 * g.abs().max(1.0))
                .map(|i| grid[i])
        };
        let k = self.variant.unwrap_or(f64::NAN);
        let k = find(&analysis.stiffness_n_per_mm, k).ok_or_else(|| {
            err(
                "variant",
                format!(
                    "{k} N/mm is not a variant of analysis.stiffness_n_per_mm {:?}",
                    analysis.stiffness_n_per_mm
                ),
            )
        })?;
        let c = match self.damping_ns_per_m {
            None => analysis
                .damping_ns_per_m
                .first()
                .copied()
                .unwrap_or(f64::NAN),
            Some(c) => find(&analysis.damping_ns_per_m, c).ok_or_else(|| {
                err(
                    "damping_ns_per_m",
                    format!(
                        "{c} N·s/m is not a damper of analysis.damping_ns_per_m {:?}",
                        analysis.damping_ns_per_m
                    ),
                )
            })?,
        };
        Ok(analysis.quarter_car(k, c))
    }

    fn condition(&self) -> Condition {
        match (self.above, self.below) {
            (Some(x), _) => Condition::Above(x),
            (None, Some(x)) => Condition::Below(x),
            (None, None) => Condition::Above(f64::INFINITY),
        }
    }
}

/// Every trigger's config checked, names unique, a `damage_rate_per_s` variant in
/// `analysis`'s grid (see [`TriggerConfig::validate`]).
pub fn validate_triggers(
    triggers: &[TriggerConfig],
    buffer_s: f64,
    analysis: &AnalysisConfig,
) -> Result<(), FieldError> {
    for (i, t) in triggers.iter().enumerate() {
        if t.validate(i, buffer_s)? == TriggerSignal::DamageRate {
            t.variant_car(i, analysis)?;
        }
        if triggers[..i].iter().any(|u| u.name == t.name) {
            return Err(FieldError::new(
                format!("trigger[{i}].name"),
                format!(
                    "{:?} is used by an earlier trigger: names must be unique",
                    t.name
                ),
            ));
        }
    }
    Ok(())
}

/// A trigger's edge on the samples' data time (ns since the Unix epoch).
#[derive(Debug, Clone, PartialEq)]
pub enum TriggerFiring {
    /// Trigger `index` fired at the sample at `time_ns` with `value`; its snapshot window
    /// starts at `window_start_ns` (`time − pre_s`).
    Start {
        index: usize,
        time_ns: i64,
        value: f64,
        window_start_ns: i64,
    },
    /// Its firing is over (the condition last held at `end_ns`): the window is
    /// `[window_start_ns, window_end_ns]` = `[start − pre_s, end + post_s]`.
    End {
        index: usize,
        start_ns: i64,
        end_ns: i64,
        peak: f64,
        window_start_ns: i64,
        window_end_ns: i64,
    },
}

struct Watched {
    signal: TriggerSignal,
    trigger: Trigger,
    /// `damage_rate_per_s`: its variant's chain.
    damage: Option<Box<DamageRate>>,
}

/// `damage_rate_per_s` of one variant (see the module doc): `(D(t) − D(t − window)) /
/// window`, `D` the Miner damage of the half cycles counted so far (before the first full
/// window, `D(t − window)` is 0).
struct DamageRate {
    car: QuarterCar,
    life: StrainLife,
    stress_per_newton_mpa: f64,
    hysteresis_n: f64,
    /// The last reversal, the running extreme since it and the direction (+1 rising, −1
    /// falling, 0 before the first range beyond the hysteresis: `lo`/`hi` so far).
    turn: f64,
    extreme: f64,
    dir: i8,
    lo: f64,
    hi: f64,
    damage: f64,
    /// `D` at each of the window's last samples (a ring; `at` the oldest).
    ring: Vec<f64>,
    at: usize,
    window_s: f64,
}

impl DamageRate {
    /// A half cycle from reversal `from` to `to` (N) into `damage`.
    fn half_cycle(&mut self, from: f64, to: f64) {
        let k = self.stress_per_newton_mpa;
        let (a, b) = (k * from, k * to);
        self.damage += self.life.damage(&Cycle {
            range: (a - b).abs(),
            mean: 0.5 * (a + b),
            count: 0.5,
            from: a,
            to: b,
        });
    }

    /// The spring force `f`: a half cycle when it confirms a reversal.
    #[inline]
    fn force(&mut self, f: f64) {
        if !f.is_finite() {
            return;
        }
        let h = self.hysteresis_n;
        match self.dir {
            1 if f > self.extreme => self.extreme = f,
            1 if self.extreme - f > h => {
                let (from, to) = (self.turn, self.extreme);
                (self.turn, self.extreme, self.dir) = (to, f, -1);
                self.half_cycle(from, to);
            }
            -1 if f < self.extreme => self.extreme = f,
            -1 if f - self.extreme > h => {
                let (from, to) = (self.turn, self.extreme);
                (self.turn, self.extreme, self.dir) = (to, f, 1);
                self.half_cycle(from, to);
            }
            0 => {
                self.lo = self.lo.min(f);
                self.hi = self.hi.max(f);
                if self.hi - self.lo > h {
                    // The first range: from the other extreme towards this one.
                    if f >= self.hi {
                        (self.turn, self.extreme, self.dir) = (self.lo, f, 1);
                    } else {
                        (self.turn, self.extreme, self.dir) = (self.hi, f, -1);
                    }
                }
            }
            _ => {}
        }
    }

    #[inline]
    fn push(&mut self, az_mps2: f64) -> f64 {
        let f = self.car.push(az_mps2).spring_force_n;
        self.force(f);
        let d = self.damage;
        let old = std::mem::replace(&mut self.ring[self.at], d);
        self.at += 1;
        if self.at == self.ring.len() {
            self.at = 0;
        }
        (d - old) / self.window_s
    }
}

/// The configured triggers and the signals they need, fed per event.
pub struct TriggerSet {
    configs: Vec<TriggerConfig>,
    watched: Vec<Watched>,
    /// The Wk filter and running r.m.s. (only if a trigger watches `running_aw_mps2`).
    aw: Option<RideEvaluator>,
    /// The latest speed, km/h (NaN before the first).
    speed_kmh: f64,
    /// The first sample's data time: trigger times are seconds since it.
    t0_ns: Option<i64>,
}

impl TriggerSet {
    /// Triggers for validated `configs` at the accelerometer's `sample_rate_hz`; `analysis`:
    /// the variants and fatigue chain of `damage_rate_per_s`.
    pub fn new(
        configs: &[TriggerConfig],
        analysis: &AnalysisConfig,
        sample_rate_hz: f64,
    ) -> Result<Self, FieldError> {
        let mut watched = Vec::with_capacity(configs.len());
        for (i, c) in configs.iter().enumerate() {
            let signal = c.validate(i, f64::INFINITY)?;
            let timing = TriggerTiming {
                pre_s: c.pre_s,
                post_s: c.post_s,
                holdoff_s: c.holdoff_s,
            };
            let damage = if signal == TriggerSignal::DamageRate {
                let p = c.variant_car(i, analysis)?;
                let field = |m: String| FieldError::new(format!("trigger[{i}].variant"), m);
                let car = QuarterCar::new(&p, sample_rate_hz)
                    .map_err(|e| field(format!("the variant's quarter car: {e}")))?;
                let fp = analysis.fatigue();
                let life = StrainLife::new(&fp.material, fp.life_model, fp.local_model)
                    .map_err(|e| field(format!("the strain-life curve: {e}")))?;
                let n = ((DAMAGE_RATE_WINDOW_S * sample_rate_hz).round() as usize).max(1);
                Some(Box::new(DamageRate {
                    car,
                    life,
                    stress_per_newton_mpa: fp.stress_map.stress_per_newton_mpa(),
                    hysteresis_n: fp.hysteresis_n,
                    turn: 0.0,
                    extreme: 0.0,
                    dir: 0,
                    lo: f64::INFINITY,
                    hi: f64::NEG_INFINITY,
                    damage: 0.0,
                    ring: vec![0.0; n],
                    at: 0,
                    window_s: DAMAGE_RATE_WINDOW_S,
                }))
            } else {
                None
            };
            watched.push(Watched {
                signal,
                trigger: Trigger::new(c.condition(), timing),
                damage,
            });
        }
        let aw = if watched.iter().any(|w| w.signal == TriggerSignal::RunningAw) {
            Some(
                RideEvaluator::new(Weighting::Wk, sample_rate_hz).map_err(|e| {
                    FieldError::new(
                        "trigger",
                        format!("running_aw_mps2 at {sample_rate_hz} Hz: {e}"),
                    )
                })?,
            )
        } else {
            None
        };
        Ok(TriggerSet {
            configs: configs.to_vec(),
            watched,
            aw,
            speed_kmh: f64::NAN,
            t0_ns: None,
        })
    }

    /// No triggers configured.
    pub fn is_empty(&self) -> bool {
        self.watched.is_empty()
    }

    /// Trigger `index`'s config.
    pub fn config(&self, index: usize) -> &TriggerConfig {
        &self.configs[index]
    }

    /// Trigger `index`'s signal.
    pub fn signal(&self, index: usize) -> TriggerSignal {
        self.watched[index].signal
    }

    /// An accelerometer sample (its data time `host_time_ns`) or a speed/fix reading: the
    /// edges it causes are appended to `out`.
    #[inline]
    pub fn push_event(&mut self, ev: &SourceEvent, out: &mut Vec<TriggerFiring>) {
        if self.watched.is_empty() {
            return;
        }
        match ev {
            SourceEvent::Sample(s) => self.push_sample(s, out),
            SourceEvent::Speed(s) => {
                self.speed_kmh = s.speed_mps * 3.6;
                self.advance(s.host_time_ns, out);
            }
            SourceEvent::Fix(f) => {
                if let Some(v) = f.speed_mps {
                    self.speed_kmh = v * 3.6;
                }
                self.advance(f.host_time_ns, out);
            }
            _ => {}
        }
    }

    /// A speed or fix at its own data time (recorded at it): firings whose window is over by
    /// then end first, so the event is not in their snapshot. (Markers, diagnostics, results
    /// and metrics are recorded at the latest sample's time.)
    fn advance(&mut self, time_ns: i64, out: &mut Vec<TriggerFiring>) {
        let Some(t0) = self.t0_ns else { return };
        let time_s = (time_ns - t0) as f64 * 1e-9;
        for (index, w) in self.watched.iter_mut().enumerate() {
            if let Some(e) = w.trigger.advance(time_s) {
                out.push(firing(index, e, t0, w.trigger.timing().pre_s));
            }
        }
    }

    fn push_sample(&mut self, s: &Sample, out: &mut Vec<TriggerFiring>) {
        let t0 = *self.t0_ns.get_or_insert(s.host_time_ns);
        let time_s = (s.host_time_ns - t0) as f64 * 1e-9;
        let aw = self.aw.as_mut().map_or(f64::NAN, |a| {
            a.push(s.az_mps2);
            a.running_rms_mps2()
        });
        for (index, w) in self.watched.iter_mut().enumerate() {
            let value = match w.signal {
                TriggerSignal::AbsAccel => s.az_mps2.abs(),
                TriggerSignal::RunningAw => aw,
                TriggerSignal::Speed => self.speed_kmh,
                TriggerSignal::DamageRate => {
                    w.damage.as_mut().map_or(f64::NAN, |d| d.push(s.az_mps2))
                }
            };
            if let Some(e) = w.trigger.push(time_s, value) {
                out.push(firing(index, e, t0, w.trigger.timing().pre_s));
            }
        }
    }

    /// The end of the input: every firing in progress ends.
    pub fn finish(&mut self, out: &mut Vec<TriggerFiring>) {
        let t0 = self.t0_ns.unwrap_or(0);
        for (index, w) in self.watched.iter_mut().enumerate() {
            if let Some(e) = w.trigger.finish() {
                out.push(firing(index, e, t0, w.trigger.timing().pre_s));
            }
        }
    }
}

/// An edge on the trigger's clock (s since `t0_ns`) as data time, ns.
fn firing(index: usize, e: TriggerEdge, t0_ns: i64, pre_s: f64) -> TriggerFiring {
    let ns = |t_s: f64| t0_ns + (t_s * 1e9).round() as i64;
    match e {
        TriggerEdge::Start { time_s, value } => TriggerFiring::Start {
            index,
            time_ns: ns(time_s),
            value,
            window_start_ns: ns(time_s - pre_s),
        },
        TriggerEdge::End {
            start_s,
            end_s,
            peak,
            window_start_s,
            window_end_s,
        } => TriggerFiring::End {
            index,
            start_ns: ns(start_s),
            end_ns: ns(end_s),
            peak,
            window_start_ns: ns(window_start_s),
            window_end_ns: ns(window_end_s),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use std::path::Path;

    const OK: &str = "[[trigger]]\nname = \"a\"\nsignal = \"abs_accel_mps2\"\nabove = 30.0\n";

    /// The field a config's validation names, or `None` when it validates.
    fn error_field(text: &str) -> Option<String> {
        let cfg: Config = toml::from_str(text).unwrap();
        cfg.validate().err().map(|e| e.field)
    }

    #[test]
    fn defaults_and_a_valid_trigger() {
        let cfg: Config = toml::from_str(OK).unwrap();
        cfg.validate().unwrap();
        let t = &cfg.triggers[0];
        assert_eq!(
            (t.pre_s, t.post_s, t.holdoff_s, t.alarm),
            (2.0, 3.0, 10.0, false)
        );
        assert!(Config::from_toml(OK, Path::new("t.toml")).is_ok());
    }

    #[test]
    fn config_errors_name_the_field() {
        let second = |body: &str| format!("{OK}[[trigger]]\nname = \"b\"\n{body}");
        for (text, field) in [
            (
                second("signal = \"abs_accel_mps2\"\nabove = 1.0\nbelow = 2.0\n"),
                "trigger[1].above",
            ),
            (second("signal = \"abs_accel_mps2\"\n"), "trigger[1].above"),
            (
                second("signal = \"abs_accel_mps2\"\nbelow = nan\n"),
                "trigger[1].below",
            ),
            (
                second("signal = \"jerk\"\nabove = 1.0\n"),
                "trigger[1].signal",
            ),
            (
                second("signal = \"damage_rate_per_s\"\nabove = 1.0\n"),
                "trigger[1].variant",
            ),
            (
                second("signal = \"damage_rate_per_s\"\nvariant = 21.0\nabove = 1.0\n"),
                "trigger[1].variant",
            ),
            (
                second(
                    "signal = \"damage_rate_per_s\"\nvariant = 20.0\ndamping_ns_per_m = 999.0\n\
                     above = 1.0\n",
                ),
                "trigger[1].damping_ns_per_m",
            ),
            (
                second("signal = \"speed_kmh\"\ndamping_ns_per_m = 999.0\nabove = 1.0\n"),
                "trigger[1].damping_ns_per_m",
            ),
            (
                second("signal = \"speed_kmh\"\nvariant = 20.0\nabove = 1.0\n"),
                "trigger[1].variant",
            ),
            (
                second("signal = \"speed_kmh\"\nabove = 1.0\npost_s = -1.0\n"),
                "trigger[1].post_s",
            ),
            (
                second("signal = \"speed_kmh\"\nabove = 1.0\nholdoff_s = inf\n"),
                "trigger[1].holdoff_s",
            ),
            (
                second("signal = \"speed_kmh\"\nabove = 1.0\npre_s = 61.0\n"),
                "trigger[1].pre_s",
            ),
            (
                format!("{OK}[[trigger]]\nname = \"a\"\nsignal = \"speed_kmh\"\nbelow = 5.0\n"),
                "trigger[1].name",
            ),
            (
                format!("{OK}[[trigger]]\nname = \"a b\"\nsignal = \"speed_kmh\"\nbelow = 5.0\n"),
                "trigger[1].name",
            ),
            (
                "[recorder]\nmode = \"snapshot\"\nsnapshot_buffer_s = 0.0\n".to_string(),
                "recorder.snapshot_buffer_s",
            ),
        ] {
            assert_eq!(error_field(&text).as_deref(), Some(field), "{text}");
        }
        // A ring of 0 s in continuous mode: no trigger may reach back.
        let t = format!("[recorder]\nsnapshot_buffer_s = 0.0\n{OK}");
        assert_eq!(error_field(&t).as_deref(), Some("trigger[0].pre_s"));
        assert_eq!(error_field(&format!("{t}pre_s = 0.0\n")), None);
        // Unknown keys are refused by serde.
        assert!(toml::from_str::<Config>(&format!("{OK}treshold = 1.0\n")).is_err());
    }

    #[test]
    fn speed_is_unknown_until_the_first_reading_then_held() {
        let cfg = TriggerConfig {
            name: "slow".into(),
            signal: "speed_kmh".into(),
            above: None,
            below: Some(20.0),
            pre_s: 0.0,
            post_s: 0.0,
            holdoff_s: 0.0,
            alarm: false,
            variant: None,
            damping_ns_per_m: None,
        };
        let mut set = TriggerSet::new(&[cfg], &AnalysisConfig::default(), 1000.0).unwrap();
        let mut out = Vec::new();
        let sample = |ms: i64| {
            SourceEvent::Sample(Sample {
                seq: ms as u64,
                daq_time_us: None,
                host_time_ns: ms * 1_000_000,
                mono_time_ns: 0,
                az_mps2: 0.0,
                ax_mps2: None,
                ay_mps2: None,
            })
        };
        for ms in 0..100 {
            set.push_event(&sample(ms), &mut out);
        }
        assert!(out.is_empty(), "unknown speed never fires");
        set.push_event(
            &SourceEvent::Speed(crate::event::Speed {
                host_time_ns: 100_000_000,
                speed_mps: 5.0,
            }),
            &mut out,
        );
        for ms in 100..200 {
            set.push_event(&sample(ms), &mut out);
        }
        assert_eq!(out.len(), 1, "{out:?}");
        assert!(
            matches!(out[0], TriggerFiring::Start { index: 0, time_ns: 100_000_000, value, window_start_ns: 100_000_000 } if (value - 18.0).abs() < 1e-9),
            "{out:?}"
        );
    }

    #[test]
    fn damage_rate_is_zero_at_rest_and_fires_on_a_bump() {
        let text = format!(
            "{OK}[[trigger]]\nname = \"hammered\"\nsignal = \"damage_rate_per_s\"\n\
             variant = 20.0\nabove = 0.0\npre_s = 0.0\npost_s = 0.5\nholdoff_s = 0.0\n"
        );
        let cfg: Config = toml::from_str(&text).unwrap();
        cfg.validate().unwrap();
        let mut set = TriggerSet::new(&cfg.triggers, &cfg.analysis, 1000.0).unwrap();
        let mut out = Vec::new();
        let sample = |ms: i64, az: f64| {
            SourceEvent::Sample(Sample {
                seq: ms as u64,
                daq_time_us: None,
                host_time_ns: ms * 1_000_000,
                mono_time_ns: 0,
                az_mps2: az,
                ax_mps2: None,
                ay_mps2: None,
            })
        };
        // 2 s at rest: no damage, no firing.
        for ms in 0..2000 {
            set.push_event(&sample(ms, 0.0), &mut out);
        }
        assert!(out.is_empty(), "{out:?}");
        // A bump: 0.3 s of a 10 Hz, 25 m/s² oscillation (below the abs_accel trigger's 30).
        for ms in 2000..2300 {
            let t = (ms - 2000) as f64 * 1e-3;
            let az = 25.0 * (2.0 * std::f64::consts::PI * 10.0 * t).sin();
            set.push_event(&sample(ms, az), &mut out);
        }
        for ms in 2300..6000 {
            set.push_event(&sample(ms, 0.0), &mut out);
        }
        let starts: Vec<_> = out
            .iter()
            .filter_map(|f| match f {
                TriggerFiring::Start {
                    index: 1,
                    time_ns,
                    value,
                    ..
                } => Some((*time_ns, *value)),
                _ => None,
            })
            .collect();
        assert_eq!(starts.len(), 1, "{out:?}");
        let (t, v) = starts[0];
        assert!((2_000_000_000..2_400_000_000).contains(&t), "{t}");
        assert!(v > 0.0 && v.is_finite(), "{v}");
    }
}
