//! The one-hidden-layer perceptron y = W2·tanh(W1·x + b1) + b2 (paper Fig. 10/12), its analytic
//! Jacobian with respect to the weights, and Nguyen–Widrow initialisation.
//!
//! tansig(n) = 2/(1 + e^(−2n)) − 1 = tanh(n) (the paper's Eq. 7 misplaces a parenthesis).
//!
//! Parameters are one flat vector (the layout the LM solver works on), for `d` inputs and `h`
//! hidden neurons, length h·(d + 2) + 1:
//! `[W1 row-major (h×d) | b1 (h) | W2 (h) | b2]`.

use super::NetworkError;
use rand::Rng;

/// A d-h-1 tansig/linear network with flat parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    inputs: usize,
    hidden: usize,
    params: Vec<f64>,
}

/// Number of parameters of a d-h-1 network: h·(d + 2) + 1.
pub fn param_count(inputs: usize, hidden: usize) -> usize {
    hidden * (inputs + 2) + 1
}

impl Mlp {
    /// A network from a flat parameter vector (layout in the module docs).
    pub fn new(inputs: usize, hidden: usize, params: Vec<f64>) -> Result<Self, NetworkError> {
        if inputs == 0 {
            return Err(NetworkError::InvalidConfig {
                field: "inputs",
                reason: "must be at least 1".into(),
            });
        }
        if hidden == 0 {
            return Err(NetworkError::InvalidConfig {
                field: "hidden",
                reason: "must be at least 1".into(),
            });
        }
        let expected = param_count(inputs, hidden);
        if params.len() != expected {
            return Err(NetworkError::InvalidConfig {
                field: "params",
                reason: format!(
                    "has {} values, a {inputs}-{hidden}-1 network needs {expected}",
                    params.len()
                ),
            });
        }
        if let Some(i) = params.iter().position(|p| !p.is_finite()) {
            return Err(NetworkError::InvalidConfig {
                field: "params",
                reason: format!("value {i} is not finite"),
            });
        }
        Ok(Self {
            inputs,
            hidden,
            params,
        })
    }

    /// From explicit matrices: `w1[j][k]` (hidden j, input k), `b1[j]`, `w2[j]`, `b2`.
    pub fn from_layers(
        w1: &[Vec<f64>],
        b1: &[f64],
        w2: &[f64],
        b2: f64,
    ) -> Result<Self, NetworkError> {
        let hidden = w1.len();
        let inputs = w1.first().map_or(0, Vec::len);
        if w1.iter().any(|row| row.len() != inputs) {
            return Err(NetworkError::InvalidConfig {
                field: "w1",
                reason: "rows have different lengths".into(),
            });
        }
        if b1.len() != hidden || w2.len() != hidden {
            return Err(NetworkError::InvalidConfig {
                field: "b1/w2",
                reason: format!(
                    "lengths {} and {} do not match the {hidden} rows of w1",
                    b1.len(),
                    w2.len()
                ),
            });
        }
        let mut params: Vec<f64> = w1.iter().flatten().copied().collect();
        params.extend_from_slice(b1);
        params.extend_from_slice(w2);
        params.push(b2);
        Self::new(inputs, hidden, params)
    }

    /// Number of inputs d.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of hidden neurons h.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The flat parameter vector.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// W1 as rows (hidden j → weights of the d inputs).
    pub fn w1(&self) -> Vec<Vec<f64>> {
        self.params[..self.hidden * self.inputs]
            .chunks(self.inputs)
            .map(<[f64]>::to_vec)
            .collect()
    }

    /// b1.
    pub fn b1(&self) -> &[f64] {
        let o = self.hidden * self.inputs;
        &self.params[o..o + self.hidden]
    }

    /// W2 (one output).
    pub fn w2(&self) -> &[f64] {
        let o = self.hidden * (self.inputs + 1);
        &self.params[o..o + self.hidden]
    }

    /// b2.
    pub fn b2(&self) -> f64 {
        self.params[self.params.len() - 1]
    }

    /// y = W2·tanh(W1·x + b1) + b2. `x.len()` must equal [`Mlp::inputs`]; extra values are
    /// ignored, missing ones are taken as 0.
    pub fn output(&self, x: &[f64]) -> f64 {
        output(self.inputs, self.hidden, &self.params, x)
    }

