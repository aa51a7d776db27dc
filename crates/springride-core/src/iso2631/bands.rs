//! One-third-octave band method (ISO 2631-1:1997 6.4.2, eq. 5; the paper's Eq. 1):
//! `a_w = √(Σ_i (W_i·a_i)²)` with `a_i` the r.m.s. of band `i` and `W_i` the Table 3 factor.
//!
//! Bands are numbered `n` with exact base-10 centres `f_n = 10^(n/10)` Hz (IEC 61260) and edges
//! `f_n·10^(∓1/20)`; the evaluator covers `n = −10..=19` (0.1 … 80 Hz nominal).
//!
//! Each band filter is the IEC 61260 class 6th-order Butterworth band pass: the 3rd-order
//! Butterworth low-pass prototype (poles `−1`, `−½ ± j√3/2`) through the low-pass → band-pass
//! transform `s → (s² + Ω0²)/(B·s)`, designed digitally by the bilinear transform with both edges
//! pre-warped (`Ω = tan(πf/fs)`, `Ω0² = Ω_lo·Ω_hi`, `B = Ω_hi − Ω_lo`): three second-order
//! sections per band, each normalised to unit gain at the centre. Their numerators are exactly
//! `g·(1 − z⁻²)` (and the anti-alias sections' `g·(1 + z⁻¹)²`), so they run without the gain,
//! which scales the band's power instead (`GainFreeSection`).
//!
//! **Multirate bank.** The 30 bands form 10 groups of three (one octave each). Stage `k` runs at
//! `fs/2^k`; each group runs at the lowest stage rate that is still ≥ [`RATE_RATIO`] × its upper
//! band edge (stage 0 if `fs` is already lower). Between stages a 4th-order Butterworth low pass
//! at [`AA_CUTOFF_FRACTION`]`·r` (pre-warped; ≤ −55 dB over 0.4–0.5·r, where aliases into the
//! next stage's bands come from, −0.02 dB at their upper edge 0.1·r) precedes decimation by 2.
//! At 1 kHz the top octave (50–80 Hz) thus runs at 500 Hz: per input sample the bank costs
//! 13 sections (5.1 at 10 kHz; tested), independent of signal length. (A ratio of 8 with the
//! cutoff at 0.125·r, the first design, cost 22; both agree with the time-domain a_w within the
//! same +1.5…+1.9 %.)
//! Bands whose upper edge is ≥ [`BAND_NYQUIST_FRACTION`]`·fs` cannot be represented and are
//! omitted (e.g. 50–80 Hz at fs = 100 Hz).

use super::filters::{AnalogSection, Biquad};
use super::{Iso2631Error, Weighting, MAX_SAMPLE_RATE_HZ, MIN_SAMPLE_RATE_HZ};
use crate::lanes::Lanes;
use nalgebra::Complex;

/// Band numbers of the evaluator: 0.1 Hz (n = −10) … 80 Hz (n = 19).
pub const BAND_NUMBERS: std::ops::RangeInclusive<i32> = -10..=19;
/// A band group runs at a rate ≥ this many times its highest band edge (when `fs` allows).
pub const RATE_RATIO: f64 = 5.0;
/// Anti-alias low-pass cutoff as a fraction of the stage's input rate.
pub const AA_CUTOFF_FRACTION: f64 = 0.18;
/// Bands with an upper edge at or above this fraction of `fs` are omitted.
pub const BAND_NYQUIST_FRACTION: f64 = 0.45;

/// Nominal centres (Hz) of bands n = −17 (0.02 Hz) … 19 (80 Hz).
const NOMINAL_CENTRES_HZ: [f64; 37] = [
    0.02, 0.025, 0.0315, 0.04, 0.05, 0.063, 0.08, 0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5,
    0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0,
    31.5, 40.0, 50.0, 63.0, 80.0,
];
const FIRST_NOMINAL_BAND: i32 = -17;

