//! Strain-life: life solve against the closed-form curves, Neuber solutions against their
//! defining equations, monotonicity, elastic limit.

use proptest::prelude::*;
use springride::rainflow::Cycle;
use springride::strain_life::{LifeModel, LocalModel, Material, StrainLife, StrainLifeError};

const MODELS: [LifeModel; 4] = [
    LifeModel::Swt,
    LifeModel::Morrow,
    LifeModel::CoffinManson,
    LifeModel::Basquin,
];

fn m() -> Material {
    Material::sae5160()
}

/// Ramberg–Osgood written independently: ε = σ/E + (σ/K')^(1/n').
fn ro_strain(sigma: f64) -> f64 {
    let m = m();
    sigma / m.youngs_modulus_mpa
        + (sigma / m.cyclic_strength_coeff_mpa).powf(1.0 / m.cyclic_hardening_exp)
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

#[test]
fn sae5160_is_table_1() {
    let m = m();
    assert_eq!(m.youngs_modulus_mpa, 207_000.0);
    assert_eq!(m.fatigue_strength_coeff_mpa, 2063.0);
    assert_eq!(m.fatigue_strength_exp, -0.08);
    assert_eq!(m.fatigue_ductility_coeff, 9.56);
    assert_eq!(m.fatigue_ductility_exp, -1.05);
    assert_eq!(m.cyclic_strength_coeff_mpa, 1940.0);
    assert_eq!(m.cyclic_hardening_exp, 0.05);
    assert_eq!(m.yield_strength_mpa, 1487.0);
    assert_eq!(m.ultimate_strength_mpa, 1584.0);
    assert!(m.validate().is_ok());
}

#[test]
fn invalid_material_names_the_field() {
    let mut bad = m();
    bad.fatigue_strength_exp = 0.08;
    let err = StrainLife::new(&bad, LifeModel::Swt, LocalModel::Neuber).unwrap_err();
    assert!(matches!(
        err,
        StrainLifeError::InvalidMaterial {
            field: "fatigue_strength_exp",
            ..
        }
    ));
    assert!(err.to_string().contains("fatigue_strength_exp"));
    let mut bad = m();
    bad.cyclic_hardening_exp = f64::NAN;
    assert!(bad.validate().is_err());
    let mut bad = m();
    bad.youngs_modulus_mpa = 0.0;
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("youngs_modulus_mpa"));
}

/// Nominal (S_max, S_min) that give exactly `n` cycles under the elastic local model, built
/// from the closed-form curves (σ = S, ε = S/E).
fn elastic_cycle_for_life(model: LifeModel, n: f64, mean: f64) -> (f64, f64) {
    let m = m();
    let (e, sf, b, ef, c) = (
        m.youngs_modulus_mpa,
        m.fatigue_strength_coeff_mpa,
        m.fatigue_strength_exp,
        m.fatigue_ductility_coeff,
        m.fatigue_ductility_exp,
    );
    let r = 2.0 * n;
    match model {
        LifeModel::CoffinManson => {
            let eps_a = sf / e * r.powf(b) + ef * r.powf(c);
            (mean + e * eps_a, mean - e * eps_a)
        }
        LifeModel::Morrow => {
            let eps_a = (sf - mean) / e * r.powf(b) + ef * r.powf(c);
            (mean + e * eps_a, mean - e * eps_a)
        }
        LifeModel::Basquin => {
            let sa = sf * r.powf(b);
            (mean + sa, mean - sa)
        }
        LifeModel::Swt => {
            // R = 0 (S_min = 0): σ_max = ΔS, ε_a = ΔS/(2E) → ΔS²/(2E) = P.
            let p = sf * sf / e * r.powf(2.0 * b) + sf * ef * r.powf(b + c);
            ((2.0 * e * p).sqrt(), 0.0)
        }
    }
}

