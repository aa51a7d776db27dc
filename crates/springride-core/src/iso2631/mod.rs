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

use crate::lanes::Lanes;
use filters::{Cascade, CascadeState};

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

/// Running r.m.s. state in `N` lanes.
#[derive(Clone, Debug)]
enum Running<const N: usize> {
    /// Ring of squared samples with a running sum, re-summed exactly at every wrap to stop drift.
    /// The re-sum `((0 + ring[0]) + ring[1]) + … + ring[len − 1]` is accumulated as the ring is
    /// written (`fresh`: the same additions in the same order, so the same value), instead of a
    /// serial pass over the ring at the wrap.
    Linear {
        ring: Vec<Lanes<N>>,
        pos: usize,
        sum: Lanes<N>,
        /// `ring[0] + … + ring[pos − 1]` in index order (0 at `pos = 0`).
        fresh: Lanes<N>,
        inv_len: f64,
    },
    /// `m ← m·d + (1−d)·y²` with `d = e^{−Δt/τ}`.
    Exponential { mean_sq: Lanes<N>, decay: f64 },
}

impl<const N: usize> Running<N> {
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
                ring: vec![Lanes::default(); n as usize],
                pos: 0,
                sum: Lanes::default(),
                fresh: Lanes::default(),
                inv_len: 1.0 / n,
            },
            RunningIntegration::Exponential => Running::Exponential {
                mean_sq: Lanes::default(),
                decay: (-1.0 / (sample_rate_hz * tau_s)).exp(),
            },
        })
    }

    fn clear(&mut self) {
        match self {
            Running::Linear {
                ring,
                pos,
                sum,
                fresh,
                ..
            } => {
                ring.iter_mut().for_each(|v| *v = Lanes::default());
                *pos = 0;
                *sum = Lanes::default();
                *fresh = Lanes::default();
            }
            Running::Exponential { mean_sq, .. } => *mean_sq = Lanes::default(),
        }
    }

    fn mean_square(&self) -> Lanes<N> {
        match self {
            Running::Linear { sum, inv_len, .. } => (*sum * *inv_len).max(Lanes::default()),
            Running::Exponential { mean_sq, .. } => *mean_sq,
        }
    }
}

/// A long sum in `N` lanes: plain additions into a block partial, which is added to a
/// compensated total ([`Lanes::add_compensated`], Kahan–Babuška–Neumaier by TwoSum) every
/// [`SUM_BLOCK`] samples — error of one block of plain additions, not of the whole signal, at
/// the cost of one add per sample.
#[derive(Clone, Copy, Debug, Default)]
struct BlockSum<const N: usize> {
    total: Lanes<N>,
    c: Lanes<N>,
    block: Lanes<N>,
}

impl<const N: usize> BlockSum<N> {
    /// The sum so far.
    fn value(&self) -> Lanes<N> {
        self.total + self.c + self.block
    }
}

/// Samples per block of a [`BlockSum`].
const SUM_BLOCK: u64 = 1024;

/// The weighting cascade and the accumulators of 6.1–6.3 in `N` lanes (one signal per lane):
/// the one implementation behind [`RideEvaluator`] (width 1) and the sweep's ride measures.
#[derive(Clone, Debug)]
pub(crate) struct RideLanes<const N: usize> {
    filter: CascadeState<N>,
    sum_sq: BlockSum<N>,
    sum_4: BlockSum<N>,
    peak: Lanes<N>,
    max_ms: Lanes<N>,
    running: Running<N>,
    count: u64,
    /// The weighted block (scratch of [`RideLanes::push_block`]'s first pass).
    weighted: Vec<Lanes<N>>,
}

impl<const N: usize> RideLanes<N> {
    /// Σa_w² so far of every lane (compensated total plus the open block): a read-only view
    /// for running values.
    pub(crate) fn sum_sq(&self) -> Lanes<N> {
        self.sum_sq.value()
    }