/// ISO 2631-1:1997 Table 3, Wk factors × 1000, bands 0.1 … 80 Hz (n = −10..=19).
const WK_X1000: [f64; 30] = [
    31.2, 48.6, 79.0, 121.0, 182.0, 263.0, 352.0, 418.0, 459.0, 477.0, 482.0, 484.0, 494.0, 531.0,
    631.0, 804.0, 967.0, 1039.0, 1054.0, 1036.0, 988.0, 902.0, 768.0, 636.0, 513.0, 405.0, 314.0,
    246.0, 186.0, 132.0,
];
/// Table 3, Wd factors × 1000, bands 0.1 … 80 Hz.
const WD_X1000: [f64; 30] = [
    62.4, 97.3, 158.0, 243.0, 365.0, 530.0, 713.0, 853.0, 944.0, 992.0, 1011.0, 1008.0, 968.0,
    890.0, 776.0, 642.0, 512.0, 409.0, 323.0, 253.0, 202.0, 161.0, 125.0, 100.0, 80.0, 63.2, 49.4,
    38.8, 29.5, 21.1,
];
/// Table 3, Wf factors × 1000, bands 0.02 … 4 Hz (n = −17..=6).
const WF_X1000: [f64; 24] = [
    24.2, 37.7, 59.7, 97.1, 157.0, 267.0, 461.0, 695.0, 895.0, 1006.0, 992.0, 854.0, 619.0, 384.0,
    224.0, 116.0, 53.0, 23.5, 9.98, 3.77, 1.55, 0.64, 0.25, 0.097,
];

/// Exact centre `10^(n/10)` Hz of band `n`.
pub fn exact_centre_hz(band_number: i32) -> f64 {
    10f64.powf(band_number as f64 / 10.0)
}

/// Nominal centre of band `n` (−17..=19), e.g. 0.315 for n = −5.
pub fn nominal_centre_hz(band_number: i32) -> Option<f64> {
    let i = usize::try_from(band_number - FIRST_NOMINAL_BAND).ok()?;
    NOMINAL_CENTRES_HZ.get(i).copied()
}

/// Band number whose centre (nominal or exact) is within 5 % of `centre_hz`.
pub fn band_number(centre_hz: f64) -> Option<i32> {
    if !(centre_hz.is_finite() && centre_hz > 0.0) {
        return None;
    }
    let n = (10.0 * centre_hz.log10()).round();
    if n.abs() > 1000.0 {
        return None;
    }
    let n = n as i32;
    ((centre_hz / exact_centre_hz(n) - 1.0).abs() < 0.05).then_some(n)
}

/// The standard's one-third-octave weighting factor for `w` at a band centre (nominal or exact,
/// within 5 %): ISO 2631-1:1997 Table 3, Wk and Wd for 0.1–80 Hz, Wf for 0.02–4 Hz. `None`
/// outside those rows and for Wc, We, Wj (their Table 4 is not tabulated here; the band method
/// then uses [`Weighting::analog_magnitude`] at the nominal centre, which is how the tables were
/// computed — they agree with it to their 3 significant digits).
pub fn band_weight(w: Weighting, nominal_centre_hz: f64) -> Option<f64> {
    let n = band_number(nominal_centre_hz)?;
    let (table, first): (&[f64], i32) = match w {
        Weighting::Wk => (&WK_X1000, -10),
        Weighting::Wd => (&WD_X1000, -10),
        Weighting::Wf => (&WF_X1000, -17),
        Weighting::Wc | Weighting::We | Weighting::Wj => return None,
    };
    let i = usize::try_from(n - first).ok()?;
    table.get(i).map(|v| v / 1000.0)
}

/// The denominator `[a1, a2]` of a gain-free second-order section of the bank in `N` lanes
/// (`na1 = −a1`, `na2 = −a2` for the fused form).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Poles<const N: usize> {
    a1: Lanes<N>,
    a2: Lanes<N>,
    na1: Lanes<N>,
    na2: Lanes<N>,
}

