//! Quarter-car models (paper Sec. 2): a 1-DOF base-excited model driven by the measured
//! lower-arm acceleration, and a 2-DOF road-driven model (sprung + unsprung mass) used by the
//! synthetic road source.
//!
//! Both are linear time-invariant state-space systems `ẋ = A x + B u (+ E u̇)` discretised
//! **exactly** at construction with the matrix exponential of an augmented matrix
//! (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., §6.3):
//!
//! * zero-order hold (ZOH): `x[k+1] = Φ x[k] + Γ₀ u[k]`, `Φ = e^{AT}`, `Γ₀ = ∫₀ᵀ e^{Aσ} dσ B`;
//! * first-order (triangle) hold (FOH, default), input linear between samples:
//!   `x[k+1] = Φ x[k] + Γ₀ u[k] + Γ₁ (u[k+1] − u[k])`, `Γ₁ = (1/T) ∫₀ᵀ e^{A(T−s)} s ds B`.
//!
//! `[Φ Γ₀ Γ₁]` is the top block row of `exp(M T)` with
//! `M = [[A, B, E/T], [0, 0, 1/T], [0, 0, 0]]` (the FOH input is the output of a double
//! integrator with constant slope over the step). The per-sample hot path is then a few
//! multiply-adds of plain `f64`s.
//!
//! FOH is exact when the continuous input is the straight-line interpolation of its samples;
//! for a sinusoid sampled at `fs` the hold itself attenuates the response at `f` by
//! `sinc²(f/fs)` (−0.13 % at 20 Hz / 1 kHz), an effect of the input reconstruction, not of the
//! discretisation.

use nalgebra::{DMatrix, DVector};

use crate::lanes::Lanes;

/// Standard gravity, m/s² (ISO 80000-3).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

/// Lowest accepted sample rate, Hz.
pub const MIN_SAMPLE_RATE_HZ: f64 = 100.0;
/// Highest accepted sample rate, Hz.
pub const MAX_SAMPLE_RATE_HZ: f64 = 10_000.0;

/// Damper value printed in the paper (Sec. 2.2, after its ref. \[12\]), N·s/m.
///
/// With m = 350 kg and k = 20 N/mm it gives ζ = c / (2√(km)) ≈ 2.94, a heavily overdamped
/// suspension: a decimal slip for [`DAMPING_NS_PER_M`] (ζ ≈ 0.29), the default. Kept for
/// reproducing the paper as printed (`--damping-ns-per-m 15564`).
pub const PAPER_DAMPING_NS_PER_M: f64 = 15_564.0;
/// The default damper, N·s/m: the paper's printed [`PAPER_DAMPING_NS_PER_M`] with its decimal
/// slip corrected (ζ ≈ 0.29 at 20 N/mm, 350 kg). The one default of the core's
/// [`QuarterCarParams`] and the shell's `analysis.damping_ns_per_m`.
pub const DAMPING_NS_PER_M: f64 = 1_556.4;
/// The probable intended damper value, N·s/m: [`DAMPING_NS_PER_M`] under its old name.
pub const LIKELY_INTENDED_DAMPING_NS_PER_M: f64 = DAMPING_NS_PER_M;

/// How the input is held between samples for the exact discretisation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hold {
    /// First-order (triangle) hold: input linear between samples. Default.
    Foh,
    /// Zero-order hold: input constant over each sample interval (exact for steps).
    Zoh,
}

