//! Streaming signal statistics: count, mean, RMS, standard deviation, skewness, kurtosis,
//! crest factor, min / max / peak.
//!
//! Central moments are updated online with the one-pass formulas of Pébay (2008, *Formulas
//! for robust, one-pass parallel computation of covariances and arbitrary-order statistical
//! moments*, SAND2008-6212, Eqs. 1.5 and 3.1 — the Terriberry form), which also give
//! [`SignalStats::merge`].
//!
//! Kurtosis is the standard (Pearson, non-excess) `β₂ = m₄ / m₂²` with central moments
//! `m_p = (1/n) Σ (x − x̄)^p`. The paper's Eq. 5 divides `Σ (x − x̄)⁴ / n` by `rms⁴`, which
//! equals `m₂²` only for zero-mean signals; the standard definition is implemented here.
//! Standard deviation is the population one (`√m₂`, divide by n), consistent with the kurtosis.

/// Online statistics of a scalar signal; bounded memory (a few `f64`s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalStats {
    n: u64,
    mean: f64,
    m2: f64,
    m3: f64,
    m4: f64,
    min: f64,
    max: f64,
    rejected: u64,
}

impl Default for SignalStats {
    fn default() -> Self {
        Self::new()
    }
}

/// A snapshot of [`SignalStats`] with `NaN` where a statistic is undefined
/// (no samples; zero variance for skewness / kurtosis; zero RMS for crest factor).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StatsSummary {
    pub count: u64,
    pub mean: f64,
    pub rms: f64,
    pub std: f64,
    pub skewness: f64,
    pub kurtosis: f64,
    pub crest_factor: f64,
    pub min: f64,
    pub max: f64,
    pub peak_abs: f64,
    /// Non-finite inputs that were skipped.
    pub rejected: u64,
}

impl SignalStats {
    /// Empty statistics.
    pub fn new() -> Self {
        SignalStats {
            n: 0,
            mean: 0.0,
            m2: 0.0,
            m3: 0.0,
            m4: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            rejected: 0,
        }
    }

    /// Statistics of a whole slice.
    pub fn from_slice(xs: &[f64]) -> Self {
        let mut s = Self::new();
        for &x in xs {
            s.push(x);
        }
        s
    }

    /// Adds one value. Non-finite values (NaN, ±∞) are counted in [`Self::rejected`] and skipped.
    #[inline]
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            self.rejected += 1;
            return;
        }
        let n1 = self.n as f64;
        self.n += 1;
        let n = self.n as f64;
        let delta = x - self.mean;
        let delta_n = delta / n;
        let delta_n2 = delta_n * delta_n;
        let term1 = delta * delta_n * n1;
        self.mean += delta_n;
        self.m4 += term1 * delta_n2 * (n * n - 3.0 * n + 3.0) + 6.0 * delta_n2 * self.m2
            - 4.0 * delta_n * self.m3;
        self.m3 += term1 * delta_n * (n - 2.0) - 3.0 * delta_n * self.m2;
        self.m2 += term1;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    /// Combines with statistics of another part of the signal (order does not matter),
    /// Pébay 2008 Eq. 3.1.
    pub fn merge(&mut self, other: &SignalStats) {
        if other.n == 0 {
            self.rejected += other.rejected;
            return;
        }
        if self.n == 0 {
            let rejected = self.rejected + other.rejected;
            *self = *other;
            self.rejected = rejected;
            return;
        }
        let na = self.n as f64;
        let nb = other.n as f64;
        let n = na + nb;
        let delta = other.mean - self.mean;
        let d2 = delta * delta;
        let d3 = d2 * delta;
        let d4 = d2 * d2;
        let m2 = self.m2 + other.m2 + d2 * na * nb / n;
        let m3 = self.m3
            + other.m3
            + d3 * na * nb * (na - nb) / (n * n)
            + 3.0 * delta * (na * other.m2 - nb * self.m2) / n;
        let m4 = self.m4
            + other.m4
            + d4 * na * nb * (na * na - na * nb + nb * nb) / (n * n * n)
            + 6.0 * d2 * (na * na * other.m2 + nb * nb * self.m2) / (n * n)
            + 4.0 * delta * (na * other.m3 - nb * self.m3) / n;
        self.mean += delta * nb / n;
        self.m2 = m2;
        self.m3 = m3;
        self.m4 = m4;
        self.n += other.n;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.rejected += other.rejected;
    }

    /// Number of finite values pushed.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Number of non-finite values skipped.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Arithmetic mean.
    pub fn mean(&self) -> Option<f64> {
        (self.n > 0).then_some(self.mean)
    }

    /// Population variance `m₂ = (1/n) Σ (x − x̄)²`.
    pub fn variance(&self) -> Option<f64> {
        (self.n > 0).then(|| self.m2 / self.n as f64)
    }

    /// Population standard deviation `√m₂`.
    pub fn std(&self) -> Option<f64> {
        self.variance().map(f64::sqrt)
    }

    /// Sample standard deviation (divide by n − 1); needs two values.
    pub fn sample_std(&self) -> Option<f64> {
        (self.n > 1).then(|| (self.m2 / (self.n - 1) as f64).sqrt())
    }

    /// Root mean square of the raw values, `√((1/n) Σ x²) = √(x̄² + m₂)`.
    pub fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.mean * self.mean + self.m2 / self.n as f64).sqrt())
    }

    /// Skewness `m₃ / m₂^{3/2}`; `None` when empty or the variance is zero.
    pub fn skewness(&self) -> Option<f64> {
        (self.n > 0 && self.m2 > 0.0).then(|| (self.n as f64).sqrt() * self.m3 / self.m2.powf(1.5))
    }

    /// Kurtosis `β₂ = m₄ / m₂²` (3 for a Gaussian; not the excess kurtosis).
    /// `None` when empty or the variance is zero. See the module docs for paper Eq. 5.
    pub fn kurtosis(&self) -> Option<f64> {
        (self.n > 0 && self.m2 > 0.0).then(|| self.n as f64 * self.m4 / (self.m2 * self.m2))
    }

    /// Smallest value.
    pub fn min(&self) -> Option<f64> {
        (self.n > 0).then_some(self.min)
    }

    /// Largest value.
    pub fn max(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max)
    }

    /// Largest absolute value `max |x|`.
    pub fn peak_abs(&self) -> Option<f64> {
        (self.n > 0).then(|| self.max.abs().max(self.min.abs()))
    }

    /// Crest factor `max |x| / rms`; `None` when empty or rms is zero.
    pub fn crest_factor(&self) -> Option<f64> {
        match (self.peak_abs(), self.rms()) {
            (Some(p), Some(r)) if r > 0.0 => Some(p / r),
            _ => None,
        }
    }

    /// All statistics at once, `NaN` where undefined.
    pub fn summary(&self) -> StatsSummary {
        let nan = f64::NAN;
        StatsSummary {
            count: self.n,
            mean: self.mean().unwrap_or(nan),
            rms: self.rms().unwrap_or(nan),
            std: self.std().unwrap_or(nan),
            skewness: self.skewness().unwrap_or(nan),
            kurtosis: self.kurtosis().unwrap_or(nan),
            crest_factor: self.crest_factor().unwrap_or(nan),
            min: self.min().unwrap_or(nan),
            max: self.max().unwrap_or(nan),
            peak_abs: self.peak_abs().unwrap_or(nan),
            rejected: self.rejected,
        }
    }
}