impl<const N: usize> Poles<N> {
    fn splat([a1, a2]: [f64; 2]) -> Self {
        Self {
            a1: Lanes::splat(a1),
            a2: Lanes::splat(a2),
            na1: Lanes::splat(-a1),
            na2: Lanes::splat(-a2),
        }
    }
}

/// A second-order section of the bank, run without its gain `g` (which scales the band's power
/// or the stage's output instead), in direct form II: the recursion `w = x − a2·w₂ − a1·w₁`
/// (its critical path a single multiply-add, `a1·w₁`, which lets a block of samples stream
/// through at the arithmetic's rate) and one of two exact numerators: the band pass
/// `g·(1 − z⁻²)` (the bilinear image of a 2nd-order analog band pass) and the low pass
/// `g·(1 + z⁻¹)²` — 2 multiplies where a general biquad needs 5. State of `N` lanes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct GainFree<const N: usize> {
    w1: Lanes<N>,
    w2: Lanes<N>,
}

impl<const N: usize> GainFree<N> {
    /// The recursion: `(w, w₁, w₂)` with the states before the shift (`FUSED`: multiply-adds).
    #[inline(always)]
    fn step<const FUSED: bool>(&mut self, c: &Poles<N>, x: Lanes<N>) -> [Lanes<N>; 3] {
        let (w1, w2) = (self.w1, self.w2);
        let w = if FUSED {
            c.na1.mul_add(w1, c.na2.mul_add(w2, x))
        } else {
            x - c.a2 * w2 - c.a1 * w1
        };
        (self.w1, self.w2) = (w, w1);
        [w, w1, w2]
    }

    /// Band pass: `y = w − w₂`.
    #[inline(always)]
    pub(crate) fn band_pass<const FUSED: bool>(&mut self, c: &Poles<N>, x: Lanes<N>) -> Lanes<N> {
        let [w, _, w2] = self.step::<FUSED>(c, x);
        w - w2
    }

    /// Low pass: `y = (w + 2·w₁) + w₂`; 2·w₁ is exact, so the fused form rounds as the plain.
    #[inline(always)]
    pub(crate) fn low_pass<const FUSED: bool>(&mut self, c: &Poles<N>, x: Lanes<N>) -> Lanes<N> {
        let [w, w1, w2] = self.step::<FUSED>(c, x);
        if FUSED {
            Lanes::splat(2.0).mul_add(w1, w) + w2
        } else {
            w + 2.0 * w1 + w2
        }
    }
}

/// The anti-alias low pass between two stages: two low-pass sections and their joint gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct AntiAlias {
    /// Low-pass section denominators `[a1, a2]`.
    pub(crate) poles: [[f64; 2]; 2],
    pub(crate) gain: f64,
}

/// A 6th-order Butterworth one-third-octave band pass: three band-pass sections.
#[derive(Clone, Debug)]
pub(crate) struct BandFilter {
    pub(crate) band_number: i32,
    pub(crate) weight: f64,
    /// Band-pass section denominators `[a1, a2]`.
    pub(crate) poles: [[f64; 2]; 3],
    /// `(g0·g1·g2)²`: the sections' gains, applied to the sum of squares.
    pub(crate) gain_sq: f64,
}

impl BandFilter {
    fn new(band_number: i32, weight: f64, rate_hz: f64) -> Self {
        let fc = exact_centre_hz(band_number);
        let half = 10f64.powf(1.0 / 20.0);
        let (lo, hi) = (fc / half, fc * half);
        let warp = |f: f64| (std::f64::consts::PI * f / rate_hz).tan();
        let (wlo, whi) = (warp(lo), warp(hi));
        let w0sq = wlo * whi;
        let bw = whi - wlo;
        let proto = [
            Complex::new(-1.0, 0.0),
            Complex::new(-0.5, 3f64.sqrt() / 2.0),
        ];
        let mut poles = Vec::with_capacity(3);
        for (k, p) in proto.iter().enumerate() {
            let pb = p * bw;
            let disc = (pb * pb - 4.0 * w0sq).sqrt();
            poles.push((pb + disc) / 2.0);
            if k == 1 {
                poles.push((pb - disc) / 2.0);
            }
        }
        // Each section normalised to unit gain at the (digital) centre.
        let fd_centre = rate_hz * w0sq.sqrt().atan() / std::f64::consts::PI;
        let mut sections = [[0.0; 2]; 3];
        let mut gain = 1.0;
        for (slot, s) in sections.iter_mut().zip(&poles) {
            let z = (Complex::new(1.0, 0.0) + s) / (Complex::new(1.0, 0.0) - s);
            let a = [-2.0 * z.re, z.norm_sqr()];
            gain /= Biquad::new([1.0, 0.0, -1.0], a)
                .response(fd_centre, rate_hz)
                .norm();
            *slot = a;
        }
        Self {
            band_number,
            weight,
            poles: sections,
            gain_sq: gain * gain,
        }
    }
}