/// Invalid quarter-car parameters or sample rate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuarterCarError {
    /// A parameter that must be finite and strictly positive is not.
    #[error("{field} must be > 0 and finite, got {value}")]
    NotPositive { field: &'static str, value: f64 },
    /// A parameter that must be finite and non-negative is not.
    #[error("{field} must be >= 0 and finite, got {value}")]
    Negative { field: &'static str, value: f64 },
    /// Sample rate outside the supported range.
    #[error("sample_rate_hz must be in {min}..={max} Hz, got {value}")]
    SampleRate { value: f64, min: f64, max: f64 },
    /// The discretisation produced a non-finite coefficient (should not happen for valid input).
    #[error("discretisation of the {model} model produced a non-finite coefficient")]
    Discretisation { model: &'static str },
}

fn check_positive(field: &'static str, value: f64) -> Result<(), QuarterCarError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(QuarterCarError::NotPositive { field, value })
    }
}

fn check_non_negative(field: &'static str, value: f64) -> Result<(), QuarterCarError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(QuarterCarError::Negative { field, value })
    }
}

fn check_sample_rate(value: f64) -> Result<(), QuarterCarError> {
    if value.is_finite() && (MIN_SAMPLE_RATE_HZ..=MAX_SAMPLE_RATE_HZ).contains(&value) {
        Ok(())
    } else {
        Err(QuarterCarError::SampleRate {
            value,
            min: MIN_SAMPLE_RATE_HZ,
            max: MAX_SAMPLE_RATE_HZ,
        })
    }
}

/// Exact discretisation of `ẋ = A x + B u + E u̇` with the given hold.
///
/// Returns `(Φ, Γ_prev, Γ_cur)` such that `x[k+1] = Φ x[k] + Γ_prev u[k] + Γ_cur u[k+1]`
/// (FOH: `Γ_prev = Γ₀ − Γ₁`, `Γ_cur = Γ₁`; ZOH: `Γ_prev = Γ₀`, `Γ_cur = 0`, `E` ignored).
fn discretise(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    e: Option<&DVector<f64>>,
    dt_s: f64,
    hold: Hold,
) -> (DMatrix<f64>, DVector<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::<f64>::zeros(n + 2, n + 2);
    m.view_mut((0, 0), (n, n)).copy_from(a);
    m.view_mut((0, n), (n, 1)).copy_from(b);
    if hold == Hold::Foh {
        if let Some(e) = e {
            m.view_mut((0, n + 1), (n, 1)).copy_from(&(e / dt_s));
        }
        m[(n, n + 1)] = 1.0 / dt_s;
    }
    let em = (m * dt_s).exp();
    let phi = em.view((0, 0), (n, n)).into_owned();
    let g0: DVector<f64> = em.view((0, n), (n, 1)).column(0).into_owned();
    let g1: DVector<f64> = em.view((0, n + 1), (n, 1)).column(0).into_owned();
    match hold {
        Hold::Foh => (phi, &g0 - &g1, g1),
        Hold::Zoh => (phi, g0, DVector::zeros(n)),
    }
}

/// Parameters of the 1-DOF base-excited quarter car.
///
/// Model (relative coordinate `z = x_s − x_u`): `m z̈ + c ż + k z = −m a_u`, with `a_u` the
/// wheel (lower-arm) acceleration. Defaults are the paper's (Sec. 2.2): m = 350 kg,
/// k = 20 N/mm, motion ratio 1, preload included, FOH; the damper is [`DAMPING_NS_PER_M`] =
/// 1,556.4 N·s/m (the paper prints 15,564, [`PAPER_DAMPING_NS_PER_M`], a decimal slip).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct QuarterCarParams {
    /// Sprung (body) mass carried by this corner, kg.
    pub sprung_mass_kg: f64,
    /// Damper coefficient at the wheel, N·s/m. Default [`DAMPING_NS_PER_M`]; see
    /// [`PAPER_DAMPING_NS_PER_M`].
    pub damping_ns_per_m: f64,
    /// Spring rate at the wheel, N/mm.
    pub stiffness_n_per_mm: f64,
    /// Ratio between accelerometer and wheel motion: `a_wheel = a_measured / motion_ratio`
    /// (e.g. 0.5 when the sensor sits half-way along the arm and so sees half the wheel motion).
    /// Default 1 (sensor moves with the wheel).
    pub motion_ratio: f64,
    /// Add the static preload `m·g` to the spring force (default true).
    pub include_preload: bool,
    /// Input hold used for the exact discretisation (default FOH).
    pub hold: Hold,
}

