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
use std::sync::Arc;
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LocalModel {
    /// Neuber's rule on the Ramberg–Osgood cyclic curve and Masing loop.
    Neuber,
    /// Linear elastic: `σ = S`, `ε = S/E`.
    Elastic,
}

/// A strain-life evaluator: material + life curve + local model, with precomputed constants
/// and seed tables for the per-cycle solves (shared between clones).
#[derive(Clone, Debug)]
pub struct StrainLife {
    m: Material,
    life: LifeModel,
    local: LocalModel,
    inv_n: f64,
    /// `ln K'^(1/n')`.
    ln_k_pow: f64,
    ln_e: f64,
    inv_e: f64,
    /// `1/b` (Basquin).
    inv_b: f64,
    ln_sf: f64,
    /// Seed `ln σ(S)` of the Neuber cyclic solve (Neuber local model only).
    neuber_seed: Option<Arc<SeedTable>>,
    /// The two-term life curve (SWT, Morrow, Coffin–Manson).
    curve: Option<TwoTermCurve>,
}

/// Local response of one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Local {
    /// NaN when the life model does not use it.
    sigma_max: f64,
    sigma_a: f64,
    eps_a: f64,
    /// `ln σ_a` when the local solve gives it.
    ln_sigma_a: Option<f64>,
}