/// One rate of the multirate bank: its bands, and the anti-alias low pass feeding the next stage.
#[derive(Clone, Debug)]
pub(crate) struct Stage {
    rate_hz: f64,
    pub(crate) bands: Vec<BandFilter>,
    pub(crate) anti_alias: Option<AntiAlias>,
}

/// The bank's layout (its [`Stage`]s) and coefficients in `N` lanes.
#[derive(Clone, Debug)]
pub(crate) struct BankCoef<const N: usize> {
    /// Band-pass sections, band by band (three each), stage by stage.
    sections: Vec<Poles<N>>,
    /// Per stage: its bands (count, first band) and anti-alias poles and joint gain.
    stages: Vec<StageCoef<N>>,
}

#[derive(Clone, Debug)]
struct StageCoef<const N: usize> {
    bands: usize,
    band_off: usize,
    anti_alias: Option<([Poles<N>; 2], Lanes<N>)>,
}

impl<const N: usize> BankCoef<N> {
    fn of(stages: &[Stage]) -> Self {
        let mut sections = Vec::new();
        let mut out = Vec::new();
        let mut band_off = 0;
        for st in stages {
            for b in &st.bands {
                sections.extend(b.poles.iter().map(|&p| Poles::splat(p)));
            }
            out.push(StageCoef {
                bands: st.bands.len(),
                band_off,
                anti_alias: st.anti_alias.map(|aa| {
                    let [p, q] = aa.poles;
                    ([Poles::splat(p), Poles::splat(q)], Lanes::splat(aa.gain))
                }),
            });
            band_off += st.bands.len();
        }
        Self {
            sections,
            stages: out,
        }
    }

    /// Number of stages.
    pub(crate) fn stages(&self) -> usize {
        self.stages.len()
    }

    /// Whether stage `k` feeds another.
    pub(crate) fn has_next(&self, k: usize) -> bool {
        self.stages[k].anti_alias.is_some()
    }
}

/// The bank's filter state and band square sums in `N` lanes (one signal per lane): the one
/// implementation behind [`BandEvaluator`] (width 1) and the sweep's band method.
#[derive(Clone, Debug)]
#[cfg_attr(test, derive(PartialEq))]
pub(crate) struct BankState<const N: usize> {
    sections: Vec<GainFree<N>>,
    anti_alias: Vec<[GainFree<N>; 2]>,
    band_sum: Vec<Lanes<N>>,
}

impl<const N: usize> BankState<N> {
    /// Zero state for the bank `coef`.
    pub(crate) fn new(coef: &BankCoef<N>) -> Self {
        let n_bands = coef.stages.iter().map(|s| s.bands).sum();
        Self {
            sections: vec![GainFree::default(); coef.sections.len()],
            anti_alias: vec![Default::default(); coef.stages.len()],
            band_sum: vec![Lanes::default(); n_bands],
        }
    }

    /// Square sum (without the gain) of stage `k`'s band `i`, lane `j`.
    pub(crate) fn band_sum(&self, coef: &BankCoef<N>, k: usize, i: usize, j: usize) -> f64 {
        self.band_sum[coef.stages[k].band_off + i].0[j]
    }