#[test]
fn life_solve_inverts_closed_forms_elastic() {
    for model in MODELS {
        let sl = StrainLife::new(&m(), model, LocalModel::Elastic).unwrap();
        for k in 0..=22 {
            let n = 10f64.powf(1.0 + k as f64 * 0.5);
            for mean in [0.0, 300.0, -200.0] {
                let (smax, smin) = elastic_cycle_for_life(model, n, mean);
                let got = sl.cycles_to_failure(smax, smin);
                assert!(
                    rel(got, n) < 1e-9,
                    "{model:?} n={n:e} mean={mean}: got {got:e}"
                );
            }
        }
    }
}

#[test]
fn life_solve_satisfies_closed_forms_with_neuber() {
    let mm = m();
    let (e, sf, b, ef, c) = (
        mm.youngs_modulus_mpa,
        mm.fatigue_strength_coeff_mpa,
        mm.fatigue_strength_exp,
        mm.fatigue_ductility_coeff,
        mm.fatigue_ductility_exp,
    );
    for model in MODELS {
        let sl = StrainLife::new(&mm, model, LocalModel::Neuber).unwrap();
        for &(smax, smin) in &[
            (1400.0, 200.0),
            (1100.0, 900.0),
            (2500.0, -1500.0),
            (600.0, -600.0),
        ] {
            let n = sl.cycles_to_failure(smax, smin);
            assert!(n.is_finite() && n > 0.5, "{model:?} {smax} {smin}: {n}");
            let r = 2.0 * n;
            let (sigma_max, _) = sl.neuber_cyclic(smax);
            let (dsigma, deps) = sl.neuber_masing(smax - smin);
            let (sa, ea) = (dsigma / 2.0, deps / 2.0);
            let (lhs, rhs) = match model {
                LifeModel::Swt => (
                    sigma_max * ea,
                    sf * sf / e * r.powf(2.0 * b) + sf * ef * r.powf(b + c),
                ),
                LifeModel::Morrow => (ea, (sf - (sigma_max - sa)) / e * r.powf(b) + ef * r.powf(c)),
                LifeModel::CoffinManson => (ea, sf / e * r.powf(b) + ef * r.powf(c)),
                LifeModel::Basquin => (sa, sf * r.powf(b)),
            };
            assert!(
                rel(lhs, rhs) < 1e-10,
                "{model:?} {smax} {smin}: {lhs} vs {rhs}"
            );
        }
    }
}

#[test]
fn neuber_solutions_satisfy_their_equations() {
    let mm = m();
    let e = mm.youngs_modulus_mpa;
    let sl = StrainLife::new(&mm, LifeModel::Swt, LocalModel::Neuber).unwrap();
    for k in 0..=60 {
        let s = 10f64.powf(0.5 + k as f64 * 0.05); // 3 MPa … 3.2 GPa
        for s in [s, -s] {
            let (sigma, eps) = sl.neuber_cyclic(s);
            assert!(rel(sigma * eps, s * s / e) < 1e-10, "S={s}");
            assert!(
                rel(eps, ro_strain(sigma.abs()).copysign(s)) < 1e-10,
                "S={s}: ε off curve"
            );
            assert!(
                sigma.abs() <= s.abs() * (1.0 + 1e-15),
                "Neuber σ never exceeds S"
            );
            assert_eq!(sigma.signum(), s.signum());
        }
        let (ds, de) = sl.neuber_masing(s);
        assert!(rel(ds * de, s * s / e) < 1e-10);
        // Masing: Δε = Δσ/E + 2(Δσ/2K')^(1/n'), written out.
        let loop_eps = ds / e
            + 2.0 * (ds / (2.0 * mm.cyclic_strength_coeff_mpa)).powf(1.0 / mm.cyclic_hardening_exp);
        assert!(rel(de, loop_eps) < 1e-10, "ΔS={s}");
    }
    assert_eq!(sl.neuber_cyclic(0.0), (0.0, 0.0));
}

