//! Coil-spring fatigue chain: spring force → nominal stress → rainflow → strain-life damage
//! (Palmgren–Miner sum) → blocks to failure (paper Sec. 2, Fig. 4).
//!
//! Each sample goes through the rainflow hysteresis gate (in N); only closed cycles are mapped
//! to stress and damaged (a Neuber + life solve per cycle). `finish(mode)` closes the residue
//! and gives the life of the block, `blocks_to_failure = 1 / D_block`.
//!
//! **Nominal stress.** Either a linear coefficient (MPa per N, as from an FE unit-load case,
//! with any notch factor folded in), or the helical-spring Wahl formula for the wire's torsional
//! shear stress `τ = K_w·8FD/(πd³)`, `K_w = (4C−1)/(4C−4) + 0.615/C`, `C = D/d`
//! (Wahl 1963; Shigley, *Mechanical Engineering Design*, §10-3). The strain-life data are
//! uniaxial, so the shear stress is converted to the von Mises equivalent `σ_eq = √3·τ`
//! (pure shear), with its sign kept (compression of the spring is the loading direction of
//! the force signal; the force includes the static preload).
//!
//! **Default calibration.** Wahl with wire `d = 12 mm`, mean coil `D = 100 mm`
//! (`C = 8.33`, `K_w = 1.176`, 0.300 MPa/N; `G d⁴/(8D³) ≈ 205 N/mm` per active turn, so ≈ 10
//! active turns give the nominal 20 N/mm). The static preload `m·g = 3434 N` of a 350 kg
//! corner gives `σ_eq ≈ 1031 MPa` (τ ≈ 595 MPa, a usual passenger-car design level); with
//! SAE 5160, SWT and Neuber a ±1 kN cycle lives ≈ 1.5·10⁶ cycles and a ±3 kN cycle ≈ 10³, so
//! 60–120 s road blocks with dynamic ±1–3 kN fall in the paper's Table 2 range (10²–10⁹).

use crate::rainflow::{Cycle, Rainflow, RainflowError, ResidueMode};
use crate::spectra::{CycleSpectra, SpectraParams};
use crate::strain_life::{LifeModel, LocalModel, Material, StrainLife, StrainLifeError};
use thiserror::Error;

/// Errors from building a [`SpringFatigue`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FatigueError {
    /// A stress-map parameter is out of range.
    #[error("stress_map: {field} = {value} is invalid ({reason})")]
    InvalidStressMap {
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// Requirement.
        reason: &'static str,
    },
    /// `hysteresis_n` must be finite and `≥ 0`.
    #[error("fatigue: hysteresis_n must be finite and >= 0, got {0}")]
    InvalidHysteresis(f64),
    /// Bad material.
    #[error(transparent)]
    Material(#[from] StrainLifeError),
    /// Bad rainflow parameters.
    #[error(transparent)]
    Rainflow(#[from] RainflowError),
}

/// Spring force → nominal (uniaxial equivalent) stress.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StressMap {
    /// `S = k·F` (MPa per N, e.g. from an FE unit-load case).
    Linear {
        /// `k` (MPa/N), > 0.
        stress_per_newton_mpa: f64,
    },
    /// `S = √3·K_w·8FD/(πd³)` (Wahl shear stress → von Mises equivalent).
    Wahl {
        /// Wire diameter `d` (mm).
        wire_diameter_mm: f64,
        /// Mean coil diameter `D` (mm).
        coil_diameter_mm: f64,
    },
}

impl Default for StressMap {
    fn default() -> Self {
        StressMap::Wahl {
            wire_diameter_mm: 12.0,
            coil_diameter_mm: 100.0,
        }
    }
}

impl StressMap {
    /// Nominal stress (MPa) for a spring force (N). Linear in `force_n` for both variants.
    pub fn stress_mpa(&self, force_n: f64) -> f64 {
        self.stress_per_newton_mpa() * force_n
    }

    /// The map's slope (MPa per N).
    pub fn stress_per_newton_mpa(&self) -> f64 {
        match *self {
            StressMap::Linear {
                stress_per_newton_mpa,
            } => stress_per_newton_mpa,
            StressMap::Wahl {
                wire_diameter_mm: d,
                coil_diameter_mm: dm,
            } => {
                let k_w = wahl_factor(dm / d);
                3f64.sqrt() * k_w * 8.0 * dm / (std::f64::consts::PI * d * d * d)
            }
        }
    }