    /// Stage `k` over the `buf.len()` samples in `buf`: each band's three sections and square
    /// sum with the state held in registers across the block, then the anti-alias low pass,
    /// whose every second output (times its gain) is written back to the buffer's front for the
    /// next stage. `odd` is the stage's decimation phase; returns the next stage's sample count
    /// and the new phase. ([`Self::run_stage_multi`] for one signal.)
    #[inline(always)]
    pub(crate) fn run_stage<const FUSED: bool>(
        &mut self,
        coef: &BankCoef<N>,
        k: usize,
        buf: &mut [Lanes<N>],
        odd: bool,
    ) -> (usize, bool) {
        Self::run_stage_multi::<FUSED, 1>(coef, k, [self], [buf], odd)
    }

    /// [`Self::run_stage`] for `M` independent signals at once — `M` banks, each with its own
    /// buffer (all of one length and decimation phase `odd`). The band filters run signal by
    /// signal (three sections and a square sum per band already fill the registers); the
    /// anti-alias low pass runs for all `M` in one loop: its two recursions are chains of
    /// multiply-adds (every sample waits for the previous one), so `M` chains side by side
    /// fill the arithmetic units where one leaves them waiting. Every signal sees exactly the
    /// operations, in the same order, of [`Self::run_stage`] on its own (same results, bit for
    /// bit).
    #[inline(always)]
    pub(crate) fn run_stage_multi<const FUSED: bool, const M: usize>(
        coef: &BankCoef<N>,
        k: usize,
        mut banks: [&mut Self; M],
        bufs: [&mut [Lanes<N>]; M],
        mut odd: bool,
    ) -> (usize, bool) {
        let st = &coef.stages[k];
        let len = bufs.first().map_or(0, |b| b.len());
        assert!(bufs.iter().all(|b| b.len() == len), "equal buffer lengths");
        let bufs = bufs.map(|b| &mut b[..len]);
        for (bank, buf) in banks.iter_mut().zip(bufs.iter()) {
            let range = 3 * st.band_off..3 * (st.band_off + st.bands);
            let sections = bank.sections[range.clone()].chunks_exact_mut(3);
            let sums = &mut bank.band_sum[st.band_off..st.band_off + st.bands];
            for ((sec, c), sum) in sections.zip(coef.sections[range].chunks_exact(3)).zip(sums) {
                let (mut s0, mut s1, mut s2, mut acc) = (sec[0], sec[1], sec[2], *sum);
                for &x in buf.iter() {
                    let y = s0.band_pass::<FUSED>(&c[0], x);
                    let y = s1.band_pass::<FUSED>(&c[1], y);
                    let y = s2.band_pass::<FUSED>(&c[2], y);
                    acc = if FUSED {
                        y.mul_add(y, acc)
                    } else {
                        acc + y * y
                    };
                }
                (sec[0], sec[1], sec[2], *sum) = (s0, s1, s2, acc);
            }
        }
        let Some(([p, q], gain)) = &st.anti_alias else {
            return (0, odd);
        };
        let mut aa: [[GainFree<N>; 2]; M] = std::array::from_fn(|m| banks[m].anti_alias[k]);
        let mut out = 0;
        for i in 0..len {
            odd = !odd;
            for m in 0..M {
                let [a, b] = &mut aa[m];
                let y = b.low_pass::<FUSED>(q, a.low_pass::<FUSED>(p, bufs[m][i]));
                if !odd {
                    bufs[m][out] = *gain * y;
                }
            }
            if !odd {
                out += 1;
            }
        }
        for (bank, aa) in banks.into_iter().zip(aa) {
            bank.anti_alias[k] = aa;
        }
        (out, odd)
    }
}

/// One band of a [`BandSummary`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Band {
    /// Exact centre `10^(n/10)` Hz.
    pub centre_hz: f64,
    /// Nominal centre (0.1, 0.125, 0.16 … 80 Hz).
    pub nominal_centre_hz: f64,
    /// Band number `n`.
    pub band_number: i32,
    /// Band r.m.s. `a_i` of the unweighted acceleration (m/s²).
    pub rms_mps2: f64,
    /// Weighting factor `W_i`.
    pub weight: f64,
}

