//! The per-sample evaluation chain for a sweep of quarter-car variants (spring stiffness and
//! damping), run for [`LANES`] variants at a time in SIMD lanes.
//!
//! Every variant sees the same input sample, so the chain of each variant — quarter car →
//! (ISO 2631-1 weighting + ride measures, one-third-octave band method, rainflow turning points
//! of the spring force, force min/max) — runs lane by lane. The models are written once, generic
//! over the lane width ([`crate::quarter_car`]'s `CarState`, [`crate::iso2631`]'s `RideLanes` and
//! the band bank's `BankState`); the scalar types [`crate::quarter_car::QuarterCar`],
//! [`crate::iso2631::RideEvaluator`] and [`crate::iso2631::BandEvaluator`] are the same code at
//! width 1. The filters' coefficients are shared by all lanes (they do not depend on the car);
//! only the quarter-car coefficients differ per lane.
//!
//! Rainflow counting and the strain-life damage stay scalar ([`SpringFatigue`]): the lanes only
//! track each spring force's pending excursion ([`crate::rainflow::Rainflow::pending`]) and
//! hand a sample to the variant's counter when it may confirm a reversal — a few percent of the
//! samples.
//!
//! Per sample, the lanes run the quarter cars, force extremes and rainflow turning points and
//! buffer the sprung-mass acceleration; every `BLOCK` (256) samples, and before results are
//! read, the weighting cascade with the ride accumulators and then the band bank, stage by
//! stage, run over the buffer with each filter's state in registers (the scalar types run the
//! same code one sample at a time; each filter sees the same input sequence either way, so the
//! results are the same).
//!
//! Two chains run side by side: the **segment** chain (reset by [`Sweep::start_segment`], all
//! measures) and the continuous **drive** chain (quarter car + fatigue, never reset) for the
//! whole-drive damage with the residue carried across segments.
//!
//! On x86-64 both loops are compiled a second time, with AVX2 (the block loop also with FMA),
//! and chosen at run time when the CPU has both. That build fuses the multiply-adds of the
//! **weighting and band filters and their square sums** (one rounding instead of two: 5
//! operations per Wk biquad instead of 9, 3 per band-pass section instead of 5), which is where
//! most of the arithmetic is. Their outputs — a_w, VDV, MTVV, crest factor, band a_w — then
//! differ from the scalar types (the portable build) by rounding (≤ 1e-10 relative, tested); the
//! quarter car, the spring force and everything that counts (rainflow, damage, force extremes)
//! stay bit for bit the scalar types' on every build. The portable build (any CPU) is bit for
//! bit the scalar types throughout.

use crate::fatigue::{FatigueError, FatigueParams, FatigueSummary, SpringFatigue};
use crate::iso2631::bands::{BankCoef, BankState};
use crate::iso2631::filters::Cascade;
use crate::iso2631::{
    BandEvaluator, Iso2631Error, RideLanes, RideSummary, RunningIntegration, Weighting,
    WeightingFilter, RUNNING_RMS_INTEGRATION_S,
};
use crate::lanes::{and, and_not, any, lane, or, Lanes, Mask};
use crate::quarter_car::{CarLanes, CarState, QuarterCar, QuarterCarError, QuarterCarParams};
use crate::rainflow::ResidueMode;

/// Variants per SIMD group.
pub const LANES: usize = 4;
/// Samples buffered before the weighting filter, ride accumulators and band bank run over them
/// (their filters' state then stays in registers across the block instead of a load and store
/// per section and sample).
const BLOCK: usize = 256;
type V = Lanes<LANES>;
/// Samples per block of plain additions in the deflection square sum (then added to a
/// compensated total, as the ride sums).
const SUM_BLOCK: u64 = 1024;

