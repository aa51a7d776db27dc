//! Plausibility of the swept cars: settings that give a car no engineer would build are
//! reported once per run, naming the variants (console summary, `summary.json`, HTML report).
//!
//! * **Overdamped**, ζ = c / (2√(k m)) > 1: the body no longer oscillates; ride and life barely
//!   depend on the spring (the paper's printed 15,564 N·s/m gives ζ ≈ 2.3–3.5 over 14–32 N/mm).
//! * **Natural frequency above a tenth of the sample rate**, f_n > f_s/10: the discretised model
//!   and the ISO 2631-1 weighting (to 80 Hz) are no longer resolved with margin.
//! * **Static sag beyond the travel**, m·g/k > travel limit: the spring would sit on the bump
//!   stop at rest.

use serde::Serialize;

use super::design::static_sag_mm;
use crate::quarter_car::QuarterCarParams;

/// A (stiffness, damper) variant, as named in warnings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VariantId {
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
}

impl std::fmt::Display for VariantId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} N/mm / {} N·s/m",
            self.stiffness_n_per_mm, self.damping_ns_per_m
        )
    }
}

/// One kind of implausibility and the variants that have it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Warning {
    /// `overdamped`, `natural_frequency_above_tenth_of_sample_rate` or
    /// `static_sag_beyond_travel`.
    pub kind: &'static str,
    pub message: String,
    pub variants: Vec<VariantId>,
}

fn id(p: &QuarterCarParams) -> VariantId {
    VariantId {
        stiffness_n_per_mm: p.stiffness_n_per_mm,
        damping_ns_per_m: p.damping_ns_per_m,
    }
}

fn names(v: &[VariantId]) -> String {
    v.iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The warnings for `variants` at `sample_rate_hz` with `travel_limit_mm` (empty = plausible).
pub fn check(
    variants: &[QuarterCarParams],
    sample_rate_hz: f64,
    travel_limit_mm: f64,
) -> Vec<Warning> {
    let mut out = Vec::new();
    let over: Vec<VariantId> = variants
        .iter()
        .filter(|p| p.damping_ratio() > 1.0)
        .map(id)
        .collect();
    if !over.is_empty() {
        let zetas: Vec<f64> = variants
            .iter()
            .filter(|p| p.damping_ratio() > 1.0)
            .map(|p| p.damping_ratio())
            .collect();
        let (lo, hi) = zetas
            .iter()
            .fold((f64::INFINITY, 0f64), |(a, b), &z| (a.min(z), b.max(z)));
        out.push(Warning {
            kind: "overdamped",
            message: format!(
                "overdamped (zeta {lo:.2}–{hi:.2} > 1) for {}: ride and life hardly depend on the \
                 spring; the paper's printed 15,564 N·s/m is a decimal slip for 1,556.4 N·s/m",
                names(&over)
            ),
            variants: over,
        });
    }
    let fast: Vec<VariantId> = variants
        .iter()
        .filter(|p| p.natural_frequency_hz() > sample_rate_hz / 10.0)
        .map(id)
        .collect();
    if !fast.is_empty() {
        out.push(Warning {
            kind: "natural_frequency_above_tenth_of_sample_rate",
            message: format!(
                "natural frequency above f_s/10 = {} Hz for {}",
                sample_rate_hz / 10.0,
                names(&fast)
            ),
            variants: fast,
        });
    }
    let sag: Vec<VariantId> = variants
        .iter()
        .filter(|p| static_sag_mm(p.sprung_mass_kg, p.stiffness_n_per_mm) > travel_limit_mm)
        .map(id)
        .collect();
    if !sag.is_empty() {
        out.push(Warning {
            kind: "static_sag_beyond_travel",
            message: format!(
                "static sag m·g/k beyond the {travel_limit_mm} mm travel limit (on the bump stop \
                 at rest) for {}",
                names(&sag)
            ),
            variants: sag,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_names_exactly_its_variants() {
        let car = |k: f64, c: f64| QuarterCarParams {
            stiffness_n_per_mm: k,
            damping_ns_per_m: c,
            ..QuarterCarParams::default()
        };
        // 350 kg: ζ(20 N/mm, 15,564) = 15564 / (2 √(20000·350)) = 2.94; sag(14) = 245 mm;
        // f_n(20000 N/mm) = √(2e7/350)/2π = 38.0 Hz > 100/10.
        let v = [car(14.0, 1556.4), car(20.0, 15564.0), car(20000.0, 1556.4)];
        let w = check(&v, 100.0, 200.0);
        let kinds: Vec<&str> = w.iter().map(|w| w.kind).collect();
        assert_eq!(
            kinds,
            [
                "overdamped",
                "natural_frequency_above_tenth_of_sample_rate",
                "static_sag_beyond_travel"
            ]
        );
        assert_eq!(w[0].variants, [id(&v[1])]);
        assert_eq!(w[1].variants, [id(&v[2])]);
        assert_eq!(w[2].variants, [id(&v[0])]);
        assert!(
            w[0].message.contains("20 N/mm / 15564 N·s/m"),
            "{}",
            w[0].message
        );
        assert!(check(&[car(20.0, 1556.4)], 1000.0, 200.0).is_empty());
    }
}