impl Default for QuarterCarParams {
    fn default() -> Self {
        QuarterCarParams {
            sprung_mass_kg: 350.0,
            damping_ns_per_m: DAMPING_NS_PER_M,
            stiffness_n_per_mm: 20.0,
            motion_ratio: 1.0,
            include_preload: true,
            hold: Hold::Foh,
        }
    }
}

impl QuarterCarParams {
    /// The paper's defaults with another spring rate (the stiffness sweep, 14–32 N/mm).
    pub fn with_stiffness(stiffness_n_per_mm: f64) -> Self {
        QuarterCarParams {
            stiffness_n_per_mm,
            ..Self::default()
        }
    }

    /// Checks every field: masses, stiffness and motion ratio > 0, damping >= 0, all finite.
    pub fn validate(&self) -> Result<(), QuarterCarError> {
        check_positive("sprung_mass_kg", self.sprung_mass_kg)?;
        check_non_negative("damping_ns_per_m", self.damping_ns_per_m)?;
        check_positive("stiffness_n_per_mm", self.stiffness_n_per_mm)?;
        check_positive("motion_ratio", self.motion_ratio)?;
        Ok(())
    }

    /// Spring rate in N/m.
    pub fn stiffness_n_per_m(&self) -> f64 {
        self.stiffness_n_per_mm * 1e3
    }

    /// Undamped natural frequency `f_n = √(k/m) / 2π`, Hz (paper Eq. 6).
    pub fn natural_frequency_hz(&self) -> f64 {
        (self.stiffness_n_per_m() / self.sprung_mass_kg).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Static sag `m·g/k`, m: the spring's compression under the sprung mass at rest (Hooke's
    /// law at the static load; g = [`STANDARD_GRAVITY_MPS2`]).
    pub fn static_sag_m(&self) -> f64 {
        self.sprung_mass_kg * STANDARD_GRAVITY_MPS2 / self.stiffness_n_per_m()
    }

    /// Damping ratio `ζ = c / (2√(k m))`.
    pub fn damping_ratio(&self) -> f64 {
        self.damping_ns_per_m / (2.0 * (self.stiffness_n_per_m() * self.sprung_mass_kg).sqrt())
    }
}

/// Per-sample output of [`QuarterCar`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct QuarterCarOutput {
    /// Spring deflection from static equilibrium, compression positive, m (`−z`).
    pub deflection_m: f64,
    /// Spring force, compression positive, N: `k·deflection (+ m·g if include_preload)`.
    pub spring_force_n: f64,
    /// Absolute acceleration of the sprung mass, m/s²: `a_s = a_u + z̈ = −(k z + c ż)/m`.
    pub sprung_accel_mps2: f64,
}

/// The discretised 1-DOF model, `x[k+1] = Φ·x[k] + Γ_prev·u[k] + Γ_cur·u[k+1]` with
/// `x = (z, ż)`, and its output gains (for vectorised sweeps, [`crate::sweep`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarCoefficients {
    pub phi: [[f64; 2]; 2],
    pub g_prev: [f64; 2],
    pub g_cur: [f64; 2],
    pub k_over_m: f64,
    pub c_over_m: f64,
    pub k_n_per_m: f64,
    pub preload_n: f64,
    pub inv_motion_ratio: f64,
}

/// The discretised 1-DOF model in `N` lanes, one variant per lane (lanes left at their default
/// are all zero and output 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct CarLanes<const N: usize> {
    p00: Lanes<N>,
    p01: Lanes<N>,
    p10: Lanes<N>,
    p11: Lanes<N>,
    gp0: Lanes<N>,
    gp1: Lanes<N>,
    gc0: Lanes<N>,
    gc1: Lanes<N>,
    neg_k_over_m: Lanes<N>,
    c_over_m: Lanes<N>,
    k: Lanes<N>,
    preload: Lanes<N>,
    inv_mr: Lanes<N>,
}

