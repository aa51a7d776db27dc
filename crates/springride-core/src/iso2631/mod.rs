//! ISO 2631-1:1997 frequency weightings and whole-body vibration measures.
//!
//! * [`WeightingFilter`]: the Annex A weightings (Wk, Wd, Wf, Wc, We, Wj) as streaming,
//!   pre-warped biquad cascades (module [`filters`]).
//! * [`RideEvaluator`]: weighted r.m.s. `a_w` (6.1, eq. 1), running r.m.s. with 1 s integration
//!   and its maximum MTVV (6.3.1, eqs. 2–3), VDV (6.3.2, eq. 4), peak and crest factor (6.2.1),
//!   and the Annex C comfort category ([`Comfort`]).
//! * [`BandEvaluator`]: the one-third-octave band method `a_w = √(Σ (W_i·a_i)²)` (6.4.2, eq. 5;
//!   the paper's Eq. 1, which says "octave band" where ISO uses one-third-octave bands) with the
//!   Table 3 factors (module [`bands`]).
//!
//! Everything is `push(sample)` streaming with memory bounded independently of signal length;
//! the largest buffer is the 1 s running-r.m.s. window.

pub mod bands;
pub mod filters;

pub use bands::{band_weight, Band, BandEvaluator, BandSummary, BAND_NUMBERS};
pub use filters::{AnnexAParameters, Biquad, WeightingFilter, PREWARP_CAP_FRACTION};

/// Lowest supported sample rate.
pub const MIN_SAMPLE_RATE_HZ: f64 = 100.0;
/// Highest supported sample rate.
pub const MAX_SAMPLE_RATE_HZ: f64 = 10_000.0;
/// Integration time of the running r.m.s. (6.3.1: "τ = 1 s recommended").
pub const RUNNING_RMS_INTEGRATION_S: f64 = 1.0;

/// Errors of the ISO 2631 evaluators.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Iso2631Error {
    /// `sample_rate_hz` outside 100 Hz – 10 kHz (or not finite).
    #[error("sample_rate_hz = {sample_rate_hz} is outside the supported 100..=10000 Hz")]
    SampleRate { sample_rate_hz: f64 },
    /// `integration_time_s` not finite and positive.
    #[error("integration_time_s = {integration_time_s} must be finite and > 0 (and cover at least one sample)")]
    IntegrationTime { integration_time_s: f64 },
}

/// An ISO 2631-1 frequency weighting (Table A.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weighting {
    /// Vertical (z) seat acceleration, health/comfort/perception.
    Wk,
    /// Horizontal (x, y) acceleration.
    Wd,
    /// Vertical acceleration, motion sickness (0.1–0.5 Hz).
    Wf,
    /// Seat-back x acceleration.
    Wc,
    /// Rotational acceleration.
    We,
    /// Vertical acceleration under the head (recumbent).
    Wj,
}

/// Annex C comfort reactions to the overall vibration total value.
///
/// Annex C's ranges overlap (`< 0.315`, `0.315–0.63`, `0.5–1`, `0.8–1.6`, `1.25–2.5`, `> 2`
/// m/s²). Deterministic mapping used here: a category starts at its *lower* bound and holds until
/// the next category's lower bound, so in an overlap the harsher reaction wins:
/// `[0, 0.315)`, `[0.315, 0.5)`, `[0.5, 0.8)`, `[0.8, 1.25)`, `[1.25, 2.0)`, `[2.0, ∞)`.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Comfort {
    NotUncomfortable,
    ALittleUncomfortable,
    FairlyUncomfortable,
    Uncomfortable,
    VeryUncomfortable,
    ExtremelyUncomfortable,
}

impl Comfort {
    /// Lower bounds (m/s²) of the categories after `NotUncomfortable`.
    pub const LOWER_BOUNDS_MPS2: [f64; 5] = [0.315, 0.5, 0.8, 1.25, 2.0];

    /// Category of a weighted r.m.s. (or vibration total value) `aw_mps2`.
    /// NaN maps to `ExtremelyUncomfortable` (never silently "comfortable").
    pub fn from_aw(aw_mps2: f64) -> Self {
        if aw_mps2.is_nan() {
            return Comfort::ExtremelyUncomfortable;
        }
        let b = Self::LOWER_BOUNDS_MPS2;
        if aw_mps2 < b[0] {
            Comfort::NotUncomfortable
        } else if aw_mps2 < b[1] {
            Comfort::ALittleUncomfortable
        } else if aw_mps2 < b[2] {
            Comfort::FairlyUncomfortable
        } else if aw_mps2 < b[3] {
            Comfort::Uncomfortable
        } else if aw_mps2 < b[4] {
            Comfort::VeryUncomfortable
        } else {
            Comfort::ExtremelyUncomfortable
        }
    }

    /// Annex C wording, e.g. `"not uncomfortable"`.
    pub fn label(&self) -> &'static str {
        match self {
            Comfort::NotUncomfortable => "not uncomfortable",
            Comfort::ALittleUncomfortable => "a little uncomfortable",
            Comfort::FairlyUncomfortable => "fairly uncomfortable",
            Comfort::Uncomfortable => "uncomfortable",
            Comfort::VeryUncomfortable => "very uncomfortable",
            Comfort::ExtremelyUncomfortable => "extremely uncomfortable",
        }
    }
}

