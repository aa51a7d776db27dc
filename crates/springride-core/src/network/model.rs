//! The trained model: scaling ranges, weights, life transform and training statistics (serde
//! derives for the shell's versioned JSON file, `"format": "springride-ann/1"`; checked by
//! [`Model::validate`]), and a_w prediction.
//!
//! Prediction: x = (f_n, L(N)) with L = log10 (default) or identity; each input scaled to
//! [−1, 1] by x′ = 2(x − min)/(max − min) − 1 (MATLAB `mapminmax`); y′ = W2·tanh(W1·x′ + b1) + b2;
//! a_w = min_t + (y′ + 1)(max_t − min_t)/2.
//!
//! Why log10(N) by default: fatigue lives in Table 2 span 4.92e2 to 8.33e8 blocks, six decades.
//! Min–max scaling of raw N maps all but the largest life into a sliver next to −1 (every
//! residential life lands within 0.003 of −1), so the network cannot resolve them; S–N / ε–N
//! relations are power laws, so log N is the natural coordinate and spreads the points evenly.
//! Raw N is kept as an option for comparison with the paper's (unstated) setup.

use super::mlp::Mlp;
use super::train::TrainingRecord;
use super::NetworkError;
use serde::{Deserialize, Serialize};

/// The `format` value of the model JSON.
pub const MODEL_FORMAT: &str = "springride-ann/1";

/// How the fatigue life enters the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LifeTransform {
    /// log10(N) (default; see the module docs).
    #[default]
    Log10,
    /// N as is.
    Raw,
}

impl LifeTransform {
    /// L(N); NaN for N ≤ 0 under log10.
    pub fn apply(self, blocks_to_failure: f64) -> f64 {
        match self {
            Self::Log10 if blocks_to_failure > 0.0 => blocks_to_failure.log10(),
            Self::Log10 => f64::NAN,
            Self::Raw => blocks_to_failure,
        }
    }

    /// A short human-readable name.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Log10 => "log10(N)",
            Self::Raw => "raw N",
        }
    }
}

/// A closed interval [min, max] used for min–max scaling to [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Smallest value seen.
    pub min: f64,
    /// Largest value seen.
    pub max: f64,
}

impl Range {
    /// The range of `values` (None when empty or any is non-finite).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut r = Range {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        };
        let mut any = false;
        for v in values {
            if !v.is_finite() {
                return None;
            }
            r.min = r.min.min(v);
            r.max = r.max.max(v);
            any = true;
        }
        any.then_some(r)
    }

    /// 2(x − min)/(max − min) − 1; 0 for a degenerate range (max = min).
    pub fn scale(&self, x: f64) -> f64 {
        let span = self.max - self.min;
        if span > 0.0 {
            2.0 * (x - self.min) / span - 1.0
        } else {
            0.0
        }
    }

    /// Inverse of [`Range::scale`]: min + (y + 1)(max − min)/2.
    pub fn unscale(&self, y: f64) -> f64 {
        self.min + (y + 1.0) * (self.max - self.min) / 2.0
    }
}

/// The inputs a model was trained on (raw units), stored at training so that predictions
/// outside them can be flagged as extrapolations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainingRange {
    pub natural_frequency_hz: Range,
    pub blocks_to_failure: Range,
}

/// Which inputs of a prediction lie outside the training range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Extrapolation {
    pub natural_frequency: bool,
    pub life: bool,
}

impl Extrapolation {
    /// Either input outside its training range.
    pub fn any(self) -> bool {
        self.natural_frequency || self.life
    }
}

/// Network weights as stored in JSON: `w1[j][k]` (hidden j, input k: 0 = f_n, 1 = L(N)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    /// Hidden-layer weights, one row per neuron.
    pub w1: Vec<Vec<f64>>,
    /// Hidden-layer biases.
    pub b1: Vec<f64>,
    /// Output weights.
    pub w2: Vec<f64>,
    /// Output bias.
    pub b2: f64,
}

/// A trained ride–durability network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    format: String,
    hidden: usize,
    life_transform: LifeTransform,
    /// Input ranges in order: natural_frequency_hz, L(blocks_to_failure).
    input_ranges: [Range; 2],
    /// Range of aw_mps2.
    target_range: Range,
    weights: Weights,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    training: Option<TrainingRecord>,
    /// Training input ranges; absent in model files written before it was stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    training_range: Option<TrainingRange>,
}

impl Model {
    /// Builds and validates a model.
    pub fn new(
        mlp: &Mlp,
        life_transform: LifeTransform,
        input_ranges: [Range; 2],
        target_range: Range,
        training: Option<TrainingRecord>,
    ) -> Result<Self, NetworkError> {
        let m = Self {
            format: MODEL_FORMAT.to_string(),
            hidden: mlp.hidden(),
            life_transform,
            input_ranges,
            target_range,
            weights: Weights {
                w1: mlp.w1(),
                b1: mlp.b1().to_vec(),
                w2: mlp.w2().to_vec(),
                b2: mlp.b2(),
            },
            training,
            training_range: None,
        };
        m.validate()?;
        Ok(m)
    }

    /// The same model with its training input ranges stored.
    pub fn with_training_range(mut self, range: TrainingRange) -> Self {
        self.training_range = Some(range);
        self
    }

