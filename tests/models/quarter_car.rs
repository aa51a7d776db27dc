//! Quarter-car models against closed-form references written here: the complex frequency
//! response of the continuous ODEs (and its exact sampled-FOH version), and the closed-form
//! step responses.

use std::f64::consts::PI;

use springride::quarter_car::{
    Hold, QuarterCar, QuarterCar2Dof, QuarterCar2DofParams, QuarterCarParams,
    LIKELY_INTENDED_DAMPING_NS_PER_M, PAPER_DAMPING_NS_PER_M, STANDARD_GRAVITY_MPS2,
};

#[derive(Clone, Copy, Debug)]
struct C(f64, f64);
impl C {
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    fn sub(self, o: C) -> C {
        C(self.0 - o.0, self.1 - o.1)
    }
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn scale(self, s: f64) -> C {
        C(self.0 * s, self.1 * s)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        C(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
}

/// 1-DOF: response of (z, a_s) to a_u = e^{jωt}: Z = −1/(k/m − ω² + jωc/m), A_s = 1 − ω² Z.
fn h_1dof(p: &QuarterCarParams, f_hz: f64) -> (C, C) {
    let w = 2.0 * PI * f_hz;
    let m = p.sprung_mass_kg;
    let den = C(
        p.stiffness_n_per_m() / m - w * w,
        w * p.damping_ns_per_m / m,
    );
    let z = C(-1.0, 0.0).div(den);
    let a_s = C(1.0, 0.0).add(z.scale(-w * w));
    (z, a_s)
}

fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        (PI * x).sin() / (PI * x)
    }
}

/// Exact response of the sampled system when the continuous input is the linear (triangle)
/// interpolation of the samples of e^{jωt}: H_d(f) = Σ_k H(f − k fs) sinc²((f − k fs)/fs).
fn h_1dof_foh_sampled(p: &QuarterCarParams, f_hz: f64, fs: f64) -> (C, C) {
    let mut z = C(0.0, 0.0);
    let mut a = C(0.0, 0.0);
    for k in -20_000i64..=20_000 {
        let fk = f_hz - k as f64 * fs;
        let s2 = sinc(fk / fs).powi(2);
        let (hz, ha) = h_1dof(p, fk);
        z = z.add(hz.scale(s2));
        a = a.add(ha.scale(s2));
    }
    (z, a)
}

/// Least-squares fit y ≈ a sin(ωt) + b cos(ωt) + c over the samples; returns the complex
/// amplitude a + jb relative to an input sin(ωt) (i.e. response = Im(H e^{jωt})).
fn fit_phasor(y: &[f64], t0_index: usize, f_hz: f64, fs: f64) -> C {
    let w = 2.0 * PI * f_hz;
    let mut ata = [[0.0f64; 3]; 3];
    let mut aty = [0.0f64; 3];
    for (i, &yi) in y.iter().enumerate() {
        let t = (t0_index + i) as f64 / fs;
        let r = [(w * t).sin(), (w * t).cos(), 1.0];
        for a in 0..3 {
            aty[a] += r[a] * yi;
            for b in 0..3 {
                ata[a][b] += r[a] * r[b];
            }
        }
    }
    // Solve 3x3 by Cramer's rule.
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&ata);
    let mut sol = [0.0; 3];
    for (c, s) in sol.iter_mut().enumerate() {
        let mut m = ata;
        for r in 0..3 {
            m[r][c] = aty[r];
        }
        *s = det(&m) / d;
    }
    // Im((X + jY)(cos + j sin)) = X sin + Y cos  →  H = a + j b.
    C(sol[0], sol[1])
}

/// Runs the 1-DOF model on sin(2πft), discards `settle_s`, fits over an integer number of
/// periods (at least 4 s) and returns the measured (deflection, force, a_s) phasors.
fn measure_1dof(p: &QuarterCarParams, f_hz: f64, fs: f64, settle_s: f64) -> (C, C, C) {
    let mut qc = QuarterCar::new(p, fs).unwrap();
    let settle = (settle_s * fs) as usize;
    let periods = (4.0 * f_hz).ceil().max(4.0);
    let n = (periods / f_hz * fs).round() as usize;
    let (mut d, mut fo, mut a) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..settle + n {
        let u = (2.0 * PI * f_hz * i as f64 / fs).sin();
        let o = qc.push(u);
        if i >= settle {
            d.push(o.deflection_m);
            fo.push(o.spring_force_n);
            a.push(o.sprung_accel_mps2);
        }
    }
    (
        fit_phasor(&d, settle, f_hz, fs),
        fit_phasor(&fo, settle, f_hz, fs),
        fit_phasor(&a, settle, f_hz, fs),
    )
}