/// Result of the band method.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BandSummary {
    /// `a_w = √(Σ (W_i·a_i)²)`.
    pub aw_mps2: f64,
    /// Bands from low to high (bands above [`BAND_NYQUIST_FRACTION`]`·fs` omitted).
    pub bands: Vec<Band>,
}

/// Streaming one-third-octave analyser for the band method (multirate, see the module docs);
/// `BankState` at width 1, the portable build (the sweep's lanes compute the same).
#[derive(Clone, Debug)]
pub struct BandEvaluator {
    weighting: Weighting,
    pub(crate) stages: Vec<Stage>,
    coef: BankCoef<1>,
    state: BankState<1>,
    /// Samples seen per stage and each stage's decimation phase.
    count: Vec<u64>,
    odd: Vec<bool>,
    skipped: u64,
}

impl BandEvaluator {
    /// Bank of the bands 0.1–80 Hz for `w` at `sample_rate_hz` (100 Hz – 10 kHz).
    pub fn new(w: Weighting, sample_rate_hz: f64) -> Result<Self, Iso2631Error> {
        if !(MIN_SAMPLE_RATE_HZ..=MAX_SAMPLE_RATE_HZ).contains(&sample_rate_hz) {
            return Err(Iso2631Error::SampleRate { sample_rate_hz });
        }
        let half = 10f64.powf(1.0 / 20.0);
        // Place each band (grouped by octave from the top) at its stage.
        let mut placed: Vec<(usize, i32)> = Vec::new();
        let top = *BAND_NUMBERS.end();
        for n in BAND_NUMBERS.rev() {
            let group_top = top - 3 * ((top - n) / 3);
            let upper_edge = exact_centre_hz(group_top) * half;
            if exact_centre_hz(n) * half >= BAND_NYQUIST_FRACTION * sample_rate_hz {
                continue;
            }
            let mut k = 0usize;
            while sample_rate_hz / 2f64.powi(k as i32 + 1) >= RATE_RATIO * upper_edge {
                k += 1;
            }
            placed.push((k, n));
        }
        let n_stages = placed.iter().map(|p| p.0).max().unwrap_or(0) + 1;
        let mut stages: Vec<Stage> = (0..n_stages)
            .map(|k| {
                let rate_hz = sample_rate_hz / 2f64.powi(k as i32);
                let anti_alias = (k + 1 < n_stages).then(|| anti_alias_filter(rate_hz));
                Stage {
                    rate_hz,
                    bands: Vec::new(),
                    anti_alias,
                }
            })
            .collect();
        for (k, n) in placed.into_iter().rev() {
            let nominal = nominal_centre_hz(n).unwrap_or_else(|| exact_centre_hz(n));
            let weight = band_weight(w, nominal).unwrap_or_else(|| w.analog_magnitude(nominal));
            let rate = stages[k].rate_hz;
            stages[k].bands.push(BandFilter::new(n, weight, rate));
        }
        let coef = BankCoef::of(&stages);
        Ok(Self {
            weighting: w,
            state: BankState::new(&coef),
            coef,
            stages,
            count: vec![0; n_stages],
            odd: vec![false; n_stages],
            skipped: 0,
        })
    }

    /// The bank's coefficients in `N` lanes.
    pub(crate) fn lanes<const N: usize>(&self) -> BankCoef<N> {
        BankCoef::of(&self.stages)
    }

    /// Add one unweighted acceleration sample (m/s²); non-finite samples are counted and skipped.
    #[inline]
    pub fn push(&mut self, accel_mps2: f64) {
        if !accel_mps2.is_finite() {
            self.skipped += 1;
            return;
        }
        let mut buf = [Lanes([accel_mps2])];
        let mut n = 1;
        for k in 0..self.coef.stages() {
            self.count[k] += n as u64;
            (n, self.odd[k]) =
                self.state
                    .run_stage::<false>(&self.coef, k, &mut buf[..n], self.odd[k]);
            if n == 0 {
                break;
            }
        }
    }

