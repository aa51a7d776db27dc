//! Synthetic road: ISO 8608 random profile, optional slow roughness modulation and half-sine
//! speed bumps, driven through the 2-DOF quarter car to give lower-arm (unsprung-mass)
//! acceleration. Pure, streaming, bit-reproducible from a `ChaCha8Rng` seed.
//!
//! **Profile.** ISO 8608:2016 §5 gives the displacement PSD (one-sided, spatial)
//! `G_d(n) = G_d(n₀) (n/n₀)^{−2}`, `n₀ = 0.1 cycles/m`, with class geometric-mean values
//! (Table 1/2) `G_d(n₀)` = A 16, B 64, C 256, D 1024, E 4096, F 16 384, G 65 536, H 262 144
//! × 10⁻⁶ m³. At speed `v` it is generated in time as the Ornstein–Uhlenbeck process
//! `dz_r = −2π n_c v z_r dt + 2π n₀ √(G_d(n₀) v / 2) dW` (W a unit Wiener process), whose
//! one-sided PSD `G_d(n₀) n₀² / (n² + n_c²)` (in spatial frequency) is the ISO slope above
//! the small cut-off `n_c` (default 0.01 cycles/m, which keeps the variance finite). The
//! process is sampled exactly (AR(1) with `ρ = e^{−2π n_c v T}`), so no integration error.
//! The common form `ż = −2π n_c v z + 2π n₀ √(G_d v) w` holds for `w` of one-sided unit PSD;
//! the `√(·/2)` here is the same thing for a two-sided unit-intensity Wiener increment.
//!
//! **Modulation** (optional): real roads are not stationary; the noise intensity is scaled by
//! `g = exp(σ X − σ²)` with `X` a unit-variance OU process of correlation length `L_c` (m).
//! `E[g²] = 1`, so the mean PSD is still the ISO class, while the (locally Gaussian) response
//! gets kurtosis ≈ `3 e^{4σ²}` (σ = 0.27 → ≈ 4.0, the paper's rural value).
//!
//! **Bumps** (optional): half-sine humps `h sin(π s / L)` over length `L`, starts spaced by a
//! uniform random interval, added to the profile.
//!
//! The vehicle is the 2-DOF [`QuarterCar2Dof`] with the likely intended damper 1,556.4 N·s/m
//! (not the paper's overdamped 15,564 N·s/m, see [`crate::quarter_car`]) for realism; the
//! output is the dynamic unsprung acceleration (gravity not included), what a lower-arm
//! accelerometer with gravity removed reads.
//!
//! **Preset results** (120 s at 1 kHz, seeds 1–4, see `tests/models/road.rs`): residential kurtosis
//! 8.9–11.2, mean 9.7 (paper 9.68); rural 3.8–4.0 (paper 4.02); RMS ≈ 3.1 / 9.1 m/s². The
//! lower-arm acceleration PSD peaks at the wheel-hop frequency (≈ 11.5 Hz), not at the 1–2 Hz
//! the paper reports: for an ISO 8608 road (w = 2, flat road-velocity spectrum) the unsprung
//! acceleration of a linear quarter car is necessarily dominated by wheel hop; the 1–2 Hz
//! content (body bounce ≈ 1.1 Hz, bump fundamental ≈ 1.1 Hz for 3.7 m at 30 km/h) is present
//! but lower. The paper's peak probably reflects its sensor / pre-processing (or a low-pass),
//! which is not specified.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::quarter_car::{
    QuarterCar2Dof, QuarterCar2DofOutput, QuarterCar2DofParams, QuarterCarError,
};

/// ISO 8608 reference spatial frequency `n₀`, cycles/m.
pub const ISO8608_N0_CYCLES_PER_M: f64 = 0.1;

/// ISO 8608 road class (A very good … H very poor).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Iso8608Class {
    A,
    B,
    C,
    D,
    E,
    F,
    G,
    H,
}