fn rel_err(got: C, want: C) -> f64 {
    got.sub(want).abs() / want.abs()
}

fn damped(c: f64) -> QuarterCarParams {
    QuarterCarParams {
        damping_ns_per_m: c,
        ..Default::default()
    }
}

#[test]
fn foh_harmonic_response_matches_continuous_transmissibility() {
    // Paper damper (ζ ≈ 2.9, slow pole τ ≈ 0.75 s) and the intended one (ζ ≈ 0.29).
    for c in [15_564.0, LIKELY_INTENDED_DAMPING_NS_PER_M] {
        let p = damped(c);
        let fn_hz = p.natural_frequency_hz();
        for f in [0.5, 1.0, fn_hz, 5.0] {
            let (d, force, a_s) = measure_1dof(&p, f, 1000.0, 40.0);
            let (hz, ha) = h_1dof(&p, f);
            let k = p.stiffness_n_per_m();
            // deflection = −z; force = −k z + preload (preload is the fitted offset, not phasor).
            let e_d = rel_err(d, hz.scale(-1.0));
            let e_f = rel_err(force, hz.scale(-k));
            let e_a = rel_err(a_s, ha);
            assert!(
                e_d < 1e-3 && e_f < 1e-3 && e_a < 1e-3,
                "c={c} f={f}: {e_d} {e_f} {e_a}"
            );
        }
    }
}

#[test]
fn foh_20hz_matches_continuous_at_10khz_and_hold_corrected_reference_at_1khz() {
    // The paper's printed damper (ζ ≈ 2.9), given explicitly: the tolerances are for it.
    let p = damped(PAPER_DAMPING_NS_PER_M);
    // At 10 kHz the triangle-hold attenuation sinc²(0.002) is 1.3e-5: continuous H within 0.1 %.
    let (d, _, a_s) = measure_1dof(&p, 20.0, 10_000.0, 10.0);
    let (hz, ha) = h_1dof(&p, 20.0);
    assert!(rel_err(d, hz.scale(-1.0)) < 1e-3);
    assert!(rel_err(a_s, ha) < 1e-3);
    // At 1 kHz the hold itself changes the response by ~0.13 % (deflection) / ~0.4 % (a_s);
    // the model must equal the exact sampled response of the triangle-held input.
    let (d, _, a_s) = measure_1dof(&p, 20.0, 1000.0, 10.0);
    let (hzd, had) = h_1dof_foh_sampled(&p, 20.0, 1000.0);
    assert!(
        rel_err(d, hzd.scale(-1.0)) < 1e-5,
        "{}",
        rel_err(d, hzd.scale(-1.0))
    );
    assert!(rel_err(a_s, had) < 1e-5, "{}", rel_err(a_s, had));
    // ...and differ from the continuous response by the predicted hold effect (not more).
    let hold_effect = rel_err(hzd.scale(-1.0), hz.scale(-1.0));
    assert!(hold_effect > 1e-3 && hold_effect < 2e-3, "{hold_effect}");
}

/// Closed-form z(t), ż(t) for m z̈ + c ż + k z = −m a0, z(0) = ż(0) = 0, t ≥ 0.
fn step_closed_form(p: &QuarterCarParams, a0: f64, t: f64) -> (f64, f64) {
    let m = p.sprung_mass_kg;
    let k = p.stiffness_n_per_m();
    let c = p.damping_ns_per_m;
    let wn = (k / m).sqrt();
    let zeta = c / (2.0 * (k * m).sqrt());
    let z_inf = -m * a0 / k;
    if zeta > 1.0 {
        let r = (zeta * zeta - 1.0).sqrt();
        let s1 = wn * (-zeta + r);
        let s2 = wn * (-zeta - r);
        let z = z_inf * (1.0 + (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s1 - s2));
        let v = z_inf * s1 * s2 * ((s1 * t).exp() - (s2 * t).exp()) / (s1 - s2);
        (z, v)
    } else {
        let sg = zeta * wn;
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let e = (-sg * t).exp();
        let z = z_inf * (1.0 - e * ((wd * t).cos() + sg / wd * (wd * t).sin()));
        let v = z_inf * e * (wn * wn / wd) * (wd * t).sin();
        (z, v)
    }
}

