//! The vectorised sweep against the scalar models it stands for: every variant's segment
//! results and whole-drive fatigue must equal those of `QuarterCar` → `RideEvaluator`,
//! `BandEvaluator`, `SpringFatigue` run one variant at a time (the reference), bit for bit —
//! except the ride and band measures of the AVX2 + FMA build, whose fused filter arithmetic
//! rounds differently: those must agree within [`FUSED_REL_TOL`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springride::fatigue::{FatigueParams, SpringFatigue};
use springride::iso2631::{BandEvaluator, RideEvaluator, Weighting};
use springride::quarter_car::{Hold, QuarterCar, QuarterCarParams};
use springride::rainflow::ResidueMode;
use springride::sweep::{SegmentVariant, Sweep};

/// Road-like lower-arm acceleration: low-passed noise plus occasional bumps, m/s².
fn signal(n: usize, fs: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let alpha = 1.0 - (-2.0 * std::f64::consts::PI * 15.0 / fs).exp();
    let mut y = 0.0;
    (0..n)
        .map(|i| {
            y += alpha * (rng.random_range(-1.0..1.0) * 40.0 - y);
            let t = i as f64 / fs;
            let bump = if (t % 7.0) < 0.15 {
                25.0 * (std::f64::consts::PI * (t % 7.0) / 0.15).sin()
            } else {
                0.0
            };
            y + bump
        })
        .collect()
}

/// Relative agreement of the fused build's filter outputs (a_w, VDV, MTVV, crest factor, peak,
/// band a_w) with the scalar models'. Measured: ≤ 9e-12 on these signals (MTVV at 2 kHz, where
/// the Wk high pass's poles sit closest to z = 1 and amplify rounding most).
const FUSED_REL_TOL: f64 = 1e-10;

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= FUSED_REL_TOL * want.abs().max(f64::MIN_POSITIVE)
}

/// Worst relative difference of the fused build's filter outputs seen by the tests.
static WORST: std::sync::Mutex<f64> = std::sync::Mutex::new(0.0);

/// `got == want`, with the filter outputs only `close` when `fused`.
fn assert_variant(got: &SegmentVariant, want: &SegmentVariant, fused: bool, what: &str) {
    if !fused {
        assert_eq!(got, want, "{what}");
        return;
    }
    assert_eq!(got.fatigue, want.fatigue, "{what}: fatigue");
    assert_eq!(got.spring_force_min_n, want.spring_force_min_n, "{what}");
    assert_eq!(got.spring_force_max_n, want.spring_force_max_n, "{what}");
    let (g, w) = (&got.ride, &want.ride);
    assert_eq!(g.duration_s, w.duration_s, "{what}");
    assert_eq!(g.comfort, w.comfort, "{what}");
    for (name, g, w) in [
        ("a_w", g.aw_mps2, w.aw_mps2),
        ("VDV", g.vdv_mps175, w.vdv_mps175),
        ("MTVV", g.mtvv_mps2, w.mtvv_mps2),
        ("crest factor", g.crest_factor, w.crest_factor),
        ("peak", g.peak_weighted_mps2, w.peak_weighted_mps2),
        ("band a_w", got.aw_band_mps2, want.aw_band_mps2),
    ] {
        assert!(close(g, w), "{what}: {name} {g} vs {w}");
        let mut worst = WORST.lock().unwrap();
        *worst = worst.max((g - w).abs() / w.abs().max(f64::MIN_POSITIVE));
    }
}

/// The scalar models of one variant over one segment.
struct Reference {
    car: QuarterCar,
    ride: RideEvaluator,
    band: BandEvaluator,
    fatigue: SpringFatigue,
    min: f64,
    max: f64,
}

