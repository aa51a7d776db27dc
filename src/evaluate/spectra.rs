//! `[analysis.spectra]`: the load spectra of the spring force and the damage-equivalent load
//! (the core's [`crate::spectra`]), per segment and over the drive, and their output forms:
//! the compact `spectra` object of `summary.json` and the rows of `spectra.parquet`.
//!
//! **Bins** (one grid for every variant, segment and the drive): by default an open grid of
//! `bin_width_n` (100 N): bin `i` holds `[i·w, (i+1)·w)` N, as many as the data reaches. With
//! `force_min_n`, `force_max_n` and `bins` all given: `bins` equal bins over `[min, max)`; a
//! spring force outside them is an error naming those keys (a spectrum with cycles left out
//! would under-state the damage). Ranges use the same width from 0. The open grid is the
//! default, not a range taken from the first segment, because a streamed count needs its bins
//! before the first sample.
//!
//! **Drive totals.** The from–to and range–mean matrices and the damage-equivalent load of the
//! drive come from the continuous drive chain (its residue closed once, at the end, as the
//! drive's damage); level crossings and time-at-level of the drive are the sums over its
//! evaluated segments (each segment counted from its own start, as its segment chain).
//!
//! **Damage-equivalent load** `del_n = (Σ nᵢ ΔFᵢ^m / N_eq)^(1/m)` (exact ranges), `N_eq` =
//! `del_cycles` (default 10⁶), `m` = `del_slope`, by default `−1/b` from the material's
//! Basquin exponent `b` (SAE 5160: b = −0.08, m = 12.5: the elastic line `σ_a = σ'_f (2N)^b`
//! gives `N ∝ σ_a^(1/b)`, and the stress is linear in the force). Per km: `del_n_per_km` is the
//! DEL of the count per km of road, `(Σ nᵢ ΔFᵢ^m / (d_km · N_eq))^(1/m)` (`N_eq` cycles per km).

use serde::{Deserialize, Serialize};

use crate::field_error::FieldError;
use crate::spectra::{
    damage_equivalent_load, CycleSpectra, Dense, LevelSpectra, SpectraParams, SpectrumBins,
};
use crate::strain_life::Material;

/// `[analysis.spectra]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpectraConfig {
    /// Count the spectra and the damage-equivalent load (default false; `--spectra`).
    pub enabled: bool,
    /// Width of the open grid's bins, N (default 100).
    pub bin_width_n: f64,
    /// Fixed bins: lower edge, N (with `force_max_n` and `bins`).
    pub force_min_n: Option<f64>,
    /// Fixed bins: upper edge, N.
    pub force_max_n: Option<f64>,
    /// Fixed bins: their number.
    pub bins: Option<usize>,
    /// Level crossings' reference, N (default: each variant's static spring force).
    pub reference_n: Option<f64>,
    /// Level crossings' reset band (ASTM E1049-85 §5.1.2), N (default 0: none).
    pub reset_band_n: f64,
    /// Width of the acceleration's time-at-level bins, m/s² (default 1; bin `i`:
    /// `[i·w, (i+1)·w)`).
    pub accel_bin_width_mps2: f64,
    /// Damage-equivalent load's cycles `N_eq` (default 10⁶; `--del-cycles`).
    pub del_cycles: f64,
    /// Damage-equivalent load's slope `m` (default `−1/b` of the material; `--del-slope`).
    pub del_slope: Option<f64>,
}

impl Default for SpectraConfig {
    fn default() -> Self {
        SpectraConfig {
            enabled: false,
            bin_width_n: 100.0,
            force_min_n: None,
            force_max_n: None,
            bins: None,
            reference_n: None,
            reset_band_n: 0.0,
            accel_bin_width_mps2: 1.0,
            del_cycles: 1e6,
            del_slope: None,
        }
    }
}

impl SpectraConfig {
    /// The DEL slope: `del_slope`, else `−1/b` of `material`.
    pub fn slope(&self, material: &Material) -> f64 {
        self.del_slope
            .unwrap_or(-1.0 / material.fatigue_strength_exp)
    }

    /// The force grid.
    pub fn grid(&self) -> SpectrumBins {
        match (self.force_min_n, self.force_max_n, self.bins) {
            (Some(lo), Some(hi), Some(n)) => SpectrumBins::fixed(lo, hi, n),
            _ => SpectrumBins::open(self.bin_width_n),
        }
    }