impl StrainLife {
    /// Validates the material and builds the evaluator.
    pub fn new(m: &Material, life: LifeModel, local: LocalModel) -> Result<Self, StrainLifeError> {
        m.validate()?;
        let inv_n = 1.0 / m.cyclic_hardening_exp;
        let ln_k_pow = inv_n * m.cyclic_strength_coeff_mpa.ln();
        let ln_e = m.youngs_modulus_mpa.ln();
        let neuber_seed = (local == LocalModel::Neuber)
            .then(|| Arc::new(neuber_seed_table(ln_e, ln_k_pow, 1.0 + inv_n)));
        let (sf, b, ef, c, e) = (
            m.fatigue_strength_coeff_mpa,
            m.fatigue_strength_exp,
            m.fatigue_ductility_coeff,
            m.fatigue_ductility_exp,
            m.youngs_modulus_mpa,
        );
        let curve = match life {
            LifeModel::Swt => Some(TwoTermCurve::new(sf * sf / e, 2.0 * b, sf * ef, b + c)),
            // Morrow's elastic coefficient depends on the cycle's mean stress; `A = σf'/E`
            // here is a placeholder that `reversals_morrow` replaces per cycle.
            LifeModel::Morrow | LifeModel::CoffinManson => {
                Some(TwoTermCurve::new(sf / e, b, ef, c))
            }
            LifeModel::Basquin => None,
        };
        Ok(Self {
            m: m.clone(),
            life,
            local,
            inv_n,
            ln_k_pow,
            ln_e,
            inv_e: 1.0 / e,
            inv_b: 1.0 / b,
            ln_sf: sf.ln(),
            neuber_seed,
            curve,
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
    /// Root of `h(u) = ln(σ²/E + σ·(σ/K')^(1/n')) − ln(S²/E)` in `u = ln σ` (convex, slope
    /// between 2 and 1 + 1/n'), by **table-seeded Halley**: a cubic seed table built at
    /// [`StrainLife::new`] gives `u` within ~1e-8, one Halley step (cubic convergence) brings it
    /// to full precision; a step above 3e-7, or `|S|` outside the table (2⁻⁶ … 2²² MPa), falls
    /// back to the full safeguarded Newton solve.
    pub fn neuber_cyclic(&self, s_mpa: f64) -> (f64, f64) {
        if s_mpa == 0.0 || !s_mpa.is_finite() {
            return (s_mpa, s_mpa / self.m.youngs_modulus_mpa);
        }
        let (sigma, eps, _) = self.neuber_abs(s_mpa.abs());
        (sigma.copysign(s_mpa), eps.copysign(s_mpa))
    }

    /// `(σ, ε, ln σ)` of Neuber on the cyclic curve for finite `s > 0`.
    #[inline]
    fn neuber_abs(&self, s: f64) -> (f64, f64, f64) {
        if let Some(r) = self.neuber_seeded(s) {
            return r;
        }
        let u = self.neuber_u_full(s);
        let sigma = u.exp();
        (sigma, s * s / (self.m.youngs_modulus_mpa * sigma), u)
    }

    /// The table-seeded Halley solve of [`StrainLife::neuber_abs`]; `None` when `s` is outside
    /// the table or the step is rejected (the caller then falls back to the full solve).
    #[inline]
    fn neuber_seeded(&self, s: f64) -> Option<(f64, f64, f64)> {
        let u0 = self.neuber_seed.as_ref()?.seed(s)?;
        let p = 1.0 + self.inv_n;
        let sigma0 = u0.exp();
        let a = sigma0 * sigma0 * self.inv_e;
        let q = (p * u0 - self.ln_k_pow).exp();
        let sum = a + q;
        let inv_sum = 1.0 / sum;
        let h = ln_1p_small(sum * self.m.youngs_modulus_mpa / (s * s) - 1.0);
        let d1 = (2.0 * a + p * q) * inv_sum;
        let d2 = (4.0 * a + p * p * q) * inv_sum - d1 * d1;
        let du = halley_step(h, d1, d2);
        // Halley leaves ≤ K·|du|³ with K = |h‴|/(6h′) + (h″/2h′)² < 600 (h′ ≥ 2, h″ and
        // h‴ are the 2nd/3rd cumulants of {2, 1 + 1/n'}): < 2e-17 for |du| ≤ 3e-7.
        (du.abs() <= 3e-7).then(|| {
            let sigma = sigma0 * (1.0 + du * (1.0 + 0.5 * du));
            let eps = s * s / (self.m.youngs_modulus_mpa * sigma);
            (sigma, eps, u0 + du)
        })
    }

    /// Reference Neuber cyclic solve (the algorithm before the seed tables), for `S ≠ 0` finite.
    #[cfg(test)]
    fn neuber_cyclic_full(&self, s_mpa: f64) -> (f64, f64) {
        let s = s_mpa.abs();
        let sigma = self.neuber_u_full(s).exp();
        let eps = s * s / (self.m.youngs_modulus_mpa * sigma);
        (sigma.copysign(s_mpa), eps.copysign(s_mpa))
    }

    /// `u = ln σ` of Neuber on the cyclic curve for finite `s > 0`, by safeguarded Newton in
    /// `u`, bracketed by `[σ*/√2, σ*]` where `σ*` is the smaller of the purely elastic (`s`)
    /// and purely plastic solutions, both upper bounds.
    fn neuber_u_full(&self, s: f64) -> f64 {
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
        // The caller takes ε from Neuber's product (exact σ·ε = S²/E); it equals ε_RO(σ) at
        // convergence.
        u
    }

    /// Neuber on the Masing loop: `(Δσ, Δε)` with `Δσ·Δε = ΔS²/E` on the loop branch.
    /// The loop is the cyclic curve doubled, so this is `2 × neuber_cyclic(ΔS/2)`.
    pub fn neuber_masing(&self, ds_mpa: f64) -> (f64, f64) {
        let (s, e) = self.neuber_cyclic(ds_mpa / 2.0);
        (2.0 * s, 2.0 * e)
    }

    /// Purely elastic local response (`σ = S`) to a cycle with maximum `hi` and range `ds`.
    fn elastic_local(&self, hi: f64, ds: f64) -> Local {
        Local {
            sigma_max: hi,
            sigma_a: ds / 2.0,
            eps_a: ds / (2.0 * self.m.youngs_modulus_mpa),
            ln_sigma_a: None,
        }
    }

    fn local(&self, s_max: f64, s_min: f64) -> Local {
        let ds = (s_max - s_min).abs();
        let hi = s_max.max(s_min);
        match self.local {
            LocalModel::Elastic => self.elastic_local(hi, ds),
            LocalModel::Neuber => {
                // Coffin–Manson and Basquin do not use σ_max; SWT does no damage when
                // σ_max ≤ 0, i.e. S_max ≤ 0 (Neuber is odd in S).
                let sigma_max = match self.life {
                    LifeModel::CoffinManson | LifeModel::Basquin => f64::NAN,
                    LifeModel::Swt if hi <= 0.0 => hi,
                    _ => self.neuber_cyclic(hi).0,
                };
                // Masing loop = 2 × cyclic curve: (σ_a, ε_a) = neuber_cyclic(ΔS/2).
                let h = ds / 2.0;
                if h == 0.0 || !h.is_finite() {
                    return Local {
                        sigma_max,
                        sigma_a: h,
                        eps_a: h / self.m.youngs_modulus_mpa,
                        ln_sigma_a: None,
                    };
                }
                let (sigma_a, eps_a, u) = self.neuber_abs(h);
                Local {
                    sigma_max,
                    sigma_a,
                    eps_a,
                    ln_sigma_a: Some(u),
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
    #[inline]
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
        match self.life {
            LifeModel::Swt => {
                if l.sigma_max <= 0.0 {
                    return f64::INFINITY;
                }
                self.curve().reversals(l.sigma_max * l.eps_a)
            }
            LifeModel::Morrow => {
                let sf = m.fatigue_strength_coeff_mpa;
                let sigma_m = l.sigma_max - l.sigma_a;
                if sf - sigma_m <= 0.0 {
                    return if l.eps_a > 0.0 { 1.0 } else { f64::INFINITY };
                }
                self.curve()
                    .reversals_with_a(l.eps_a, (sf - sigma_m) / m.youngs_modulus_mpa)
            }
            LifeModel::CoffinManson => self.curve().reversals(l.eps_a),
            LifeModel::Basquin => {
                if l.sigma_a <= 0.0 {
                    return f64::INFINITY;
                }
                // (σ_a/σf')^(1/b) with one exp (and the ln σ_a of the Neuber solve).
                let ln_sa = l.ln_sigma_a.unwrap_or_else(|| l.sigma_a.ln());
                ((ln_sa - self.ln_sf) * self.inv_b).exp().max(1.0)
            }
        }
    }

    #[inline]
    fn curve(&self) -> &TwoTermCurve {
        self.curve
            .as_ref()
            .expect("two-term life models build their curve")
    }

    /// Reference `N_f`: the algorithm before the seed tables (full Newton solves, `powf`).
    #[cfg(test)]
    fn cycles_to_failure_reference(&self, nominal_max_mpa: f64, nominal_min_mpa: f64) -> f64 {
        if !nominal_max_mpa.is_finite() || !nominal_min_mpa.is_finite() {
            return f64::INFINITY;
        }
        let neuber = |s: f64| {
            if s == 0.0 || !s.is_finite() {
                (s, s / self.m.youngs_modulus_mpa)
            } else {
                self.neuber_cyclic_full(s)
            }
        };
        let ds = (nominal_max_mpa - nominal_min_mpa).abs();
        let hi = nominal_max_mpa.max(nominal_min_mpa);
        let l = match self.local {
            LocalModel::Elastic => self.elastic_local(hi, ds),
            LocalModel::Neuber => {
                let (sigma_max, _) = neuber(hi);
                let (s, e) = neuber(ds / 2.0);
                let (dsigma, deps) = (2.0 * s, 2.0 * e);
                Local {
                    sigma_max,
                    sigma_a: dsigma / 2.0,
                    eps_a: deps / 2.0,
                    ln_sigma_a: None,
                }
            }
        };
        let m = &self.m;
        let (sf, b, ef, c, e) = (
            m.fatigue_strength_coeff_mpa,
            m.fatigue_strength_exp,
            m.fatigue_ductility_coeff,
            m.fatigue_ductility_exp,
            m.youngs_modulus_mpa,
        );
        let r = match self.life {
            LifeModel::Swt => {
                if l.sigma_max <= 0.0 {
                    return f64::INFINITY;
                }
                solve_reversals(l.sigma_max * l.eps_a, sf * sf / e, 2.0 * b, sf * ef, b + c)
            }
            LifeModel::Morrow => {
                let sigma_m = l.sigma_max - l.sigma_a;
                if sf - sigma_m <= 0.0 {
                    return if l.eps_a > 0.0 { 0.5 } else { f64::INFINITY };
                }
                solve_reversals(l.eps_a, (sf - sigma_m) / e, b, ef, c)
            }
            LifeModel::CoffinManson => solve_reversals(l.eps_a, sf / e, b, ef, c),
            LifeModel::Basquin => {
                if l.sigma_a <= 0.0 {
                    return f64::INFINITY;
                }
                (l.sigma_a / sf).powf(1.0 / b).max(1.0)
            }
        };
        r / 2.0
    }
}

/// A two-term life curve `P = A·(2N)^α + B·(2N)^β` (`A, B > 0`, `α, β < 0`) with its seed
/// table. With `2N = λz`, `λ = (B/A)^(1/(α−β))`, it reads `z^α + z^β = P/K`, `K = Aλ^α`: one
/// table `ln z(P/K)` per exponent pair serves every `A` (Morrow's `A` depends on the cycle).
#[derive(Clone, Debug)]
struct TwoTermCurve {
    a: f64,
    ln_a: f64,
    alpha: f64,
    b: f64,
    ln_b: f64,
    beta: f64,
    /// `1/(α − β)`.
    inv_dab: f64,
    /// `ln λ` and `1/K` for `a`.
    ln_lambda: f64,
    inv_k: f64,
    table: Arc<SeedTable>,
}

impl TwoTermCurve {
    fn new(a: f64, alpha: f64, b: f64, beta: f64) -> Self {
        let table = Arc::new(two_term_seed_table(alpha, beta));
        let ln_a = a.ln();
        let mut c = Self {
            a,
            ln_a,
            alpha,
            b,
            ln_b: b.ln(),
            beta,
            inv_dab: 1.0 / (alpha - beta),
            ln_lambda: 0.0,
            inv_k: 0.0,
            table,
        };
        (c.ln_lambda, c.inv_k) = c.scale(ln_a);
        c
    }

    /// `(ln λ, 1/K)` for the coefficient `A = e^{ln_a}`.
    #[inline]
    fn scale(&self, ln_a: f64) -> (f64, f64) {
        let ln_lambda = (self.ln_b - ln_a) * self.inv_dab;
        (ln_lambda, (-(ln_a + self.alpha * ln_lambda)).exp())
    }

    /// Reversals `2N ≥ 1` at damage parameter `p` (the curve's own `A`).
    #[inline]
    fn reversals(&self, p: f64) -> f64 {
        self.solve(p, self.a, self.ln_a, self.ln_lambda, self.inv_k)
    }

    /// Reversals `2N ≥ 1` at damage parameter `p` with the coefficient `A = a` instead.
    #[inline]
    fn reversals_with_a(&self, p: f64, a: f64) -> f64 {
        if p.is_nan() || p <= 0.0 {
            return f64::INFINITY;
        }
        let ln_a = a.ln();
        let (ln_lambda, inv_k) = self.scale(ln_a);
        self.solve(p, a, ln_a, ln_lambda, inv_k)
    }

    /// Same result as [`solve_reversals`], by **table-seeded Halley** on
    /// `g(x) = ln(A e^{αx} + B e^{βx}) − ln P`, `x = ln 2N`: the seed `x = ln λ + z(P/K)` is
    /// within ~1e-6, one Halley step brings it to full precision; a step above 4e-6, or `P/K`
    /// outside the table, falls back to [`solve_reversals`].
    #[inline]
    fn solve(&self, p: f64, a: f64, ln_a: f64, ln_lambda: f64, inv_k: f64) -> f64 {
        if p.is_nan() || p <= 0.0 {
            return f64::INFINITY;
        }
        // At x = 0 (one reversal) the curve is A + B.
        if p >= a + self.b {
            return 1.0;
        }
        if let Some(r) = self.seeded(p, ln_a, ln_lambda, inv_k) {
            return r;
        }
        solve_reversals(p, a, self.alpha, self.b, self.beta)
    }
}

impl TwoTermCurve {
    /// The table-seeded Halley solve of [`TwoTermCurve::solve`] for `0 < p < A + B`; `None`
    /// when `P/K` is outside the table or the step is rejected (the caller then falls back to
    /// [`solve_reversals`]).
    #[inline]
    fn seeded(&self, p: f64, ln_a: f64, ln_lambda: f64, inv_k: f64) -> Option<f64> {
        let y0 = self.table.seed(p * inv_k)?;
        let x0 = ln_lambda + y0;
        let ta = (ln_a + self.alpha * x0).exp();
        let tb = (self.ln_b + self.beta * x0).exp();
        // Independent of the step: off the critical path.
        let r0 = x0.exp();
        let sum = ta + tb;
        let inv_sum = 1.0 / sum;
        let g = ln_1p_small(sum / p - 1.0);
        let d1 = (self.alpha * ta + self.beta * tb) * inv_sum;
        let d2 = (self.alpha * self.alpha * ta + self.beta * self.beta * tb) * inv_sum - d1 * d1;
        let dx = halley_step(g, d1, d2);
        // Halley leaves ≤ K·|dx|³, K = |g‴|/(6|g′|) + (g″/2g′)² ≲ 3 (|g′| ≥ |α|, g″ and
        // g‴ the cumulants of {α, β}): < 2e-16 for |dx| ≤ 4e-6.
        // e^{x0+dx} (series error dx⁴/24 < 1e-22).
        (dx.abs() <= 4e-6)
            .then(|| (r0 * (1.0 + dx * (1.0 + dx * (0.5 + dx * (1.0 / 6.0))))).max(1.0))
    }
}

/// Halley step `−f/f′ / (1 − f·f″/(2f′²))` (cubic convergence), with the division by
/// `1 − t` as `1 + t + t²` (callers accept only steps with `|t| < 1e-4`, error `t³`).
#[inline]
fn halley_step(f: f64, d1: f64, d2: f64) -> f64 {
    let inv_d1 = 1.0 / d1;
    let newton = f * inv_d1;
    let t = 0.5 * newton * d2 * inv_d1;
    -newton * (1.0 + t * (1.0 + t))
}

/// `ln(1 + r)` for `|r| ≲ 1e-4` (series to `r³`; error `r⁴/4`). Monotone, so a large `|r|`
/// (a bad seed) gives a large step, which the callers reject.
#[inline]
fn ln_1p_small(r: f64) -> f64 {
    r * (1.0 - r * (0.5 - r * (1.0 / 3.0)))
}

/// Seed `y(v)` for `v > 0` on `[2^lo, 2^hi)`: `2^cell_bits` cells per octave, uniform in `v`
/// within the octave and indexed by the top bits of the `f64` (exponent and first `cell_bits`
/// mantissa bits, no log), a cubic Hermite interpolant in `v − v_cell` per cell.
struct SeedTable {
    /// `52 − cell_bits`.
    shift: u32,
    /// `bits >> shift` of the first cell.
    base: u64,
    /// `y = c0 + d·(c1 + d·(c2 + d·c3))`, `d = v − v_cell`.
    coef: Box<[[f64; 4]]>,
}

impl std::fmt::Debug for SeedTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SeedTable")
            .field("base", &self.base)
            .field("cells", &self.coef.len())
            .finish()
    }
}

impl SeedTable {
    /// Builds the table from `node(v) = (y, dy/dv)` at the cell edges, called in increasing `v`.
    fn build(
        cell_bits: u32,
        lo_exp: i32,
        hi_exp: i32,
        mut node: impl FnMut(f64) -> (f64, f64),
    ) -> Self {
        let shift = 52 - cell_bits;
        let base = ((lo_exp + 1023) as u64) << cell_bits;
        let cells = ((hi_exp - lo_exp) as usize) << cell_bits;
        let edge = |k: usize| f64::from_bits((base + k as u64) << shift);
        let mut prev = node(edge(0));
        let coef = (0..cells)
            .map(|k| {
                let h = edge(k + 1) - edge(k);
                let next = node(edge(k + 1));
                let ((y0, d0), (y1, d1)) = (prev, next);
                prev = next;
                let slope = (y1 - y0) / h;
                [
                    y0,
                    d0,
                    (3.0 * slope - 2.0 * d0 - d1) / h,
                    (d0 + d1 - 2.0 * slope) / (h * h),
                ]
            })
            .collect();
        Self { shift, base, coef }
    }

    /// The seed at `v`, `None` outside the table (also for `v ≤ 0`, subnormal or non-finite).
    #[inline]
    fn seed(&self, v: f64) -> Option<f64> {
        let bits = v.to_bits();
        let k = (bits >> self.shift).wrapping_sub(self.base);
        let c = self.coef.get(k as usize)?;
        let d = v - f64::from_bits((bits >> self.shift) << self.shift);
        Some(c[0] + d * (c[1] + d * (c[2] + d * c[3])))
    }
}

/// Newton for a table node: root of a convex monotone `h` (`h(y) → (h, h′)`) from `y`.
fn node_newton(mut y: f64, h: impl Fn(f64) -> (f64, f64)) -> f64 {
    for _ in 0..100 {
        let (f, df) = h(y);
        let step = f / df;
        y -= step;
        if step.abs() <= 1e-15 * y.abs().max(1.0) || step.is_nan() {
            break;
        }
    }
    y
}

/// Seed table `u = ln σ(S)` of the Neuber cyclic solve, `S` in `2⁻⁶ … 2²²` MPa, 64 cells per
/// octave (the elastic–plastic transition of a small `n'` is sharp).
fn neuber_seed_table(ln_e: f64, ln_k_pow: f64, p: f64) -> SeedTable {
    let mut u = f64::NAN;
    SeedTable::build(6, -6, 22, |s| {
        let t = 2.0 * s.ln() - ln_e;
        let h = |u: f64| {
            let a = (2.0 * u - ln_e).exp();
            let q = (p * u - ln_k_pow).exp();
            ((a + q).ln() - t, (2.0 * a + p * q) / (a + q))
        };
        // Start: previous node (a lower bound), else the elastic solution (an upper bound).
        u = node_newton(if u.is_finite() { u } else { s.ln() }, h);
        let du_ds = 2.0 / (s * h(u).1);
        (u, du_ds)
    })
}

/// Seed table `y = ln z(v)` of `z^α + z^β = v`, for `y` in about `−30 … 100`, 32 cells per
/// octave.
fn two_term_seed_table(alpha: f64, beta: f64) -> SeedTable {
    let v_of = |y: f64| (alpha * y).exp() + (beta * y).exp();
    let lo = v_of(100.0).log2().floor() as i32;
    let hi = v_of(-30.0).log2().ceil() as i32;
    let mut y = f64::NAN;
    SeedTable::build(5, lo, hi, |v| {
        let ln_v = v.ln();
        let h = |y: f64| {
            let (ta, tb) = ((alpha * y).exp(), (beta * y).exp());
            ((ta + tb).ln() - ln_v, (alpha * ta + beta * tb) / (ta + tb))
        };
        // Start: previous node (an upper bound), else the larger one-term solution (a lower
        // bound).
        y = node_newton(
            if y.is_finite() {
                y
            } else {
                (ln_v / alpha).max(ln_v / beta)
            },
            h,
        );
        (y, 1.0 / (v * h(y).1))
    })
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

crate::named::named!(LifeModel {
    Swt => "swt",
    Morrow => "morrow",
    CoffinManson => "coffin-manson",
    Basquin => "basquin",
});
crate::named::named!(LocalModel { Neuber => "neuber", Elastic => "elastic" });

#[cfg(test)]
mod tests {
    use super::*;

    const LIVES: [LifeModel; 4] = [
        LifeModel::Swt,
        LifeModel::Morrow,
        LifeModel::CoffinManson,
        LifeModel::Basquin,
    ];

    /// SAE 5160 and a softer steel with other exponents (SAE 1045-like).
    fn materials() -> [Material; 2] {
        let soft = Material {
            youngs_modulus_mpa: 202_000.0,
            fatigue_strength_coeff_mpa: 1227.0,
            fatigue_strength_exp: -0.095,
            fatigue_ductility_coeff: 1.0,
            fatigue_ductility_exp: -0.66,
            cyclic_strength_coeff_mpa: 1344.0,
            cyclic_hardening_exp: 0.18,
            yield_strength_mpa: 380.0,
            ultimate_strength_mpa: 621.0,
        };
        [Material::sae5160(), soft]
    }

    /// Uniform in [0, 1) (splitmix64).
    fn uniform(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / 2f64.powi(64)
    }

    /// Relative difference, 0 for identical values (infinities included).
    fn rel_diff(got: f64, want: f64) -> f64 {
        if got == want {
            0.0
        } else {
            ((got - want) / want).abs()
        }
    }

    #[test]
    fn neuber_fast_matches_full_solve() {
        let mut worst = 0.0f64;
        let mut state = 1;
        for m in materials() {
            let sl = StrainLife::new(&m, LifeModel::Swt, LocalModel::Neuber).unwrap();
            for _ in 0..50_000 {
                // |S| log-uniform 1e-4 … 1e8 MPa (inside and outside the table), both signs.
                let s = 10f64.powf(-4.0 + 12.0 * uniform(&mut state));
                let s = if uniform(&mut state) < 0.5 { -s } else { s };
                let (sigma, eps) = sl.neuber_cyclic(s);
                let (sigma_ref, eps_ref) = sl.neuber_cyclic_full(s);
                let d = rel_diff(sigma, sigma_ref).max(rel_diff(eps, eps_ref));
                assert!(
                    d < 1e-12,
                    "S={s}: ({sigma}, {eps}) vs ({sigma_ref}, {eps_ref})"
                );
                worst = worst.max(d);
            }
        }
        eprintln!("neuber_cyclic: max relative deviation {worst:e}");
    }

    #[test]
    fn life_fast_matches_reference_all_models() {
        let specials = [
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            5e-324,
            1e-300,
            1e300,
            f64::MAX,
            -f64::MAX,
        ];
        let mut worst = 0.0f64;
        let mut state = 2;
        for m in materials() {
            for life in LIVES {
                for local in [LocalModel::Neuber, LocalModel::Elastic] {
                    let sl = StrainLife::new(&m, life, local).unwrap();
                    let mut check = |a: f64, b: f64| {
                        let got = sl.cycles_to_failure(a, b);
                        let want = sl.cycles_to_failure_reference(a, b);
                        let d = rel_diff(got, want);
                        assert!(
                            d < 1e-12 || (got.is_nan() && want.is_nan()),
                            "{life:?} {local:?} ({a}, {b}): {got:e} vs {want:e}"
                        );
                        worst = worst.max(d);
                    };
                    for _ in 0..25_000 {
                        // Amplitude log-uniform 0.1 MPa … 10 GPa (lives ∞ … 1 reversal), mean
                        // uniform −3 … 3 GPa; a tenth of them around a fixed nominal level.
                        let amp = 10f64.powf(-1.0 + 6.0 * uniform(&mut state));
                        let mean = if uniform(&mut state) < 0.1 {
                            1031.0
                        } else {
                            6000.0 * (uniform(&mut state) - 0.5)
                        };
                        check(mean + amp, mean - amp);
                        // (max, min) drawn independently, magnitudes log-uniform 1 … 1e4 MPa.
                        let x = 10f64.powf(4.0 * uniform(&mut state));
                        let y = 10f64.powf(4.0 * uniform(&mut state));
                        let sx = if uniform(&mut state) < 0.3 { -x } else { x };
                        check(sx, y.copysign(uniform(&mut state) - 0.5));
                    }
                    for &a in &specials {
                        for &b in &specials {
                            check(a, b);
                            check(a, 1000.0);
                            check(1000.0, a);
                        }
                    }
                }
            }
        }
        eprintln!("cycles_to_failure: max relative deviation {worst:e}");
    }

    /// Inside the tables the seeded Halley step is always accepted: the full solves are only a
    /// fallback outside them.
    #[test]
    fn seeds_inside_the_tables_are_accepted() {
        let mut state = 3;
        for m in materials() {
            let sl = StrainLife::new(&m, LifeModel::Swt, LocalModel::Neuber).unwrap();
            for _ in 0..50_000 {
                // |S| log-uniform over the table, 2⁻⁶ … 2²² MPa.
                let s = 2f64.powf(-6.0 + 28.0 * uniform(&mut state));
                assert!(sl.neuber_seeded(s).is_some(), "S = {s} MPa: seed rejected");
            }
            for life in [LifeModel::Swt, LifeModel::Morrow, LifeModel::CoffinManson] {
                let sl = StrainLife::new(&m, life, LocalModel::Elastic).unwrap();
                let c = sl.curve();
                let (mut inside, mut total) = (0, 0);
                for _ in 0..50_000 {
                    // A scaled 0.1 … 2 (Morrow's mean-stress coefficient), P log-uniform over
                    // 1e-12 … 1 of A + B (lives 1 … ∞).
                    let a = c.a * (0.1 + 1.9 * uniform(&mut state));
                    let p = (a + c.b) * 10f64.powf(-12.0 * uniform(&mut state));
                    let ln_a = a.ln();
                    let (ln_lambda, inv_k) = c.scale(ln_a);
                    total += 1;
                    if c.table.seed(p * inv_k).is_none() {
                        continue;
                    }
                    inside += 1;
                    let r = c.seeded(p, ln_a, ln_lambda, inv_k);
                    assert!(r.is_some(), "{life:?}: P = {p}, A = {a}: seed rejected");
                    let full = solve_reversals(p, a, c.alpha, c.b, c.beta);
                    assert!(rel_diff(r.unwrap(), full) < 1e-12);
                }
                assert!(
                    inside > total / 2,
                    "{life:?}: {inside} of {total} inside the table"
                );
            }
        }
    }

    #[test]
    fn seed_tables_are_close() {
        let mut state = 3;
        for m in materials() {
            let sl = StrainLife::new(&m, LifeModel::Morrow, LocalModel::Neuber).unwrap();
            let t = sl.neuber_seed.as_ref().unwrap();
            let mut worst = 0.0f64;
            for _ in 0..20_000 {
                let s = 2f64.powf(-6.0 + 28.0 * uniform(&mut state));
                let u = sl.neuber_u_full(s);
                worst = worst.max((t.seed(s).unwrap() - u).abs());
            }
            eprintln!("neuber seed: max |Δu| {worst:e}");
            assert!(worst < 1e-7, "{worst:e}");
            let c = sl.curve();
            let mut worst = 0.0f64;
            for _ in 0..20_000 {
                let y = -30.0 + 130.0 * uniform(&mut state);
                let v = (c.alpha * y).exp() + (c.beta * y).exp();
                worst = worst.max((c.table.seed(v).unwrap() - y).abs());
            }
            eprintln!("two-term seed: max |Δy| {worst:e}");
            assert!(worst < 3e-6, "{worst:e}");
        }
    }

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
