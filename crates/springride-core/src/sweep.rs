//! The per-sample evaluation chain for a sweep of spring stiffnesses, run for [`LANES`]
//! variants at a time in SIMD lanes.
//!
//! Every variant sees the same input sample, so the chain of each variant — [`QuarterCar`] →
//! (ISO 2631-1 weighting + [`crate::iso2631::RideEvaluator`] measures, one-third-octave
//! [`BandEvaluator`], rainflow turning points of the spring force, force min/max) — runs lane
//! by lane with the
//! same operations as the scalar models, and gives **bit for bit** their results (the tests
//! compare against the scalar types). The filters' coefficients are shared by all lanes (they do
//! not depend on the stiffness); only the quarter-car coefficients differ per lane.
//!
//! Rainflow counting and the strain-life damage stay scalar ([`SpringFatigue`]): the lanes only
//! track each spring force's pending excursion ([`crate::rainflow::Rainflow::pending`]) and
//! hand a sample to the variant's counter when it may confirm a reversal — a few percent of the
//! samples.
//!
//! Per sample, the lanes run the quarter cars, force extremes and rainflow turning points and
//! buffer the sprung-mass acceleration; every `BLOCK` (256) samples, and before results are
//! read, the weighting cascade with the ride accumulators and then the band bank, stage by
//! stage, run over the buffer with each filter's state in registers (the scalar models run
//! sample by sample; each filter sees the same input sequence either way, so the results are
//! the same).
//!
//! Two chains run side by side: the **segment** chain (reset by [`Sweep::start_segment`], all
//! measures) and the continuous **drive** chain (quarter car + fatigue, never reset) for the
//! whole-drive damage with the residue carried across segments.
//!
//! On x86-64 both loops are compiled a second time, with AVX2 (the block loop also with FMA),
//! and chosen at run time when the CPU has both. That build fuses the multiply-adds of the
//! **weighting and band filters and their square sums** (one rounding instead of two: 5 operations per Wk biquad instead of 9, 3 per
//! band-pass section instead of 5), which is where most of the arithmetic is. Their outputs —
//! a_w, VDV, MTVV, crest factor, band a_w — then differ from the scalar models by rounding
//! (≤ 1e-10 relative, tested); the quarter car, the spring force and everything that counts
//! (rainflow, damage, force extremes) stay bit for bit the scalar models' on every build. The
//! portable build (any CPU) is bit for bit the scalar models throughout.

use crate::fatigue::{FatigueError, FatigueParams, FatigueSummary, SpringFatigue};
use crate::iso2631::{
    ride_summary, BandEvaluator, Biquad, Iso2631Error, RideSummary, Weighting, WeightingFilter,
    RUNNING_RMS_INTEGRATION_S, SUM_BLOCK,
};
use crate::lanes::{and, any, lane, or, Lanes, Mask};
use crate::quarter_car::{QuarterCar, QuarterCarError, QuarterCarParams};
use crate::rainflow::ResidueMode;

/// Variants per SIMD group.
pub const LANES: usize = 4;
/// Samples buffered before the weighting filter, ride accumulators and band bank run over them
/// (their filters' state then stays in registers across the block instead of a load and store
/// per section and sample).
const BLOCK: usize = 256;
/// Sections of the weighting cascade in the sweep: the longest cascade a [`WeightingFilter`]
/// has (shorter ones are padded with identity sections, `y = 1·x + 0`, which leave the outputs'
/// magnitudes unchanged).
const WEIGHTING_SECTIONS: usize = crate::iso2631::filters::MAX_SECTIONS;
type V = Lanes<LANES>;