impl Iso8608Class {
    /// Geometric-mean `G_d(n₀)` of the class, m³ (ISO 8608:2016 Table 1): 16·4^i × 10⁻⁶.
    pub fn gd_n0_m3(self) -> f64 {
        let i = self as i32;
        16e-6 * 4f64.powi(i)
    }

    /// The class for a letter `A`..`H` (case-insensitive).
    pub fn from_letter(c: char) -> Option<Self> {
        use Iso8608Class::*;
        Some(match c.to_ascii_uppercase() {
            'A' => A,
            'B' => B,
            'C' => C,
            'D' => D,
            'E' => E,
            'F' => F,
            'G' => G,
            'H' => H,
            _ => return None,
        })
    }

    /// ISO 8608 displacement PSD `G_d(n) = G_d(n₀) (n/n₀)^{−2}`, m³ (one-sided, spatial).
    pub fn gd_m3(self, n_cycles_per_m: f64) -> f64 {
        let r = n_cycles_per_m / ISO8608_N0_CYCLES_PER_M;
        self.gd_n0_m3() / (r * r)
    }
}

/// The two built-in drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoadPreset {
    /// Smooth road (class A), 30 km/h, 85 mm × 3.7 m half-sine speed bumps every 20–40 s.
    Residential,
    /// Rougher road (class B), log-normal roughness modulation (σ = 0.27, 20 m), 70 km/h, no bumps.
    Rural,
}

/// Half-sine speed bumps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BumpParams {
    /// Bump height, m.
    pub height_m: f64,
    /// Bump length along the road, m.
    pub length_m: f64,
    /// Shortest time between bump starts, s.
    pub min_interval_s: f64,
    /// Longest time between bump starts, s.
    pub max_interval_s: f64,
}

/// Slow log-normal modulation of the roughness intensity (see the module docs).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModulationParams {
    /// σ of ln(intensity); response kurtosis ≈ 3 e^{4σ²}.
    pub log_std: f64,
    /// Correlation length of the modulation, m.
    pub correlation_length_m: f64,
}

/// Everything that defines a synthetic drive.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoadParams {
    /// ISO 8608 class of the random profile.
    pub iso8608_class: Iso8608Class,
    /// Constant vehicle speed, km/h.
    pub speed_kmh: f64,
    /// Low cut-off of the profile PSD `n_c`, cycles/m.
    #[serde(default = "default_cutoff")]
    pub cutoff_cycles_per_m: f64,
    /// Speed bumps, if any.
    #[serde(default)]
    pub bumps: Option<BumpParams>,
    /// Roughness modulation, if any.
    #[serde(default)]
    pub modulation: Option<ModulationParams>,
    /// The vehicle corner that turns the profile into lower-arm acceleration.
    #[serde(default)]
    pub vehicle: QuarterCar2DofParams,
}

fn default_cutoff() -> f64 {
    0.01
}

/// Invalid road parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    /// A field out of range.
    #[error("{field} {requirement}, got {value}")]
    Invalid {
        field: &'static str,
        requirement: &'static str,
        value: f64,
    },
    /// The vehicle parameters or the sample rate are invalid.
    #[error("vehicle: {0}")]
    Vehicle(#[from] QuarterCarError),
}

fn require(
    ok: bool,
    field: &'static str,
    requirement: &'static str,
    value: f64,
) -> Result<(), RoadError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(RoadError::Invalid {
            field,
            requirement,
            value,
        })
    }
}

impl RoadParams {
    /// The built-in presets, tuned so that 120 s at 1 kHz gives lower-arm kurtosis near the
    /// paper's (residential 9.68, rural 4.02); see the tests for the bands.
    pub fn preset(p: RoadPreset) -> Self {
        match p {
            RoadPreset::Residential => RoadParams {
                iso8608_class: Iso8608Class::A,
                speed_kmh: 30.0,
                cutoff_cycles_per_m: default_cutoff(),
                bumps: Some(BumpParams {
                    height_m: 0.085,
                    length_m: 3.7,
                    min_interval_s: 20.0,
                    max_interval_s: 40.0,
                }),
                modulation: None,
                vehicle: QuarterCar2DofParams::default(),
            },
            RoadPreset::Rural => RoadParams {
                iso8608_class: Iso8608Class::B,
                speed_kmh: 70.0,
                cutoff_cycles_per_m: default_cutoff(),
                bumps: None,
                modulation: Some(ModulationParams {
                    log_std: 0.27,
                    correlation_length_m: 20.0,
                }),
                vehicle: QuarterCar2DofParams::default(),
            },
        }
    }

