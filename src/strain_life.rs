//! Strain-life fatigue: Neuber + Ramberg–Osgood local stress-strain, SWT, Morrow,
//! Coffin–Manson and Basquin life curves, Miner damage per cycle.
//!
//! * Cyclic stress-strain curve (Ramberg–Osgood): `ε = σ/E + (σ/K')^(1/n')`.
//! * Hysteresis loop branch (Masing, doubled cyclic curve): `Δε = Δσ/E + 2(Δσ/(2K'))^(1/n')`.
//! * Neuber's rule with the notch factor folded into the nominal stress `S` (nominal local
//!   elastic stress): `σ·ε = S²/E` on the cyclic curve and `Δσ·Δε = ΔS²/E` on the loop.
//!
//! **Convention for a cycle** (`S_max`, `S_min`, `ΔS = S_max − S_min`): `σ_max` is Neuber on the
//! cyclic curve at `S_max`; `Δσ, Δε` are Neuber on the Masing loop of `ΔS`; `ε_a = Δε/2`,
//! `σ_a = Δσ/2`, `σ_m = σ_max − σ_a`. With [`LocalModel::Elastic`], `σ = S`, `ε = S/E`.
//!
//! Life curves, in reversals `2N_f` (paper Eq. 2 written correctly; the paper writes `ε` where
//! the SWT parameter needs the strain *amplitude* `ε_a`):
//! * SWT: `σ_max·ε_a = (σf')²/E·(2N)^(2b) + σf'·εf'·(2N)^(b+c)`; a cycle with `σ_max ≤ 0`
//!   does no damage (crack closed; SWT is undefined there).
//! * Morrow: `ε_a = (σf' − σ_m)/E·(2N)^b + εf'·(2N)^c`.
//! * Coffin–Manson: `ε_a = σf'/E·(2N)^b + εf'·(2N)^c`.
//! * Basquin: `σ_a = σf'·(2N)^b`.
//!
//! Lives are clamped to `2N_f ≥ 1` (a damage parameter above the curve's value at one reversal,
//! or Morrow with `σ_m ≥ σf'`, fails in the first reversal: `N_f = 0.5`). A zero amplitude gives
//! `N_f = ∞`. No endurance limit is applied (the curves are pure power laws).

use crate::rainflow::Cycle;
use thiserror::Error;

/// Errors from material or model parameters.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StrainLifeError {
    /// A material constant is out of its physical range.
    #[error("material: {field} = {value} is invalid ({reason})")]
    InvalidMaterial {
        /// Field name as in [`Material`].
        field: &'static str,
        /// Offending value.
        value: f64,
        /// Requirement.
        reason: &'static str,
    },
}

/// Cyclic and strain-life properties of a steel.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// `E` (MPa).
    pub youngs_modulus_mpa: f64,
    /// `σf'` (MPa).
    pub fatigue_strength_coeff_mpa: f64,
    /// `b` (< 0).
    pub fatigue_strength_exp: f64,
    /// `εf'` (-).
    pub fatigue_ductility_coeff: f64,
    /// `c` (< 0).
    pub fatigue_ductility_exp: f64,
    /// `K'` (MPa).
    pub cyclic_strength_coeff_mpa: f64,
    /// `n'` (0 < n' < 1).
    pub cyclic_hardening_exp: f64,
    /// Monotonic yield strength (MPa), informational.
    pub yield_strength_mpa: f64,
    /// Ultimate tensile strength (MPa), informational.
    pub ultimate_strength_mpa: f64,
}

impl Default for Material {
    fn default() -> Self {
        Self::sae5160()
    }
}

impl Material {
    /// SAE 5160 spring steel, paper Table 1.
    pub fn sae5160() -> Self {
        Self {
            youngs_modulus_mpa: 207_000.0,
            fatigue_strength_coeff_mpa: 2063.0,
            fatigue_strength_exp: -0.08,
            fatigue_ductility_coeff: 9.56,
            fatigue_ductility_exp: -1.05,
            cyclic_strength_coeff_mpa: 1940.0,
            cyclic_hardening_exp: 0.05,
            yield_strength_mpa: 1487.0,
            ultimate_strength_mpa: 1584.0,
        }
    }

