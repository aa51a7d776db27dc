//! The per-sample evaluation chain for a sweep of quarter-car variants (spring stiffness and
//! damping), run for [`LANES`] variants at a time in SIMD lanes.
//!
//! The variants of a run are a [`VariantGrid`] (dampers × springs, damper-major); a variant is
//! identified by its [`VariantIndex`] in it, never by its floats.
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
//! The input samples are buffered; every `BLOCK` (256) samples, and before results are read,
//! each lane group runs the buffer through its quarter cars, deflection (hence force) extremes
//! and rainflow turning points (leaving the sprung-mass accelerations in a second buffer), then the
//! weighting cascade with the ride accumulators and then the band bank, stage by stage, run
//! over that buffer — each with its state in registers for the whole block instead of a load
//! and store per sample (the scalar types run the same code one sample at a time; each model
//! sees the same input sequence either way, so the results are the same).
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
use crate::spectra::{
    LevelCrossings, LevelSpectra, SpectraParams, SpectrumBins, Tally, TimeAtLevel,
};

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
/// from the spring's free length to the bump stop. 200 mm is a chosen passenger-car value (a
/// corner's ~100–170 mm static sag plus ~70–100 mm jounce travel); the shell's
/// `analysis.travel_limit_mm` defaults to this same constant. The paper's softest springs
/// (14 and 16 N/mm under 350 kg: sag 245 and 215 mm) sit on the bump stop at rest with it.
pub const DEFAULT_TRAVEL_LIMIT_MM: f64 = 200.0;

/// A variant's place in the damper × spring grid ([`VariantGrid`]): what identifies it in
/// every list of results (never its floats).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VariantIndex {
    /// Index into [`VariantGrid::dampers_ns_per_m`].
    pub damper: usize,
    /// Index into [`VariantGrid::springs_n_per_mm`].
    pub spring: usize,
    /// Position in the damper-major order, `damper · springs + spring`: the variant's index in
    /// the sweep and in every per-variant list of the reports.
    pub index: usize,
}

/// The swept variants: every damper × every spring, **damper-major** (all springs of the first
/// damper, then of the second, …), the order of the sweep's variants and of every report.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantGrid {
    dampers_ns_per_m: Vec<f64>,
    springs_n_per_mm: Vec<f64>,
}

impl VariantGrid {
    /// The grid of `dampers_ns_per_m` × `springs_n_per_mm` (the lists are checked by the
    /// caller's validation, e.g. for repeats with [`first_repeat`]).
    pub fn new(dampers_ns_per_m: Vec<f64>, springs_n_per_mm: Vec<f64>) -> Self {
        VariantGrid {
            dampers_ns_per_m,
            springs_n_per_mm,
        }
    }

    /// The dampers, N·s/m.
    pub fn dampers_ns_per_m(&self) -> &[f64] {
        &self.dampers_ns_per_m
    }

    /// The springs, N/mm.
    pub fn springs_n_per_mm(&self) -> &[f64] {
        &self.springs_n_per_mm
    }

    /// Number of variants (dampers × springs).
    pub fn len(&self) -> usize {
        self.dampers_ns_per_m.len() * self.springs_n_per_mm.len()
    }

    /// True without a damper or without a spring.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The variant at position `index` of the damper-major order. Panics beyond [`Self::len`].
    pub fn variant(&self, index: usize) -> VariantIndex {
        assert!(index < self.len(), "variant {index} of {}", self.len());
        let n = self.springs_n_per_mm.len();
        VariantIndex {
            damper: index / n,
            spring: index % n,
            index,
        }
    }

    /// Every variant, damper-major.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = VariantIndex> + '_ {
        (0..self.len()).map(|i| self.variant(i))
    }

    /// The positions of damper `damper`'s variants (one per spring, in spring order).
    pub fn damper_variants(&self, damper: usize) -> std::ops::Range<usize> {
        let n = self.springs_n_per_mm.len();
        damper * n..(damper + 1) * n
    }

    /// A variant's spring (N/mm) and damper (N·s/m).
    pub fn values(&self, v: VariantIndex) -> (f64, f64) {
        (
            self.springs_n_per_mm[v.spring],
            self.dampers_ns_per_m[v.damper],
        )
    }
}