#[test]
fn elastic_limit_small_stress() {
    let mm = m();
    let sl = StrainLife::new(&mm, LifeModel::Swt, LocalModel::Neuber).unwrap();
    for s in [1.0, 10.0, 100.0, 500.0] {
        let (sigma, eps) = sl.neuber_cyclic(s);
        assert!(rel(sigma, s) < 1e-9, "S={s}: σ={sigma}");
        assert!(rel(eps, s / mm.youngs_modulus_mpa) < 1e-9);
    }
    // Well above the cyclic yield, plasticity lowers σ clearly below S.
    let (sigma, _) = sl.neuber_cyclic(2000.0);
    assert!(sigma < 1700.0 && sigma > 1300.0, "σ={sigma}");
    // Elastic local model = identity.
    let el = StrainLife::new(&mm, LifeModel::Swt, LocalModel::Elastic).unwrap();
    assert!(el.cycles_to_failure(1400.0, 200.0) > sl.cycles_to_failure(2000.0, 200.0));
}

#[test]
fn swt_compressive_cycles_do_no_damage() {
    for local in [LocalModel::Neuber, LocalModel::Elastic] {
        let sl = StrainLife::new(&m(), LifeModel::Swt, local).unwrap();
        assert_eq!(sl.cycles_to_failure(-100.0, -900.0), f64::INFINITY);
        assert_eq!(sl.cycles_to_failure(0.0, -900.0), f64::INFINITY);
        let c = Cycle {
            range: 800.0,
            mean: -500.0,
            count: 1.0,
            from: -100.0,
            to: -900.0,
        };
        assert_eq!(sl.damage(&c), 0.0);
    }
    // Coffin–Manson ignores the mean: same cycle damages.
    let cm = StrainLife::new(&m(), LifeModel::CoffinManson, LocalModel::Neuber).unwrap();
    assert!(cm.cycles_to_failure(-100.0, -900.0).is_finite());
}

#[test]
fn zero_amplitude_is_infinite_life_and_damage_is_count_over_life() {
    for model in MODELS {
        let sl = StrainLife::new(&m(), model, LocalModel::Neuber).unwrap();
        assert_eq!(
            sl.cycles_to_failure(800.0, 800.0),
            f64::INFINITY,
            "{model:?}"
        );
        let n = sl.cycles_to_failure(1300.0, 500.0);
        let half = Cycle {
            range: 800.0,
            mean: 900.0,
            count: 0.5,
            from: 500.0,
            to: 1300.0,
        };
        assert!(rel(sl.damage(&half), 0.5 / n) < 1e-15);
    }
}

#[test]
fn huge_amplitude_fails_in_first_reversal() {
    let sl = StrainLife::new(&m(), LifeModel::CoffinManson, LocalModel::Elastic).unwrap();
    // ε_a far above σf'/E + εf' (the curve at 2N = 1).
    assert_eq!(sl.cycles_to_failure(1.0e8, -1.0e8), 0.5);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn more_amplitude_or_mean_never_longer_life(
        mean in -500.0f64..1500.0,
        amp in 1.0f64..1200.0,
        d_amp in 0.0f64..300.0,
        d_mean in 0.0f64..300.0,
        mi in 0usize..4,
        neuber in any::<bool>(),
    ) {
        let local = if neuber { LocalModel::Neuber } else { LocalModel::Elastic };
        let sl = StrainLife::new(&m(), MODELS[mi], local).unwrap();
        let base = sl.cycles_to_failure(mean + amp, mean - amp);
        let more_amp = sl.cycles_to_failure(mean + amp + d_amp, mean - amp - d_amp);
        let more_mean = sl.cycles_to_failure(mean + d_mean + amp, mean + d_mean - amp);
        prop_assert!(more_amp <= base * (1.0 + 1e-12), "{:?}: {} > {}", MODELS[mi], more_amp, base);
        prop_assert!(more_mean <= base * (1.0 + 1e-12), "{:?}: {} > {}", MODELS[mi], more_mean, base);
        prop_assert!(base >= 0.5);
    }
}
