//! The design decision and the Pareto fronts against a brute force written here: every subset
//! order is tried for the choice, every pair for dominance, on random grids with ties.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springride::evaluate::design::{
    decide, pareto_front, static_sag_mm, Candidate, LifeTarget, Rejection,
};

const G: f64 = 9.80665;

/// Random candidates on a coarse lattice, so that equal a_w and equal lives (ties) occur.
fn random_case(rng: &mut ChaCha8Rng, n: usize, labels: usize) -> Vec<Candidate> {
    (0..n)
        .map(|_| Candidate {
            stiffness_n_per_mm: rng.random_range(7..20) as f64 * 2.0,
            damping_ns_per_m: [800.0, 1556.4, 3000.0][rng.random_range(0..3)],
            sprung_mass_kg: 350.0,
            aw_mps2: (0..labels)
                .map(|_| rng.random_range(1..8) as f64 * 0.1)
                .collect(),
            blocks_to_failure: (0..labels)
                .map(|_| match rng.random_range(0..10) {
                    0 => f64::INFINITY,
                    k => 10f64.powi(k),
                })
                .collect(),
            // Kilometres to failure: unknown (no distance) on some labels.
            km_to_failure: (0..labels)
                .map(|_| {
                    rng.random_bool(0.8)
                        .then(|| rng.random_range(1..6) as f64 * 1e4)
                })
                .collect(),
            // Negative: the spring never compressed beyond its static position.
            max_compression_mm: rng
                .random_bool(0.5)
                .then(|| rng.random_range(-10..80) as f64),
            bump_stop_contacts: rng.random_bool(0.5).then(|| rng.random_range(0..3)),
        })
        .collect()
}

/// Brute-force Pareto front: `i` is on it when the set of variants at least as good in both
/// objectives contains only variants exactly equal to `i` in both.
fn brute_front(aw: &[f64], life: &[f64]) -> Vec<usize> {
    (0..aw.len())
        .filter(|&i| {
            let at_least_as_good: Vec<usize> = (0..aw.len())
                .filter(|&j| aw[j] <= aw[i] && life[j] >= life[i])
                .collect();
            at_least_as_good
                .iter()
                .all(|&j| aw[j] == aw[i] && life[j] == life[i])
        })
        .collect()
}

#[test]
fn decision_and_fronts_equal_a_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut chosen_some = 0;
    let mut chosen_none = 0;
    for case in 0..400 {
        let n = rng.random_range(1..25);
        let nl = rng.random_range(1..4);
        let labels: Vec<String> = (0..nl).map(|i| format!("road{i}")).collect();
        let cands = random_case(&mut rng, n, nl);
        let target = 10f64.powi(rng.random_range(2..8));
        // Blocks, km or both.
        let (blocks, km) = match rng.random_range(0..3) {
            0 => (Some(target), None),
            1 => (None, Some(rng.random_range(1..6) as f64 * 1e4)),
            _ => (Some(target), Some(rng.random_range(1..6) as f64 * 1e4)),
        };
        let limit = rng.random_range(100..300) as f64;
        let d = decide(&labels, &cands, LifeTarget { blocks, km }, limit);
        let target = blocks.unwrap_or(0.0);
        let km_target = km.unwrap_or(0.0);

        // Feasibility from the definition, written out independently.
        let feasible: Vec<bool> = cands
            .iter()
            .map(|c| {
                let sag = c.sprung_mass_kg * G / c.stiffness_n_per_mm;
                let dynamic = c.max_compression_mm.map_or(0.0, |x| x.max(0.0));
                c.blocks_to_failure.iter().all(|&b| b >= target)
                    && c.km_to_failure.iter().flatten().all(|&k| k >= km_target)
                    && sag + dynamic <= limit
                    && c.bump_stop_contacts.unwrap_or(0) == 0
            })
            .collect();
        let mean = |c: &Candidate| c.aw_mps2.iter().sum::<f64>() / c.aw_mps2.len() as f64;
        // Brute-force choice: the feasible variant no other feasible variant beats (lower mean
        // a_w, or equal and earlier).
        let brute = (0..n).find(|&i| {
            feasible[i]
                && (0..n).all(|j| {
                    !feasible[j]
                        || mean(&cands[j]) > mean(&cands[i])
                        || (mean(&cands[j]) == mean(&cands[i]) && j >= i)
                })
        });
        assert_eq!(d.chosen, brute, "case {case}");
        match brute {
            Some(_) => chosen_some += 1,
            None => chosen_none += 1,
        }
        for (i, v) in d.verdicts.iter().enumerate() {
            assert_eq!(v.feasible, feasible[i], "case {case} variant {i}");
            assert_eq!(v.chosen, brute == Some(i));
            // Every reason is a violated constraint, and every violated constraint is given.
            let c = &cands[i];
            let low: Vec<&str> = labels
                .iter()
                .zip(&c.blocks_to_failure)
                .filter(|(_, &b)| b < target)
                .map(|(l, _)| l.as_str())
                .collect();
            let low_km: Vec<&str> = labels
                .iter()
                .zip(&c.km_to_failure)
                .filter(|(_, k)| k.is_some_and(|k| k < km_target))
                .map(|(l, _)| l.as_str())
                .collect();
            let mut got_low = Vec::new();
            let mut got_low_km = Vec::new();
            let (mut travel, mut contacts, mut worse) = (false, false, false);
            for r in &v.rejected_because {
                match r {
                    Rejection::LifeBelowTarget { label, .. } => got_low.push(label.as_str()),
                    Rejection::KmBelowTarget { label, .. } => got_low_km.push(label.as_str()),
                    Rejection::BeyondTravel { .. } => travel = true,
                    Rejection::BumpStopContacts { contacts: k } => {
                        assert!(*k > 0);
                        contacts = true
                    }
                    Rejection::WorseRide { .. } => worse = true,
                }
            }
            assert_eq!(got_low, low, "case {case} variant {i}");
            assert_eq!(got_low_km, low_km, "case {case} variant {i}");
            let used = static_sag_mm(350.0, c.stiffness_n_per_mm)
                + c.max_compression_mm.unwrap_or(0.0).max(0.0);
            assert_eq!(travel, used > limit);
            // The verdict carries the travel it was judged on.
            assert_eq!(v.travel_used_mm, used);
            assert_eq!(v.max_compression_mm, c.max_compression_mm);
            assert_eq!(v.bump_stop_contacts, c.bump_stop_contacts);
            assert_eq!(contacts, c.bump_stop_contacts.unwrap_or(0) > 0);
            assert_eq!(worse, feasible[i] && brute != Some(i));
            assert_eq!(v.rejected_because.is_empty(), brute == Some(i));
        }
        for (li, front) in d.pareto.iter().enumerate() {
            let aw: Vec<f64> = cands.iter().map(|c| c.aw_mps2[li]).collect();
            let life: Vec<f64> = cands.iter().map(|c| c.blocks_to_failure[li]).collect();
            assert_eq!(
                front.variants,
                brute_front(&aw, &life),
                "case {case} label {li}"
            );
            assert!(!front.variants.is_empty());
        }
    }
    // The random cases exercise both outcomes.
    assert!(
        chosen_some > 50 && chosen_none > 50,
        "{chosen_some} / {chosen_none}"
    );
}