    /// Speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.speed_kmh / 3.6
    }

    /// Checks every field (names the bad one).
    pub fn validate(&self) -> Result<(), RoadError> {
        let v = self.speed_kmh;
        require(v > 0.0 && v <= 400.0, "speed_kmh", "must be in (0, 400]", v)?;
        let nc = self.cutoff_cycles_per_m;
        require(
            nc > 0.0 && nc < ISO8608_N0_CYCLES_PER_M,
            "cutoff_cycles_per_m",
            "must be in (0, 0.1)",
            nc,
        )?;
        if let Some(b) = &self.bumps {
            require(
                b.height_m.abs() <= 1.0,
                "bumps.height_m",
                "must be in [-1, 1] m",
                b.height_m,
            )?;
            require(
                b.length_m > 0.0,
                "bumps.length_m",
                "must be > 0",
                b.length_m,
            )?;
            let dur = b.length_m / self.speed_mps();
            require(
                b.min_interval_s > dur,
                "bumps.min_interval_s",
                "must exceed the bump duration length_m / speed",
                b.min_interval_s,
            )?;
            require(
                b.max_interval_s >= b.min_interval_s,
                "bumps.max_interval_s",
                "must be >= bumps.min_interval_s",
                b.max_interval_s,
            )?;
        }
        if let Some(m) = &self.modulation {
            require(
                (0.0..=2.0).contains(&m.log_std),
                "modulation.log_std",
                "must be in [0, 2]",
                m.log_std,
            )?;
            require(
                m.correlation_length_m > 0.0,
                "modulation.correlation_length_m",
                "must be > 0",
                m.correlation_length_m,
            )?;
        }
        self.vehicle.validate()?;
        Ok(())
    }
}

/// Streaming road height `z_r(t)` (m): ISO 8608 profile (+ modulation) + bumps.
#[derive(Clone, Debug)]
pub struct RoadProfile {
    rng: ChaCha8Rng,
    dt_s: f64,
    rho: f64,
    innovation_std_m: f64,
    z_m: f64,
    modulation: Option<(f64, f64, f64)>, // (rho_x, sqrt(1 - rho_x²), log_std)
    x_mod: f64,
    bumps: Option<BumpParams>,
    bump_duration_s: f64,
    next_bump_s: f64,
    t_s: f64,
}

impl RoadProfile {
    /// A profile sampled at `sample_rate_hz`, seeded by `seed`.
    pub fn new(params: &RoadParams, sample_rate_hz: f64, seed: u64) -> Result<Self, RoadError> {
        params.validate()?;
        require(
            sample_rate_hz > 0.0,
            "sample_rate_hz",
            "must be > 0",
            sample_rate_hz,
        )?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let v = params.speed_mps();
        let dt = 1.0 / sample_rate_hz;
        let a = 2.0 * std::f64::consts::PI * params.cutoff_cycles_per_m * v;
        let n0 = ISO8608_N0_CYCLES_PER_M;
        let b2 = 2.0 * std::f64::consts::PI.powi(2) * n0 * n0 * params.iso8608_class.gd_n0_m3() * v;
        let stationary_var = b2 / (2.0 * a);
        let rho = (-a * dt).exp();
        let innovation_std_m = (stationary_var * (1.0 - rho * rho)).sqrt();
        let (modulation, x_mod) = match &params.modulation {
            Some(m) => {
                let tau = m.correlation_length_m / v;
                let rx = (-dt / tau).exp();
                let x0: f64 = rng.sample(StandardNormal);
                (Some((rx, (1.0 - rx * rx).sqrt(), m.log_std)), x0)
            }
            None => (None, 0.0),
        };
        let (bump_duration_s, next_bump_s) = match &params.bumps {
            Some(b) => {
                let first = b.min_interval_s * rng.random_range(0.25..=1.0);
                (b.length_m / v, first)
            }
            None => (0.0, f64::INFINITY),
        };
        Ok(RoadProfile {
            rng,
            dt_s: dt,
            rho,
            innovation_std_m,
            z_m: 0.0,
            modulation,
            x_mod,
            bumps: params.bumps.clone(),
            bump_duration_s,
            next_bump_s,
            t_s: 0.0,
        })
    }