fn check_step(p: &QuarterCarParams, fs: f64, step_at: usize) {
    let a0 = 3.0;
    let mut qc = QuarterCar::new(p, fs).unwrap();
    let k = p.stiffness_n_per_m();
    let m = p.sprung_mass_kg;
    let scale = m * a0 / k; // static deflection
    let mut max_err: f64 = 0.0;
    let mut max_err_a: f64 = 0.0;
    for i in 0..(5.0 * fs) as usize {
        let u = if i >= step_at { a0 } else { 0.0 };
        let o = qc.push(u);
        let t = (i as f64 - step_at as f64) / fs;
        let (z, v) = if t >= 0.0 {
            step_closed_form(p, a0, t)
        } else {
            (0.0, 0.0)
        };
        max_err = max_err.max((o.deflection_m + z).abs() / scale);
        let preload = m * STANDARD_GRAVITY_MPS2;
        assert!((o.spring_force_n - (-k * z + preload)).abs() < 1e-9 * k * scale + 1e-6);
        max_err_a = max_err_a
            .max((o.sprung_accel_mps2 - (-(k * z + p.damping_ns_per_m * v) / m)).abs() / a0);
    }
    assert!(max_err < 1e-10, "deflection error {max_err}");
    assert!(max_err_a < 1e-9, "a_s error {max_err_a}");
}

#[test]
fn step_response_matches_closed_form_overdamped_and_underdamped() {
    for c in [15_564.0, LIKELY_INTENDED_DAMPING_NS_PER_M] {
        for hold in [Hold::Foh, Hold::Zoh] {
            let p = QuarterCarParams { hold, ..damped(c) };
            // A step at the first sample is a true step at t = 0 under both holds.
            check_step(&p, 1000.0, 0);
            check_step(&p, 250.0, 0);
        }
    }
}

#[test]
fn zoh_is_exact_for_a_step_at_any_sample_foh_is_not() {
    // Under ZOH, u[k] = 0 for k < 10 and a0 afterwards is exactly a continuous step at t = 10 T.
    for c in [15_564.0, LIKELY_INTENDED_DAMPING_NS_PER_M] {
        let p = QuarterCarParams {
            hold: Hold::Zoh,
            ..damped(c)
        };
        check_step(&p, 1000.0, 10);
    }
    // FOH sees a ramp over the sample before the step, so it must differ from the step solution
    // by a relative amount of order T·ω (here ~1e-3), proving the hold option is honoured.
    let p = damped(LIKELY_INTENDED_DAMPING_NS_PER_M);
    let mut qc = QuarterCar::new(&p, 1000.0).unwrap();
    let mut max_diff: f64 = 0.0;
    for i in 0..3000usize {
        let o = qc.push(if i >= 10 { 3.0 } else { 0.0 });
        if i >= 10 {
            let (z, _) = step_closed_form(&p, 3.0, (i - 10) as f64 / 1000.0);
            max_diff = max_diff.max((o.deflection_m + z).abs());
        }
    }
    let scale = 350.0 * 3.0 / 20_000.0;
    assert!(max_diff / scale > 1e-4, "{}", max_diff / scale);
}

#[test]
fn preload_option_only_shifts_the_force() {
    let with = damped(PAPER_DAMPING_NS_PER_M);
    let without = QuarterCarParams {
        include_preload: false,
        ..damped(PAPER_DAMPING_NS_PER_M)
    };
    let mut a = QuarterCar::new(&with, 1000.0).unwrap();
    let mut b = QuarterCar::new(&without, 1000.0).unwrap();
    for i in 0..2000 {
        let u = (i as f64 * 0.01).sin() * 4.0;
        let (oa, ob) = (a.push(u), b.push(u));
        assert!(
            (oa.spring_force_n - ob.spring_force_n - 350.0 * STANDARD_GRAVITY_MPS2).abs() < 1e-9
        );
        assert_eq!(oa.deflection_m, ob.deflection_m);
    }
}

