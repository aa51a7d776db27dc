//! Levenberg–Marquardt least squares with epoch-level control (paper Eqs. 3–4, Sec. 2).
//!
//! Minimises SSE(p) = Σ eᵢ², e = y − ŷ(p), with J = ∂ŷ/∂p. Each epoch solves, for the current
//! damping μ,
//!
//! * Levenberg (paper Eq. 3, corrected): (JᵀWJ + μI) h = JᵀW(y − ŷ)
//! * Marquardt (paper Eq. 4, corrected): (JᵀWJ + μ·diag(JᵀWJ)) h = JᵀW(y − ŷ)
//!
//! with W = I (unweighted, as MATLAB `trainlm`; the paper prints `[JᵀW] + λI]`, dropping the J
//! and a bracket). A step that lowers the SSE is accepted and μ ← μ·0.1; otherwise μ ← μ·10 and
//! the system is solved again, until μ > μ_max = 1e10, which ends training (MATLAB `trainlm`
//! defaults: μ0 = 0.001, μ_dec = 0.1, μ_inc = 10, μ_max = 1e10).
//!
//! Why not the `levenberg-marquardt` crate: 0.15 needs nalgebra 0.34 (this crate uses 0.35) and
//! runs to convergence on its own, while early stopping on a validation set needs control after
//! every epoch — so this is a small loop on nalgebra ([`LevenbergMarquardt::epoch`]).
//!
//! For Marquardt scaling, zero diagonal entries of JᵀJ are floored at 1e-12·max(diag) so a
//! parameter with no influence does not make the system singular.

use super::NetworkError;
use nalgebra::{DMatrix, DVector};

/// A least-squares problem in model form: residuals e = y − ŷ(p) and J = ∂ŷ/∂p.
pub trait LeastSquares {
    /// Number of parameters.
    fn n_params(&self) -> usize;
    /// Number of residuals.
    fn n_residuals(&self) -> usize;
    /// e = y − ŷ(p), written to `e` (length [`LeastSquares::n_residuals`]).
    fn residuals(&self, p: &DVector<f64>, e: &mut DVector<f64>);
    /// J = ∂ŷ/∂p (n_residuals × n_params), written to `j`. Note the sign: J = −∂e/∂p.
    fn jacobian(&self, p: &DVector<f64>, j: &mut DMatrix<f64>);
}

/// Which damping matrix multiplies μ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    /// μ·I (paper Eq. 3).
    #[default]
    Levenberg,
    /// μ·diag(JᵀJ) (paper Eq. 4, Marquardt 1963): invariant to parameter scaling.
    Marquardt,
}

/// LM parameters (defaults: MATLAB `trainlm`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LmConfig {
    /// Initial μ (0.001).
    pub mu_initial: f64,
    /// Factor on success (0.1).
    pub mu_decrease: f64,
    /// Factor on failure (10).
    pub mu_increase: f64,
    /// Stop when μ exceeds this (1e10).
    pub mu_max: f64,
    /// Stop when ‖Jᵀe‖ falls below this (1e-7).
    pub min_gradient: f64,
    /// Damping matrix.
    pub damping: Damping,
}

impl Default for LmConfig {
    fn default() -> Self {
        Self {
            mu_initial: 1e-3,
            mu_decrease: 0.1,
            mu_increase: 10.0,
            mu_max: 1e10,
            min_gradient: 1e-7,
            damping: Damping::Levenberg,
        }
    }
}

impl LmConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), NetworkError> {
        let bad = |field: &'static str, reason: &str| {
            Err(NetworkError::InvalidConfig {
                field,
                reason: reason.into(),
            })
        };
        if !(self.mu_initial.is_finite() && self.mu_initial > 0.0) {
            return bad("mu_initial", "must be finite and > 0");
        }
        if !(self.mu_decrease > 0.0 && self.mu_decrease < 1.0) {
            return bad("mu_decrease", "must be in (0, 1)");
        }
        if !(self.mu_increase.is_finite() && self.mu_increase > 1.0) {
            return bad("mu_increase", "must be finite and > 1");
        }
        if !(self.mu_max.is_finite() && self.mu_max > self.mu_initial) {
            return bad("mu_max", "must be finite and > mu_initial");
        }
        if self.min_gradient.is_nan() || self.min_gradient < 0.0 {
            return bad("min_gradient", "must be >= 0");
        }
        Ok(())
    }
}

/// Why the LM iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LmStop {
    /// μ exceeded μ_max without finding a lower SSE (a local minimum to working precision).
    MuMax,
    /// ‖Jᵀe‖ < min_gradient.
    MinGradient,
    /// SSE is exactly zero.
    ZeroError,
}