    /// Checks the parameters (positive, finite; Wahl needs spring index `C = D/d > 1`).
    pub fn validate(&self) -> Result<(), FatigueError> {
        let bad = |field, value, reason| {
            Err(FatigueError::InvalidStressMap {
                field,
                value,
                reason,
            })
        };
        match *self {
            StressMap::Linear {
                stress_per_newton_mpa: k,
            } => {
                if !(k.is_finite() && k > 0.0) {
                    return bad("stress_per_newton_mpa", k, "must be finite and > 0");
                }
            }
            StressMap::Wahl {
                wire_diameter_mm: d,
                coil_diameter_mm: dm,
            } => {
                if !(d.is_finite() && d > 0.0) {
                    return bad("wire_diameter_mm", d, "must be finite and > 0");
                }
                if !(dm.is_finite() && dm > d) {
                    return bad(
                        "coil_diameter_mm",
                        dm,
                        "must be finite and > wire_diameter_mm (spring index C > 1)",
                    );
                }
            }
        }
        Ok(())
    }
}

/// Wahl stress-correction factor `K_w = (4C−1)/(4C−4) + 0.615/C`.
pub fn wahl_factor(spring_index: f64) -> f64 {
    let c = spring_index;
    (4.0 * c - 1.0) / (4.0 * c - 4.0) + 0.615 / c
}

/// Parameters of the spring fatigue chain.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FatigueParams {
    /// Force → stress.
    pub stress_map: StressMap,
    /// Spring steel (default SAE 5160).
    pub material: Material,
    /// Life curve (default SWT, as the paper).
    pub life_model: LifeModel,
    /// Local model (default Neuber).
    pub local_model: LocalModel,
    /// Rainflow hysteresis gate on the force (N); default 20 N (≈ 6 MPa of stress range).
    pub hysteresis_n: f64,
}

impl Default for FatigueParams {
    fn default() -> Self {
        Self {
            stress_map: StressMap::default(),
            material: Material::sae5160(),
            life_model: LifeModel::Swt,
            local_model: LocalModel::Neuber,
            hysteresis_n: 20.0,
        }
    }
}

/// Histogram of cycle counts by nominal stress range, fixed bins (bounded memory).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RangeHistogram {
    /// Bin width (MPa); bin `i` covers `[i·w, (i+1)·w)`.
    pub bin_width_mpa: f64,
    /// Cycle counts (half cycles count 0.5) per bin.
    pub counts: Vec<f64>,
    /// Counts with range `≥ counts.len()·w`.
    pub overflow: f64,
}

impl RangeHistogram {
    /// Number of bins.
    pub const BINS: usize = 64;
    /// Bin width (MPa): 64 × 25 MPa covers 0–1600 MPa of stress range.
    pub const BIN_WIDTH_MPA: f64 = 25.0;

    /// Empty histogram with the fixed bins.
    pub fn new() -> Self {
        Self {
            bin_width_mpa: Self::BIN_WIDTH_MPA,
            counts: vec![0.0; Self::BINS],
            overflow: 0.0,
        }
    }

    /// Adds `count` cycles of stress range `range_mpa`.
    pub fn add(&mut self, range_mpa: f64, count: f64) {
        let i = (range_mpa / self.bin_width_mpa).floor();
        if i >= 0.0 && (i as usize) < self.counts.len() {
            self.counts[i as usize] += count;
        } else {
            self.overflow += count;
        }
    }

    /// Total counted cycles.
    pub fn total(&self) -> f64 {
        self.counts.iter().sum::<f64>() + self.overflow
    }
}

impl Default for RangeHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Result of a block.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FatigueSummary {
    /// Counted cycles (half cycles count 0.5).
    pub cycles: f64,
    /// Miner damage of the block `Σ nᵢ/N_f,i`.
    pub damage: f64,
    /// `1 / damage` (∞ when no damage).
    pub blocks_to_failure: f64,
    /// Stress-range histogram.
    pub range_histogram: RangeHistogram,
    /// The force's cycle spectra, when on ([`SpringFatigue::with_spectra`]).
    #[serde(skip)]
    pub spectra: Option<Box<CycleSpectra>>,
}

