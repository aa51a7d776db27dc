//! Seeded random division into training / validation / test sets (MATLAB `dividerand`):
//! n_val = round(f_val·n), n_test = round(f_test·n), n_train = n − n_val − n_test; for the
//! paper's 20 points and 70/15/15 that is 14/3/3 (paper Sec. 3).

use super::NetworkError;
use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Split fractions (default 0.70 / 0.15 / 0.15).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Division {
    /// Training fraction.
    pub train: f64,
    /// Validation fraction (early stopping).
    pub validation: f64,
    /// Test fraction.
    pub test: f64,
}

impl Default for Division {
    fn default() -> Self {
        Self {
            train: 0.70,
            validation: 0.15,
            test: 0.15,
        }
    }
}

impl Division {
    /// Checks that the fractions are in [0, 1], sum to 1, and train > 0.
    pub fn validate(&self) -> Result<(), NetworkError> {
        for (field, v) in [
            ("division.train", self.train),
            ("division.validation", self.validation),
            ("division.test", self.test),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(NetworkError::InvalidConfig {
                    field,
                    reason: format!("{v} is not in [0, 1]"),
                });
            }
        }
        if self.train <= 0.0 {
            return Err(NetworkError::InvalidConfig {
                field: "division.train",
                reason: "must be > 0".into(),
            });
        }
        let sum = self.train + self.validation + self.test;
        if (sum - 1.0).abs() > 1e-9 {
            return Err(NetworkError::InvalidConfig {
                field: "division",
                reason: format!("fractions sum to {sum}, not 1"),
            });
        }
        Ok(())
    }

    /// (n_train, n_val, n_test) for n points, as `dividerand` rounds.
    pub fn counts(&self, n: usize) -> (usize, usize, usize) {
        let nf = n as f64;
        let n_val = ((self.validation * nf).round() as usize).min(n);
        let n_test = ((self.test * nf).round() as usize).min(n - n_val);
        (n - n_val - n_test, n_val, n_test)
    }
}

/// Indices of each set (disjoint, together 0..n).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Split {
    /// Training indices.
    pub train: Vec<usize>,
    /// Validation indices.
    pub validation: Vec<usize>,
    /// Test indices.
    pub test: Vec<usize>,
}

/// A random permutation of 0..n cut by [`Division::counts`].
pub fn random_split<R: Rng + ?Sized>(n: usize, division: &Division, rng: &mut R) -> Split {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(rng);
    let (n_train, n_val, _) = division.counts(n);
    let test = idx.split_off(n_train + n_val);
    let validation = idx.split_off(n_train);
    Split {
        train: idx,
        validation,
        test,
    }
}