impl<const N: usize> CarLanes<N> {
    /// Lane `j` runs the model `c`.
    pub(crate) fn set_lane(&mut self, j: usize, c: &CarCoefficients) {
        self.p00.0[j] = c.phi[0][0];
        self.p01.0[j] = c.phi[0][1];
        self.p10.0[j] = c.phi[1][0];
        self.p11.0[j] = c.phi[1][1];
        self.gp0.0[j] = c.g_prev[0];
        self.gp1.0[j] = c.g_prev[1];
        self.gc0.0[j] = c.g_cur[0];
        self.gc1.0[j] = c.g_cur[1];
        self.neg_k_over_m.0[j] = -c.k_over_m;
        self.c_over_m.0[j] = c.c_over_m;
        self.k.0[j] = c.k_n_per_m;
        self.preload.0[j] = c.preload_n;
        self.inv_mr.0[j] = c.inv_motion_ratio;
    }

    /// Spring force `k·d + preload` (N, compression positive) at deflection `d` (m): the one
    /// formula of [`CarState::push`]'s force. Non-decreasing in `d` (`k > 0`; IEEE rounding
    /// is monotone), so the force extremes over samples are this at the deflection extremes.
    #[inline(always)]
    pub(crate) fn spring_force_n(&self, deflection_m: Lanes<N>) -> Lanes<N> {
        self.k * deflection_m + self.preload
    }

    /// The model of lane `j`.
    fn lane(&self, j: usize) -> CarCoefficients {
        CarCoefficients {
            phi: [
                [self.p00.0[j], self.p01.0[j]],
                [self.p10.0[j], self.p11.0[j]],
            ],
            g_prev: [self.gp0.0[j], self.gp1.0[j]],
            g_cur: [self.gc0.0[j], self.gc1.0[j]],
            k_over_m: -self.neg_k_over_m.0[j],
            c_over_m: self.c_over_m.0[j],
            k_n_per_m: self.k.0[j],
            preload_n: self.preload.0[j],
            inv_motion_ratio: self.inv_mr.0[j],
        }
    }
}

/// The outputs of [`CarState::push`] per lane (see [`QuarterCarOutput`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct CarLaneOutput<const N: usize> {
    pub(crate) deflection_m: Lanes<N>,
    pub(crate) spring_force_n: Lanes<N>,
    pub(crate) sprung_accel_mps2: Lanes<N>,
}

/// State `(z, ż)` and the previous input of the 1-DOF model in `N` lanes: the one
/// implementation behind [`QuarterCar`] (width 1) and the sweep's variants.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct CarState<const N: usize> {
    z_m: Lanes<N>,
    v_mps: Lanes<N>,
    u_prev: Lanes<N>,
}

impl<const N: usize> CarState<N> {
    /// One sample of the measured acceleration `a_u_mps2` (the same in every lane); `started`:
    /// a sample came before (the first one is the input at t = 0, the state stays at rest).
    #[inline(always)]
    pub(crate) fn push(
        &mut self,
        c: &CarLanes<N>,
        a_u_mps2: f64,
        started: bool,
    ) -> CarLaneOutput<N> {
        let u = Lanes::splat(a_u_mps2) * c.inv_mr;
        if started {
            let (z, v, up) = (self.z_m, self.v_mps, self.u_prev);
            self.z_m = c.p00 * z + c.p01 * v + c.gp0 * up + c.gc0 * u;
            self.v_mps = c.p10 * z + c.p11 * v + c.gp1 * up + c.gc1 * u;
        }
        self.u_prev = u;
        let deflection_m = -self.z_m;
        CarLaneOutput {
            deflection_m,
            spring_force_n: c.spring_force_n(deflection_m),
            sprung_accel_mps2: c.neg_k_over_m * self.z_m - c.c_over_m * self.v_mps,
        }
    }
}

