//! The vectorised sweep against the scalar models it stands for: every variant's segment
//! results and whole-drive fatigue must equal those of `QuarterCar` → `RideEvaluator`,
//! `BandEvaluator`, `SpringFatigue` run one variant at a time (the reference), bit for bit —
//! except the ride and band measures of the AVX2 + FMA build, whose fused filter arithmetic
//! rounds differently: those must agree within [`FUSED_REL_TOL`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springride::fatigue::{FatigueParams, SpringFatigue};
use springride::iso2631::{BandEvaluator, RideEvaluator, Weighting};
use springride::quarter_car::{Hold, QuarterCar, QuarterCarParams, PAPER_DAMPING_NS_PER_M};
use springride::rainflow::ResidueMode;
use springride::sweep::{SegmentVariant, Sweep, Travel, DEFAULT_TRAVEL_LIMIT_MM};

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

/// The sweep's travel against the reference's: all exact but the r.m.s., whose square sum the
/// sweep accumulates in compensated blocks and the reference plainly.
fn assert_travel(got: &Travel, want: &Travel, what: &str) {
    let rms = (got.deflection_rms_m - want.deflection_rms_m).abs();
    assert!(
        rms <= 1e-12 * want.deflection_rms_m,
        "{what}: {got:?} vs {want:?}"
    );
    let same = Travel {
        deflection_rms_m: want.deflection_rms_m,
        ..*got
    };
    assert_eq!(same, *want, "{what}: travel");
}

/// `got == want`, with the filter outputs only `close` when `fused`.
fn assert_variant(got: &SegmentVariant, want: &SegmentVariant, fused: bool, what: &str) {
    assert_travel(&got.travel, &want.travel, what);
    let got = &SegmentVariant {
        travel: want.travel,
        ..got.clone()
    };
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
    travel: TravelReference,
}

/// Suspension travel by brute force: every deflection kept, contacts counted by their
/// definition (a sample beyond `L − sag` whose predecessor, or the segment start, was not).
struct TravelReference {
    sag_m: f64,
    threshold_m: f64,
    deflections: Vec<f64>,
}

impl TravelReference {
    fn new(p: &QuarterCarParams, travel_limit_mm: f64) -> Self {
        let sag_m = p.sprung_mass_kg * 9.80665 / (p.stiffness_n_per_mm * 1e3);
        Self {
            sag_m,
            threshold_m: travel_limit_mm * 1e-3 - sag_m,
            deflections: Vec::new(),
        }
    }

