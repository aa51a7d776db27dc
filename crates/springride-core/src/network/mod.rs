//! The paper's ride–durability neural network (Sec. 2–3, Figs. 10–14): inputs natural frequency
//! f_n and spring fatigue life N, one hidden layer of tansig neurons (default 2), a linear output
//! predicting the ISO 2631-1 weighted vertical acceleration a_w.
//!
//! y = W2·tanh(W1·x + b1) + b2, with inputs and target min–max scaled to [−1, 1] (as MATLAB's
//! `fitnet`/`mapminmax` does; the ranges are stored in the [`Model`]). The paper's Eq. 7 is
//! misprinted as 2/((1 + e^(−2n)) − 1); the tansig function is 2/(1 + e^(−2n)) − 1 = tanh(n).
//!
//! * [`mlp`] — the network function, its analytic Jacobian, Nguyen–Widrow initialisation.
//! * [`lm`] — a Levenberg–Marquardt loop with epoch-level control (paper Eqs. 3–4, corrected).
//! * [`split`] — seeded random 70/15/15 division (MATLAB `dividerand`).
//! * [`metrics`] — R², squared Pearson r, MSE, error range (paper Eq. 8).
//! * [`regression`] — the multiple-linear-regression baseline.
//! * [`table`] — reading the paper-shaped table or the CSV that `analyze` writes.
//! * [`mod@train`] — training with restarts and early stopping, repeated-split summaries.
//! * [`model`] — the trained model (saved by the shell as `springride-ann/1` JSON) and
//!   prediction.
//!
//! All of it is pure synchronous code (no tokio), deterministic for a given seed.

pub mod lm;
pub mod metrics;
pub mod mlp;
pub mod model;
pub mod regression;
pub mod split;
pub mod table;
pub mod train;

pub use lm::{Damping, EpochOutcome, LeastSquares, LevenbergMarquardt, LmConfig, LmStop};
pub use metrics::{fit_stats, FitStats};
pub use mlp::Mlp;
pub use model::{Extrapolation, LifeTransform, Model, Range, TrainingRange, MODEL_FORMAT};
pub use regression::LinearRegression;
pub use split::{random_split, Division, Split};
pub use table::{parse_table, Observation, SkippedRow, Table, TableFormat};
pub use train::{
    repeated_splits, train, RepeatSummary, SplitStats, StopReason, Summary, TrainConfig,
    TrainReport, TrainingRecord,
};

use std::path::PathBuf;

/// Errors of the network module; each names the file, column, row or field at fault.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    /// A file could not be opened, read or written (the shell's file functions; the core
    /// itself does no I/O).
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The CSV reader failed (bad quoting, bad UTF-8, unreadable header).
    #[error("{source_name}: CSV error: {source}")]
    Csv {
        /// File name or other description of the input.
        source_name: String,
        /// The underlying error.
        #[source]
        source: csv::Error,
    },
    /// A required column is not in the CSV header.
    #[error("{source_name}: header has no column `{column}` (header: {header})")]
    MissingColumn {
        /// File name or other description of the input.
        source_name: String,
        /// The missing column (or the alternatives, e.g. `road` or `label`).
        column: &'static str,
        /// The header as read.
        header: String,
    },
    /// The model declares another format.
    #[error(
        "unsupported model format `{found}` (expected `{}`)",
        model::MODEL_FORMAT
    )]
    Format {
        /// The `format` field as found.
        found: String,
    },
    /// The model's fields are inconsistent (sizes, non-finite numbers, empty ranges).
    #[error("invalid model field `{field}`: {reason}")]
    InvalidModel {
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A training or LM configuration value is out of range.
    #[error("invalid configuration field `{field}`: {reason}")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Not enough usable observations to train.
    #[error("too few usable observations: {found} (need at least {needed})")]
    TooFewObservations {
        /// Usable observations.
        found: usize,
        /// Minimum required.
        needed: usize,
    },
    /// A prediction input is outside the model's domain (non-finite, or N ≤ 0 with log10).
    #[error("input `{field}` = {value} is not usable: {reason}")]
    InvalidInput {
        /// The input's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
}