/// Errors building a [`Sweep`] (they name the stiffness variant where there is one).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("stiffness variant {stiffness_n_per_mm} N/mm: {source}")]
    QuarterCar {
        stiffness_n_per_mm: f64,
        source: QuarterCarError,
    },
    #[error(transparent)]
    Fatigue(#[from] FatigueError),
    #[error(transparent)]
    Iso2631(#[from] Iso2631Error),
    #[error("a sweep needs at least one stiffness variant")]
    Empty,
}

/// One variant's results over a segment.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentVariant {
    pub ride: RideSummary,
    /// a_w by the band method (paper Eq. 1).
    pub aw_band_mps2: f64,
    pub fatigue: FatigueSummary,
    pub spring_force_min_n: f64,
    pub spring_force_max_n: f64,
}

/// A biquad's coefficients, splatted to all lanes (`na1 = −a1`, `na2 = −a2` for the fused form).
#[derive(Clone, Copy, Debug)]
struct Coef {
    b0: V,
    b1: V,
    b2: V,
    a1: V,
    a2: V,
    na1: V,
    na2: V,
}

impl Coef {
    fn of(b: &Biquad) -> Self {
        let ([b0, b1, b2], [a1, a2]) = b.coefficients();
        Self {
            b0: V::splat(b0),
            b1: V::splat(b1),
            b2: V::splat(b2),
            a1: V::splat(a1),
            a2: V::splat(a2),
            na1: V::splat(-a1),
            na2: V::splat(-a2),
        }
    }
}

/// Transposed direct form II state, as [`Biquad::push`] (`FUSED`: with multiply-adds).
#[derive(Clone, Copy, Debug, Default)]
struct Section {
    s1: V,
    s2: V,
}

impl Section {
    #[inline(always)]
    fn push<const FUSED: bool>(&mut self, c: &Coef, x: V) -> V {
        if FUSED {
            let y = c.b0.mul_add(x, self.s1);
            self.s1 = c.na1.mul_add(y, c.b1.mul_add(x, self.s2));
            self.s2 = c.na2.mul_add(y, c.b2 * x);
            return y;
        }
        let y = c.b0 * x + self.s1;
        self.s1 = c.b1 * x - c.a1 * y + self.s2;
        self.s2 = c.b2 * x - c.a2 * y;
        y
    }
}

/// Denominator `[a1, a2]` of a gain-free band-pass or low-pass section, splatted
/// (`na1 = −a1`, `na2 = −a2`).
#[derive(Clone, Copy, Debug)]
struct Poles {
    a1: V,
    a2: V,
    na1: V,
    na2: V,
}

/// State of a gain-free band-bank section, as `bands::GainFreeSection` (direct form II).
#[derive(Clone, Copy, Debug, Default)]
struct GainFree {
    w1: V,
    w2: V,
}

impl GainFree {
    /// The recursion `w = x − a2·w₂ − a1·w₁`: `(w, w₁, w₂)` with the states before the shift.
    #[inline(always)]
    fn step<const FUSED: bool>(&mut self, c: &Poles, x: V) -> (V, V, V) {
        let (w1, w2) = (self.w1, self.w2);
        let w = if FUSED {
            c.na1.mul_add(w1, c.na2.mul_add(w2, x))
        } else {
            x - c.a2 * w2 - c.a1 * w1
        };
        (self.w1, self.w2) = (w, w1);
        (w, w1, w2)
    }

    /// Band pass (numerator `1 − z⁻²`).
    #[inline(always)]
    fn band_pass<const FUSED: bool>(&mut self, c: &Poles, x: V) -> V {
        let (w, _, w2) = self.step::<FUSED>(c, x);
        w - w2
    }

    /// Low pass (numerator `(1 + z⁻¹)²`); 2·w₁ is exact, so the fused form rounds as the plain.
    #[inline(always)]
    fn low_pass<const FUSED: bool>(&mut self, c: &Poles, x: V) -> V {
        let (w, w1, w2) = self.step::<FUSED>(c, x);
        if FUSED {
            V::splat(2.0).mul_add(w1, w) + w2
        } else {
            w + 2.0 * w1 + w2
        }
    }
}