/// Streaming 1-DOF base-excited quarter car (see [`QuarterCarParams`]): `CarState` at width 1.
///
/// Starts at rest at static equilibrium; the first pushed sample is the input at t = 0.
#[derive(Clone, Debug)]
pub struct QuarterCar {
    params: QuarterCarParams,
    sample_rate_hz: f64,
    coef: CarLanes<1>,
    state: CarState<1>,
    started: bool,
}

impl QuarterCar {
    /// Builds the model and its exact discretisation at `sample_rate_hz` (100 Hz–10 kHz).
    ///
    /// An overdamped car (ζ > 1, as the paper's printed damper gives) is accepted: callers read
    /// [`QuarterCarParams::damping_ratio`] and report it once.
    pub fn new(params: &QuarterCarParams, sample_rate_hz: f64) -> Result<Self, QuarterCarError> {
        params.validate()?;
        check_sample_rate(sample_rate_hz)?;
        let m = params.sprung_mass_kg;
        let c = params.damping_ns_per_m;
        let k = params.stiffness_n_per_m();
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -c / m]);
        let b = DVector::from_column_slice(&[0.0, -1.0]);
        let (phi, gp, gc) = discretise(&a, &b, None, 1.0 / sample_rate_hz, params.hold);
        let all = phi.iter().chain(gp.iter()).chain(gc.iter());
        if all.clone().any(|v| !v.is_finite()) {
            return Err(QuarterCarError::Discretisation { model: "1-DOF" });
        }
        let mut coef = CarLanes::default();
        coef.set_lane(
            0,
            &CarCoefficients {
                phi: [[phi[(0, 0)], phi[(0, 1)]], [phi[(1, 0)], phi[(1, 1)]]],
                g_prev: [gp[0], gp[1]],
                g_cur: [gc[0], gc[1]],
                k_over_m: k / m,
                c_over_m: c / m,
                k_n_per_m: k,
                preload_n: if params.include_preload {
                    m * STANDARD_GRAVITY_MPS2
                } else {
                    0.0
                },
                inv_motion_ratio: 1.0 / params.motion_ratio,
            },
        );
        Ok(QuarterCar {
            params: params.clone(),
            sample_rate_hz,
            coef,
            state: CarState::default(),
            started: false,
        })
    }

    /// Advances one sample with the measured lower-arm acceleration (m/s², gravity removed)
    /// and returns the outputs at that sample's instant.
    #[inline]
    pub fn push(&mut self, a_u_mps2: f64) -> QuarterCarOutput {
        let started = std::mem::replace(&mut self.started, true);
        let o = self.state.push(&self.coef, a_u_mps2, started);
        QuarterCarOutput {
            deflection_m: o.deflection_m.0[0],
            spring_force_n: o.spring_force_n.0[0],
            sprung_accel_mps2: o.sprung_accel_mps2.0[0],
        }
    }

    /// The discretised model (what [`QuarterCar::push`] computes with).
    pub fn coefficients(&self) -> CarCoefficients {
        self.coef.lane(0)
    }

    /// Back to rest at static equilibrium; the next sample is t = 0 again.
    pub fn reset(&mut self) {
        self.state = CarState::default();
        self.started = false;
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &QuarterCarParams {
        &self.params
    }

    /// Sample rate the model was discretised for, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Relative displacement `z = x_s − x_u` (m) and velocity `ż` (m/s) at the last sample.
    pub fn state(&self) -> (f64, f64) {
        (self.state.z_m.0[0], self.state.v_mps.0[0])
    }
}