/// The first value of `values` equal to an earlier one, as (its index, the earlier one's): a
/// grid list with a repeat would sweep the same variant twice.
pub fn first_repeat(values: &[f64]) -> Option<(usize, usize)> {
    values.iter().enumerate().find_map(|(i, v)| {
        values[..i]
            .iter()
            .position(|w| w == v)
            .map(|first| (i, first))
    })
}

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
    /// Level crossings and time-at-level of the spring force, when the spectra are on
    /// ([`Sweep::with_spectra`]; the cycle matrices are in `fatigue.spectra`).
    pub levels: Option<LevelSpectra>,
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
    /// Deflection extremes and square sum (block sum: total, compensation, block partial).
    /// The force extremes are the force at the deflection extremes
    /// ([`CarLanes::spring_force_n`] is non-decreasing: the same values as a min/max of the
    /// forces, two fewer registers in the lane loop).
    defl_min: V,
    defl_max: V,
    defl_sq: V,
    defl_sq_c: V,
    defl_sq_b: V,
    /// Lanes in bump-stop contact at the last sample, and the entries counted so far.
    in_contact: Mask<LANES>,
    contacts: V,
    /// With the spectra on: the block's spring forces (as `block`, [`BLOCK`] at most), for the
    /// spectra's own pass over them ([`spectra_block`]); empty with them off.
    forces: Vec<V>,
}

/// The per-sample spectra of the segment chain ([`Sweep::with_spectra`]), counted in a pass of
/// their own over each block's buffered forces and input samples after the lane loop
/// ([`spectra_block`]), so that the lane loop only stores the force.
#[derive(Clone, Debug)]
struct SegSpectra {
    bins: SpectrumBins,
    /// Level-crossing counters per variant as at a segment's start, and the running ones.
    fresh: Vec<LevelCrossings>,
    levels: Vec<LevelCrossings>,
    /// Per group: the force's turning-point state with no hysteresis (every turning point).
    turns: Vec<LevelTurns>,
    turns_fresh: Vec<LevelTurns>,
    /// Time-at-level tallies per variant.
    time: Vec<Tally>,
    /// The input acceleration's time-at-level: bin `⌊a/w⌋`, `1/w` = `accel_inv_width`.
    accel: Tally,
    accel_inv_width: f64,
}

/// The level crossings' turning points in one lane group (no hysteresis: a run's running
/// extreme is its last sample): per lane the last finite sample and the running direction
/// (+1, −1; NaN before the signal first moved, so each sample takes [`feed_levels`] until it
/// has; 0 in padding lanes, which never do).
#[derive(Clone, Copy, Debug)]
struct LevelTurns {
    prev: V,
    dir: V,
}

impl LevelTurns {
    fn new(n_real: usize) -> Self {
        let mut dir = V::default();
        dir.0[..n_real].fill(f64::NAN);
        LevelTurns {
            prev: V::default(),
            dir,
        }
    }

    /// The lanes force `f` sends to [`feed_levels`]: reversed, no direction yet or not finite
    /// (`!(dir·(f − prev) ≥ 0)`; an infinite `f` only where `CHECKED`). The others only move
    /// `prev` to `f` ([`LevelTurns::step`]).
    #[inline(always)]
    fn slow<const CHECKED: bool>(&self, f: V) -> Mask<LANES> {
        let slow = (self.dir * (f - self.prev)).not_ge(V::default());
        if CHECKED {
            or(slow, f.not_finite())
        } else {
            slow
        }
    }

    /// Takes force `f` (the flagged lanes through [`feed_levels`]). By value, so that a loop
    /// keeps the state in registers (through a `&mut` to the cold call it lived on the stack:
    /// `prev`, stored in halves, was read back whole, a failed store-to-load forwarding per
    /// sample).
    #[inline(always)]
    fn step<const CHECKED: bool>(self, f: V, counters: &mut [LevelCrossings], g: usize) -> Self {
        if any(self.slow::<CHECKED>(f)) {
            feed_levels::<CHECKED>(self, f, counters, g)
        } else {
            LevelTurns {
                prev: f,
                dir: self.dir,
            }
        }
    }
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
    /// Input samples of the segment chain not yet run ([`BLOCK`] at most): the first
    /// `pending` of `seg_in`.
    seg_in: Vec<f64>,
    pending: usize,
    // drive chain
    /// Input samples of the drive chain not yet run: the first `drive_pending` of `drive_in`.
    drive_in: Vec<f64>,
    drive_pending: usize,
    drive: Vec<DriveGroup>,
    drive_fatigue: Vec<SpringFatigue>,
    drive_started: bool,
    band_on: bool,
    drive_on: bool,
    /// Run the AVX2 + FMA build.
    fused: bool,
    /// Level crossings and time-at-level per variant (segment chain), when on.
    spectra: Option<SegSpectra>,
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
                block: vec![V::default(); BLOCK],
                defl_min: V::splat(f64::INFINITY),
                defl_max: V::splat(f64::NEG_INFINITY),
                defl_sq: V::default(),
                defl_sq_c: V::default(),
                defl_sq_b: V::default(),
                in_contact: [0; LANES],
                contacts: V::default(),
                forces: Vec::new(),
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
            seg_in: vec![0.0; BLOCK],
            pending: 0,
            drive_in: vec![0.0; BLOCK],
            drive_pending: 0,
            drive,
            drive_started: false,
            band_on: true,
            drive_on: true,
            fused: avx2_fma_available(),
            spectra: None,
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