    /// Zero state and accumulators, running r.m.s. `mode` over `integration_time_s`.
    pub(crate) fn new(
        sample_rate_hz: f64,
        mode: RunningIntegration,
        integration_time_s: f64,
    ) -> Result<Self, Iso2631Error> {
        Ok(Self {
            filter: Default::default(),
            sum_sq: BlockSum::default(),
            sum_4: BlockSum::default(),
            peak: Lanes::default(),
            max_ms: Lanes::default(),
            running: Running::new(mode, sample_rate_hz, integration_time_s)?,
            count: 0,
            weighted: Vec::new(),
        })
    }

    /// Runs a block of unweighted samples (one per lane each) through the cascade `wk` and the
    /// accumulators. The state lives in locals (registers) across the block. `FUSED`: with
    /// multiply-adds in the filter and the fourth-power sum (see [`crate::sweep`]).
    #[inline(always)]
    pub(crate) fn push_block<const FUSED: bool>(&mut self, wk: &Cascade<N>, block: &[Lanes<N>]) {
        let Self {
            filter,
            sum_sq,
            sum_4,
            peak,
            max_ms,
            running,
            count,
            weighted,
        } = self;
        // Two passes over the block: the cascade alone (its eight state values stay in
        // registers, each biquad's recursion two multiply-adds per sample), then the
        // accumulators over the weighted samples. In one loop the state of both did not fit
        // the registers and part of the cascade's went through memory every sample, which
        // lengthened its recursions. Each sample sees the same operations in the same order.
        if weighted.len() < block.len() {
            weighted.resize(block.len(), Lanes::default());
        }
        let weighted = &mut weighted[..block.len()];
        weigh::<N, FUSED>(filter, wk, block, weighted);
        let block = &*weighted;
        match running {
            Running::Linear {
                ring,
                pos,
                sum,
                fresh,
                inv_len,
            } => {
                let (mut p, mut run_sum, mut fr, inv_len) = (*pos, *sum, *fresh, *inv_len);
                let zero = Lanes::default();
                let len = ring.len();
                let mut rest = block;
                while !rest.is_empty() {
                    // The samples before the one that fills the ring (no wrap test per sample),
                    // then that one, which re-sums.
                    let (piece, tail) = rest.split_at(rest.len().min(len - p - 1));
                    let mut slots = ring[p..p + piece.len()].iter_mut();
                    accumulate::<N, FUSED>(
                        (
                            &mut *sum_sq,
                            &mut *sum_4,
                            &mut *peak,
                            &mut *max_ms,
                            &mut *count,
                        ),
                        piece,
                        |y2| {
                            let slot = slots.next().expect("a slot per sample");
                            let old = std::mem::replace(slot, y2);
                            run_sum += y2 - old;
                            fr += y2;
                            (run_sum * inv_len).max(zero)
                        },
                    );
                    p += piece.len();
                    let Some((last, tail)) = tail.split_first() else {
                        break;
                    };
                    accumulate::<N, FUSED>(
                        (
                            &mut *sum_sq,
                            &mut *sum_4,
                            &mut *peak,
                            &mut *max_ms,
                            &mut *count,
                        ),
                        std::slice::from_ref(last),
                        |y2| {
                            let old = std::mem::replace(&mut ring[p], y2);
                            run_sum += y2 - old;
                            fr += y2;
                            // The ring is full: its exact re-sum (see `Running::Linear`).
                            p = 0;
                            run_sum = fr;
                            fr = zero;
                            (run_sum * inv_len).max(zero)
                        },
                    );
                    rest = tail;
                }
                (*pos, *sum, *fresh) = (p, run_sum, fr);
            }
            Running::Exponential { mean_sq, decay } => {
                let (mut m, d) = (*mean_sq, *decay);
                accumulate::<N, FUSED>((sum_sq, sum_4, peak, max_ms, count), block, |y2| {
                    m = m * d + (1.0 - d) * y2;
                    m
                });
                *mean_sq = m;
            }
        }
    }