/// Parameters of the 2-DOF quarter car driven by road displacement.
///
/// Equations (coordinates from static equilibrium, up positive):
/// `m_s z̈_s = −k_s (z_s − z_u) − c_s (ż_s − ż_u)`,
/// `m_u z̈_u = k_s (z_s − z_u) + c_s (ż_s − ż_u) − k_t (z_u − z_r) − c_t (ż_u − ż_r)`.
/// The tyre never leaves the road (linear model).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct QuarterCar2DofParams {
    /// Sprung mass, kg.
    pub sprung_mass_kg: f64,
    /// Unsprung mass (wheel, hub, lower arm share), kg.
    pub unsprung_mass_kg: f64,
    /// Suspension spring rate, N/mm.
    pub stiffness_n_per_mm: f64,
    /// Suspension damper, N·s/m.
    pub damping_ns_per_m: f64,
    /// Tyre vertical stiffness, N/m.
    pub tyre_stiffness_n_per_m: f64,
    /// Tyre damping, N·s/m (0 = none, default).
    pub tyre_damping_ns_per_m: f64,
}

impl Default for QuarterCar2DofParams {
    /// A sensible passenger-car corner: 350 kg sprung, 40 kg unsprung, 20 N/mm,
    /// [`DAMPING_NS_PER_M`] = 1,556.4 N·s/m (ζ ≈ 0.29), tyre 200 kN/m, no tyre damping.
    fn default() -> Self {
        QuarterCar2DofParams {
            sprung_mass_kg: 350.0,
            unsprung_mass_kg: 40.0,
            stiffness_n_per_mm: 20.0,
            damping_ns_per_m: DAMPING_NS_PER_M,
            tyre_stiffness_n_per_m: 200_000.0,
            tyre_damping_ns_per_m: 0.0,
        }
    }
}

impl QuarterCar2DofParams {
    /// Checks every field: masses and stiffnesses > 0, dampings >= 0, all finite.
    pub fn validate(&self) -> Result<(), QuarterCarError> {
        check_positive("sprung_mass_kg", self.sprung_mass_kg)?;
        check_positive("unsprung_mass_kg", self.unsprung_mass_kg)?;
        check_positive("stiffness_n_per_mm", self.stiffness_n_per_mm)?;
        check_non_negative("damping_ns_per_m", self.damping_ns_per_m)?;
        check_positive("tyre_stiffness_n_per_m", self.tyre_stiffness_n_per_m)?;
        check_non_negative("tyre_damping_ns_per_m", self.tyre_damping_ns_per_m)?;
        Ok(())
    }

    /// Body-bounce frequency estimate `√(k_s k_t/(k_s+k_t) / m_s) / 2π`, Hz.
    pub fn body_frequency_hz(&self) -> f64 {
        let ks = self.stiffness_n_per_mm * 1e3;
        let kt = self.tyre_stiffness_n_per_m;
        (ks * kt / (ks + kt) / self.sprung_mass_kg).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Wheel-hop frequency estimate `√((k_s+k_t)/m_u) / 2π`, Hz.
    pub fn wheel_hop_frequency_hz(&self) -> f64 {
        let ks = self.stiffness_n_per_mm * 1e3;
        ((ks + self.tyre_stiffness_n_per_m) / self.unsprung_mass_kg).sqrt()
            / (2.0 * std::f64::consts::PI)
    }
}

/// Per-sample output of [`QuarterCar2Dof`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct QuarterCar2DofOutput {
    /// Sprung-mass displacement from equilibrium, m (up positive).
    pub sprung_displacement_m: f64,
    /// Unsprung-mass displacement from equilibrium, m (up positive).
    pub unsprung_displacement_m: f64,
    /// Sprung-mass acceleration, m/s².
    pub sprung_accel_mps2: f64,
    /// Unsprung-mass (wheel / lower-arm) acceleration, m/s².
    pub unsprung_accel_mps2: f64,
    /// Suspension compression `z_u − z_s`, m (compression positive).
    pub suspension_deflection_m: f64,
    /// Dynamic tyre compression `z_r − z_u`, m (compression positive).
    pub tyre_deflection_m: f64,
}