    /// Turns the load spectra on ([`crate::spectra`]): every counted cycle of both chains into
    /// the from–to and range–mean matrices and the damage-equivalent load's sum, and per sample
    /// of the segment chain the level crossings (reference `reference_n`, default each
    /// variant's static spring force, the preload `m·g` or 0 without it), the force's
    /// time-at-level and the input acceleration's ([`Sweep::accel_time_at_level`], bins of
    /// `accel_bin_width_mps2`). Set it before the first sample.
    pub fn with_spectra(
        mut self,
        p: &SpectraParams,
        reference_n: Option<f64>,
        accel_bin_width_mps2: f64,
    ) -> Self {
        self.fatigue_template = self.fatigue_template.clone().with_spectra(p);
        for f in self.seg_fatigue.iter_mut().chain(&mut self.drive_fatigue) {
            f.clone_from(&self.fatigue_template);
        }
        for s in self.seg_fresh.iter_mut().chain(&mut self.seg) {
            s.forces = vec![V::default(); BLOCK];
        }
        let turns: Vec<LevelTurns> = (0..self.cars.len())
            .map(|g| LevelTurns::new(real_lanes(self.len(), g)))
            .collect();
        let fresh: Vec<LevelCrossings> = (0..self.len())
            .map(|i| {
                let c = &self.params[i];
                let r = reference_n.unwrap_or(if c.include_preload {
                    c.sprung_mass_kg * crate::quarter_car::STANDARD_GRAVITY_MPS2
                } else {
                    0.0
                });
                LevelCrossings::new(p.bins, r, p.reset_band_n)
            })
            .collect();
        self.spectra = Some(SegSpectra {
            bins: p.bins,
            levels: fresh.clone(),
            fresh,
            turns: turns.clone(),
            turns_fresh: turns,
            time: vec![Tally::default(); self.len()],
            accel: Tally::default(),
            accel_inv_width: 1.0 / accel_bin_width_mps2,
        });
        self
    }

    /// The input acceleration's time-at-level over the segment so far, samples per bin `⌊a/w⌋`
    /// ([`Sweep::with_spectra`]; `None` with the spectra off).
    pub fn accel_time_at_level(&mut self) -> Option<crate::spectra::Dense> {
        self.flush_block();
        self.spectra.as_ref().map(|sp| sp.accel.to_dense())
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
        if let Some(sp) = self.spectra.as_mut() {
            sp.levels.clone_from(&sp.fresh);
            sp.turns.clone_from(&sp.turns_fresh);
            sp.time.iter_mut().for_each(Tally::clear);
            sp.accel.clear();
        }
    }

    /// Feeds one finite lower-arm acceleration sample (m/s²) to the drive chain and, when
    /// `in_segment`, to the segment chain. Non-finite samples must be filtered by the caller.
    ///
    /// The sample is buffered; every `BLOCK` (256) samples (and before results are read) each lane
    /// group runs the buffered samples in one loop with its state in registers (the same
    /// per-sample operations in the same order per variant as one call per sample).
    #[inline]
    pub fn push(&mut self, accel_mps2: f64, in_segment: bool) {
        if self.drive_on {
            self.drive_in[self.drive_pending] = accel_mps2;
            self.drive_pending += 1;
            if self.drive_pending == BLOCK {
                self.flush_drive();
            }
        }
        if in_segment {
            self.seg_in[self.pending] = accel_mps2;
            self.pending += 1;
            self.seg_count += 1;
            if self.pending == BLOCK {
                self.flush_block();
            }
        }
    }

    /// [`Self::push`] of each of `accel_mps2` in order, with the same `in_segment`: the samples
    /// are copied into the block buffers a block's room at a time, each full block run where
    /// `push` runs it (the drive and segment chains are independent, so the order of their
    /// blocks between them does not matter).
    pub fn push_slice(&mut self, accel_mps2: &[f64], in_segment: bool) {
        if self.drive_on {
            let mut rest = accel_mps2;
            while !rest.is_empty() {
                let k = (BLOCK - self.drive_pending).min(rest.len());
                self.drive_in[self.drive_pending..self.drive_pending + k]
                    .copy_from_slice(&rest[..k]);
                self.drive_pending += k;
                rest = &rest[k..];
                if self.drive_pending == BLOCK {
                    self.flush_drive();
                }
            }
        }
        if in_segment {
            let mut rest = accel_mps2;
            while !rest.is_empty() {
                let k = (BLOCK - self.pending).min(rest.len());
                self.seg_in[self.pending..self.pending + k].copy_from_slice(&rest[..k]);
                self.pending += k;
                self.seg_count += k as u64;
                rest = &rest[k..];
                if self.pending == BLOCK {
                    self.flush_block();
                }
            }
        }
    }