    /// The core's settings, `None` when off.
    pub fn params(&self, material: &Material) -> Option<SpectraParams> {
        self.enabled.then(|| SpectraParams {
            bins: self.grid(),
            reset_band_n: self.reset_band_n,
            del_slope: self.slope(material),
            del_cycles: self.del_cycles,
        })
    }

    /// Checks the keys; errors name them as `analysis.spectra.<key>`.
    pub fn validate(&self, material: &Material) -> Result<(), FieldError> {
        let f = |k: &str, m: String| FieldError::new(format!("analysis.spectra.{k}"), m);
        let positive = |k: &str, flag: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(f(k, format!("must be finite and > 0{flag}, got {v}")))
            }
        };
        positive("bin_width_n", "", self.bin_width_n)?;
        positive("accel_bin_width_mps2", "", self.accel_bin_width_mps2)?;
        positive("del_cycles", " (--del-cycles)", self.del_cycles)?;
        positive("del_slope", " (--del-slope)", self.slope(material))?;
        if !(self.reset_band_n.is_finite() && self.reset_band_n >= 0.0) {
            return Err(f(
                "reset_band_n",
                format!("must be ≥ 0 N, got {}", self.reset_band_n),
            ));
        }
        if let Some(r) = self.reference_n.filter(|r| !r.is_finite()) {
            return Err(f("reference_n", format!("must be finite, got {r}")));
        }
        match (self.force_min_n, self.force_max_n, self.bins) {
            (None, None, None) => {}
            (Some(lo), Some(hi), Some(n)) => {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(f(
                        "force_max_n",
                        format!("must be finite and > force_min_n ({lo}), got {hi}"),
                    ));
                }
                if !(1..=1 << 16).contains(&n) {
                    return Err(f("bins", format!("must be 1–65536, got {n}")));
                }
            }
            _ => {
                return Err(f(
                    "bins",
                    "fixed bins need all of force_min_n, force_max_n and bins".into(),
                ))
            }
        }
        Ok(())
    }
}

/// One variant's spectra over a segment or the drive.
#[derive(Debug, Clone, PartialEq)]
pub struct VariantSpectra {
    /// From–to and range–mean matrices, `Σ n ΔF^m`.
    pub cycles: CycleSpectra,
    /// Level crossings, time-at-level (samples) and the reference (none for a drive chain
    /// alone).
    pub levels: Option<LevelSpectra>,
}

impl VariantSpectra {
    /// Adds a segment's level spectra (the drive's sums).
    pub fn add_levels(&mut self, l: &LevelSpectra) {
        match self.levels.as_mut() {
            Some(m) => {
                m.level_crossings.merge(&l.level_crossings);
                m.time_at_level.samples.merge(&l.time_at_level.samples);
            }
            None => self.levels = Some(l.clone()),
        }
    }

    /// `del_n` for `slope` and `cycles`.
    pub fn del_n(&self, slope: f64, cycles: f64) -> f64 {
        damage_equivalent_load(self.cycles.del_sum, slope, cycles)
    }

    /// Cycles and samples outside a fixed grid.
    pub fn out_of_range(&self) -> f64 {
        let b = self.cycles.bins();
        self.cycles.out_of_range
            + self
                .levels
                .as_ref()
                .map_or(0.0, |l| l.time_at_level.out_of_range(b))
    }
}

/// The error for spectra that a fixed grid cannot hold (names the keys).
pub fn out_of_range_error(
    bins: &SpectrumBins,
    segment: Option<u64>,
    stiffness_n_per_mm: f64,
    force_min_n: f64,
    force_max_n: f64,
) -> Option<FieldError> {
    let (lo, hi, _) = bins.fixed_range()?;
    let at = segment.map_or("the drive".to_string(), |s| format!("segment {s}"));
    Some(FieldError::new(
        "analysis.spectra.force_min_n/force_max_n",
        format!(
            "the fixed bins [{lo}, {hi}) N cannot hold the spring force of {at}, \
             {stiffness_n_per_mm} N/mm ({force_min_n:.1}…{force_max_n:.1} N): widen them, or \
             leave out force_min_n, force_max_n and bins for the open grid"
        ),
    ))
}