/// Quarter-car coefficients of one lane group (padding lanes are all zero: output 0).
#[derive(Clone, Copy, Debug, Default)]
struct CarCoef {
    p00: V,
    p01: V,
    p10: V,
    p11: V,
    gp0: V,
    gp1: V,
    gc0: V,
    gc1: V,
    neg_k_over_m: V,
    c_over_m: V,
    k: V,
    preload: V,
    inv_mr: V,
}

/// Quarter-car state, as [`QuarterCar::push`].
#[derive(Clone, Copy, Debug, Default)]
struct Car {
    z: V,
    v: V,
    u_prev: V,
}

impl Car {
    /// One sample: returns `(spring force, sprung-mass acceleration)`.
    #[inline(always)]
    fn push(&mut self, c: &CarCoef, a: f64, started: bool) -> (V, V) {
        let u = V::splat(a) * c.inv_mr;
        if started {
            let (z, v, up) = (self.z, self.v, self.u_prev);
            self.z = c.p00 * z + c.p01 * v + c.gp0 * up + c.gc0 * u;
            self.v = c.p10 * z + c.p11 * v + c.gp1 * up + c.gc1 * u;
        }
        self.u_prev = u;
        let force = c.k * -self.z + c.preload;
        let accel = c.neg_k_over_m * self.z - c.c_over_m * self.v;
        (force, accel)
    }
}

/// Pending rainflow excursion per lane: direction (+1, −1, 0 = not yet established) and extreme.
#[derive(Clone, Copy, Debug)]
struct Turns {
    dir: V,
    ext: V,
}

impl Turns {
    /// Padding lanes look like a rising excursion that never reverses.
    fn new(n_real: usize) -> Self {
        let mut t = Turns {
            dir: V::default(),
            ext: V::default(),
        };
        for j in n_real..LANES {
            t.dir.0[j] = 1.0;
            t.ext.0[j] = f64::NEG_INFINITY;
        }
        t
    }

    /// Moves the extremes; returns the lanes that need the scalar counter.
    #[inline(always)]
    fn push(&mut self, f: V, hysteresis: V) -> Mask<LANES> {
        let y = self.dir * f;
        let e = self.dir * self.ext;
        self.ext = V::select(and(y.gt(e), f.finite()), f, self.ext);
        let unknown = self.dir.eq(V::default());
        let back = (e - y).gt(hysteresis);
        or(or(unknown, back), f.not_finite())
    }
}

/// Running r.m.s. (linear 1 s window) and the 6.1–6.3 accumulators, as [`RideEvaluator`].
#[derive(Clone, Debug)]
struct Ride {
    filter: [Section; WEIGHTING_SECTIONS],
    /// Block sums as `iso2631::BlockSum`: total, compensation, block partial.
    sum_sq: V,
    sum_sq_c: V,
    sum_sq_b: V,
    sum_4: V,
    sum_4_c: V,
    sum_4_b: V,
    peak: V,
    ring: Vec<V>,
    run_sum: V,
    max_ms: V,
}

/// Segment chain of one lane group.
#[derive(Clone, Debug)]
struct SegmentGroup {
    car: Car,
    ride: Ride,
    /// Band-pass sections, band by band (three each), stage by stage.
    band: Vec<GainFree>,
    /// Each stage's anti-alias pair (the last stage's unused).
    anti_alias: Vec<[GainFree; 2]>,
    band_sum: Vec<V>,
    /// Sprung-mass accelerations not yet run through the weighting filter and the band bank:
    /// [`BLOCK`] at most; reused in place for each band stage's decimated input.
    block: Vec<V>,
    turns: Turns,
    force_min: V,
    force_max: V,
}

/// Drive chain of one lane group.
#[derive(Clone, Copy, Debug)]
struct DriveGroup {
    car: Car,
    turns: Turns,
}