    /// Checks every constant is finite and in range.
    pub fn validate(&self) -> Result<(), StrainLifeError> {
        let check = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(StrainLifeError::InvalidMaterial {
                    field,
                    value,
                    reason,
                })
            }
        };
        check(
            "youngs_modulus_mpa",
            self.youngs_modulus_mpa,
            self.youngs_modulus_mpa > 0.0,
            "must be > 0",
        )?;
        check(
            "fatigue_strength_coeff_mpa",
            self.fatigue_strength_coeff_mpa,
            self.fatigue_strength_coeff_mpa > 0.0,
            "must be > 0",
        )?;
        check(
            "fatigue_strength_exp",
            self.fatigue_strength_exp,
            self.fatigue_strength_exp < 0.0,
            "must be < 0",
        )?;
        check(
            "fatigue_ductility_coeff",
            self.fatigue_ductility_coeff,
            self.fatigue_ductility_coeff > 0.0,
            "must be > 0",
        )?;
        check(
            "fatigue_ductility_exp",
            self.fatigue_ductility_exp,
            self.fatigue_ductility_exp < 0.0,
            "must be < 0",
        )?;
        check(
            "cyclic_strength_coeff_mpa",
            self.cyclic_strength_coeff_mpa,
            self.cyclic_strength_coeff_mpa > 0.0,
            "must be > 0",
        )?;
        check(
            "cyclic_hardening_exp",
            self.cyclic_hardening_exp,
            self.cyclic_hardening_exp > 0.0 && self.cyclic_hardening_exp < 1.0,
            "must be in (0, 1)",
        )?;
        check(
            "yield_strength_mpa",
            self.yield_strength_mpa,
            self.yield_strength_mpa > 0.0,
            "must be > 0",
        )?;
        check(
            "ultimate_strength_mpa",
            self.ultimate_strength_mpa,
            self.ultimate_strength_mpa > 0.0,
            "must be > 0",
        )?;
        Ok(())
    }
}

/// Strain-life (or stress-life) curve.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum LifeModel {
    /// Smith–Watson–Topper (paper Eq. 2).
    Swt,
    /// Morrow mean-stress-corrected Coffin–Manson.
    Morrow,
    /// Coffin–Manson–Basquin strain-life, no mean-stress correction.
    CoffinManson,
    /// Basquin stress-life on the local stress amplitude.
    Basquin,
}

/// Local (notch) stress-strain model.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum LocalModel {
    /// Neuber's rule on the Ramberg–Osgood cyclic curve and Masing loop.
    Neuber,
    /// Linear elastic: `σ = S`, `ε = S/E`.
    Elastic,
}

/// A strain-life evaluator: material + life curve + local model, with precomputed constants.
#[derive(Clone, Debug)]
pub struct StrainLife {
    m: Material,
    life: LifeModel,
    local: LocalModel,
    inv_n: f64,
    /// `ln K'^(1/n')`.
    ln_k_pow: f64,
    ln_e: f64,
}

/// Local response of one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Local {
    sigma_max: f64,
    sigma_a: f64,
    eps_a: f64,
}

impl StrainLife {
    /// Validates the material and builds the evaluator.
    pub fn new(m: &Material, life: LifeModel, local: LocalModel) -> Result<Self, StrainLifeError> {
        m.validate()?;
        let inv_n = 1.0 / m.cyclic_hardening_exp;
        Ok(Self {
            m: m.clone(),
            life,
            local,
            inv_n,
            ln_k_pow: inv_n * m.cyclic_strength_coeff_mpa.ln(),
            ln_e: m.youngs_modulus_mpa.ln(),
        })
    }

    /// The material.
    pub fn material(&self) -> &Material {
        &self.m
    }

    /// The life curve.
    pub fn life_model(&self) -> LifeModel {
        self.life
    }

    /// The local model.
    pub fn local_model(&self) -> LocalModel {
        self.local
    }