/// How the running r.m.s. of 6.3.1 integrates.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunningIntegration {
    /// Eq. 2: `a_w(t0) = [1/τ ∫_{t0−τ}^{t0} a_w²(t) dt]^½`, a moving window of τ
    /// (signal taken as zero before the start).
    Linear,
    /// Exponential averaging (6.3.1 note, ISO 8041): `a_w(t0) = [1/τ ∫_{−∞}^{t0} a_w²(t)·e^{(t−t0)/τ} dt]^½`.
    Exponential,
}

/// Running r.m.s. state.
#[derive(Clone, Debug)]
enum Running {
    /// Ring of squared samples with a running sum, re-summed exactly at every wrap to stop drift.
    Linear {
        ring: Vec<f64>,
        pos: usize,
        sum: f64,
        inv_len: f64,
    },
    /// `m ← m·d + (1−d)·y²` with `d = e^{−Δt/τ}`.
    Exponential { mean_sq: f64, decay: f64 },
}

impl Running {
    fn new(
        mode: RunningIntegration,
        sample_rate_hz: f64,
        tau_s: f64,
    ) -> Result<Self, Iso2631Error> {
        let n = (tau_s * sample_rate_hz).round();
        if !(tau_s.is_finite() && tau_s > 0.0 && n >= 1.0) {
            return Err(Iso2631Error::IntegrationTime {
                integration_time_s: tau_s,
            });
        }
        Ok(match mode {
            RunningIntegration::Linear => Running::Linear {
                ring: vec![0.0; n as usize],
                pos: 0,
                sum: 0.0,
                inv_len: 1.0 / n,
            },
            RunningIntegration::Exponential => Running::Exponential {
                mean_sq: 0.0,
                decay: (-1.0 / (sample_rate_hz * tau_s)).exp(),
            },
        })
    }

    fn clear(&mut self) {
        match self {
            Running::Linear { ring, pos, sum, .. } => {
                ring.iter_mut().for_each(|v| *v = 0.0);
                *pos = 0;
                *sum = 0.0;
            }
            Running::Exponential { mean_sq, .. } => *mean_sq = 0.0,
        }
    }

    fn mean_square(&self) -> f64 {
        match self {
            Running::Linear { sum, inv_len, .. } => (*sum * *inv_len).max(0.0),
            Running::Exponential { mean_sq, .. } => *mean_sq,
        }
    }

    /// Add one squared sample, return the current mean square.
    #[inline]
    fn push(&mut self, y2: f64) -> f64 {
        match self {
            Running::Linear {
                ring,
                pos,
                sum,
                inv_len,
            } => {
                let old = std::mem::replace(&mut ring[*pos], y2);
                *sum += y2 - old;
                *pos += 1;
                if *pos == ring.len() {
                    *pos = 0;
                    *sum = ring.iter().sum();
                }
                (*sum * *inv_len).max(0.0)
            }
            Running::Exponential { mean_sq, decay } => {
                *mean_sq = *mean_sq * *decay + (1.0 - *decay) * y2;
                *mean_sq
            }
        }
    }
}

/// Ride-comfort measures of one segment.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RideSummary {
    /// Weighted r.m.s. `a_w = [1/T ∫ a_w²(t) dt]^½` (6.1, eq. 1).
    pub aw_mps2: f64,
    /// Vibration dose value `VDV = [∫ a_w⁴(t) dt]^¼` (6.3.2, eq. 4), m/s^1.75.
    pub vdv_mps175: f64,
    /// Maximum transient vibration value, the maximum of the running r.m.s. (6.3.1, eq. 3).
    pub mtvv_mps2: f64,
    /// Crest factor `peak / a_w` (6.2.1); 0 while `a_w` is 0.
    pub crest_factor: f64,
    /// Maximum `|a_w(t)|` of the weighted signal.
    pub peak_weighted_mps2: f64,
    /// Evaluated duration `N / fs`.
    pub duration_s: f64,
    /// Annex C category of `aw_mps2` ([`Comfort::from_aw`]).
    pub comfort: Comfort,
}

/// The measures of 6.1–6.3 from their accumulators: `Σa_w²`, `Σa_w⁴`, peak `|a_w|` and the
/// maximum running mean square over `count` samples at `fs`.
pub(crate) fn ride_summary(
    fs: f64,
    count: u64,
    sum_sq: f64,
    sum_4: f64,
    peak: f64,
    max_running_ms: f64,
) -> RideSummary {
    let n = count as f64;
    let aw = if count == 0 {
        0.0
    } else {
        (sum_sq / n).max(0.0).sqrt()
    };
    let vdv = (sum_4 / fs).max(0.0).powf(0.25);
    RideSummary {
        aw_mps2: aw,
        vdv_mps175: vdv,
        mtvv_mps2: max_running_ms.sqrt(),
        crest_factor: if aw > 0.0 { peak / aw } else { 0.0 },
        peak_weighted_mps2: peak,
        duration_s: n / fs,
        comfort: Comfort::from_aw(aw),
    }
}