/// Band bank layout and coefficients of one stage (shared by all lanes).
#[derive(Clone, Debug)]
struct BandStage {
    bands: usize,
    /// First band of the stage.
    band_off: usize,
    /// The anti-alias pair's poles and joint gain, if a stage follows.
    anti_alias: Option<([Poles; 2], V)>,
}

/// The sweep: `n` stiffness variants, each with a segment chain and a drive chain.
#[derive(Clone, Debug)]
pub struct Sweep {
    params: Vec<QuarterCarParams>,
    sample_rate_hz: f64,
    cars: Vec<CarCoef>,
    hysteresis: V,
    wk: [Coef; WEIGHTING_SECTIONS],
    band_coef: Vec<Poles>,
    band_stages: Vec<BandStage>,
    band_template: BandEvaluator,
    fatigue_template: SpringFatigue,
    // segment chain
    seg: Vec<SegmentGroup>,
    seg_fresh: Vec<SegmentGroup>,
    seg_fatigue: Vec<SpringFatigue>,
    seg_started: bool,
    seg_count: u64,
    ring_pos: usize,
    band_count: Vec<u64>,
    band_odd: Vec<bool>,
    /// Samples waiting in every group's `block`.
    pending: usize,
    // drive chain
    drive: Vec<DriveGroup>,
    drive_fatigue: Vec<SpringFatigue>,
    drive_started: bool,
    band_on: bool,
    drive_on: bool,
    /// Run the AVX2 + FMA build.
    fused: bool,
}