    /// Road height at the next sample, m. The first sample is t = 0 with height 0.
    pub fn next_height_m(&mut self) -> f64 {
        let t = self.t_s;
        let z = self.z_m;
        // Advance the random profile to the following sample.
        let xi: f64 = self.rng.sample(StandardNormal);
        let gain = match self.modulation {
            Some((rx, sx, sigma)) => {
                let g = (sigma * self.x_mod - sigma * sigma).exp();
                let e: f64 = self.rng.sample(StandardNormal);
                self.x_mod = rx * self.x_mod + sx * e;
                g
            }
            None => 1.0,
        };
        self.z_m = self.rho * z + gain * self.innovation_std_m * xi;
        // Bumps.
        let mut bump = 0.0;
        if let Some(b) = &self.bumps {
            let tau = t - self.next_bump_s;
            if tau >= self.bump_duration_s {
                let gap = self.rng.random_range(b.min_interval_s..=b.max_interval_s);
                self.next_bump_s += gap;
            } else if tau > 0.0 {
                bump = b.height_m * (std::f64::consts::PI * tau / self.bump_duration_s).sin();
            }
        }
        self.t_s = t + self.dt_s;
        z + bump
    }

    /// Time of the next sample, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }
}

/// Synthetic lower-arm acceleration (m/s²): [`RoadProfile`] through [`QuarterCar2Dof`].
/// An endless iterator.
#[derive(Clone, Debug)]
pub struct SyntheticRoad {
    profile: RoadProfile,
    car: QuarterCar2Dof,
    sample_rate_hz: f64,
    samples: u64,
    last_road_m: f64,
    last: QuarterCar2DofOutput,
}

impl SyntheticRoad {
    /// A drive sampled at `sample_rate_hz` (100 Hz–10 kHz), seeded by `seed`.
    pub fn new(params: &RoadParams, sample_rate_hz: f64, seed: u64) -> Result<Self, RoadError> {
        let car = QuarterCar2Dof::new(&params.vehicle, sample_rate_hz)?;
        let profile = RoadProfile::new(params, sample_rate_hz, seed)?;
        Ok(SyntheticRoad {
            profile,
            car,
            sample_rate_hz,
            samples: 0,
            last_road_m: 0.0,
            last: QuarterCar2DofOutput::default(),
        })
    }

    /// The next lower-arm acceleration sample, m/s².
    #[inline]
    pub fn next_accel_mps2(&mut self) -> f64 {
        self.last_road_m = self.profile.next_height_m();
        self.last = self.car.push(self.last_road_m);
        self.samples += 1;
        self.last.unsprung_accel_mps2
    }

    /// Time of the next sample to be returned, s (samples returned so far / fs).
    pub fn time_s(&self) -> f64 {
        self.samples as f64 / self.sample_rate_hz
    }

    /// Samples returned so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Road height under the tyre at the last sample, m.
    pub fn last_road_m(&self) -> f64 {
        self.last_road_m
    }

    /// Full 2-DOF output at the last sample.
    pub fn last_output(&self) -> &QuarterCar2DofOutput {
        &self.last
    }
}

impl Iterator for SyntheticRoad {
    type Item = f64;

    fn next(&mut self) -> Option<f64> {
        Some(self.next_accel_mps2())
    }
}

crate::named::named!(RoadPreset { Residential => "residential", Rural => "rural" });