impl Reference {
    fn new(p: &QuarterCarParams, f: &FatigueParams, w: Weighting, fs: f64) -> Self {
        Self {
            car: QuarterCar::new(p, fs).unwrap(),
            ride: RideEvaluator::new(w, fs).unwrap(),
            band: BandEvaluator::new(w, fs).unwrap(),
            fatigue: SpringFatigue::new(f).unwrap(),
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }

    fn push(&mut self, a: f64) {
        let o = self.car.push(a);
        self.ride.push(o.sprung_accel_mps2);
        self.band.push(o.sprung_accel_mps2);
        self.fatigue.push(o.spring_force_n);
        self.min = self.min.min(o.spring_force_n);
        self.max = self.max.max(o.spring_force_n);
    }

    fn result(&self, residue: ResidueMode) -> SegmentVariant {
        SegmentVariant {
            ride: self.ride.summary(),
            aw_band_mps2: self.band.summary().aw_mps2,
            fatigue: self.fatigue.summary(residue),
            spring_force_min_n: self.min,
            spring_force_max_n: self.max,
        }
    }
}

/// Runs sweep and references over `x`, starting segments at `starts` (sample indices), with
/// samples before the first start outside any segment; compares at every segment end.
fn compare(
    portable: bool,
    cars: &[QuarterCarParams],
    fat: &FatigueParams,
    w: Weighting,
    fs: f64,
    x: &[f64],
    starts: &[usize],
) -> usize {
    let mut sweep = Sweep::new(cars, fat, w, fs).unwrap();
    if portable {
        sweep = sweep.portable();
    }
    let fused = sweep.fused();
    let mut drive: Vec<(QuarterCar, SpringFatigue)> = cars
        .iter()
        .map(|p| {
            (
                QuarterCar::new(p, fs).unwrap(),
                SpringFatigue::new(fat).unwrap(),
            )
        })
        .collect();
    let mut refs: Option<Vec<Reference>> = None;
    let mut compared = 0;
    let mut check = |sweep: &mut Sweep, refs: &Option<Vec<Reference>>| {
        if let Some(r) = refs {
            for residue in [ResidueMode::Half, ResidueMode::Repeat] {
                let got = sweep.segment(residue);
                for (i, (g, r)) in got.iter().zip(r).enumerate() {
                    let what = format!("variant {i}, {residue:?}");
                    assert_variant(g, &r.result(residue), fused, &what);
                }
            }
            compared += 1;
        }
    };
    for (i, &a) in x.iter().enumerate() {
        if starts.contains(&i) {
            check(&mut sweep, &refs);
            sweep.start_segment();
            refs = Some(cars.iter().map(|p| Reference::new(p, fat, w, fs)).collect());
        }
        sweep.push(a, refs.is_some());
        if let Some(r) = refs.as_mut() {
            r.iter_mut().for_each(|r| r.push(a));
        }
        for (car, f) in &mut drive {
            f.push(car.push(a).spring_force_n);
        }
    }
    check(&mut sweep, &refs);
    for residue in [ResidueMode::Half, ResidueMode::Repeat] {
        let got = sweep.drive(residue);
        for (i, (g, (_, f))) in got.iter().zip(&drive).enumerate() {
            assert_eq!(*g, f.summary(residue), "drive variant {i}");
            assert!(g.cycles > 10.0, "the signal must exercise the counter");
        }
    }
    compared
}

fn variants(ks: &[f64], f: impl Fn(&mut QuarterCarParams)) -> Vec<QuarterCarParams> {
    ks.iter()
        .map(|&k| {
            let mut p = QuarterCarParams::with_stiffness(k);
            f(&mut p);
            p
        })
        .collect()
}

#[test]
fn ten_variants_equal_the_scalar_models_across_segments() {
    let fs = 1000.0;
    let x = signal(40_000, fs, 1);
    let ks: Vec<f64> = (0..10).map(|i| 14.0 + 2.0 * i as f64).collect();
    let cars = variants(&ks, |_| {});
    // Both builds of the hot loop (AVX2 + FMA where the CPU has it, and the portable one).
    for portable in [false, true] {
        let n = compare(
            portable,
            &cars,
            &FatigueParams::default(),
            Weighting::Wk,
            fs,
            &x,
            &[1500, 12_000, 12_001, 30_000],
        );
        assert_eq!(n, 4);
    }
    eprintln!(
        "fused build: worst relative difference of the filter outputs {:.1e}",
        *WORST.lock().unwrap()
    );
}

#[test]
fn options_and_rates_equal_the_scalar_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (case, (fs, w, hold)) in [
        (1000.0, Weighting::Wd, Hold::Zoh),
        (500.0, Weighting::Wf, Hold::Foh),
        (2000.0, Weighting::Wk, Hold::Foh),
        (200.0, Weighting::Wk, Hold::Zoh),
    ]
    .into_iter()
    .enumerate()
    {
        let x = signal((fs * 25.0) as usize, fs, 10 + case as u64);
        let n_var = [1, 3, 5, 8][case];
        let ks: Vec<f64> = (0..n_var).map(|_| rng.random_range(10.0..40.0)).collect();
        let cars = variants(&ks, |p| {
            p.hold = hold;
            p.include_preload = case % 2 == 0;
            p.motion_ratio = 1.0 + 0.2 * case as f64;
            p.damping_ns_per_m = [15_564.0, 1_556.4, 3_000.0, 15_564.0][case];
        });
        let fat = FatigueParams {
            hysteresis_n: [20.0, 0.0, 5.0, 50.0][case],
            ..FatigueParams::default()
        };
        let starts = [0, (fs * 10.0) as usize, (fs * 10.0) as usize + 3];
        compare(case == 3, &cars, &fat, w, fs, &x, &starts);
    }
}