    fn result(&self) -> Travel {
        let d = &self.deflections;
        let mut contacts = 0;
        for i in 0..d.len() {
            let before = i > 0 && d[i - 1] > self.threshold_m;
            if d[i] > self.threshold_m && !before {
                contacts += 1;
            }
        }
        Travel {
            static_sag_m: self.sag_m,
            deflection_min_m: d.iter().copied().fold(f64::INFINITY, f64::min),
            deflection_max_m: d.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            deflection_rms_m: if d.is_empty() {
                0.0
            } else {
                (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
            },
            bump_stop_contacts: contacts,
        }
    }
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
            travel: TravelReference::new(p, DEFAULT_TRAVEL_LIMIT_MM),
        }
    }

    fn push(&mut self, a: f64) {
        let o = self.car.push(a);
        self.ride.push(o.sprung_accel_mps2);
        self.band.push(o.sprung_accel_mps2);
        self.fatigue.push(o.spring_force_n);
        self.min = self.min.min(o.spring_force_n);
        self.max = self.max.max(o.spring_force_n);
        self.travel.deflections.push(o.deflection_m);
    }

    fn result(&self, residue: ResidueMode) -> SegmentVariant {
        SegmentVariant {
            ride: self.ride.summary(),
            aw_band_mps2: self.band.summary().aw_mps2,
            fatigue: self.fatigue.summary(residue),
            spring_force_min_n: self.min,
            spring_force_max_n: self.max,
            travel: self.travel.result(),
            // The spectra are off here (their sweep-vs-scalar test is in core's spectra.rs).
            levels: None,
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
            // The paper's printed damper unless `f` sets another (these tests predate the
            // corrected default and keep their cases).
            let mut p = QuarterCarParams {
                damping_ns_per_m: PAPER_DAMPING_NS_PER_M,
                ..QuarterCarParams::with_stiffness(k)
            };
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

/// Runs `sweep` over `x` with segments starting at `starts`; the results at each segment end
/// (both residue modes) and the drive at the end.
fn run(mut sweep: Sweep, x: &[f64], starts: &[usize]) -> (Vec<Vec<SegmentVariant>>, Vec<String>) {
    let mut segments = Vec::new();
    let mut in_segment = false;
    for (i, &a) in x.iter().enumerate() {
        if starts.contains(&i) {
            if in_segment {
                segments.push(sweep.segment(ResidueMode::Half));
                segments.push(sweep.segment(ResidueMode::Repeat));
            }
            sweep.start_segment();
            in_segment = true;
        }
        sweep.push(a, in_segment);
    }
    segments.push(sweep.segment(ResidueMode::Half));
    segments.push(sweep.segment(ResidueMode::Repeat));
    // The drive summaries hold f64s only: compared through their exact Debug text.
    let drive = [ResidueMode::Half, ResidueMode::Repeat]
        .iter()
        .flat_map(|&r| sweep.drive(r))
        .map(|d| format!("{d:?}"))
        .collect();
    (segments, drive)
}

/// A spring × damper grid: `ks` outer, `cs` inner.
fn grid(ks: &[f64], cs: &[f64]) -> Vec<QuarterCarParams> {
    ks.iter()
        .flat_map(|&k| {
            cs.iter().map(move |&c| QuarterCarParams {
                damping_ns_per_m: c,
                ..QuarterCarParams::with_stiffness(k)
            })
        })
        .collect()
}

/// Variant `i` of every result set.
fn variant(r: &(Vec<Vec<SegmentVariant>>, Vec<String>), i: usize, n: usize) -> Vec<String> {
    let seg = r.0.iter().map(|s| format!("{:?}", s[i]));
    let drive = r.1.iter().skip(i).step_by(n).cloned();
    seg.chain(drive).collect()
}

fn build(cars: &[QuarterCarParams], fs: f64, portable: bool) -> Sweep {
    let s = Sweep::new(cars, &FatigueParams::default(), Weighting::Wk, fs).unwrap();
    if portable {
        s.portable()
    } else {
        s
    }
}

#[test]
fn every_spring_damper_variant_equals_its_single_variant_sweep() {
    let fs = 1000.0;
    let x = signal(20_000, fs, 3);
    let starts = [0, 7_000, 7_001];
    let cars = grid(&[14.0, 17.5, 23.0, 28.0, 32.0], &[800.0, 1_556.4, 15_564.0]);
    for portable in [false, true] {
        let all = run(build(&cars, fs, portable), &x, &starts);
        for (i, p) in cars.iter().enumerate() {
            let one = run(build(std::slice::from_ref(p), fs, portable), &x, &starts);
            assert_eq!(
                variant(&all, i, cars.len()),
                variant(&one, 0, 1),
                "k = {}, c = {}, portable {portable}",
                p.stiffness_n_per_mm,
                p.damping_ns_per_m
            );
        }
        // The dampers matter: the same spring with another damper gives another a_w.
        let aw = |v: usize| all.0[0][v].ride.aw_mps2;
        assert!(aw(0) != aw(1) && aw(1) != aw(2));
    }
}

#[test]
fn a_200_variant_grid_equals_the_10_variant_runs_it_contains() {
    let fs = 1000.0;
    let x = signal(30_000, fs, 4);
    let starts = [1_000, 16_000];
    let ks: Vec<f64> = (0..20).map(|i| 12.0 + 1.5 * i as f64).collect();
    let cs: Vec<f64> = (0..10).map(|i| 600.0 + 400.0 * i as f64).collect();
    // Damper outer here, so each 10-variant run is 10 consecutive stiffnesses at one damper.
    let cars: Vec<QuarterCarParams> = cs
        .iter()
        .flat_map(|&c| {
            ks.iter().map(move |&k| QuarterCarParams {
                damping_ns_per_m: c,
                ..QuarterCarParams::with_stiffness(k)
            })
        })
        .collect();
    assert_eq!(cars.len(), 200);
    for portable in [false, true] {
        let all = run(build(&cars, fs, portable), &x, &starts);
        for (r, run_cars) in cars.chunks(10).enumerate() {
            let part = run(build(run_cars, fs, portable), &x, &starts);
            for j in 0..10 {
                assert_eq!(
                    variant(&all, 10 * r + j, 200),
                    variant(&part, j, 10),
                    "run {r}, variant {j}, portable {portable}"
                );
            }
        }
        for i in [0, 37, 199] {
            let one = run(build(&cars[i..=i], fs, portable), &x, &starts);
            assert_eq!(variant(&all, i, 200), variant(&one, 0, 1), "variant {i}");
        }
    }
}

/// Static sag against `m·g/k`, and a constant input from rest against the static solution: an
/// overdamped car's deflection rises without overshoot to `m·a/k`.
#[test]
fn sag_and_static_deflection_match_the_closed_form() {
    let fs = 1000.0;
    let ks = [14.0, 20.0, 32.0];
    let cars = variants(&ks, |p| p.damping_ns_per_m = 15_564.0);
    let mut sweep = Sweep::new(&cars, &FatigueParams::default(), Weighting::Wk, fs).unwrap();
    sweep.start_segment();
    let a = 1.5;
    for _ in 0..120_000 {
        sweep.push(a, true);
    }
    for (v, &k) in sweep.segment(ResidueMode::Half).iter().zip(&ks) {
        let t = v.travel;
        let k_n_per_m = k * 1e3;
        assert_eq!(t.static_sag_m, 350.0 * 9.80665 / k_n_per_m);
        let want = 350.0 * a / k_n_per_m;
        assert!((t.deflection_max_m / want - 1.0).abs() < 1e-9, "{k}: {t:?}");
        assert_eq!(t.deflection_min_m, 0.0, "{k}: at rest at the first sample");
        // Spring force at rest = k·sag (the preload) and at the end k·(sag + m·a/k).
        let f = v.spring_force_max_n;
        assert!((f / (k_n_per_m * (t.static_sag_m + want)) - 1.0).abs() < 1e-9);
    }
}

/// Harmonic base excitation `ÿ = A·sin ωt` (base amplitude `Y = A/ω²`): in steady state the
/// deflection's amplitude is `Z = Y·r²/√((1 − r²)² + (2ζr)²)`, its r.m.s. `Z/√2`. A segment's
/// car starts at rest, so the amplitude ramps in (raised cosine over `T`, slow against the
/// car's decay) and then holds for `H`: the extremes are `±Z`, and the mean square is
/// `Z²/2·(H + 3T/8)/(H + T)` (`∫₀ᵀ e² dt = 3T/8` for the ramp `e`).
#[test]
fn deflection_matches_the_harmonic_steady_state() {
    let fs = 1000.0;
    let cars = grid(&[14.0, 20.0, 32.0], &[1_556.4, 4_000.0]);
    let (ramp_s, hold_s) = (30.0, 1000.0);
    for f_hz in [0.6, 1.2, 2.5] {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let amp = 2.0;
        let y = amp / (w * w);
        let mut sweep = Sweep::new(&cars, &FatigueParams::default(), Weighting::Wk, fs).unwrap();
        sweep.start_segment();
        for i in 0..((ramp_s + hold_s) * fs) as usize {
            let t = i as f64 / fs;
            let e = if t < ramp_s {
                0.5 * (1.0 - (std::f64::consts::PI * t / ramp_s).cos())
            } else {
                1.0
            };
            sweep.push(e * amp * (w * t).sin(), true);
        }
        for (v, p) in sweep.segment(ResidueMode::Half).iter().zip(&cars) {
            let k = p.stiffness_n_per_mm * 1e3;
            let wn = (k / p.sprung_mass_kg).sqrt();
            let zeta = p.damping_ns_per_m / (2.0 * (k * p.sprung_mass_kg).sqrt());
            let r = w / wn;
            let z = y * r * r / ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt();
            let rms = z / 2f64.sqrt() * ((hold_s + 0.375 * ramp_s) / (hold_s + ramp_s)).sqrt();
            let t = v.travel;
            let what = format!("f {f_hz} Hz, k {k}, zeta {zeta:.3}: {t:?} vs amplitude {z}");
            // FOH hold (sinc² ≈ 1 − 2e-5 at 2.5 Hz), peak sampling (≤ 3e-5); the r.m.s. also
            // the ramp's lag against the quasi-static `e·Z` (near resonance, a few 1e-4).
            assert!((t.deflection_max_m / z - 1.0).abs() < 2e-4, "{what}");
            assert!((-t.deflection_min_m / z - 1.0).abs() < 2e-4, "{what}");
            let rel = (t.deflection_rms_m / rms - 1.0).abs();
            assert!(rel < 1e-3, "{what}: r.m.s. {rms}, off by {rel:e}");
        }
    }
}

/// Bump-stop contacts on bumps of growing height against the brute-force count, for limits
/// that give none, some and many contacts.
#[test]
fn bump_stop_contacts_match_a_brute_force_count() {
    let fs = 1000.0;
    // Half-sine acceleration pulses (0.2 s, 1 … 10.5 m/s²) every 3 s, each followed by its
    // opposite (a bump and its drop), and a little noise.
    let n = 60_000;
    let noise = signal(n, fs, 9);
    let x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            let (k, tau) = ((t / 3.0) as usize, t % 3.0);
            let height = 1.0 + 0.5 * k as f64;
            let pulse = |t0: f64| {
                if (t0..t0 + 0.2).contains(&tau) {
                    (std::f64::consts::PI * (tau - t0) / 0.2).sin()
                } else {
                    0.0
                }
            };
            height * (pulse(0.5) - pulse(0.7)) + 0.05 * noise[i]
        })
        .collect();
    let cars = variants(&[14.0, 18.0, 24.0, 32.0, 40.0], |p| {
        p.damping_ns_per_m = 1_556.4;
    });
    let mut counts = Vec::new();
    for limit_mm in [200.0, 260.0, 300.0, 1000.0] {
        let mut sweep = Sweep::new(&cars, &FatigueParams::default(), Weighting::Wk, fs)
            .unwrap()
            .with_travel_limit_mm(limit_mm);
        let mut refs: Vec<(QuarterCar, TravelReference)> = cars
            .iter()
            .map(|p| {
                (
                    QuarterCar::new(p, fs).unwrap(),
                    TravelReference::new(p, limit_mm),
                )
            })
            .collect();
        sweep.start_segment();
        for &a in &x {
            sweep.push(a, true);
            for (car, t) in &mut refs {
                t.deflections.push(car.push(a).deflection_m);
            }
        }
        for (i, (v, (_, t))) in sweep
            .segment(ResidueMode::Half)
            .iter()
            .zip(&refs)
            .enumerate()
        {
            let want = t.result();
            assert_travel(
                &v.travel,
                &want,
                &format!("limit {limit_mm} mm, variant {i}"),
            );
            counts.push(want.bump_stop_contacts);
        }
    }
    // The case covers none, a few and many contacts, and a car resting on its bump stop
    // (14 N/mm: sag 245 mm > 200 mm) counts a contact from the first sample.
    assert!(counts[0] >= 1, "{counts:?}");
    assert!(counts.contains(&0), "{counts:?}");
    assert!(counts.iter().any(|&c| (2..10).contains(&c)), "{counts:?}");
    assert!(counts.iter().any(|&c| c >= 10), "{counts:?}");
}