    /// Ramberg–Osgood cyclic curve `ε(σ) = σ/E + (σ/K')^(1/n')` (odd in `σ`).
    pub fn cyclic_strain(&self, sigma_mpa: f64) -> f64 {
        let s = sigma_mpa.abs();
        let e =
            s / self.m.youngs_modulus_mpa + (s / self.m.cyclic_strength_coeff_mpa).powf(self.inv_n);
        e.copysign(sigma_mpa)
    }

    /// Masing loop branch `Δε(Δσ) = Δσ/E + 2(Δσ/2K')^(1/n')`.
    pub fn masing_strain_range(&self, dsigma_mpa: f64) -> f64 {
        2.0 * self.cyclic_strain(dsigma_mpa / 2.0)
    }

    /// Neuber on the cyclic curve: `(σ, ε)` with `σ·ε = S²/E` and `ε = ε_RO(σ)`; odd in `S`.
    ///
    /// Solved by safeguarded Newton in `u = ln σ` on `ln(σ²/E + σ·(σ/K')^(1/n')) = ln(S²/E)`
    /// (convex, slope between 2 and 1 + 1/n'), bracketed by `[σ*/√2, σ*]` where `σ*` is the
    /// smaller of the purely elastic (`|S|`) and purely plastic solutions, both upper bounds.
    pub fn neuber_cyclic(&self, s_mpa: f64) -> (f64, f64) {
        if s_mpa == 0.0 || !s_mpa.is_finite() {
            return (s_mpa, s_mpa / self.m.youngs_modulus_mpa);
        }
        let s = s_mpa.abs();
        let ln_target = 2.0 * s.ln() - self.ln_e;
        let p = 1.0 + self.inv_n;
        // Plastic-only: σ^(1+1/n') / K'^(1/n') = S²/E.
        let u_plastic = (ln_target + self.ln_k_pow) / p;
        let mut hi = s.ln().min(u_plastic);
        let mut lo = hi - std::f64::consts::LN_2 / 2.0;
        // h(u) = ln(a + q) − ln_target with a = e^{2u}/E, q = e^{p·u}/K'^{1/n'}.
        let h = |u: f64| -> (f64, f64) {
            let a = (2.0 * u - self.ln_e).exp();
            let q = (p * u - self.ln_k_pow).exp();
            let sum = a + q;
            (sum.ln() - ln_target, (2.0 * a + p * q) / sum)
        };
        let mut u = hi;
        for _ in 0..60 {
            let (f, df) = h(u);
            if f == 0.0 {
                break;
            }
            if f > 0.0 {
                hi = u;
            } else {
                lo = u;
            }
            let mut next = u - f / df;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let step = (next - u).abs();
            u = next;
            if step < 1e-15 * u.abs().max(1.0) {
                break;
            }
        }
        let sigma = u.exp();
        // ε from Neuber's product (exact σ·ε = S²/E); equals ε_RO(σ) at convergence.
        let eps = s * s / (self.m.youngs_modulus_mpa * sigma);
        (sigma.copysign(s_mpa), eps.copysign(s_mpa))
    }

    /// Neuber on the Masing loop: `(Δσ, Δε)` with `Δσ·Δε = ΔS²/E` on the loop branch.
    /// The loop is the cyclic curve doubled, so this is `2 × neuber_cyclic(ΔS/2)`.
    pub fn neuber_masing(&self, ds_mpa: f64) -> (f64, f64) {
        let (s, e) = self.neuber_cyclic(ds_mpa / 2.0);
        (2.0 * s, 2.0 * e)
    }

    fn local(&self, s_max: f64, s_min: f64) -> Local {
        let ds = (s_max - s_min).abs();
        let hi = s_max.max(s_min);
        match self.local {
            LocalModel::Elastic => Local {
                sigma_max: hi,
                sigma_a: ds / 2.0,
                eps_a: ds / (2.0 * self.m.youngs_modulus_mpa),
            },
            LocalModel::Neuber => {
                let (sigma_max, _) = self.neuber_cyclic(hi);
                let (dsigma, deps) = self.neuber_masing(ds);
                Local {
                    sigma_max,
                    sigma_a: dsigma / 2.0,
                    eps_a: deps / 2.0,
                }
            }
        }
    }