    /// y and its gradient ∂y/∂p (written to `grad`, length [`param_count`]).
    pub fn output_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        output_and_gradient(self.inputs, self.hidden, &self.params, x, grad)
    }

    /// Nguyen–Widrow initialisation (Nguyen & Widrow 1990, as MATLAB `initnw`) for inputs
    /// scaled to [−1, 1]: hidden weight rows of random direction and magnitude
    /// β = 0.7·h^(1/d), hidden biases β·linspace(−1, 1, h)·sign(w_j1) (0 for h = 1), so the
    /// neurons' active regions tile the input box. The linear output layer has no active
    /// region; its weights and bias are uniform in [−1, 1] (MATLAB's `rands` fallback).
    pub fn nguyen_widrow<R: Rng + ?Sized>(
        inputs: usize,
        hidden: usize,
        rng: &mut R,
    ) -> Result<Self, NetworkError> {
        if inputs == 0 || hidden == 0 {
            return Err(NetworkError::InvalidConfig {
                field: if inputs == 0 { "inputs" } else { "hidden" },
                reason: "must be at least 1".into(),
            });
        }
        let beta = 0.7 * (hidden as f64).powf(1.0 / inputs as f64);
        let mut w1 = Vec::with_capacity(hidden);
        for _ in 0..hidden {
            let mut row: Vec<f64>;
            loop {
                row = (0..inputs).map(|_| rng.random_range(-1.0..1.0)).collect();
                let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                if norm > 1e-6 {
                    row.iter_mut().for_each(|v| *v *= beta / norm);
                    break;
                }
            }
            w1.push(row);
        }
        let b1: Vec<f64> = (0..hidden)
            .map(|j| {
                if hidden == 1 {
                    0.0
                } else {
                    let t = -1.0 + 2.0 * j as f64 / (hidden - 1) as f64;
                    beta * t * w1[j][0].signum()
                }
            })
            .collect();
        let w2: Vec<f64> = (0..hidden).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b2 = rng.random_range(-1.0..1.0);
        Self::from_layers(&w1, &b1, &w2, b2)
    }
}

/// y for flat parameters `p` of a `inputs`-`hidden`-1 network.
pub(crate) fn output(inputs: usize, hidden: usize, p: &[f64], x: &[f64]) -> f64 {
    let (ob1, ow2) = (hidden * inputs, hidden * (inputs + 1));
    let mut y = p[p.len() - 1];
    for j in 0..hidden {
        let mut a = p[ob1 + j];
        for (k, w) in p[j * inputs..(j + 1) * inputs].iter().enumerate() {
            a += w * x.get(k).copied().unwrap_or(0.0);
        }
        y += p[ow2 + j] * a.tanh();
    }
    y
}

/// y and ∂y/∂p: ∂y/∂W1_jk = W2_j·(1 − t_j²)·x_k, ∂y/∂b1_j = W2_j·(1 − t_j²), ∂y/∂W2_j = t_j,
/// ∂y/∂b2 = 1, with t_j = tanh(W1_j·x + b1_j) (tanh′ = 1 − tanh²).
pub(crate) fn output_and_gradient(
    inputs: usize,
    hidden: usize,
    p: &[f64],
    x: &[f64],
    grad: &mut [f64],
) -> f64 {
    let (ob1, ow2) = (hidden * inputs, hidden * (inputs + 1));
    let last = p.len() - 1;
    let mut y = p[last];
    for j in 0..hidden {
        let mut a = p[ob1 + j];
        for k in 0..inputs {
            a += p[j * inputs + k] * x.get(k).copied().unwrap_or(0.0);
        }
        let t = a.tanh();
        let w2 = p[ow2 + j];
        y += w2 * t;
        let d = w2 * (1.0 - t * t);
        for k in 0..inputs {
            grad[j * inputs + k] = d * x.get(k).copied().unwrap_or(0.0);
        }
        grad[ob1 + j] = d;
        grad[ow2 + j] = t;
    }
    grad[last] = 1.0;
    y
}
