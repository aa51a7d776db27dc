//! Goodness-of-fit statistics of one data split (paper Sec. 3, Figs. 13–14).
//!
//! * R² = 1 − SS_res/SS_tot, SS_res = Σ(tᵢ − yᵢ)², SS_tot = Σ(tᵢ − t̄)² (coefficient of
//!   determination; can be negative on held-out data).
//! * r² = squared Pearson correlation of targets and outputs. The paper derives its "R²" of
//!   0.88/0.98/0.96 from r (0.94/0.99/0.98, MATLAB's regression plot), so its figures are r²;
//!   both are reported, labelled.
//! * MSE = SS_res/n, and the error range with Error = Target − Output (paper Eq. 8, Fig. 14).

use serde::{Deserialize, Serialize};

/// Statistics of outputs against targets on one split. `None` where undefined (empty split,
/// or a constant target / output for R² / r²).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FitStats {
    /// Number of points.
    pub n: usize,
    /// R² = 1 − SS_res/SS_tot.
    pub r2: Option<f64>,
    /// Squared Pearson correlation r².
    pub pearson_r2: Option<f64>,
    /// Mean squared error, target units².
    pub mse: Option<f64>,
    /// Smallest error (target − output).
    pub error_min: Option<f64>,
    /// Largest error (target − output).
    pub error_max: Option<f64>,
}

/// Computes [`FitStats`] of `outputs` against `targets` (pairs beyond the shorter are ignored).
pub fn fit_stats(targets: &[f64], outputs: &[f64]) -> FitStats {
    let n = targets.len().min(outputs.len());
    if n == 0 {
        return FitStats::default();
    }
    let (t, y) = (&targets[..n], &outputs[..n]);
    let nf = n as f64;
    let t_mean = t.iter().sum::<f64>() / nf;
    let y_mean = y.iter().sum::<f64>() / nf;
    let mut ss_res = 0.0;
    let mut ss_tot = 0.0;
    let mut s_yy = 0.0;
    let mut s_ty = 0.0;
    let mut e_min = f64::INFINITY;
    let mut e_max = f64::NEG_INFINITY;
    for (&ti, &yi) in t.iter().zip(y) {
        let e = ti - yi;
        ss_res += e * e;
        ss_tot += (ti - t_mean).powi(2);
        s_yy += (yi - y_mean).powi(2);
        s_ty += (ti - t_mean) * (yi - y_mean);
        e_min = e_min.min(e);
        e_max = e_max.max(e);
    }
    let r2 = if ss_tot > 0.0 {
        Some(1.0 - ss_res / ss_tot)
    } else {
        None
    };
    let pearson_r2 = if ss_tot > 0.0 && s_yy > 0.0 {
        Some(s_ty * s_ty / (ss_tot * s_yy))
    } else {
        None
    };
    FitStats {
        n,
        r2,
        pearson_r2,
        mse: Some(ss_res / nf),
        error_min: Some(e_min),
        error_max: Some(e_max),
    }
}