/// The acceleration's time-at-level: samples per bin of `width_mps2` (bin `i`:
/// `[i·w, (i+1)·w)`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AccelLevels {
    pub width_mps2: f64,
    pub samples: Dense,
}

impl AccelLevels {
    /// Empty, bins of `width_mps2`.
    pub fn new(width_mps2: f64) -> Self {
        AccelLevels {
            width_mps2,
            samples: Dense::default(),
        }
    }

    /// One sample.
    #[inline]
    pub fn add(&mut self, a_mps2: f64) {
        self.samples
            .add((a_mps2 / self.width_mps2).floor() as i64, 1.0);
    }
}

/// The public bin index of a force key: bin `i` holds `[origin + i·w, origin + (i+1)·w)`.
fn index(bins: &SpectrumBins, key: i64) -> i64 {
    match bins.fixed_range() {
        Some(_) => key - 1,
        None => key - SpectrumBins::OPEN_LIMIT,
    }
}

/// One variant's drive spectra in `summary.json`: sparse `[i, j, count]` triples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantSpectraSummary {
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub del_n: f64,
    /// Level crossings' reference, N.
    pub reference_n: Option<f64>,
    /// `[from bin, to bin, cycles]`.
    pub from_to: Vec<(i64, i64, f64)>,
    /// `[range bin, mean bin, cycles]` (range bin `i`: `[i·w, (i+1)·w)`).
    pub range_mean: Vec<(i64, i64, f64)>,
    /// `[level bin, crossings]` (the level is the bin's centre).
    pub level_crossing: Vec<(i64, f64)>,
    /// `[bin, seconds]`.
    pub time_at_level_s: Vec<(i64, f64)>,
    /// Cycles outside fixed bins (0 with the open grid).
    pub out_of_range: f64,
}

/// The `spectra` object of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpectraSummary {
    /// Force bin `i` is `[bin_origin_n + i·bin_width_n, … + (i+1)·bin_width_n)`; its centre
    /// is the value the Parquet rows give.
    pub bin_origin_n: f64,
    pub bin_width_n: f64,
    /// Fixed bins: their number (null for the open grid).
    pub bins: Option<usize>,
    /// The force bins' edges from the lowest to the highest bin used (any variant), N.
    pub force_edges_n: Vec<f64>,
    pub del_cycles: f64,
    pub del_slope: f64,
    pub reset_band_n: f64,
    /// The acceleration's time-at-level over the evaluated segments: bin `i` is
    /// `[i·w, (i+1)·w)` m/s², `[i, seconds]`.
    pub accel_bin_width_mps2: f64,
    pub accel_time_at_level_s: Vec<(i64, f64)>,
    pub variants: Vec<VariantSpectraSummary>,
}

/// The drive's compact spectra: `variants` as (stiffness, damping, spectra).
pub fn summary(
    cfg: &SpectraConfig,
    slope: f64,
    dt_s: f64,
    variants: &[(f64, f64, &VariantSpectra)],
    accel: &AccelLevels,
) -> SpectraSummary {
    let bins = cfg.grid();
    let ix = |k| index(&bins, k);
    let (mut lo, mut hi) = (i64::MAX, i64::MIN);
    let vs = variants
        .iter()
        .map(|(k, c, s)| {
            let from_to: Vec<_> = s
                .cycles
                .from_to
                .iter()
                .map(|((a, b), cell)| (ix(a), ix(b), cell.count))
                .collect();
            for (a, b, _) in &from_to {
                lo = lo.min(*a.min(b));
                hi = hi.max(*a.max(b));
            }
            let levels = s.levels.as_ref();
            let time: Vec<_> = levels
                .map(|l| {
                    l.time_at_level
                        .samples
                        .iter()
                        .filter(|(k, _)| bins.holds(*k))
                        .map(|(k, n)| (ix(k), n * dt_s))
                        .collect()
                })
                .unwrap_or_default();
            for (a, _) in &time {
                lo = lo.min(*a);
                hi = hi.max(*a);
            }
            VariantSpectraSummary {
                stiffness_n_per_mm: *k,
                damping_ns_per_m: *c,
                del_n: s.del_n(slope, cfg.del_cycles),
                reference_n: levels.map(|l| l.reference_n),
                from_to,
                range_mean: s
                    .cycles
                    .range_mean
                    .iter()
                    .map(|((r, m), cell)| (r, ix(m), cell.count))
                    .collect(),
                level_crossing: levels
                    .map(|l| l.level_crossings.iter().map(|(k, n)| (ix(k), n)).collect())
                    .unwrap_or_default(),
                time_at_level_s: time,
                out_of_range: s.out_of_range(),
            }
        })
        .collect();
    let origin = bins.fixed_range().map_or(0.0, |(lo, _, _)| lo);
    let w = bins.width_n();
    SpectraSummary {
        bin_origin_n: origin,
        bin_width_n: w,
        bins: bins.fixed_range().map(|(_, _, n)| n),
        force_edges_n: if lo <= hi {
            (lo..=hi + 1).map(|i| origin + i as f64 * w).collect()
        } else {
            Vec::new()
        },
        del_cycles: cfg.del_cycles,
        del_slope: slope,
        reset_band_n: cfg.reset_band_n,
        accel_bin_width_mps2: accel.width_mps2,
        accel_time_at_level_s: accel.samples.iter().map(|(k, n)| (k, n * dt_s)).collect(),
        variants: vs,
    }
}