impl Sweep {
    /// One variant per quarter-car parameter set, all with the same fatigue chain and ride
    /// weighting, at `sample_rate_hz`.
    pub fn new(
        cars: &[QuarterCarParams],
        fatigue: &FatigueParams,
        weighting: Weighting,
        sample_rate_hz: f64,
    ) -> Result<Self, SweepError> {
        if cars.is_empty() {
            return Err(SweepError::Empty);
        }
        let models = cars
            .iter()
            .map(|p| {
                QuarterCar::new(p, sample_rate_hz).map_err(|source| SweepError::QuarterCar {
                    stiffness_n_per_mm: p.stiffness_n_per_mm,
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let groups = cars.len().div_ceil(LANES);
        let mut coefs = vec![CarCoef::default(); groups];
        for (i, m) in models.iter().enumerate() {
            let (g, j) = (&mut coefs[i / LANES], i % LANES);
            let c = m.coefficients();
            g.p00.0[j] = c.phi[0][0];
            g.p01.0[j] = c.phi[0][1];
            g.p10.0[j] = c.phi[1][0];
            g.p11.0[j] = c.phi[1][1];
            g.gp0.0[j] = c.g_prev[0];
            g.gp1.0[j] = c.g_prev[1];
            g.gc0.0[j] = c.g_cur[0];
            g.gc1.0[j] = c.g_cur[1];
            g.neg_k_over_m.0[j] = -c.k_over_m;
            g.c_over_m.0[j] = c.c_over_m;
            g.k.0[j] = c.k_n_per_m;
            g.preload.0[j] = c.preload_n;
            g.inv_mr.0[j] = c.inv_motion_ratio;
        }
        let fatigue_template = SpringFatigue::new(fatigue)?;
        let mut wk = [Coef::of(&Biquad::new([1.0, 0.0, 0.0], [0.0, 0.0])); WEIGHTING_SECTIONS];
        let weighting_filter = WeightingFilter::new(weighting, sample_rate_hz)?;
        for (c, b) in wk.iter_mut().zip(weighting_filter.sections()) {
            *c = Coef::of(b);
        }
        let band_template = BandEvaluator::new(weighting, sample_rate_hz)?;
        let mut band_coef = Vec::new();
        let mut band_stages = Vec::new();
        let mut band_off = 0;
        let poles = |a1: f64, a2: f64| Poles {
            a1: V::splat(a1),
            a2: V::splat(a2),
            na1: V::splat(-a1),
            na2: V::splat(-a2),
        };
        for st in &band_template.stages {
            for b in &st.bands {
                band_coef.extend(b.sections.iter().map(|s| poles(s.a1, s.a2)));
            }
            band_stages.push(BandStage {
                bands: st.bands.len(),
                band_off,
                anti_alias: st.anti_alias.map(|aa| {
                    let [p, q] = aa.sections;
                    ([poles(p.a1, p.a2), poles(q.a1, q.a2)], V::splat(aa.gain))
                }),
            });
            band_off += st.bands.len();
        }
        let n_bands: usize = band_stages.iter().map(|s| s.bands).sum();
        let ring_len = (RUNNING_RMS_INTEGRATION_S * sample_rate_hz).round() as usize;
        let fresh: Vec<SegmentGroup> = (0..groups)
            .map(|g| SegmentGroup {
                car: Car::default(),
                ride: Ride {
                    filter: [Section::default(); WEIGHTING_SECTIONS],
                    sum_sq: V::default(),
                    sum_sq_c: V::default(),
                    sum_sq_b: V::default(),
                    sum_4: V::default(),
                    sum_4_c: V::default(),
                    sum_4_b: V::default(),
                    peak: V::default(),
                    ring: vec![V::default(); ring_len],
                    run_sum: V::default(),
                    max_ms: V::default(),
                },
                band: vec![GainFree::default(); band_coef.len()],
                anti_alias: vec![Default::default(); band_stages.len()],
                band_sum: vec![V::default(); n_bands],
                turns: Turns::new(real_lanes(cars.len(), g)),
                force_min: V::splat(f64::INFINITY),
                force_max: V::splat(f64::NEG_INFINITY),
                block: vec![V::default(); BLOCK],
            })
            .collect();
        let drive = (0..groups)
            .map(|g| DriveGroup {
                car: Car::default(),
                turns: Turns::new(real_lanes(cars.len(), g)),
            })
            .collect();
        let n_stages = band_stages.len();
        Ok(Self {
            params: cars.to_vec(),
            sample_rate_hz,
            cars: coefs,
            hysteresis: V::splat(fatigue.hysteresis_n),
            wk,
            band_coef,
            band_stages,
            band_template,
            seg: fresh.clone(),
            seg_fresh: fresh,
            seg_fatigue: vec![fatigue_template.clone(); cars.len()],
            drive_fatigue: vec![fatigue_template.clone(); cars.len()],
            fatigue_template,
            seg_started: false,
            seg_count: 0,
            ring_pos: 0,
            band_count: vec![0; n_stages],
            band_odd: vec![false; n_stages],
            pending: 0,
            drive,
            drive_started: false,
            band_on: true,
            drive_on: true,
            fused: avx2_fma_available(),
        })
    }

    /// Leaves out the band method (its `aw_band_mps2` stays 0) and/or the drive chain (its
    /// fatigue stays empty), e.g. to benchmark the bare chain.
    pub fn with_parts(mut self, band: bool, drive: bool) -> Self {
        self.band_on = band;
        self.drive_on = drive;
        self
    }

    /// Runs the portable build of the hot loop even where AVX2 and FMA are available (bit for
    /// bit the scalar models; see the module docs).
    pub fn portable(mut self) -> Self {
        self.fused = false;
        self
    }

    /// Whether the AVX2 + FMA build runs (fused filter arithmetic, see the module docs).
    pub fn fused(&self) -> bool {
        self.fused
    }

    /// Number of variants.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Always false (a sweep has at least one variant).
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// The variants' quarter-car parameters.
    pub fn params(&self) -> &[QuarterCarParams] {
        &self.params
    }

    /// Sample rate, Hz.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Starts a new segment: the segment chain back to rest (quarter cars at static
    /// equilibrium, filters and accumulators zero, empty rainflow residue), as a fresh model.
    pub fn start_segment(&mut self) {
        self.seg.clone_from(&self.seg_fresh);
        for f in &mut self.seg_fatigue {
            f.clone_from(&self.fatigue_template);
        }
        self.seg_started = false;
        self.seg_count = 0;
        self.ring_pos = 0;
        self.band_count.iter_mut().for_each(|c| *c = 0);
        self.band_odd.iter_mut().for_each(|o| *o = false);
        self.pending = 0;
    }

    /// Feeds one finite lower-arm acceleration sample (m/s²) to the drive chain and, when
    /// `in_segment`, to the segment chain. Non-finite samples must be filtered by the caller.
    #[inline]
    pub fn push(&mut self, accel_mps2: f64, in_segment: bool) {
        #[cfg(target_arch = "x86_64")]
        if self.fused {
            // SAFETY: AVX2 and FMA support were detected at run time in `Sweep::new`.
            unsafe { self.push_avx2(accel_mps2, in_segment) };
            return;
        }
        self.push_lanes(accel_mps2, in_segment);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn push_avx2(&mut self, a: f64, in_segment: bool) {
        self.push_lanes(a, in_segment);
    }

    #[inline(always)]
    fn push_lanes(&mut self, a: f64, in_segment: bool) {
        let started = self.drive_started;
        self.drive_started = true;
        let drive = if self.drive_on {
            &mut self.drive[..]
        } else {
            &mut []
        };
        for (g, (d, c)) in drive.iter_mut().zip(&self.cars).enumerate() {
            let (force, _) = d.car.push(c, a, started);
            let slow = d.turns.push(force, self.hysteresis);
            if any(slow) {
                feed_counters(&mut d.turns, slow, force, &mut self.drive_fatigue, g);
            }
        }
        if in_segment {
            self.push_segment(a);
        }
    }

    #[inline(always)]
    fn push_segment(&mut self, a: f64) {
        let started = self.seg_started;
        self.seg_started = true;
        self.seg_count += 1;
        for (g, (s, c)) in self.seg.iter_mut().zip(&self.cars).enumerate() {
            let (force, accel) = s.car.push(c, a, started);
            s.force_min = s.force_min.min(force);
            s.force_max = s.force_max.max(force);
            s.block[self.pending] = accel;
            // Rainflow turning points.
            let slow = s.turns.push(force, self.hysteresis);
            if any(slow) {
                feed_counters(&mut s.turns, slow, force, &mut self.seg_fatigue, g);
            }
        }
        self.pending += 1;
        if self.pending == BLOCK {
            self.flush_block();
        }
    }

    /// Runs the buffered samples through the weighting filter, ride accumulators and band bank.
    fn flush_block(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.fused {
            // SAFETY: AVX2 and FMA support were detected at run time in `Sweep::new`.
            unsafe { self.block_avx2_fma() };
            return;
        }
        self.run_block::<false>();
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn block_avx2_fma(&mut self) {
        self.run_block::<true>();
    }

    /// The buffered block through the ride chain of every group, then through the band bank,
    /// stage by stage (as `BandEvaluator::push`, whose stages each see the same input
    /// sequence): each stage over every group, its decimated output left in the buffer as the
    /// next stage's input.
    #[inline(always)]
    fn run_block<const FUSED: bool>(&mut self) {
        let mut n = std::mem::take(&mut self.pending);
        if n == 0 {
            return;
        }
        // The segment samples before this block (`seg_count` already counts the block).
        let (count, pos) = (self.seg_count - n as u64, self.ring_pos);
        for s in &mut self.seg {
            self.ring_pos = ride_block::<FUSED>(&mut s.ride, &self.wk, &s.block[..n], count, pos);
        }
        if !self.band_on {
            return;
        }
        for (k, st) in self.band_stages.iter().enumerate() {
            if n == 0 {
                break;
            }
            self.band_count[k] += n as u64;
            let odd = self.band_odd[k];
            let mut next = (0, odd);
            for s in &mut self.seg {
                next = band_stage::<FUSED>(s, k, st, &self.band_coef, n, odd);
            }
            if st.anti_alias.is_none() {
                break;
            }
            (n, self.band_odd[k]) = next;
        }
    }

    /// Results of every variant for the segment so far (residue closed by `residue`).
    pub fn segment(&mut self, residue: ResidueMode) -> Vec<SegmentVariant> {
        self.flush_block();
        (0..self.len())
            .map(|i| {
                let (g, j) = (&self.seg[i / LANES], i % LANES);
                let r = &g.ride;
                let ride = ride_summary(
                    self.sample_rate_hz,
                    self.seg_count,
                    r.sum_sq.0[j] + r.sum_sq_c.0[j] + r.sum_sq_b.0[j],
                    r.sum_4.0[j] + r.sum_4_c.0[j] + r.sum_4_b.0[j],
                    r.peak.0[j],
                    r.max_ms.0[j],
                );
                let band = self.band_template.summary_from(
                    |k, b| g.band_sum[self.band_stages[k].band_off + b].0[j],
                    |k| self.band_count[k],
                );
                SegmentVariant {
                    ride,
                    aw_band_mps2: band.aw_mps2,
                    fatigue: summary_of(&self.seg_fatigue[i], &g.turns, j, residue),
                    spring_force_min_n: g.force_min.0[j],
                    spring_force_max_n: g.force_max.0[j],
                }
            })
            .collect()
    }

    /// Running a_w (ISO 2631-1 6.1, `sqrt(Σa_w² / n)`, m/s²) of every variant over the current
    /// segment's samples already run through the weighting filter — all but the last
    /// (< 256) buffered ones. A read-only snapshot for a live view: nothing is flushed, so the
    /// segment's results stay exactly those of an undisturbed run. 0 before any sample.
    pub fn running_aw_mps2(&self) -> Vec<f64> {
        let count = self.seg_count - self.pending as u64;
        (0..self.len())
            .map(|i| {
                let (r, j) = (&self.seg[i / LANES].ride, i % LANES);
                let sum_sq = r.sum_sq.0[j] + r.sum_sq_c.0[j] + r.sum_sq_b.0[j];
                if count == 0 {
                    0.0
                } else {
                    (sum_sq / count as f64).max(0.0).sqrt()
                }
            })
            .collect()
    }

    /// Whole-drive fatigue of every variant so far (residue closed by `residue`).
    pub fn drive(&self, residue: ResidueMode) -> Vec<FatigueSummary> {
        (0..self.len())
            .map(|i| {
                let g = &self.drive[i / LANES];
                summary_of(&self.drive_fatigue[i], &g.turns, i % LANES, residue)
            })
            .collect()
    }
}

/// Lanes of group `g` that hold a variant.
fn real_lanes(n: usize, g: usize) -> usize {
    (n - g * LANES).min(LANES)
}

/// The counter's summary with the lane's pending extreme written back.
fn summary_of(f: &SpringFatigue, t: &Turns, j: usize, residue: ResidueMode) -> FatigueSummary {
    let mut f = f.clone();
    if t.dir.0[j] != 0.0 {
        f.extend_pending(t.ext.0[j]);
    }
    f.finish(residue)
}

/// Hands the flagged lanes' samples to their scalar rainflow counters and reloads their
/// pending excursions.
#[cold]
#[inline(never)]
fn feed_counters(
    t: &mut Turns,
    slow: Mask<LANES>,
    force: V,
    counters: &mut [SpringFatigue],
    group: usize,
) {
    for j in 0..LANES {
        let Some(f) = counters.get_mut(group * LANES + j) else {
            break;
        };
        if !lane(&slow, j) {
            continue;
        }
        if t.dir.0[j] != 0.0 {
            f.extend_pending(t.ext.0[j]);
        }
        f.push(force.0[j]);
        let (dir, ext) = f.pending().unwrap_or((0.0, 0.0));
        t.dir.0[j] = dir;
        t.ext.0[j] = ext;
    }
}

/// The weighting cascade and the ride accumulators of one group over a block of its sprung-mass
/// accelerations (as `RideEvaluator::push` sample by sample), `count` samples and ring position
/// `pos` before it; returns the ring position after it.
#[inline(always)]
fn ride_block<const FUSED: bool>(
    r: &mut Ride,
    wk: &[Coef; WEIGHTING_SECTIONS],
    block: &[V],
    mut count: u64,
    mut pos: usize,
) -> usize {
    let mut f = r.filter;
    let (mut sum_sq_b, mut sum_4_b, mut peak) = (r.sum_sq_b, r.sum_4_b, r.peak);
    let (mut run_sum, mut max_ms) = (r.run_sum, r.max_ms);
    let inv_len = 1.0 / r.ring.len() as f64;
    for &x in block {
        count += 1;
        let mut y = x;
        for (sec, c) in f.iter_mut().zip(wk) {
            y = sec.push::<FUSED>(c, y);
        }
        let y2 = y * y;
        sum_sq_b += y2;
        sum_4_b = if FUSED {
            y2.mul_add(y2, sum_4_b)
        } else {
            sum_4_b + y2 * y2
        };
        if count % SUM_BLOCK == 0 {
            V::add_compensated(&mut r.sum_sq, &mut r.sum_sq_c, sum_sq_b);
            V::add_compensated(&mut r.sum_4, &mut r.sum_4_c, sum_4_b);
            sum_sq_b = V::default();
            sum_4_b = V::default();
        }
        peak = peak.max(y.abs());
        let old = std::mem::replace(&mut r.ring[pos], y2);
        run_sum += y2 - old;
        pos += 1;
        if pos == r.ring.len() {
            pos = 0;
            let mut sum = V::default();
            for &v in &r.ring {
                sum += v;
            }
            run_sum = sum;
        }
        let ms = (run_sum * inv_len).max(V::default());
        max_ms = max_ms.max(ms);
    }
    r.filter = f;
    (r.sum_sq_b, r.sum_4_b, r.peak) = (sum_sq_b, sum_4_b, peak);
    (r.run_sum, r.max_ms) = (run_sum, max_ms);
    pos
}

/// Band stage `k` over the `n` samples in one group's buffer (as a stage of
/// `BandEvaluator::push`): each band's three sections and square sum with the state held in
/// registers across the block, then the anti-alias low pass, whose every second output (times
/// its gain) is written back to the buffer's front for the next stage. `odd` is the stage's
/// decimation phase; returns the next stage's sample count and the new phase.
#[inline(always)]
fn band_stage<const FUSED: bool>(
    s: &mut SegmentGroup,
    k: usize,
    st: &BandStage,
    coef: &[Poles],
    n: usize,
    mut odd: bool,
) -> (usize, bool) {
    let buf = &mut s.block[..n];
    let range = 3 * st.band_off..3 * (st.band_off + st.bands);
    let sections = s.band[range.clone()].chunks_exact_mut(3);
    let sums = &mut s.band_sum[st.band_off..st.band_off + st.bands];
    for ((sec, c), sum) in sections.zip(coef[range].chunks_exact(3)).zip(sums) {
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
    let Some(([p, q], gain)) = &st.anti_alias else {
        return (0, odd);
    };
    let [mut a, mut b] = s.anti_alias[k];
    let mut m = 0;
    for i in 0..n {
        let y = b.low_pass::<FUSED>(q, a.low_pass::<FUSED>(p, buf[i]));
        odd = !odd;
        if !odd {
            buf[m] = *gain * y;
            m += 1;
        }
    }
    s.anti_alias[k] = [a, b];
    (m, odd)
}

/// Whether the AVX2 + FMA build of the hot loop can run here.
fn avx2_fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