    /// The training input ranges, when the model file stores them.
    pub fn training_range(&self) -> Option<TrainingRange> {
        self.training_range
    }

    /// Which inputs lie outside the training range: the stored [`TrainingRange`], else (an
    /// older model file) the input scaling ranges, which `train` sets to the training data's
    /// span of f_n and L(N).
    pub fn extrapolation(&self, natural_frequency_hz: f64, life_blocks: f64) -> Extrapolation {
        let inside = |r: &Range, x: f64| (r.min..=r.max).contains(&x);
        match &self.training_range {
            Some(t) => Extrapolation {
                natural_frequency: !inside(&t.natural_frequency_hz, natural_frequency_hz),
                life: !inside(&t.blocks_to_failure, life_blocks),
            },
            None => Extrapolation {
                natural_frequency: !inside(&self.input_ranges[0], natural_frequency_hz),
                life: !inside(
                    &self.input_ranges[1],
                    self.life_transform.apply(life_blocks),
                ),
            },
        }
    }

    /// Checks a model built by deserialisation (the file format lives in the shell): the
    /// `format` value ([`MODEL_FORMAT`]), layer sizes, finite weights and finite ranges.
    pub fn validate(&self) -> Result<(), NetworkError> {
        let bad =
            |field: &'static str, reason: String| Err(NetworkError::InvalidModel { field, reason });
        if self.format != MODEL_FORMAT {
            return Err(NetworkError::Format {
                found: self.format.clone(),
            });
        }
        let w = &self.weights;
        if self.hidden == 0 {
            return bad("hidden", "must be at least 1".into());
        }
        if w.w1.len() != self.hidden || w.w1.iter().any(|r| r.len() != 2) {
            return bad("weights.w1", format!("must be {}×2", self.hidden));
        }
        if w.b1.len() != self.hidden {
            return bad("weights.b1", format!("must have {} values", self.hidden));
        }
        if w.w2.len() != self.hidden {
            return bad("weights.w2", format!("must have {} values", self.hidden));
        }
        let finite =
            w.w1.iter()
                .flatten()
                .chain(&w.b1)
                .chain(&w.w2)
                .all(|v| v.is_finite())
                && w.b2.is_finite();
        if !finite {
            return bad("weights", "contain a non-finite value".into());
        }
        for (field, r) in [
            ("input_ranges[0]", self.input_ranges[0]),
            ("input_ranges[1]", self.input_ranges[1]),
            ("target_range", self.target_range),
        ] {
            if !(r.min.is_finite() && r.max.is_finite() && r.min <= r.max) {
                return bad(
                    field,
                    format!("[{}, {}] is not a finite interval", r.min, r.max),
                );
            }
        }
        Ok(())
    }

    /// Hidden neurons.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Life transform.
    pub fn life_transform(&self) -> LifeTransform {
        self.life_transform
    }

    /// Input scaling ranges (f_n, L(N)).
    pub fn input_ranges(&self) -> [Range; 2] {
        self.input_ranges
    }

    /// Target scaling range (a_w).
    pub fn target_range(&self) -> Range {
        self.target_range
    }

    /// Stored weights.
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// Training statistics, when the model came from [`super::train()`].
    pub fn training(&self) -> Option<&TrainingRecord> {
        self.training.as_ref()
    }

    /// The network in scaled units.
    pub fn mlp(&self) -> Result<Mlp, NetworkError> {
        let w = &self.weights;
        Mlp::from_layers(&w.w1, &w.b1, &w.w2, w.b2)
    }

    /// Predicted a_w (m/s²) for a natural frequency (Hz) and a fatigue life (blocks); NaN when
    /// an input is non-finite or N ≤ 0 under log10 (see [`Model::try_predict_aw`]).
    pub fn predict_aw(&self, natural_frequency_hz: f64, life_blocks: f64) -> f64 {
        self.try_predict_aw(natural_frequency_hz, life_blocks)
            .unwrap_or(f64::NAN)
    }

    /// As [`Model::predict_aw`], with an error naming the bad input.
    pub fn try_predict_aw(
        &self,
        natural_frequency_hz: f64,
        life_blocks: f64,
    ) -> Result<f64, NetworkError> {
        if !natural_frequency_hz.is_finite() {
            return Err(NetworkError::InvalidInput {
                field: "natural_frequency_hz",
                value: natural_frequency_hz,
                reason: "must be finite",
            });
        }
        let life = self.life_transform.apply(life_blocks);
        if !life.is_finite() {
            return Err(NetworkError::InvalidInput {
                field: "life_blocks",
                value: life_blocks,
                reason: "must be finite (and > 0 with the log10 life transform)",
            });
        }
        let x = [
            self.input_ranges[0].scale(natural_frequency_hz),
            self.input_ranges[1].scale(life),
        ];
        let w = &self.weights;
        let mut y = w.b2;
        for ((row, b1), w2) in w.w1.iter().zip(&w.b1).zip(&w.w2) {
            let a = b1 + row[0] * x[0] + row[1] * x[1];
            y += w2 * a.tanh();
        }
        Ok(self.target_range.unscale(y))
    }
}