    /// Feeds finite samples (m/s²) to the drive chain only, in order: as `push(a, false)` for
    /// each, without buffering them.
    pub fn push_drive(&mut self, accel_mps2: &[f64]) {
        if !self.drive_on {
            return;
        }
        self.flush_drive();
        run_drive(
            &mut self.drive,
            &mut self.drive_fatigue,
            &mut self.drive_started,
            &self.cars,
            self.hysteresis,
            self.fused,
            accel_mps2,
        );
    }

    /// Runs the drive chain's buffered samples.
    fn flush_drive(&mut self) {
        let n = std::mem::take(&mut self.drive_pending);
        run_drive(
            &mut self.drive,
            &mut self.drive_fatigue,
            &mut self.drive_started,
            &self.cars,
            self.hysteresis,
            self.fused,
            &self.drive_in[..n],
        );
    }

    /// Runs the segment chain's buffered samples through the quarter cars, force and travel
    /// extremes and rainflow turning points, leaving the sprung-mass accelerations in each
    /// group's `block`.
    fn run_seg_cars(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.fused {
            // SAFETY: AVX2 support was detected at run time in `Sweep::new`.
            unsafe { self.seg_cars_avx2() };
            return;
        }
        self.seg_cars();
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn seg_cars_avx2(&mut self) {
        self.seg_cars();
    }

    #[inline(always)]
    fn seg_cars(&mut self) {
        let n = self.pending;
        if n == 0 {
            return;
        }
        let started = self.seg_started;
        self.seg_started = true;
        // Samples of the segment before the first buffered one.
        let before = self.seg_count - n as u64;
        let input = &self.seg_in[..n];
        let groups = self
            .seg
            .iter_mut()
            .zip(&self.cars)
            .zip(&self.contact_threshold);
        for (g, ((s, c), threshold)) in groups.enumerate() {
            let args = (s, c, *threshold, self.hysteresis, input, started, before);
            match self.spectra.as_mut() {
                None => {
                    seg_group::<false>(args, &mut self.seg_fatigue, g);
                }
                Some(sp) => {
                    let rejected = rejected_samples(&self.seg_fatigue, g);
                    let s = seg_group::<true>(args, &mut self.seg_fatigue, g);
                    // A non-finite force in the block (the rainflow counters skipped it):
                    // the checked pass.
                    let finite = rejected_samples(&self.seg_fatigue, g) == rejected;
                    spectra_block(sp, &s.forces[..input.len()], g, finite);
                }
            }
        }
        if let Some(sp) = self.spectra.as_mut() {
            let inv = sp.accel_inv_width;
            for &a in input {
                sp.accel.add((a * inv).floor() as i64);
            }
        }
    }

    /// Runs the buffered samples through the quarter cars, then the weighting filter, ride
    /// accumulators and band bank.
    fn flush_block(&mut self) {
        self.run_seg_cars();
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
            // Two groups side by side (their filter chains interleaved), the odd one alone.
            let mut pairs = self.seg.chunks_exact_mut(2);
            for pair in &mut pairs {
                let [a, b] = pair else {
                    unreachable!("chunks of two")
                };
                next = BankState::run_stage_multi::<FUSED, 2>(
                    &self.bank,
                    k,
                    [&mut a.bank, &mut b.bank],
                    [&mut a.block[..n], &mut b.block[..n]],
                    odd,
                );
            }
            for s in pairs.into_remainder() {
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
                let car = &self.cars[i / LANES];
                let band = self.band_template.summary_from(
                    |k, b| g.bank.band_sum(&self.bank, k, b, j),
                    |k| self.band_count[k],
                );
                SegmentVariant {
                    ride: g.ride.summary(self.sample_rate_hz, j),
                    aw_band_mps2: band.aw_mps2,
                    fatigue: summary_of(&self.seg_fatigue[i], &g.turns, j, residue),
                    spring_force_min_n: car.spring_force_n(g.defl_min).0[j],
                    spring_force_max_n: car.spring_force_n(g.defl_max).0[j],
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
                    levels: self.spectra.as_ref().map(|sp| {
                        let mut lc = sp.levels[i].clone();
                        lc.extend_pending(sp.turns[i / LANES].prev.0[j]);
                        LevelSpectra {
                            level_crossings: lc.counts(),
                            reference_n: lc.reference_n(),
                            time_at_level: TimeAtLevel {
                                samples: sp.time[i].to_dense(),
                            },
                        }
                    }),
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
        if self.drive_pending > 0 {
            // The buffered samples run on a copy of the drive chain (this is a read).
            let (mut drive, mut fatigue) = (self.drive.clone(), self.drive_fatigue.clone());
            let mut started = self.drive_started;
            run_drive(
                &mut drive,
                &mut fatigue,
                &mut started,
                &self.cars,
                self.hysteresis,
                self.fused,
                &self.drive_in[..self.drive_pending],
            );
            return drive_summaries(&drive, &fatigue, residue);
        }
        drive_summaries(&self.drive, &self.drive_fatigue, residue)
    }
}

/// Whole-drive fatigue of every variant from the drive chain's state.
fn drive_summaries(
    drive: &[DriveGroup],
    fatigue: &[SpringFatigue],
    residue: ResidueMode,
) -> Vec<FatigueSummary> {
    fatigue
        .iter()
        .enumerate()
        .map(|(i, f)| summary_of(f, &drive[i / LANES].turns, i % LANES, residue))
        .collect()
}

/// `samples` through the drive chain (quarter car, rainflow turning points) of every group,
/// group by group; `started`: a sample came before.
fn run_drive(
    drive: &mut [DriveGroup],
    fatigue: &mut [SpringFatigue],
    started: &mut bool,
    cars: &[CarLanes<LANES>],
    hysteresis: V,
    fused: bool,
    samples: &[f64],
) {
    if samples.is_empty() {
        return;
    }
    let was = std::mem::replace(started, true);
    #[cfg(target_arch = "x86_64")]
    if fused {
        // SAFETY: AVX2 support was detected at run time in `Sweep::new` (`fused`).
        unsafe { drive_avx2(drive, fatigue, was, cars, hysteresis, samples) };
        return;
    }
    let _ = fused;
    drive_lanes(drive, fatigue, was, cars, hysteresis, samples);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn drive_avx2(
    drive: &mut [DriveGroup],
    fatigue: &mut [SpringFatigue],
    started: bool,
    cars: &[CarLanes<LANES>],
    hysteresis: V,
    samples: &[f64],
) {
    drive_lanes(drive, fatigue, started, cars, hysteresis, samples);
}

#[inline(always)]
fn drive_lanes(
    drive: &mut [DriveGroup],
    fatigue: &mut [SpringFatigue],
    started: bool,
    cars: &[CarLanes<LANES>],
    hysteresis: V,
    samples: &[f64],
) {
    for (g, (d, c)) in drive.iter_mut().zip(cars).enumerate() {
        // The state in locals for the loop (not re-read and written per sample).
        let (mut car, mut turns) = (d.car, d.turns);
        for (i, &a) in samples.iter().enumerate() {
            let force = car.push(c, a, started || i > 0).spring_force_n;
            let slow = turns.push(force, hysteresis);
            if any(slow) {
                turns = feed_counters(turns, slow, force, fatigue, g);
            }
        }
        (d.car, d.turns) = (car, turns);
    }
}

/// The segment chain of one lane group over `input` (the segment's samples after its first
/// `before`; `started`: a sample of the segment came before): quarter car, deflection extremes
/// (hence force extremes), sprung-mass acceleration into `s.block`, travel, rainflow turning
/// points.
///
/// `SPECTRA`: also store each force in `s.forces` (for [`spectra_block`]); the only per-sample
/// work the spectra add to this loop, and none without them (a separate instance).
#[inline(always)]
fn seg_group<'s, const SPECTRA: bool>(
    (s, c, threshold, hysteresis, input, started, before): SegArgs<'s, '_>,
    counters: &mut [SpringFatigue],
    g: usize,
) -> &'s mut SegmentGroup {
    // The state in locals for the loop (not re-read and written per sample); the
    // deflection's compensated square sum (`sq`, `sq_c`) is touched only between the loop's
    // parts, at the sample that completes a [`SUM_BLOCK`].
    let mut l = SegLoop {
        car: s.car,
        turns: s.turns,
        defl_min: s.defl_min,
        defl_max: s.defl_max,
        sq_b: s.defl_sq_b,
        in_contact: s.in_contact,
        contacts: s.contacts,
    };
    let to_flush = (SUM_BLOCK - before % SUM_BLOCK) as usize;
    let split = to_flush.min(input.len());
    let (sq, sq_c) = (&mut s.defl_sq, &mut s.defl_sq_c);
    let (block, forces) = (&mut s.block, &mut s.forces);
    l.run::<SPECTRA>(
        c,
        threshold,
        hysteresis,
        input,
        started,
        0..split,
        block,
        forces,
        counters,
        g,
    );
    if split == to_flush {
        V::add_compensated(sq, sq_c, l.sq_b);
        l.sq_b = V::default();
    }
    l.run::<SPECTRA>(
        c,
        threshold,
        hysteresis,
        input,
        started,
        split..input.len(),
        block,
        forces,
        counters,
        g,
    );
    s.car = l.car;
    s.turns = l.turns;
    (s.defl_min, s.defl_max, s.defl_sq_b) = (l.defl_min, l.defl_max, l.sq_b);
    (s.in_contact, s.contacts) = (l.in_contact, l.contacts);
    s
}

/// [`seg_group`]'s per-sample state, in locals (registers) for its loop.
struct SegLoop {
    car: CarState<LANES>,
    turns: Turns,
    defl_min: V,
    defl_max: V,
    /// The deflection's square sum in the current [`SUM_BLOCK`].
    sq_b: V,
    in_contact: Mask<LANES>,
    contacts: V,
}

impl SegLoop {
    /// The samples `range` of `input` (none completes a [`SUM_BLOCK`] before the last).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn run<const SPECTRA: bool>(
        &mut self,
        c: &CarLanes<LANES>,
        threshold: V,
        hysteresis: V,
        input: &[f64],
        started: bool,
        range: std::ops::Range<usize>,
        block: &mut [V],
        forces: &mut [V],
        counters: &mut [SpringFatigue],
        g: usize,
    ) {
        let l = self;
        let first = range.start;
        let forces: &mut [V] = if SPECTRA {
            &mut forces[range.clone()]
        } else {
            &mut []
        };
        let samples = input[range.clone()].iter().zip(&mut block[range]);
        for (k, (&a, out_accel)) in samples.enumerate() {
            let out = l.car.push(c, a, started || first + k > 0);
            let force = out.spring_force_n;
            *out_accel = out.sprung_accel_mps2;
            // Travel.
            let d = out.deflection_m;
            l.defl_min = l.defl_min.min(d);
            l.defl_max = l.defl_max.max(d);
            l.sq_b += d * d;
            let over = d.gt(threshold);
            let entered = and_not(over, l.in_contact);
            l.contacts += V::select(entered, V::splat(1.0), V::default());
            l.in_contact = over;
            // Rainflow turning points.
            let slow = l.turns.push(force, hysteresis);
            if any(slow) {
                l.turns = feed_counters(l.turns, slow, force, counters, g);
            }
            if SPECTRA {
                forces[k] = force;
            }
        }
    }
}

/// [`seg_group`]'s arguments: the group, its cars, the contact threshold, the hysteresis, the
/// block's input, whether a sample of the segment came before and how many.
type SegArgs<'s, 'i> = (
    &'s mut SegmentGroup,
    &'i CarLanes<LANES>,
    V,
    V,
    &'i [f64],
    bool,
    u64,
);

/// The spectra's pass over one group's block of spring forces (after [`seg_group`]): the
/// level crossings from every turning point (no hysteresis: [`LevelTurns`] in SIMD lanes, the
/// scalar [`LevelCrossings`] counts the levels between consecutive ones) and each real lane's
/// time-at-level tally, bin `⌊y⌋` of `y = min(max((x − lo)/w, 0), top)` ([`SpectrumBins::key`]).
///
/// `finite` (no force of the block was non-finite): [`finite_pass`], the tallies run-length
/// counted. Otherwise a checked pass: non-finite forces are skipped by the level crossings and
/// tallied at `⌊y⌋`'s clamp as `key` does (NaN: bin 0).
#[inline(always)]
fn spectra_block(sp: &mut SegSpectra, forces: &[V], g: usize, finite: bool) {
    let real = real_lanes(sp.levels.len(), g);
    let bins = sp.bins;
    let (lo, inv) = bins.origin_and_inverse_width();
    let top = bins.key(f64::INFINITY);
    let mut turns = sp.turns[g];
    let levels = &mut sp.levels[..];
    let tallies = &mut sp.time[g * LANES..g * LANES + real];
    if finite {
        sp.turns[g] = finite_pass((turns, levels, g, forces, lo, inv, top), tallies);
        return;
    }
    let top_v = V::splat(top as f64);
    for &force in forces {
        turns = turns.step::<true>(force, levels, g);
        let y = ((force - lo) * inv).max(V::default()).min(top_v);
        for (j, t) in tallies.iter_mut().enumerate() {
            t.add(y.0[j] as i64);
        }
    }
    sp.turns[g] = turns;
}

/// [`finite_pass`]'s state and block: the group's turning points, its level-crossing
/// counters, the group, the forces, the grid's origin, `1/w` and top key.
type FinitePass<'a> = (
    LevelTurns,
    &'a mut [LevelCrossings],
    usize,
    &'a [V],
    f64,
    f64,
    i64,
);