#[test]
fn static_sag_is_weight_over_rate() {
    // 350 kg on 20 N/mm: 350 · 9.80665 / 20 = 171.616375 mm.
    assert!((static_sag_mm(350.0, 20.0) - 171.616375).abs() < 1e-9);
}

#[test]
fn the_paper_shaped_sweep_rejects_soft_springs_for_travel_and_stiff_for_life() {
    // Lives falling and a_w rising with k (the paper's Table 2 shape); 200 mm of travel.
    let ks = [14.0, 16.0, 18.0, 20.0, 22.0, 24.0];
    let cands: Vec<Candidate> = ks
        .iter()
        .enumerate()
        .map(|(i, &k)| Candidate {
            stiffness_n_per_mm: k,
            damping_ns_per_m: 1556.4,
            sprung_mass_kg: 350.0,
            aw_mps2: vec![0.28 + 0.03 * i as f64],
            blocks_to_failure: vec![2.6e6 / 4f64.powi(i as i32)],
            km_to_failure: vec![None],
            max_compression_mm: None,
            bump_stop_contacts: None,
        })
        .collect();
    let target = LifeTarget {
        blocks: Some(1e4),
        km: None,
    };
    let d = decide(&["residential".into()], &cands, target, 200.0);
    // 14 and 16 N/mm sag 245 and 215 mm > 200; 24 N/mm lives 2.6e6/4⁵ ≈ 2.5e3 < 1e4.
    assert_eq!(d.chosen, Some(2));
    assert_eq!(d.chosen_stiffness_n_per_mm, Some(18.0));
    assert!(matches!(
        d.verdicts[0].rejected_because[0],
        Rejection::BeyondTravel { .. }
    ));
    assert!(matches!(
        d.verdicts[5].rejected_because[0],
        Rejection::LifeBelowTarget { .. }
    ));
    assert!(matches!(
        d.verdicts[3].rejected_because[0],
        Rejection::WorseRide { .. }
    ));
    // Softer is better for ride and life alike: the softest dominates, the front is one point
    // (which is why the travel constraint decides).
    assert_eq!(d.pareto[0].variants, vec![0]);
    // A real trade-off (lower a_w, shorter life): every variant on the front.
    assert_eq!(
        pareto_front(&[0.3, 0.4, 0.5], &[1.0, 2.0, 3.0]),
        vec![0, 1, 2]
    );
    assert_eq!(pareto_front(&[0.3, 0.4, 0.5], &[3.0, 2.0, 1.0]), vec![0]);
}