    /// Number of non-finite samples skipped.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The weighting whose factors are applied.
    pub fn weighting(&self) -> Weighting {
        self.weighting
    }

    /// Per-input-sample cost in second-order sections (bands plus anti-alias filters; each
    /// costs 2 multiplies and 3–4 adds).
    pub fn biquads_per_sample(&self) -> f64 {
        self.stages
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let n = 3 * s.bands.len() + if s.anti_alias.is_some() { 2 } else { 0 };
                n as f64 / 2f64.powi(k as i32)
            })
            .sum()
    }

    /// Band r.m.s. values and `a_w` so far (readable at any time).
    pub fn summary(&self) -> BandSummary {
        self.summary_from(
            |k, i| self.state.band_sum(&self.coef, k, i, 0),
            |k| self.count[k],
        )
    }

    /// The summary of this bank's layout from externally kept accumulators: `sum_sq(stage,
    /// band)` of the band outputs and `count(stage)` samples per stage (vectorised sweeps).
    pub(crate) fn summary_from(
        &self,
        sum_sq: impl Fn(usize, usize) -> f64,
        count: impl Fn(usize) -> u64,
    ) -> BandSummary {
        let mut bands: Vec<Band> = Vec::new();
        for (k, s) in self.stages.iter().enumerate() {
            for (i, b) in s.bands.iter().enumerate() {
                let n = count(k);
                bands.push(Band {
                    centre_hz: exact_centre_hz(b.band_number),
                    nominal_centre_hz: nominal_centre_hz(b.band_number)
                        .unwrap_or_else(|| exact_centre_hz(b.band_number)),
                    band_number: b.band_number,
                    rms_mps2: if n == 0 {
                        0.0
                    } else {
                        (sum_sq(k, i) * b.gain_sq / n as f64).sqrt()
                    },
                    weight: b.weight,
                });
            }
        }
        bands.sort_by_key(|b| b.band_number);
        let aw_mps2 = bands
            .iter()
            .map(|b| (b.weight * b.rms_mps2).powi(2))
            .sum::<f64>()
            .sqrt();
        BandSummary { aw_mps2, bands }
    }

    /// Final band summary.
    pub fn finish(self) -> BandSummary {
        self.summary()
    }
}