/// [`spectra_block`]'s pass over a block of finite forces; returns the turning points' state.
///
/// Turning points as [`LevelTurns::slow`], from `s = dir·f`: `dir·(f − prev) ≥ 0` is
/// `dir·f ≥ dir·prev` (for `dir` = ±1 both are `f ≥ prev` or `f ≤ prev`, the products
/// exact; NaN before the signal first moved: never; 0 in padding lanes: always), and the last
/// sample's `s` is the next one's `dir·prev`, so the loop keeps `dir` and `s`, not `prev` (the
/// previous force is the block's last one, or at its first sample the state's).
///
/// Time-at-level run-length counted: each lane keeps its bin's `y` interval `[lo, hi)` and adds
/// the samples since it entered the bin to its [`Tally`] only when the force leaves the bin
/// (consecutive samples at 1 kHz nearly always stay: one increment per sample through the
/// same address was a store-to-load chain) and at the block's end. The counts are integers,
/// the same as one per sample.
///
/// The two rare events — a turning point ([`feed_levels`]) and a bin change
/// ([`BinRuns::moved`]) — take the block and the sample's index and return the vectors they
/// change, so the loop stores nothing per sample; the runs' keys and start samples, touched
/// only then, stay in [`BinRuns`].
#[inline(always)]
fn finite_pass(
    (turns, levels, g, forces, lo, inv, top): FinitePass<'_>,
    tallies: &mut [Tally],
) -> LevelTurns {
    let Some(&first) = forces.first() else {
        return turns;
    };
    let grid = (V::splat(lo), V::splat(inv));
    let y_of = |f: V| (f - grid.0) * grid.1;
    let (mut runs, mut bin) = BinRuns::new(y_of(first), tallies.len(), top);
    let real = runs.real_mask();
    let mut dir = turns.dir;
    // `dir · prev`.
    let mut s_prev = dir * turns.prev;
    for i in 0..forces.len() {
        let force = forces[i];
        let s = dir * force;
        if any(s.not_ge(s_prev)) {
            let prev = if i == 0 { turns.prev } else { forces[i - 1] };
            dir = feed_levels::<false>(LevelTurns { prev, dir }, force, levels, g).dir;
            s_prev = dir * force;
        } else {
            s_prev = s;
        }
        let y = y_of(force);
        // `y < lo` or (a real lane) `!(y < hi)`.
        if any(or(bin.lo.gt(y), and_not(real, bin.hi.gt(y)))) {
            bin = runs.moved(bin, y_of, forces, i, tallies);
        }
    }
    runs.flush(forces.len(), tallies);
    LevelTurns {
        prev: forces[forces.len() - 1],
        dir,
    }
}

