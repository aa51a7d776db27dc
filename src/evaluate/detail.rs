//! Drive detail of one variant for the report: the rainflow range–mean matrix of its nominal
//! spring stress over the whole drive and its ISO 2631-1 running r.m.s. (1 s, eq. 2) against
//! time with the MTVV. A second pass over the inputs with the scalar models
//! ([`QuarterCar`], [`Rainflow`], [`RideEvaluator`]), which the sweep reproduces bit for bit, so
//! the matrix's cycles are the whole drive's cycles of that variant. Memory is bounded: the
//! matrix is sparse over fixed bins, the running r.m.s. is kept as its maximum per 0.1 s.

use std::collections::BTreeMap;

use serde::Serialize;

use super::analysis::AnalysisConfig;
use crate::iso2631::RideEvaluator;
use crate::quarter_car::{QuarterCar, QuarterCarParams};
use crate::rainflow::{Cycle, Rainflow, ResidueMode};

/// Bin width of the matrix's stress range, MPa.
pub const RANGE_BIN_MPA: f64 = 20.0;
/// Bin width of the matrix's mean stress, MPa.
pub const MEAN_BIN_MPA: f64 = 20.0;
/// Time resolution of the kept running r.m.s., s.
pub const RUNNING_BIN_S: f64 = 0.1;

/// Rainflow range–mean matrix: counts (half cycles 0.5) per (range bin, mean bin).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RangeMeanMatrix {
    pub range_bin_mpa: f64,
    pub mean_bin_mpa: f64,
    /// `((range bin i, mean bin j), count)`: range `[i·w, (i+1)·w)`, mean `[j·w, (j+1)·w)`.
    pub cells: Vec<((i64, i64), f64)>,
    pub cycles: f64,
}

/// The detail of one variant over the drive.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveDetail {
    pub variant: usize,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub matrix: RangeMeanMatrix,
    /// `(drive time s, max running r.m.s. in the 0.1 s bin, m/s²)`.
    pub running_rms: Vec<(f64, f64)>,
    pub mtvv_mps2: f64,
    pub mtvv_time_s: f64,
}

/// The streaming second pass.
pub struct DetailPass {
    variant: usize,
    params: QuarterCarParams,
    car: QuarterCar,
    rainflow: Rainflow,
    ride: RideEvaluator,
    stress_per_newton_mpa: f64,
    residue: ResidueMode,
    cells: BTreeMap<(i64, i64), f64>,
    cycles: f64,
    samples: u64,
    sample_rate_hz: f64,
    bin_samples: u64,
    running: Vec<(f64, f64)>,
    bin_max: f64,
    mtvv: (f64, f64),
}

fn add_cycle(cells: &mut BTreeMap<(i64, i64), f64>, cycles: &mut f64, k: f64, c: &Cycle) {
    let range = k * c.range;
    let mean = k * c.mean;
    let key = (
        (range / RANGE_BIN_MPA).floor() as i64,
        (mean / MEAN_BIN_MPA).floor() as i64,
    );
    *cells.entry(key).or_insert(0.0) += c.count;
    *cycles += c.count;
}

impl DetailPass {
    /// The pass for variant `variant` of `cfg.variants()` at `sample_rate_hz`.
    pub fn new(cfg: &AnalysisConfig, variant: usize, sample_rate_hz: f64) -> Result<Self, String> {
        let params = cfg
            .variants()
            .get(variant)
            .cloned()
            .ok_or_else(|| format!("no variant {variant}"))?;
        let car = QuarterCar::new(&params, sample_rate_hz).map_err(|e| e.to_string())?;
        let rainflow = Rainflow::new(cfg.hysteresis_n).map_err(|e| e.to_string())?;
        let ride = RideEvaluator::new(cfg.weighting, sample_rate_hz).map_err(|e| e.to_string())?;
        Ok(DetailPass {
            variant,
            params,
            car,
            rainflow,
            ride,
            stress_per_newton_mpa: cfg.stress.stress_per_newton_mpa(),
            residue: cfg.residue,
            cells: BTreeMap::new(),
            cycles: 0.0,
            samples: 0,
            sample_rate_hz,
            bin_samples: ((RUNNING_BIN_S * sample_rate_hz).round() as u64).max(1),
            running: Vec::new(),
            bin_max: 0.0,
            mtvv: (0.0, 0.0),
        })
    }

    /// One lower-arm acceleration sample (non-finite samples are skipped, as in the sweep).
    pub fn push(&mut self, accel_mps2: f64) {
        if !accel_mps2.is_finite() {
            return;
        }
        let out = self.car.push(accel_mps2);
        let k = self.stress_per_newton_mpa;
        let (cells, cycles) = (&mut self.cells, &mut self.cycles);
        self.rainflow
            .push(out.spring_force_n, &mut |c| add_cycle(cells, cycles, k, &c));
        self.ride.push(out.sprung_accel_mps2);
        let r = self.ride.running_rms_mps2();
        let t = self.samples as f64 / self.sample_rate_hz;
        if r > self.mtvv.1 {
            self.mtvv = (t, r);
        }
        self.bin_max = self.bin_max.max(r);
        self.samples += 1;
        if self.samples % self.bin_samples == 0 {
            self.running.push((t, self.bin_max));
            self.bin_max = 0.0;
        }
    }

    /// Close the residue and return the detail.
    pub fn finish(self) -> DriveDetail {
        let DetailPass {
            variant,
            params,
            rainflow,
            stress_per_newton_mpa: k,
            residue,
            mut cells,
            mut cycles,
            running,
            mtvv,
            ..
        } = self;
        rainflow.finish(residue, &mut |c| add_cycle(&mut cells, &mut cycles, k, &c));
        DriveDetail {
            variant,
            stiffness_n_per_mm: params.stiffness_n_per_mm,
            damping_ns_per_m: params.damping_ns_per_m,
            matrix: RangeMeanMatrix {
                range_bin_mpa: RANGE_BIN_MPA,
                mean_bin_mpa: MEAN_BIN_MPA,
                cells: cells.into_iter().collect(),
                cycles,
            },
            running_rms: running,
            mtvv_mps2: mtvv.1,
            mtvv_time_s: mtvv.0,
        }
    }
}