    /// Clears every accumulator and the running window, keeps the filter state.
    pub(crate) fn reset_measures(&mut self) {
        self.running.clear();
        self.sum_sq = BlockSum::default();
        self.sum_4 = BlockSum::default();
        self.peak = Lanes::default();
        self.max_ms = Lanes::default();
        self.count = 0;
    }

    /// Samples evaluated.
    pub(crate) fn count(&self) -> u64 {
        self.count
    }

    /// The measures of lane `j` at `fs`.
    pub(crate) fn summary(&self, fs: f64, j: usize) -> RideSummary {
        ride_summary(
            fs,
            self.count,
            self.sum_sq.value().0[j],
            self.sum_4.value().0[j],
            self.peak.0[j],
            self.max_ms.0[j],
        )
    }

    /// Current running mean square of lane `j`.
    fn running_mean_square(&self, j: usize) -> f64 {
        self.running.mean_square().0[j]
    }
}

/// The cascade `wk` (state `filter`) over `block` into `out` (same length).
#[inline(always)]
fn weigh<const N: usize, const FUSED: bool>(
    filter: &mut CascadeState<N>,
    wk: &Cascade<N>,
    block: &[Lanes<N>],
    out: &mut [Lanes<N>],
) {
    let mut f = *filter;
    for (&x, out) in block.iter().zip(out) {
        let mut y = x;
        for (sec, c) in f.iter_mut().zip(wk) {
            y = sec.push::<FUSED>(c, y);
        }
        *out = y;
    }
    *filter = f;
}