/// Per lane the `y` interval `[lo, hi)` of [`finite_pass`]'s current bin (`(−∞, 1)` for key 0
/// and `[top, ∞)` for the top key, the clamp of [`SpectrumBins::key`]; `(−∞, ∞)` in padding
/// lanes).
#[derive(Clone, Copy, Debug)]
struct BinBounds {
    lo: V,
    hi: V,
}

/// [`finite_pass`]'s run-length tally of the real lanes: per lane the current bin's key and
/// the block's sample that entered it (the run's samples so far: the current sample's index
/// minus it).
#[derive(Clone, Copy, Debug)]
struct BinRuns {
    key: [i64; LANES],
    start: [usize; LANES],
    real: usize,
    top: i64,
}

impl BinRuns {
    /// Runs of the first `real` lanes starting at sample 0 in the bins of `y`, and their
    /// bounds.
    fn new(y: V, real: usize, top: i64) -> (Self, BinBounds) {
        let mut r = BinRuns {
            key: [0; LANES],
            start: [0; LANES],
            real,
            top,
        };
        let mut b = BinBounds {
            lo: V::splat(f64::NEG_INFINITY),
            hi: V::splat(f64::INFINITY),
        };
        for j in 0..real {
            r.enter(&mut b, j, y.0[j], 0);
        }
        (r, b)
    }