/// 4th-order Butterworth low pass at `AA_CUTOFF_FRACTION·rate` (pole-pair Q = 0.5412, 1.3066).
/// Each bilinear section is `(1 + z⁻¹)²/d0` over its denominator, so its gain is `b0 = 1/d0`.
fn anti_alias_filter(rate_hz: f64) -> AntiAlias {
    let fc = AA_CUTOFF_FRACTION * rate_hz;
    let iw = 1.0 / (2.0 * std::f64::consts::PI * fc);
    let q = |k: f64| 1.0 / (2.0 * (std::f64::consts::PI * (2.0 * k - 1.0) / 8.0).cos());
    let section = |qk: f64| {
        let ([b0, b1, b2], [a1, a2]) = AnalogSection {
            num: [1.0, 0.0, 0.0],
            num_prewarp_hz: fc,
            den: [1.0, iw / qk, iw * iw],
            den_prewarp_hz: fc,
        }
        .to_biquad(rate_hz)
        .coefficients();
        debug_assert!(b1 == 2.0 * b0 && b2 == b0, "numerator b0·(1 + z⁻¹)²");
        ([a1, a2], b0)
    };
    let ((s0, g0), (s1, g1)) = (section(q(1.0)), section(q(2.0)));
    AntiAlias {
        poles: [s0, s1],
        gain: g0 * g1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two banks run side by side (`run_stage_multi`, M = 2) leave the same state, band sums
    /// and decimated outputs as each run alone, stage by stage, over blocks of odd and
    /// even lengths.
    #[test]
    fn two_banks_side_by_side_equal_each_alone() {
        let coef = BandEvaluator::new(Weighting::Wk, 1000.0)
            .unwrap()
            .lanes::<2>();
        let signal = |i: usize, f: f64| {
            let t = i as f64;
            Lanes([(t * f).sin() + (t * 0.013).cos(), (t * 0.29 * f).sin()])
        };
        let (mut a, mut b) = (BankState::new(&coef), BankState::new(&coef));
        let (mut a1, mut b1) = (a.clone(), b.clone());
        let (mut odd, mut odd1) = (vec![false; coef.stages()], vec![false; coef.stages()]);
        let mut start = 0;
        for len in [256usize, 255, 1, 77, 256, 256, 3, 256] {
            let mut bufs = [0.31, 0.57].map(|f| {
                (start..start + len)
                    .map(|i| signal(i, f))
                    .collect::<Vec<_>>()
            });
            let mut alone = bufs.clone();
            start += len;
            let (mut n, mut n1) = (len, len);
            for k in 0..coef.stages() {
                let [x, y] = &mut bufs;
                let next = BankState::run_stage_multi::<false, 2>(
                    &coef,
                    k,
                    [&mut a, &mut b],
                    [&mut x[..n], &mut y[..n]],
                    odd[k],
                );
                let na = a1.run_stage::<false>(&coef, k, &mut alone[0][..n1], odd1[k]);
                let nb = b1.run_stage::<false>(&coef, k, &mut alone[1][..n1], odd1[k]);
                assert_eq!(na, nb);
                assert_eq!(next, na);
                assert_eq!(bufs, alone, "stage {k}");
                if !coef.has_next(k) {
                    break;
                }
                ((n, odd[k]), (n1, odd1[k])) = (next, na);
            }
        }
        assert_eq!(a, a1);
        assert_eq!(b, b1);
        assert!(a.band_sum.iter().all(|s| s.0[0] > 0.0));
    }

    /// The gain-free sections times their gains are the general biquads they replace.
    #[test]
    fn sections_equal_the_general_biquads() {
        let bank = BandEvaluator::new(Weighting::Wk, 1000.0).unwrap();
        let x: Vec<f64> = (0..4000)
            .map(|i| ((i as f64) * 0.37).sin() + ((i as f64) * 0.011).cos())
            .collect();
        for st in &bank.stages {
            for b in &st.bands {
                let g = b.gain_sq.sqrt();
                let c = b.poles.map(Poles::<1>::splat);
                let mut fast = [GainFree::<1>::default(); 3];
                let mut slow = b.poles.map(|a| Biquad::new([1.0, 0.0, -1.0], a));
                for &xi in &x {
                    let mut y = Lanes([xi]);
                    for (s, c) in fast.iter_mut().zip(&c) {
                        y = s.band_pass::<false>(c, y);
                    }
                    let y_fast = y.0[0] * g;
                    let y_slow = slow.iter_mut().fold(xi, |v, s| s.push(v)) * g;
                    assert!((y_fast - y_slow).abs() <= 1e-9 * (1.0 + y_slow.abs()));
                }
            }
            if let Some(aa) = st.anti_alias {
                let c = aa.poles.map(Poles::<1>::splat);
                let mut fast = [GainFree::<1>::default(); 2];
                let mut slow = aa.poles.map(|a| Biquad::new([1.0, 2.0, 1.0], a));
                for &xi in &x {
                    let y = fast[0].low_pass::<false>(&c[0], Lanes([xi]));
                    let y_fast = fast[1].low_pass::<false>(&c[1], y).0[0] * aa.gain;
                    let y_slow = slow.iter_mut().fold(xi, |v, s| s.push(v)) * aa.gain;
                    assert!((y_fast - y_slow).abs() <= 1e-9 * (1.0 + y_slow.abs()));
                }
                // Unit gain at DC.
                let dc = aa
                    .poles
                    .iter()
                    .fold(aa.gain, |g, [a1, a2]| g * 4.0 / (1.0 + a1 + a2));
                assert!((dc - 1.0).abs() < 1e-12, "AA DC gain {dc}");
            }
        }
    }
}
