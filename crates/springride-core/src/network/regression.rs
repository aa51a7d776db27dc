//! Multiple linear regression baseline: y = c0 + Σ cₖ·xₖ by least squares (the comparison the
//! paper cites, ref. \[24\]), fitted on the same training split and inputs as the network.

use super::NetworkError;
use nalgebra::{DMatrix, DVector};

/// A fitted linear model.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRegression {
    /// c0.
    pub intercept: f64,
    /// c1..cd.
    pub coefficients: Vec<f64>,
}

impl LinearRegression {
    /// Least-squares fit of `y` on the rows of `x` (all of the same length d), via SVD
    /// (minimum-norm solution when the design is rank deficient).
    pub fn fit(x: &[Vec<f64>], y: &[f64]) -> Result<Self, NetworkError> {
        let n = x.len();
        if n == 0 || n != y.len() {
            return Err(NetworkError::TooFewObservations {
                found: n.min(y.len()),
                needed: 1,
            });
        }
        let d = x[0].len();
        if x.iter().any(|r| r.len() != d) {
            return Err(NetworkError::InvalidConfig {
                field: "x",
                reason: "rows have different lengths".into(),
            });
        }
        let a = DMatrix::from_fn(n, d + 1, |i, k| if k == 0 { 1.0 } else { x[i][k - 1] });
        let b = DVector::from_column_slice(y);
        let c =
            a.svd(true, true)
                .solve(&b, 1e-12)
                .map_err(|reason| NetworkError::InvalidConfig {
                    field: "x",
                    reason: format!("least squares failed: {reason}"),
                })?;
        Ok(Self {
            intercept: c[0],
            coefficients: c.iter().skip(1).copied().collect(),
        })
    }

    /// c0 + Σ cₖ·xₖ.
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.intercept
            + self
                .coefficients
                .iter()
                .zip(x)
                .map(|(c, v)| c * v)
                .sum::<f64>()
    }
}