    /// The real lanes as a mask.
    fn real_mask(&self) -> Mask<LANES> {
        let mut m = [0; LANES];
        m[..self.real].fill(u64::MAX);
        m
    }

    /// Lane `j` into the bin of `y` (`(y as i64).clamp(0, top)`, as [`SpectrumBins::key`]) at
    /// sample `i`.
    #[inline(always)]
    fn enter(&mut self, b: &mut BinBounds, j: usize, y: f64, i: usize) {
        let k = (y as i64).max(0).min(self.top);
        self.key[j] = k;
        self.start[j] = i;
        b.lo.0[j] = if k == 0 { f64::NEG_INFINITY } else { k as f64 };
        b.hi.0[j] = if k == self.top {
            f64::INFINITY
        } else {
            (k + 1) as f64
        };
    }

    /// At sample `i` of `forces` (`y` by `y_of`): the runs of the real lanes that left their
    /// bin `b` into their tallies, those lanes into the bins of `y`; returns the new bounds.
    #[cold]
    #[inline(never)]
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(hi > y)`: the loop's mask, lane by lane
    fn moved(
        &mut self,
        mut b: BinBounds,
        y_of: impl Fn(V) -> V,
        forces: &[V],
        i: usize,
        tallies: &mut [Tally],
    ) -> BinBounds {
        let y = y_of(forces[i]);
        // The real lanes that left (as `finite_pass` tests), as bits: only those are visited.
        let mut bits = 0u32;
        for j in 0..LANES {
            let v = y.0[j];
            bits |= u32::from(b.lo.0[j] > v || !(b.hi.0[j] > v)) << j;
        }
        bits &= (1 << self.real) - 1;
        while bits != 0 {
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            tallies[j].add_n(self.key[j], (i - self.start[j]) as u32);
            self.enter(&mut b, j, y.0[j], i);
        }
        b
    }

    /// Every run, to the block's `end`, into its tally.
    fn flush(&self, end: usize, tallies: &mut [Tally]) {
        for (j, t) in tallies.iter_mut().enumerate().take(self.real) {
            t.add_n(self.key[j], (end - self.start[j]) as u32);
        }
    }
}

/// The rejected (non-finite) samples of group `g`'s rainflow counters.
fn rejected_samples(counters: &[SpringFatigue], g: usize) -> u64 {
    counters
        .iter()
        .skip(g * LANES)
        .take(LANES)
        .map(|f| f.rainflow().rejected_samples())
        .sum()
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
    mut t: Turns,
    slow: Mask<LANES>,
    force: V,
    counters: &mut [SpringFatigue],
    group: usize,
) -> Turns {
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
    t
}

/// Force `f` in every lane of `t` ([`LevelTurns::slow`]): a reversal counts the run to its
/// turning point, the last sample; before the signal first moved the sample goes to the
/// counter's own [`LevelCrossings::push`]; a non-finite one is skipped (`prev` stays).
#[cold]
#[inline(never)]
fn feed_levels<const CHECKED: bool>(
    t: LevelTurns,
    f: V,
    counters: &mut [LevelCrossings],
    group: usize,
) -> LevelTurns {
    let slow = t.slow::<CHECKED>(f);
    let (mut prev, mut dir) = (f, t.dir);
    let real = real_lanes(counters.len(), group);
    let counters = &mut counters[group * LANES..group * LANES + real];
    for (j, c) in counters.iter_mut().enumerate() {
        if !lane(&slow, j) {
            continue;
        }
        let (x, p) = (f.0[j], t.prev.0[j]);
        if CHECKED && !x.is_finite() {
            prev.0[j] = p;
            continue;
        }
        if dir.0[j].is_nan() {
            c.push(x);
            let d = c.direction();
            dir.0[j] = if d == 0.0 { f64::NAN } else { d };
        } else {
            c.turn(p, x);
            dir.0[j] = -dir.0[j];
        }
    }
    LevelTurns { prev, dir }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_damper_major() {
        let g = VariantGrid::new(vec![1000.0, 1556.4], vec![14.0, 20.0, 26.0]);
        assert_eq!(g.len(), 6);
        let v = g.variant(4);
        assert_eq!(
            v,
            VariantIndex {
                damper: 1,
                spring: 1,
                index: 4
            }
        );
        assert_eq!(g.values(v), (20.0, 1556.4));
        assert_eq!(g.damper_variants(1), 3..6);
        assert!(g.iter().enumerate().all(|(i, v)| v.index == i));
        assert!(VariantGrid::new(vec![], vec![14.0]).is_empty());
    }

    #[test]
    fn first_repeat_names_both_places() {
        assert_eq!(first_repeat(&[1556.4, 700.0, 1556.4]), Some((2, 0)));
        assert_eq!(first_repeat(&[1.0, 2.0, 3.0, 2.0, 3.0]), Some((3, 1)));
        assert_eq!(first_repeat(&[14.0, 16.0]), None);
        assert_eq!(first_repeat(&[]), None);
    }
}
