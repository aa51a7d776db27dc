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
#[derive(Clone, Copy, Debug)]
pub struct SignalStats {
    n: u64,
    mean: f64,
    m2: f64,
    m3: f64,
    m4: f64,
    min: f64,
    max: f64,
    rejected: u64,
    /// Open block: power sums of `x − shift` over `bn` samples, merged every [`BLOCK`].
    shift: f64,
    bn: u32,
    s1: f64,
    s2: f64,
    s3: f64,
    s4: f64,
}

/// Equal when the statistics (with open blocks merged) are equal.
impl PartialEq for SignalStats {
    fn eq(&self, other: &Self) -> bool {
        let (a, b) = (self.folded(), other.folded());
        (a.n, a.mean, a.m2, a.m3, a.m4, a.min, a.max, a.rejected)
            == (b.n, b.mean, b.m2, b.m3, b.m4, b.min, b.max, b.rejected)
    }
}

/// Samples per block of plain power sums before they are merged (Pébay Eq. 3.1).
const BLOCK: u32 = 256;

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
            shift: 0.0,
            bn: 0,
            s1: 0.0,
            s2: 0.0,
            s3: 0.0,
            s4: 0.0,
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
    ///
    /// Values are summed as powers of `x − shift` (the block's first value, so no cancellation)
    /// in blocks of 256; each block's central moments then join the running ones by
    /// Pébay's merge — no division per sample.
    #[inline]
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            self.rejected += 1;
            return;
        }
        if self.bn == 0 {
            self.shift = x;
        }
        let d = x - self.shift;
        let d2 = d * d;
        self.s1 += d;
        self.s2 += d2;
        self.s3 += d2 * d;
        self.s4 += d2 * d2;
        self.bn += 1;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
        if self.bn == BLOCK {
            self.flush();
        }
    }

    /// Merges the open block into the running moments.
    fn flush(&mut self) {
        if self.bn == 0 {
            return;
        }
        let n = self.bn as f64;
        let (s1, s2, s3, s4) = (self.s1, self.s2, self.s3, self.s4);
        let mean = s1 / n;
        // Central sums from power sums about the shift.
        let m2 = s2 - s1 * mean;
        let m3 = s3 - 3.0 * mean * s2 + 2.0 * mean * mean * s1;
        let m4 = s4 - 4.0 * mean * s3 + 6.0 * mean * mean * s2 - 3.0 * mean * mean * mean * s1;
        let block = SignalStats {
            n: self.bn as u64,
            mean: self.shift + mean,
            m2: m2.max(0.0),
            m3,
            m4: m4.max(0.0),
            min: self.min,
            max: self.max,
            ..SignalStats::new()
        };
        self.bn = 0;
        self.s1 = 0.0;
        self.s2 = 0.0;
        self.s3 = 0.0;
        self.s4 = 0.0;
        self.merge_moments(&block);
    }

    /// A copy with the open block merged.
    fn folded(&self) -> SignalStats {
        let mut s = *self;
        s.flush();
        s
    }

    /// Combines with statistics of another part of the signal (order does not matter),
    /// Pébay 2008 Eq. 3.1.
    pub fn merge(&mut self, other: &SignalStats) {
        self.flush();
        self.merge_moments(&other.folded());
    }

    fn merge_moments(&mut self, other: &SignalStats) {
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
        let s = self.folded();
        s.n
    }

    /// Number of non-finite values skipped.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Arithmetic mean.
    pub fn mean(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then_some(s.mean)
    }

    /// Population variance `m₂ = (1/n) Σ (x − x̄)²`.
    pub fn variance(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then(|| s.m2 / s.n as f64)
    }

    /// Population standard deviation `√m₂`.
    pub fn std(&self) -> Option<f64> {
        self.variance().map(f64::sqrt)
    }

    /// Sample standard deviation (divide by n − 1); needs two values.
    pub fn sample_std(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 1).then(|| (s.m2 / (s.n - 1) as f64).sqrt())
    }

    /// Root mean square of the raw values, `√((1/n) Σ x²) = √(x̄² + m₂)`.
    pub fn rms(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then(|| (s.mean * s.mean + s.m2 / s.n as f64).sqrt())
    }

    /// Skewness `m₃ / m₂^{3/2}`; `None` when empty or the variance is zero.
    pub fn skewness(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0 && s.m2 > 0.0).then(|| (s.n as f64).sqrt() * s.m3 / s.m2.powf(1.5))
    }

    /// Kurtosis `β₂ = m₄ / m₂²` (3 for a Gaussian; not the excess kurtosis).
    /// `None` when empty or the variance is zero. See the module docs for paper Eq. 5.
    pub fn kurtosis(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0 && s.m2 > 0.0).then(|| s.n as f64 * s.m4 / (s.m2 * s.m2))
    }

    /// Smallest value.
    pub fn min(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then_some(s.min)
    }

    /// Largest value.
    pub fn max(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then_some(s.max)
    }

    /// Largest absolute value `max |x|`.
    pub fn peak_abs(&self) -> Option<f64> {
        let s = self.folded();
        (s.n > 0).then(|| s.max.abs().max(s.min.abs()))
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
            count: self.count(),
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