/// Streaming 2-DOF quarter car driven by road displacement `z_r` (m), exact FOH discretisation.
///
/// State `[z_s, ż_s, z_u, ż_u]`; with tyre damping the road velocity enters as `E ż_r`, and
/// under FOH `ż_r` is constant over each step, which the augmented exponential handles exactly.
/// The reported unsprung acceleration then uses the road velocity of the step just ended
/// (the left limit: the FOH input has a slope break at each sample). Starts at rest with the
/// first road sample taken as the height at t = 0.
#[derive(Clone, Debug)]
pub struct QuarterCar2Dof {
    params: QuarterCar2DofParams,
    phi: [[f64; 4]; 4],
    g_prev: [f64; 4],
    g_cur: [f64; 4],
    x: [f64; 4],
    r_prev: f64,
    started: bool,
    ks: f64,
    cs: f64,
    kt: f64,
    ct: f64,
    inv_ms: f64,
    inv_mu: f64,
    fs: f64,
}

impl QuarterCar2Dof {
    /// Builds the model and its exact FOH discretisation at `sample_rate_hz` (100 Hz–10 kHz).
    pub fn new(
        params: &QuarterCar2DofParams,
        sample_rate_hz: f64,
    ) -> Result<Self, QuarterCarError> {
        params.validate()?;
        check_sample_rate(sample_rate_hz)?;
        let ms = params.sprung_mass_kg;
        let mu = params.unsprung_mass_kg;
        let ks = params.stiffness_n_per_mm * 1e3;
        let cs = params.damping_ns_per_m;
        let kt = params.tyre_stiffness_n_per_m;
        let ct = params.tyre_damping_ns_per_m;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            -ks / ms, -cs / ms, ks / ms, cs / ms,
            0.0, 0.0, 0.0, 1.0,
            ks / mu, cs / mu, -(ks + kt) / mu, -(cs + ct) / mu,
        ]);
        let b = DVector::from_column_slice(&[0.0, 0.0, 0.0, kt / mu]);
        let e = DVector::from_column_slice(&[0.0, 0.0, 0.0, ct / mu]);
        let (phi, gp, gc) = discretise(&a, &b, Some(&e), 1.0 / sample_rate_hz, Hold::Foh);
        if phi
            .iter()
            .chain(gp.iter())
            .chain(gc.iter())
            .any(|v| !v.is_finite())
        {
            return Err(QuarterCarError::Discretisation { model: "2-DOF" });
        }
        let mut phi_a = [[0.0; 4]; 4];
        for (i, row) in phi_a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = phi[(i, j)];
            }
        }
        Ok(QuarterCar2Dof {
            params: params.clone(),
            phi: phi_a,
            g_prev: [gp[0], gp[1], gp[2], gp[3]],
            g_cur: [gc[0], gc[1], gc[2], gc[3]],
            x: [0.0; 4],
            r_prev: 0.0,
            started: false,
            ks,
            cs,
            kt,
            ct,
            inv_ms: 1.0 / ms,
            inv_mu: 1.0 / mu,
            fs: sample_rate_hz,
        })
    }

    /// Advances one sample with the road height `road_m` (m) under the tyre.
    #[inline]
    pub fn push(&mut self, road_m: f64) -> QuarterCar2DofOutput {
        let mut road_vel = 0.0;
        if self.started {
            let x = self.x;
            let rp = self.r_prev;
            let mut nx = [0.0; 4];
            for (i, out) in nx.iter_mut().enumerate() {
                let p = &self.phi[i];
                *out = p[0] * x[0]
                    + p[1] * x[1]
                    + p[2] * x[2]
                    + p[3] * x[3]
                    + self.g_prev[i] * rp
                    + self.g_cur[i] * road_m;
            }
            self.x = nx;
            road_vel = (road_m - rp) * self.fs;
        } else {
            self.started = true;
        }
        self.r_prev = road_m;
        let [zs, vs, zu, vu] = self.x;
        let susp_force = self.ks * (zs - zu) + self.cs * (vs - vu);
        let tyre_force = self.kt * (road_m - zu) + self.ct * (road_vel - vu);
        QuarterCar2DofOutput {
            sprung_displacement_m: zs,
            unsprung_displacement_m: zu,
            sprung_accel_mps2: -susp_force * self.inv_ms,
            unsprung_accel_mps2: (susp_force + tyre_force) * self.inv_mu,
            suspension_deflection_m: zu - zs,
            tyre_deflection_m: road_m - zu,
        }
    }

    /// Back to rest; the next sample is t = 0 again.
    pub fn reset(&mut self) {
        self.x = [0.0; 4];
        self.r_prev = 0.0;
        self.started = false;
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &QuarterCar2DofParams {
        &self.params
    }
}