/// Weighting filter plus the accumulators of 6.1–6.3 for one segment.
#[derive(Clone, Debug)]
pub struct RideEvaluator {
    filter: WeightingFilter,
    running: Running,
    sum_sq: BlockSum,
    sum_4: BlockSum,
    peak: f64,
    max_running_ms: f64,
    count: u64,
    skipped: u64,
}

/// Kahan–Babuška (Neumaier) compensated addition: `c` collects the exact rounding error of
/// each `sum + x`, computed branch-free by Knuth's TwoSum (the same value Neumaier's
/// branch on `|sum| ≥ |x|` gives, and it vectorises).
#[inline(always)]
pub(crate) fn add_compensated(sum: &mut f64, c: &mut f64, x: f64) {
    let t = *sum + x;
    let bp = t - *sum;
    *c += (*sum - (t - bp)) + (x - bp);
    *sum = t;
}

/// Samples per block of [`BlockSum`].
pub(crate) const SUM_BLOCK: u64 = 1024;

/// A long sum: plain additions into a block partial, which is added to a compensated total
/// ([`add_compensated`]) every [`SUM_BLOCK`] samples — error of one block of plain additions,
/// not of the whole signal, at the cost of one add per sample.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct BlockSum {
    total: f64,
    c: f64,
    block: f64,
}

impl BlockSum {
    #[inline(always)]
    fn push(&mut self, x: f64) {
        self.block += x;
    }

    #[inline(always)]
    fn flush(&mut self) {
        add_compensated(&mut self.total, &mut self.c, self.block);
        self.block = 0.0;
    }

    /// The sum so far.
    pub(crate) fn value(&self) -> f64 {
        self.total + self.c + self.block
    }
}

impl RideEvaluator {
    /// Evaluator with a linear 1 s running r.m.s.
    pub fn new(w: Weighting, sample_rate_hz: f64) -> Result<Self, Iso2631Error> {
        Self::with_running(
            w,
            sample_rate_hz,
            RunningIntegration::Linear,
            RUNNING_RMS_INTEGRATION_S,
        )
    }

    /// Evaluator with a chosen running-r.m.s. integration and time `integration_time_s`.
    pub fn with_running(
        w: Weighting,
        sample_rate_hz: f64,
        mode: RunningIntegration,
        integration_time_s: f64,
    ) -> Result<Self, Iso2631Error> {
        let filter = WeightingFilter::new(w, sample_rate_hz)?;
        let running = Running::new(mode, sample_rate_hz, integration_time_s)?;
        Ok(Self {
            filter,
            running,
            sum_sq: BlockSum::default(),
            sum_4: BlockSum::default(),
            peak: 0.0,
            max_running_ms: 0.0,
            count: 0,
            skipped: 0,
        })
    }

    /// Add one unweighted acceleration sample (m/s²). Non-finite samples are counted in
    /// [`RideEvaluator::skipped`] and ignored.
    #[inline]
    pub fn push(&mut self, accel_mps2: f64) {
        if !accel_mps2.is_finite() {
            self.skipped += 1;
            return;
        }
        let y = self.filter.push(accel_mps2);
        let y2 = y * y;
        self.sum_sq.push(y2);
        self.sum_4.push(y2 * y2);
        self.peak = self.peak.max(y.abs());
        let ms = self.running.push(y2);
        self.max_running_ms = self.max_running_ms.max(ms);
        self.count += 1;
        if self.count % SUM_BLOCK == 0 {
            self.sum_sq.flush();
            self.sum_4.flush();
        }
    }

    /// Number of non-finite input samples skipped.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Start a new evaluation (next road segment) on a continuous signal: clears every
    /// accumulator and the running-r.m.s. window (the signal counts as zero before this point,
    /// as in eq. 2) but keeps the weighting filter's state, so no filter transient is re-introduced.
    pub fn reset_measures(&mut self) {
        self.running.clear();
        self.sum_sq = BlockSum::default();
        self.sum_4 = BlockSum::default();
        self.peak = 0.0;
        self.max_running_ms = 0.0;
        self.count = 0;
        self.skipped = 0;
    }

    /// Current running r.m.s. `a_w(t0)` (6.3.1, eq. 2) at the latest sample.
    pub fn running_rms_mps2(&self) -> f64 {
        self.running.mean_square().sqrt()
    }

    /// Number of samples evaluated.
    pub fn samples(&self) -> u64 {
        self.count
    }

    /// The measures so far (readable at any time).
    pub fn summary(&self) -> RideSummary {
        ride_summary(
            self.filter.sample_rate_hz(),
            self.count,
            self.sum_sq.value(),
            self.sum_4.value(),
            self.peak,
            self.max_running_ms,
        )
    }

    /// Final measures of the segment.
    pub fn finish(self) -> RideSummary {
        self.summary()
    }

    /// The weighting filter (state included).
    pub fn filter(&self) -> &WeightingFilter {
        &self.filter
    }
}

crate::named::named!(Weighting {
    Wk => "wk",
    Wd => "wd",
    Wf => "wf",
    Wc => "wc",
    We => "we",
    Wj => "wj",
});