/// Damage accumulator (separate from the counter so the counter's callback can borrow it).
#[derive(Clone, Debug)]
struct Accumulator {
    strain_life: StrainLife,
    stress_per_newton_mpa: f64,
    damage: f64,
    cycles: f64,
    histogram: RangeHistogram,
    spectra: Option<Box<CycleSpectra>>,
}

impl Accumulator {
    #[inline]
    fn add(&mut self, c: Cycle) {
        let k = self.stress_per_newton_mpa;
        let s = Cycle {
            range: k * c.range,
            mean: k * c.mean,
            count: c.count,
            from: k * c.from,
            to: k * c.to,
        };
        let d = self.strain_life.damage(&s);
        self.damage += d;
        self.cycles += c.count;
        self.histogram.add(s.range, c.count);
        if let Some(sp) = self.spectra.as_mut() {
            sp.add(&c, d);
        }
    }
}

/// Streaming coil-spring fatigue of one block (road segment). `Clone` = snapshot.
#[derive(Clone, Debug)]
pub struct SpringFatigue {
    rainflow: Rainflow,
    acc: Accumulator,
}

impl SpringFatigue {
    /// Validates the parameters and builds the chain.
    pub fn new(p: &FatigueParams) -> Result<Self, FatigueError> {
        p.stress_map.validate()?;
        if !(p.hysteresis_n.is_finite() && p.hysteresis_n >= 0.0) {
            return Err(FatigueError::InvalidHysteresis(p.hysteresis_n));
        }
        let strain_life = StrainLife::new(&p.material, p.life_model, p.local_model)?;
        Ok(Self {
            rainflow: Rainflow::new(p.hysteresis_n)?,
            acc: Accumulator {
                strain_life,
                stress_per_newton_mpa: p.stress_map.stress_per_newton_mpa(),
                damage: 0.0,
                cycles: 0.0,
                histogram: RangeHistogram::new(),
                spectra: None,
            },
        })
    }

    /// Also bins every counted cycle of the force into the from–to and range–mean matrices
    /// and sums `n·ΔF^m` for the damage-equivalent load ([`crate::spectra`]).
    pub fn with_spectra(mut self, p: &SpectraParams) -> Self {
        self.acc.spectra = Some(Box::new(CycleSpectra::new(p)));
        self
    }

    /// Feeds one spring-force sample (N). Non-finite samples are skipped and counted.
    #[inline]
    pub fn push(&mut self, force_n: f64) {
        let acc = &mut self.acc;
        self.rainflow.push(force_n, &mut |c| acc.add(c));
    }

    /// The rainflow counter's pending excursion ([`Rainflow::pending`]).
    #[inline]
    pub fn pending(&self) -> Option<(f64, f64)> {
        self.rainflow.pending()
    }

    /// Moves the pending extreme ([`Rainflow::extend_pending`]).
    #[inline]
    pub fn extend_pending(&mut self, force_n: f64) {
        self.rainflow.extend_pending(force_n);
    }

    /// Miner damage of the cycles closed so far (residue not included).
    pub fn damage(&self) -> f64 {
        self.acc.damage
    }

    /// Cycles closed so far (residue not included).
    pub fn cycles(&self) -> f64 {
        self.acc.cycles
    }

    /// The rainflow counter (residue, turning points, rejected samples).
    pub fn rainflow(&self) -> &Rainflow {
        &self.rainflow
    }

    /// Closes the residue per `mode` and returns the block's result.
    pub fn finish(self, mode: ResidueMode) -> FatigueSummary {
        let Self { rainflow, mut acc } = self;
        rainflow.finish(mode, &mut |c| acc.add(c));
        FatigueSummary {
            cycles: acc.cycles,
            damage: acc.damage,
            blocks_to_failure: if acc.damage > 0.0 {
                1.0 / acc.damage
            } else {
                f64::INFINITY
            },
            range_histogram: acc.histogram,
            spectra: acc.spectra,
        }
    }

    /// The result if the block ended now (`clone().finish(mode)`).
    pub fn summary(&self, mode: ResidueMode) -> FatigueSummary {
        self.clone().finish(mode)
    }
}