crate::named::named!(Hold { Foh => "foh", Zoh => "zoh" });

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_defaults_give_expected_frequency_and_damping() {
        let p = QuarterCarParams {
            damping_ns_per_m: PAPER_DAMPING_NS_PER_M,
            ..QuarterCarParams::default()
        };
        // f_n = sqrt(20000/350)/2pi = 1.2031 Hz; zeta = 15564 / (2 sqrt(7e6)) = 2.9413
        assert!((p.natural_frequency_hz() - 1.203_095).abs() < 1e-5);
        assert!((p.damping_ratio() - 2.941_3).abs() < 1e-3);
        // The default: 1556.4 / (2 sqrt(7e6)) = 0.29413.
        let q = QuarterCarParams::default();
        assert_eq!(q.damping_ns_per_m, DAMPING_NS_PER_M);
        assert!((q.damping_ratio() - 0.294_13).abs() < 1e-4);
    }

    #[test]
    fn validation_names_the_field() {
        let p = QuarterCarParams::with_stiffness(-3.0);
        let err = p.validate().unwrap_err().to_string();
        assert_eq!(err, "stiffness_n_per_mm must be > 0 and finite, got -3");
        let p = QuarterCarParams {
            damping_ns_per_m: f64::NAN,
            ..Default::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("damping_ns_per_m"));
        let e = QuarterCar::new(&QuarterCarParams::default(), 50.0).unwrap_err();
        assert!(e.to_string().contains("sample_rate_hz"));
        assert!(QuarterCar::new(&QuarterCarParams::default(), 20_000.0).is_err());
        let p2 = QuarterCar2DofParams {
            unsprung_mass_kg: 0.0,
            ..Default::default()
        };
        assert!(QuarterCar2Dof::new(&p2, 1000.0)
            .unwrap_err()
            .to_string()
            .starts_with("unsprung_mass_kg"));
    }

    #[test]
    fn static_preload_and_motion_ratio() {
        // Constant input from t=0 settles to z = -m a / k: compression m a / k, force m(g + a).
        let p = QuarterCarParams {
            damping_ns_per_m: DAMPING_NS_PER_M,
            motion_ratio: 0.5,
            ..Default::default()
        };
        let mut qc = QuarterCar::new(&p, 1000.0).unwrap();
        let mut out = QuarterCarOutput::default();
        for _ in 0..60_000 {
            out = qc.push(1.0); // wheel sees 2 m/s²
        }
        let expect_defl = 350.0 * 2.0 / 20_000.0;
        assert!((out.deflection_m - expect_defl).abs() < 1e-9);
        assert!((out.spring_force_n - 350.0 * (STANDARD_GRAVITY_MPS2 + 2.0)).abs() < 1e-6);
        assert!((out.sprung_accel_mps2 - 2.0).abs() < 1e-9);
        qc.reset();
        assert_eq!(qc.state(), (0.0, 0.0));
        let o = qc.push(0.0);
        assert!((o.spring_force_n - 350.0 * STANDARD_GRAVITY_MPS2).abs() < 1e-9);
    }
}