/// 2-DOF: complex response to z_r = e^{jωt}.
fn h_2dof(p: &QuarterCar2DofParams, f_hz: f64) -> (C, C) {
    let w = 2.0 * PI * f_hz;
    let ks = p.stiffness_n_per_mm * 1e3;
    let jw = C(0.0, w);
    let cs = jw.scale(p.damping_ns_per_m).add(C(ks, 0.0)); // k_s + jω c_s
    let ct = jw
        .scale(p.tyre_damping_ns_per_m)
        .add(C(p.tyre_stiffness_n_per_m, 0.0));
    let a11 = C(-w * w * p.sprung_mass_kg, 0.0).add(cs);
    let a12 = cs.scale(-1.0);
    let a22 = C(-w * w * p.unsprung_mass_kg, 0.0).add(cs).add(ct);
    // [a11 a12; a12 a22] [Zs; Zu] = [0; ct]
    let det = a11.mul(a22).sub(a12.mul(a12));
    let zs = C(0.0, 0.0).sub(a12.mul(ct)).div(det);
    let zu = a11.mul(ct).div(det);
    (zs, zu)
}

#[test]
fn two_dof_harmonic_response_matches_analytic() {
    let fs = 10_000.0;
    for ct in [0.0, 100.0] {
        let p = QuarterCar2DofParams {
            tyre_damping_ns_per_m: ct,
            ..Default::default()
        };
        for f in [
            0.5,
            1.0,
            p.body_frequency_hz(),
            5.0,
            p.wheel_hop_frequency_hz(),
            20.0,
        ] {
            let mut car = QuarterCar2Dof::new(&p, fs).unwrap();
            let settle = (20.0 * fs) as usize;
            let periods = (4.0 * f).ceil().max(4.0);
            let n = (periods / f * fs).round() as usize;
            let (mut zs, mut zu, mut az, mut au) = (vec![], vec![], vec![], vec![]);
            for i in 0..settle + n {
                let r = 0.01 * (2.0 * PI * f * i as f64 / fs).sin();
                let o = car.push(r);
                if i >= settle {
                    zs.push(o.sprung_displacement_m / 0.01);
                    zu.push(o.unsprung_displacement_m / 0.01);
                    az.push(o.sprung_accel_mps2 / 0.01);
                    au.push(o.unsprung_accel_mps2 / 0.01);
                }
            }
            let (hs, hu) = h_2dof(&p, f);
            let w2 = -(2.0 * PI * f).powi(2);
            let e = [
                rel_err(fit_phasor(&zs, settle, f, fs), hs),
                rel_err(fit_phasor(&zu, settle, f, fs), hu),
                rel_err(fit_phasor(&az, settle, f, fs), hs.scale(w2)),
                rel_err(fit_phasor(&au, settle, f, fs), hu.scale(w2)),
            ];
            for (i, ei) in e.iter().enumerate() {
                // Accelerations with tyre damping use the left-limit road velocity: O(T) error.
                let tol = if ct > 0.0 && i == 3 { 5e-3 } else { 1e-3 };
                assert!(*ei < tol, "ct={ct} f={f} output {i}: rel err {ei}");
            }
        }
    }
}

#[test]
fn two_dof_at_1khz_wheel_hop_within_hold_effect() {
    // The synthetic road runs at 1 kHz: the unsprung response at wheel hop must still be
    // within the triangle-hold effect (sinc² ≈ 1 − 5e-4 at 12 Hz) plus 0.1 %.
    let p = QuarterCar2DofParams::default();
    let fs = 1000.0;
    let f = p.wheel_hop_frequency_hz();
    let mut car = QuarterCar2Dof::new(&p, fs).unwrap();
    let settle = 10_000;
    let n = (48.0 / f * fs).round() as usize;
    let mut au = vec![];
    for i in 0..settle + n {
        let o = car.push((2.0 * PI * f * i as f64 / fs).sin());
        if i >= settle {
            au.push(o.unsprung_accel_mps2);
        }
    }
    let (_, hu) = h_2dof(&p, f);
    let e = rel_err(
        fit_phasor(&au, settle, f, fs),
        hu.scale(-(2.0 * PI * f).powi(2)),
    );
    assert!(e < 2e-3, "{e}");
}