    /// Cycles to failure `N_f` of a cycle between nominal stresses (MPa); may be `∞`.
    pub fn cycles_to_failure(&self, nominal_max_mpa: f64, nominal_min_mpa: f64) -> f64 {
        if !nominal_max_mpa.is_finite() || !nominal_min_mpa.is_finite() {
            return f64::INFINITY;
        }
        let l = self.local(nominal_max_mpa, nominal_min_mpa);
        self.reversals_from_local(l) / 2.0
    }

    /// Miner damage of a rainflow cycle given in MPa: `count / N_f` (0 when `N_f = ∞`).
    pub fn damage(&self, c: &Cycle) -> f64 {
        let n = self.cycles_to_failure(c.max(), c.min());
        if n.is_finite() {
            c.count / n
        } else {
            0.0
        }
    }

    fn reversals_from_local(&self, l: Local) -> f64 {
        let m = &self.m;
        let (sf, b, ef, c, e) = (
            m.fatigue_strength_coeff_mpa,
            m.fatigue_strength_exp,
            m.fatigue_ductility_coeff,
            m.fatigue_ductility_exp,
            m.youngs_modulus_mpa,
        );
        match self.life {
            LifeModel::Swt => {
                if l.sigma_max <= 0.0 {
                    return f64::INFINITY;
                }
                solve_reversals(l.sigma_max * l.eps_a, sf * sf / e, 2.0 * b, sf * ef, b + c)
            }
            LifeModel::Morrow => {
                let sigma_m = l.sigma_max - l.sigma_a;
                if sf - sigma_m <= 0.0 {
                    return if l.eps_a > 0.0 { 1.0 } else { f64::INFINITY };
                }
                solve_reversals(l.eps_a, (sf - sigma_m) / e, b, ef, c)
            }
            LifeModel::CoffinManson => solve_reversals(l.eps_a, sf / e, b, ef, c),
            LifeModel::Basquin => {
                if l.sigma_a <= 0.0 {
                    return f64::INFINITY;
                }
                let r = (l.sigma_a / sf).powf(1.0 / b);
                r.max(1.0)
            }
        }
    }
}

/// Reversals `2N ≥ 1` solving `P = A·(2N)^α + B·(2N)^β` (`A, B > 0`, `α, β < 0`).
///
/// Newton on `g(x) = ln(A e^{αx} + B e^{βx}) − ln P`, `x = ln 2N`: `g` is convex and
/// decreasing, so Newton started at the lower bound `max_i ln(P/A_i)/α_i` (each term alone
/// undershoots the root) increases monotonically to the root without overshoot.
fn solve_reversals(p: f64, a: f64, alpha: f64, b: f64, beta: f64) -> f64 {
    if p.is_nan() || p <= 0.0 {
        return f64::INFINITY;
    }
    let ln_p = p.ln();
    let (ln_a, ln_b) = (a.ln(), b.ln());
    // At x = 0 (one reversal) the curve is A + B.
    if ln_p >= (a + b).ln() {
        return 1.0;
    }
    let mut x = ((ln_p - ln_a) / alpha).max((ln_p - ln_b) / beta).max(0.0);
    for _ in 0..100 {
        let ta = (ln_a + alpha * x).exp();
        let tb = (ln_b + beta * x).exp();
        let sum = ta + tb;
        let g = sum.ln() - ln_p;
        let dg = (alpha * ta + beta * tb) / sum;
        let step = g / dg;
        x -= step;
        if step.abs() <= 1e-14 * x.abs().max(1.0) || !x.is_finite() {
            break;
        }
    }
    x.exp().max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_reversals_inverts_two_term_curve() {
        let (a, alpha, b, beta) = (20.56, -0.16, 19722.0, -1.13);
        for &r in &[1.0e1, 1.0e3, 1.0e6, 1.0e12] {
            let p = a * f64::powf(r, alpha) + b * f64::powf(r, beta);
            let got = solve_reversals(p, a, alpha, b, beta);
            assert!((got / r - 1.0).abs() < 1e-10, "{got} vs {r}");
        }
    }
}