/// One row of `spectra.parquet` (bin centres; null where not applicable).
#[derive(Debug, Clone, PartialEq)]
pub struct SpectrumRow {
    /// The segment, −1 for the whole drive.
    pub segment: i64,
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    /// `from_to`, `range_mean`, `level_crossing`, `time_at_level`.
    pub kind: &'static str,
    pub from_n: Option<f64>,
    pub to_n: Option<f64>,
    pub range_n: Option<f64>,
    pub mean_n: Option<f64>,
    pub level_n: Option<f64>,
    /// Cycles (half cycles 0.5) or crossings.
    pub count: Option<f64>,
    /// Time-at-level, s.
    pub time_s: Option<f64>,
}

/// The rows of one variant's spectra (non-empty bins only), appended to `out`.
pub fn rows(
    segment: i64,
    stiffness_n_per_mm: f64,
    damping_ns_per_m: f64,
    s: &VariantSpectra,
    dt_s: f64,
    out: &mut Vec<SpectrumRow>,
) {
    let b = *s.cycles.bins();
    let row = |kind| SpectrumRow {
        segment,
        stiffness_n_per_mm,
        damping_ns_per_m,
        kind,
        from_n: None,
        to_n: None,
        range_n: None,
        mean_n: None,
        level_n: None,
        count: None,
        time_s: None,
    };
    for ((f, t), c) in &s.cycles.from_to {
        out.push(SpectrumRow {
            from_n: Some(b.centre(f)),
            to_n: Some(b.centre(t)),
            count: Some(c.count),
            ..row("from_to")
        });
    }
    for ((r, m), c) in &s.cycles.range_mean {
        out.push(SpectrumRow {
            range_n: Some(b.range_centre(r)),
            mean_n: Some(b.centre(m)),
            count: Some(c.count),
            ..row("range_mean")
        });
    }
    if let Some(l) = &s.levels {
        for (k, n) in l.level_crossings.iter() {
            out.push(SpectrumRow {
                level_n: Some(b.centre(k)),
                count: Some(n),
                ..row("level_crossing")
            });
        }
        for (k, n) in l.time_at_level.samples.iter().filter(|(k, _)| b.holds(*k)) {
            out.push(SpectrumRow {
                level_n: Some(b.centre(k)),
                time_s: Some(n * dt_s),
                ..row("time_at_level")
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_slope_is_the_basquin_exponent_of_sae_5160() {
        let c = SpectraConfig::default();
        let m = Material::sae5160();
        assert_eq!(m.fatigue_strength_exp, -0.08);
        assert!((c.slope(&m) - 12.5).abs() < 1e-12);
        assert!(c.validate(&m).is_ok());
    }

    #[test]
    fn fixed_bins_need_all_three_keys() {
        let m = Material::sae5160();
        let c = SpectraConfig {
            force_min_n: Some(0.0),
            ..SpectraConfig::default()
        };
        assert_eq!(c.validate(&m).unwrap_err().field, "analysis.spectra.bins");
        let c = SpectraConfig {
            force_min_n: Some(10.0),
            force_max_n: Some(0.0),
            bins: Some(4),
            ..SpectraConfig::default()
        };
        assert_eq!(
            c.validate(&m).unwrap_err().field,
            "analysis.spectra.force_max_n"
        );
    }
}