/// Default travel limit of [`Sweep::with_travel_limit_mm`], mm: the wheel's compression travel
/// from the spring's free length to the bump stop. 250 mm is a chosen passenger-car value that
/// the paper's softest spring (14 N/mm, 350 kg: sag 245 mm) just clears at rest.
pub const DEFAULT_TRAVEL_LIMIT_MM: f64 = 250.0;

/// Errors building a [`Sweep`] (they name the stiffness variant where there is one).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("variant {stiffness_n_per_mm} N/mm, {damping_ns_per_m} N·s/m: {source}")]
    QuarterCar {
        stiffness_n_per_mm: f64,
        damping_ns_per_m: f64,
        source: QuarterCarError,
    },
    #[error(transparent)]
    Fatigue(#[from] FatigueError),
    #[error(transparent)]
    Iso2631(#[from] Iso2631Error),
    #[error("a sweep needs at least one variant")]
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
    pub travel: Travel,
}

/// Suspension travel of one variant over a segment.
///
/// * `static_sag_m = m·g/k`: the spring's compression under the sprung mass at rest (Hooke's
///   law at the static load `m·g`, g = [`crate::quarter_car::STANDARD_GRAVITY_MPS2`]).
/// * `deflection_*`: the dynamic spring deflection from static equilibrium, compression
///   positive (`−z`, [`crate::quarter_car::QuarterCarOutput::deflection_m`]), its minimum,
///   maximum and r.m.s. `√(Σd²/N)` over the segment's samples. For a harmonic input its
///   amplitude is the relative-displacement transmissibility of the base-excited 1-DOF model,
///   `|Z/Y| = r²/√((1 − r²)² + (2ζr)²)`, `r = f/f_n` (Rao, *Mechanical Vibrations*, 5th ed.,
///   §3.6.2, relative motion; tested).
/// * `bump_stop_contacts`: with the travel limit `L` (compression travel of the wheel from the
///   spring's free length to the bump stop, [`Sweep::with_travel_limit_mm`]), the spring is in
///   contact at a sample whose deflection exceeds `L − sag`; a contact is counted at each
///   sample that is in contact while the one before it (or the segment start, which is at rest)
///   was not — entries into contact, not samples in contact. A car whose sag exceeds `L` sits
///   on the bump stop at rest: one contact from the segment's first sample.
///
/// An empty segment gives minimum +∞, maximum −∞ and r.m.s. 0 (as the force extremes). All of
/// it in memory bounded independently of the segment's length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Travel {
    /// Static sag `m·g/k`, m.
    pub static_sag_m: f64,
    /// Minimum dynamic deflection (largest extension below static equilibrium when < 0), m.
    pub deflection_min_m: f64,
    /// Maximum dynamic deflection (largest compression beyond static equilibrium), m.
    pub deflection_max_m: f64,
    /// R.m.s. dynamic deflection, m.
    pub deflection_rms_m: f64,
    /// Entries into bump-stop contact (see the type's docs).
    pub bump_stop_contacts: u64,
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

/// Segment chain of one lane group.
#[derive(Clone, Debug)]
struct SegmentGroup {
    car: CarState<LANES>,
    ride: RideLanes<LANES>,
    bank: BankState<LANES>,
    /// Sprung-mass accelerations not yet run through the weighting filter and the band bank:
    /// [`BLOCK`] at most; reused in place for each band stage's decimated input.
    block: Vec<V>,
    turns: Turns,
    force_min: V,
    force_max: V,
    /// Deflection extremes and square sum (block sum: total, compensation, block partial).
    defl_min: V,
    defl_max: V,
    defl_sq: V,
    defl_sq_c: V,
    defl_sq_b: V,
    /// Lanes in bump-stop contact at the last sample, and the entries counted so far.
    in_contact: Mask<LANES>,
    contacts: V,
}

/// Drive chain of one lane group.
#[derive(Clone, Copy, Debug)]
struct DriveGroup {
    car: CarState<LANES>,
    turns: Turns,
}

/// The sweep: `n` quarter-car variants, each with a segment chain and a drive chain.
#[derive(Clone, Debug)]
pub struct Sweep {
    params: Vec<QuarterCarParams>,
    sample_rate_hz: f64,
    cars: Vec<CarLanes<LANES>>,
    /// Per group: `L − sag` per lane, the deflection beyond which a lane is in contact (+∞ in
    /// padding lanes).
    contact_threshold: Vec<V>,
    travel_limit_m: f64,
    hysteresis: V,
    wk: Cascade<LANES>,
    bank: BankCoef<LANES>,
    band_template: BandEvaluator,
    fatigue_template: SpringFatigue,
    // segment chain
    seg: Vec<SegmentGroup>,
    seg_fresh: Vec<SegmentGroup>,
    seg_fatigue: Vec<SpringFatigue>,
    seg_started: bool,
    seg_count: u64,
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
    /// One variant per quarter-car parameter set (each with its own stiffness, damping, mass,
    /// motion ratio, preload and hold), all with the same fatigue chain and ride weighting, at
    /// `sample_rate_hz`. Any number of variants: they run in groups of [`LANES`], all in the
    /// one pass over the samples.
    pub fn new(
        cars: &[QuarterCarParams],
        fatigue: &FatigueParams,
        weighting: Weighting,
        sample_rate_hz: f64,
    ) -> Result<Self, SweepError> {
        if cars.is_empty() {
            return Err(SweepError::Empty);
        }
        let groups = cars.len().div_ceil(LANES);
        let mut coefs = vec![CarLanes::default(); groups];
        for (i, p) in cars.iter().enumerate() {
            let m =
                QuarterCar::new(p, sample_rate_hz).map_err(|source| SweepError::QuarterCar {
                    stiffness_n_per_mm: p.stiffness_n_per_mm,
                    damping_ns_per_m: p.damping_ns_per_m,
                    source,
                })?;
            coefs[i / LANES].set_lane(i % LANES, &m.coefficients());
        }
        let fatigue_template = SpringFatigue::new(fatigue)?;
        let wk = WeightingFilter::new(weighting, sample_rate_hz)?.cascade();
        let band_template = BandEvaluator::new(weighting, sample_rate_hz)?;
        let bank = band_template.lanes();
        let ride = RideLanes::new(
            sample_rate_hz,
            RunningIntegration::Linear,
            RUNNING_RMS_INTEGRATION_S,
        )?;
        let fresh: Vec<SegmentGroup> = (0..groups)
            .map(|g| SegmentGroup {
                car: CarState::default(),
                ride: ride.clone(),
                bank: BankState::new(&bank),
                turns: Turns::new(real_lanes(cars.len(), g)),
                force_min: V::splat(f64::INFINITY),
                force_max: V::splat(f64::NEG_INFINITY),
                block: vec![V::default(); BLOCK],
                defl_min: V::splat(f64::INFINITY),
                defl_max: V::splat(f64::NEG_INFINITY),
                defl_sq: V::default(),
                defl_sq_c: V::default(),
                defl_sq_b: V::default(),
                in_contact: [0; LANES],
                contacts: V::default(),
            })
            .collect();
        let drive = (0..groups)
            .map(|g| DriveGroup {
                car: CarState::default(),
                turns: Turns::new(real_lanes(cars.len(), g)),
            })
            .collect();
        let n_stages = bank.stages();
        Ok(Self {
            params: cars.to_vec(),
            sample_rate_hz,
            cars: coefs,
            contact_threshold: Vec::new(),
            travel_limit_m: 0.0,
            hysteresis: V::splat(fatigue.hysteresis_n),
            wk,
            bank,
            band_template,
            seg: fresh.clone(),
            seg_fresh: fresh,
            seg_fatigue: vec![fatigue_template.clone(); cars.len()],
            drive_fatigue: vec![fatigue_template.clone(); cars.len()],
            fatigue_template,
            seg_started: false,
            seg_count: 0,
            band_count: vec![0; n_stages],
            band_odd: vec![false; n_stages],
            pending: 0,
            drive,
            drive_started: false,
            band_on: true,
            drive_on: true,
            fused: avx2_fma_available(),
        }
        .with_travel_limit_mm(DEFAULT_TRAVEL_LIMIT_MM))
    }

    /// Sets the travel limit `L` (mm, [`Travel`]) for the bump-stop contacts; takes effect from
    /// the next sample (set it before the first).
    pub fn with_travel_limit_mm(mut self, travel_limit_mm: f64) -> Self {
        self.travel_limit_m = travel_limit_mm * 1e-3;
        self.contact_threshold = (0..self.cars.len())
            .map(|g| {
                let mut t = V::splat(f64::INFINITY);
                for (j, p) in self.params.iter().skip(g * LANES).take(LANES).enumerate() {
                    t.0[j] = self.travel_limit_m - p.static_sag_m();
                }
                t
            })
            .collect();
        self
    }

    /// The travel limit, m.
    pub fn travel_limit_m(&self) -> f64 {
        self.travel_limit_m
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
            let force = d.car.push(c, a, started).spring_force_n;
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
        let flush = self.seg_count % SUM_BLOCK == 0;
        let groups = self
            .seg
            .iter_mut()
            .zip(&self.cars)
            .zip(&self.contact_threshold);
        for (g, ((s, c), threshold)) in groups.enumerate() {
            let out = s.car.push(c, a, started);
            let force = out.spring_force_n;
            s.force_min = s.force_min.min(force);
            s.force_max = s.force_max.max(force);
            s.block[self.pending] = out.sprung_accel_mps2;
            // Travel.
            let d = out.deflection_m;
            s.defl_min = s.defl_min.min(d);
            s.defl_max = s.defl_max.max(d);
            s.defl_sq_b += d * d;
            if flush {
                V::add_compensated(&mut s.defl_sq, &mut s.defl_sq_c, s.defl_sq_b);
                s.defl_sq_b = V::default();
            }
            let over = d.gt(*threshold);
            let entered = and_not(over, s.in_contact);
            s.contacts += V::select(entered, V::splat(1.0), V::default());
            s.in_contact = over;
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
        for s in &mut self.seg {
            s.ride.push_block::<FUSED>(&self.wk, &s.block[..n]);
        }
        if !self.band_on {
            return;
        }
        for k in 0..self.bank.stages() {
            if n == 0 {
                break;
            }
            self.band_count[k] += n as u64;
            let odd = self.band_odd[k];
            let mut next = (0, odd);
            for s in &mut self.seg {
                next = s
                    .bank
                    .run_stage::<FUSED>(&self.bank, k, &mut s.block[..n], odd);
            }
            if !self.bank.has_next(k) {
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
                let band = self.band_template.summary_from(
                    |k, b| g.bank.band_sum(&self.bank, k, b, j),
                    |k| self.band_count[k],
                );
                SegmentVariant {
                    ride: g.ride.summary(self.sample_rate_hz, j),
                    aw_band_mps2: band.aw_mps2,
                    fatigue: summary_of(&self.seg_fatigue[i], &g.turns, j, residue),
                    spring_force_min_n: g.force_min.0[j],
                    spring_force_max_n: g.force_max.0[j],
                    travel: Travel {
                        static_sag_m: self.params[i].static_sag_m(),
                        deflection_min_m: g.defl_min.0[j],
                        deflection_max_m: g.defl_max.0[j],
                        deflection_rms_m: if self.seg_count == 0 {
                            0.0
                        } else {
                            let sum = g.defl_sq.0[j] + g.defl_sq_c.0[j] + g.defl_sq_b.0[j];
                            (sum / self.seg_count as f64).sqrt()
                        },
                        bump_stop_contacts: g.contacts.0[j] as u64,
                    },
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
                let sum_sq = r.sum_sq().0[j];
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