/// The per-sample accumulators of [`RideLanes::push_block`] over the weighted samples `block`:
/// `Σy²`, `Σy⁴` (flushed every [`SUM_BLOCK`] samples), peak `|y|`, and `running(y²)` → running
/// mean square and its maximum.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn accumulate<const N: usize, const FUSED: bool>(
    (sum_sq, sum_4, peak, max_ms, count): (
        &mut BlockSum<N>,
        &mut BlockSum<N>,
        &mut Lanes<N>,
        &mut Lanes<N>,
        &mut u64,
    ),
    block: &[Lanes<N>],
    mut running: impl FnMut(Lanes<N>) -> Lanes<N>,
) {
    let (mut sum_sq_b, mut sum_4_b, mut pk, mut mx, mut n) =
        (sum_sq.block, sum_4.block, *peak, *max_ms, *count);
    let mut rest = block;
    while !rest.is_empty() {
        // Up to the sample that completes a block of the sums (no test per sample), then the
        // flush, as after that sample (peak and running value do not depend on the sums).
        let to_flush = (SUM_BLOCK - n % SUM_BLOCK) as usize;
        let (piece, tail) = rest.split_at(rest.len().min(to_flush));
        for &y in piece {
            let y2 = y * y;
            sum_sq_b += y2;
            sum_4_b = if FUSED {
                y2.mul_add(y2, sum_4_b)
            } else {
                sum_4_b + y2 * y2
            };
            pk = pk.max(y.abs());
            mx = mx.max(running(y2));
        }
        n += piece.len() as u64;
        if n % SUM_BLOCK == 0 {
            Lanes::add_compensated(&mut sum_sq.total, &mut sum_sq.c, sum_sq_b);
            Lanes::add_compensated(&mut sum_4.total, &mut sum_4.c, sum_4_b);
            sum_sq_b = Lanes::default();
            sum_4_b = Lanes::default();
        }
        rest = tail;
    }
    (sum_sq.block, sum_4.block, *peak, *max_ms, *count) = (sum_sq_b, sum_4_b, pk, mx, n);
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

/// Weighting filter plus the accumulators of 6.1–6.3 for one segment (`RideLanes` at
/// width 1, the portable build: the sweep's lanes compute the same).
#[derive(Clone, Debug)]
pub struct RideEvaluator {
    weighting: Weighting,
    sample_rate_hz: f64,
    wk: Cascade<1>,
    ride: RideLanes<1>,
    skipped: u64,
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
        Ok(Self {
            weighting: w,
            sample_rate_hz,
            wk: filter.cascade(),
            ride: RideLanes::new(sample_rate_hz, mode, integration_time_s)?,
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
        self.ride
            .push_block::<false>(&self.wk, &[Lanes([accel_mps2])]);
    }

    /// Number of non-finite input samples skipped.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Start a new evaluation (next road segment) on a continuous signal: clears every
    /// accumulator and the running-r.m.s. window (the signal counts as zero before this point,
    /// as in eq. 2) but keeps the weighting filter's state, so no filter transient is re-introduced.
    pub fn reset_measures(&mut self) {
        self.ride.reset_measures();
        self.skipped = 0;
    }

    /// Current running r.m.s. `a_w(t0)` (6.3.1, eq. 2) at the latest sample.
    pub fn running_rms_mps2(&self) -> f64 {
        self.ride.running_mean_square(0).sqrt()
    }

    /// Number of samples evaluated.
    pub fn samples(&self) -> u64 {
        self.ride.count()
    }

    /// The measures so far (readable at any time).
    pub fn summary(&self) -> RideSummary {
        self.ride.summary(self.sample_rate_hz, 0)
    }

    /// Final measures of the segment.
    pub fn finish(self) -> RideSummary {
        self.summary()
    }

    /// The weighting applied.
    pub fn weighting(&self) -> Weighting {
        self.weighting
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The block loop (cascade pass, then the accumulators split at ring wraps and sum-block
    /// flushes) gives bit for bit what one sample per call gives, for any block lengths: the
    /// lengths here cross the 1 s ring (1000 samples) and the 1024-sample sum blocks at every
    /// offset, in both builds of the arithmetic and both running integrations.
    #[test]
    fn blocks_of_any_length_equal_one_sample_at_a_time() {
        let fs = 1000.0;
        let wk = WeightingFilter::new(Weighting::Wk, fs)
            .unwrap()
            .cascade::<2>();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let x: Vec<Lanes<2>> = (0..9000)
            .map(|_| Lanes([rng.random_range(-9.0..9.0), rng.random_range(-0.5..0.5)]))
            .collect();
        for mode in [RunningIntegration::Linear, RunningIntegration::Exponential] {
            let fresh = RideLanes::<2>::new(fs, mode, 1.0).unwrap();
            let (mut one, mut blocks) = (fresh.clone(), fresh.clone());
            let (mut one_fused, mut blocks_fused) = (fresh.clone(), fresh);
            for s in x.chunks(1) {
                one.push_block::<false>(&wk, s);
                one_fused.push_block::<true>(&wk, s);
            }
            let mut rest = &x[..];
            while !rest.is_empty() {
                let (b, tail) = rest.split_at(rng.random_range(1..=700).min(rest.len()));
                blocks.push_block::<false>(&wk, b);
                blocks_fused.push_block::<true>(&wk, b);
                rest = tail;
            }
            for (a, b) in [(&one, &blocks), (&one_fused, &blocks_fused)] {
                for j in 0..2 {
                    let (sa, sb) = (a.summary(fs, j), b.summary(fs, j));
                    assert_eq!(sa.aw_mps2.to_bits(), sb.aw_mps2.to_bits(), "{mode:?}");
                    assert_eq!(sa.vdv_mps175.to_bits(), sb.vdv_mps175.to_bits());
                    assert_eq!(sa.mtvv_mps2.to_bits(), sb.mtvv_mps2.to_bits());
                    assert_eq!(
                        sa.peak_weighted_mps2.to_bits(),
                        sb.peak_weighted_mps2.to_bits()
                    );
                    assert_eq!(
                        a.running.mean_square().0[j].to_bits(),
                        b.running.mean_square().0[j].to_bits()
                    );
                }
            }
            // The fused build differs from the plain one only by rounding.
            let (p, f) = (one.summary(fs, 0), one_fused.summary(fs, 0));
            assert!((p.aw_mps2 / f.aw_mps2 - 1.0).abs() < 1e-10);
            assert_ne!(one.summary(fs, 0).mtvv_mps2, 0.0);
        }
    }
}