/// Result of one epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EpochOutcome {
    /// A step was accepted; the new SSE.
    Step {
        /// SSE after the step.
        sse: f64,
    },
    /// No step taken; the iteration is over.
    Stopped(LmStop),
}

/// The LM state: parameters, their SSE, μ, and work buffers.
#[derive(Debug, Clone)]
pub struct LevenbergMarquardt {
    config: LmConfig,
    params: DVector<f64>,
    sse: f64,
    mu: f64,
    epochs: usize,
    e: DVector<f64>,
    trial_e: DVector<f64>,
    j: DMatrix<f64>,
    gradient_norm: f64,
}

impl LevenbergMarquardt {
    /// Starts at `params0` (length `problem.n_params()`).
    pub fn new<P: LeastSquares + ?Sized>(
        problem: &P,
        params0: DVector<f64>,
        config: LmConfig,
    ) -> Result<Self, NetworkError> {
        config.validate()?;
        if params0.len() != problem.n_params() {
            return Err(NetworkError::InvalidConfig {
                field: "params0",
                reason: format!(
                    "has {} values, the problem has {} parameters",
                    params0.len(),
                    problem.n_params()
                ),
            });
        }
        let m = problem.n_residuals();
        let mut e = DVector::zeros(m);
        problem.residuals(&params0, &mut e);
        let sse = e.norm_squared();
        Ok(Self {
            config,
            sse,
            mu: config.mu_initial,
            epochs: 0,
            trial_e: DVector::zeros(m),
            j: DMatrix::zeros(m, params0.len()),
            e,
            params: params0,
            gradient_norm: f64::INFINITY,
        })
    }

    /// One epoch: J and Jᵀe at the current point, then damped solves with μ rising ×10 until
    /// the SSE drops (accept, μ ×0.1) or μ > μ_max (stop).
    pub fn epoch<P: LeastSquares + ?Sized>(&mut self, problem: &P) -> EpochOutcome {
        if self.sse == 0.0 {
            return EpochOutcome::Stopped(LmStop::ZeroError);
        }
        if !self.sse.is_finite() {
            return EpochOutcome::Stopped(LmStop::MuMax);
        }
        problem.jacobian(&self.params, &mut self.j);
        let jtj = self.j.tr_mul(&self.j);
        let jte = self.j.tr_mul(&self.e);
        self.gradient_norm = jte.norm();
        if self.gradient_norm < self.config.min_gradient {
            return EpochOutcome::Stopped(LmStop::MinGradient);
        }
        let n = jtj.nrows();
        let diag: DVector<f64> = match self.config.damping {
            Damping::Levenberg => DVector::from_element(n, 1.0),
            Damping::Marquardt => {
                let d = jtj.diagonal();
                let floor = 1e-12 * d.max().max(f64::MIN_POSITIVE);
                d.map(|v| v.max(floor))
            }
        };
        while self.mu <= self.config.mu_max {
            let mut a = jtj.clone();
            for i in 0..n {
                a[(i, i)] += self.mu * diag[i];
            }
            if let Some(chol) = a.cholesky() {
                let h = chol.solve(&jte);
                let trial = &self.params + &h;
                problem.residuals(&trial, &mut self.trial_e);
                let trial_sse = self.trial_e.norm_squared();
                if trial_sse.is_finite() && trial_sse < self.sse {
                    self.params = trial;
                    std::mem::swap(&mut self.e, &mut self.trial_e);
                    self.sse = trial_sse;
                    self.mu = (self.mu * self.config.mu_decrease).max(1e-20);
                    self.epochs += 1;
                    return EpochOutcome::Step { sse: trial_sse };
                }
            }
            self.mu *= self.config.mu_increase;
        }
        EpochOutcome::Stopped(LmStop::MuMax)
    }

    /// Current parameters.
    pub fn params(&self) -> &DVector<f64> {
        &self.params
    }

    /// SSE at the current parameters.
    pub fn sse(&self) -> f64 {
        self.sse
    }

    /// Current damping μ.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// Accepted epochs so far.
    pub fn epochs(&self) -> usize {
        self.epochs
    }

    /// ‖Jᵀe‖ at the start of the last epoch (∞ before the first).
    pub fn gradient_norm(&self) -> f64 {
        self.gradient_norm
    }

    /// Runs epochs until a stop or `max_epochs`; returns the stop reason (None: epoch limit).
    pub fn run<P: LeastSquares + ?Sized>(
        &mut self,
        problem: &P,
        max_epochs: usize,
    ) -> Option<LmStop> {
        for _ in 0..max_epochs {
            if let EpochOutcome::Stopped(reason) = self.epoch(problem) {
                return Some(reason);
            }
        }
        None
    }
}
