//! Rainflow counting against ASTM E1049-85's worked example and a brute-force, non-streaming
//! ASTM §5.4.4 implementation written here.

use proptest::prelude::*;
use springride::rainflow::{Cycle, Rainflow, RainflowError, ResidueMode};
use std::collections::BTreeMap;

/// Peaks and valleys of a full sequence (ASTM §3.2.10): drop repeats, keep the end points and
/// every sample where the slope changes sign.
fn brute_reversals(xs: &[f64]) -> Vec<f64> {
    let mut dedup: Vec<f64> = Vec::new();
    for &x in xs {
        if dedup.last() != Some(&x) {
            dedup.push(x);
        }
    }
    if dedup.len() < 3 {
        return dedup;
    }
    let mut out = vec![dedup[0]];
    for i in 1..dedup.len() - 1 {
        let (a, b, c) = (dedup[i - 1], dedup[i], dedup[i + 1]);
        if (b > a && b > c) || (b < a && b < c) {
            out.push(b);
        }
    }
    out.push(dedup[dedup.len() - 1]);
    out
}

/// ASTM E1049-85 §5.4.4, literally: read reversals one by one; with X the latest range and Y
/// the previous one, while X ≥ Y: if Y contains the starting point S, count Y as ½ cycle and
/// discard its first point, else count Y as 1 cycle and discard both its points. At the end
/// count every remaining range as ½ cycle. Returns (from, to, count).
fn brute_astm(xs: &[f64]) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    let mut s: Vec<f64> = Vec::new();
    for r in brute_reversals(xs) {
        s.push(r);
        while s.len() >= 3 {
            let n = s.len();
            let x = (s[n - 1] - s[n - 2]).abs();
            let y = (s[n - 2] - s[n - 3]).abs();
            if x < y {
                break;
            }
            if n == 3 {
                out.push((s[0], s[1], 0.5));
                s.remove(0);
            } else {
                out.push((s[n - 3], s[n - 2], 1.0));
                s.drain(n - 3..n - 1);
            }
        }
    }
    for w in s.windows(2) {
        out.push((w[0], w[1], 0.5));
    }
    out
}

type Key = (u64, u64);

/// Multiset of (range, mean) → total count.
fn histogram(cycles: impl IntoIterator<Item = (f64, f64, f64)>) -> BTreeMap<Key, f64> {
    let mut h = BTreeMap::new();
    for (from, to, count) in cycles {
        let range: f64 = (from - to).abs();
        let mean: f64 = (from + to) / 2.0;
        *h.entry((range.to_bits(), mean.to_bits())).or_insert(0.0) += count;
    }
    h.retain(|_, v| *v != 0.0);
    h
}

fn streaming(xs: &[f64], hysteresis: f64, mode: ResidueMode) -> Vec<Cycle> {
    let mut rf = Rainflow::new(hysteresis).unwrap();
    let mut out = Vec::new();
    for &x in xs {
        rf.push(x, &mut |c| out.push(c));
    }
    rf.finish(mode, &mut |c| out.push(c));
    out
}

fn as_triples(cs: &[Cycle]) -> Vec<(f64, f64, f64)> {
    cs.iter().map(|c| (c.from, c.to, c.count)).collect()
}

#[test]
fn astm_e1049_fig6_example() {
    // ASTM E1049-85 Fig. 6 / Table 4 (rainflow counting): A..I.
    let xs = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0];
    // Table 4 of the standard: range → cycle counts.
    let table: [(f64, f64); 8] = [
        (10.0, 0.0),
        (9.0, 0.5),
        (8.0, 1.0),
        (7.0, 0.0),
        (6.0, 0.5),
        (5.0, 0.0),
        (4.0, 1.5),
        (3.0, 0.5),
    ];
    let cycles = streaming(&xs, 0.0, ResidueMode::Half);
    for (range, expected) in table {
        let got: f64 = cycles
            .iter()
            .filter(|c| c.range == range)
            .map(|c| c.count)
            .sum();
        assert_eq!(got, expected, "range {range}");
    }
    let total: f64 = cycles.iter().map(|c| c.count).sum();
    assert_eq!(total, 4.0);
    // Means per cycle, from the standard's figure: 3 (-2→1), 4 (1→-3), 4 (-1→3), 8 (-3→5),
    // 9 (5→-4), 8 (-4→4), 6 (4→-2).
    let expected = histogram([
        (-2.0, 1.0, 0.5),
        (1.0, -3.0, 0.5),
        (-1.0, 3.0, 1.0),
        (-3.0, 5.0, 0.5),
        (5.0, -4.0, 0.5),
        (-4.0, 4.0, 0.5),
        (4.0, -2.0, 0.5),
    ]);
    assert_eq!(histogram(as_triples(&cycles)), expected);
    // The only full cycle closes during push (when G = -4 arrives), before finish.
    let mut rf = Rainflow::new(0.0).unwrap();
    let mut during = Vec::new();
    for &x in &xs {
        rf.push(x, &mut |c| during.push(c));
    }
    assert_eq!(during.len(), 1);
    assert_eq!(
        (during[0].from, during[0].to, during[0].count),
        (-1.0, 3.0, 1.0)
    );
    assert_eq!(during[0].max(), 3.0);
    assert_eq!(during[0].min(), -1.0);
    // Residue: the diverging part -2, 1, -3, 5 (ASTM's starting-point half cycles), the
    // converging part 5, -4, 4, then the pending last point -2.
    assert_eq!(rf.residue(), &[-2.0, 1.0, -3.0, 5.0, -4.0, 4.0, -2.0]);
    assert_eq!(rf.turning_points(), 8);
}

#[test]
fn astm_example_repeat_mode() {
    // Per-block counts of a long repetition of the block, by brute force.
    let xs = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0];
    let got = streaming(&xs, 0.0, ResidueMode::Repeat);
    assert!(got.iter().all(|c| c.count == 1.0));
    let per_block = repeated_block_counts(&xs);
    assert_eq!(histogram(as_triples(&got)), per_block);
    // A repeated block has as many full cycles as half its reversals: 8 reversals per block.
    let total: f64 = got.iter().map(|c| c.count).sum();
    assert_eq!(total, 4.0);
}

/// Per-block counts of a long repetition: counts(4 blocks) − counts(3 blocks), by brute force.
fn repeated_block_counts(block: &[f64]) -> BTreeMap<Key, f64> {
    let rep = |k: usize| -> Vec<f64> {
        block
            .iter()
            .copied()
            .cycle()
            .take(block.len() * k)
            .collect()
    };
    let h4 = histogram(brute_astm(&rep(4)));
    let h3 = histogram(brute_astm(&rep(3)));
    let mut diff = h4;
    for (k, v) in h3 {
        *diff.entry(k).or_insert(0.0) -= v;
    }
    diff.retain(|_, v| *v != 0.0);
    diff
}

#[test]
fn plateaus_and_repeats_are_not_turning_points() {
    let xs = [0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 1.0, 3.0, 3.0, 0.0];
    let mut rf = Rainflow::new(0.0).unwrap();
    for &x in &xs {
        rf.push(x, &mut |_| {});
    }
    // Reversals 0, 2, 1, 3 confirmed; 0 pending.
    assert_eq!(rf.turning_points(), 4);
    assert_eq!(rf.residue(), &[0.0, 3.0, 0.0]);
    let got = streaming(&xs, 0.0, ResidueMode::Half);
    assert_eq!(histogram(as_triples(&got)), histogram(brute_astm(&xs)));
}

#[test]
fn constant_amplitude_sine_closes_full_cycles_with_small_residue() {
    let xs: Vec<f64> = (0..100_000).map(|i| [0.0, 3.0, 0.0, -3.0][i % 4]).collect();
    let mut rf = Rainflow::new(0.0).unwrap();
    let mut full = 0.0;
    for &x in &xs {
        rf.push(x, &mut |c| {
            assert_eq!((c.range, c.mean, c.count), (6.0, 0.0, 1.0));
            full += c.count;
        });
        // 0, 3, -3, 3 and the pending extreme at most.
        assert!(rf.residue().len() <= 5);
    }
    assert_eq!(full, 24_999.0 - 1.0);
    let got = streaming(&xs, 0.0, ResidueMode::Half);
    assert_eq!(histogram(as_triples(&got)), histogram(brute_astm(&xs)));
}

#[test]
fn constant_or_empty_signal_counts_nothing() {
    assert!(streaming(&[], 0.0, ResidueMode::Half).is_empty());
    assert!(streaming(&[4.0; 100], 0.0, ResidueMode::Repeat).is_empty());
    let rf = Rainflow::new(0.0).unwrap();
    assert!(rf.residue().is_empty());
}

#[test]
fn hysteresis_gate_filters_small_ripple() {
    // Triangle wave 0↔10 with ripple of ±0.4 riding on each slope.
    let mut clean = Vec::new();
    let mut rippled = Vec::new();
    for cycle in 0..5 {
        let hi = 10.0 + cycle as f64; // growing peaks: different cycles
        for &(a, b) in &[(0.0, hi), (hi, 0.0)] {
            for i in 0..=20 {
                let t = i as f64 / 20.0;
                let v = a + (b - a) * t;
                clean.push(v);
                let ripple = if i % 2 == 0 { 0.4 } else { -0.4 };
                rippled.push(if i == 0 || i == 20 { v } else { v + ripple });
            }
        }
    }
    let reference = histogram(brute_astm(&clean));
    let gated = streaming(&rippled, 1.0, ResidueMode::Half);
    assert_eq!(histogram(as_triples(&gated)), reference);
    // Without the gate the ripple produces many small cycles.
    let ungated = streaming(&rippled, 0.0, ResidueMode::Half);
    assert!(ungated.iter().filter(|c| c.range < 2.0).count() > 50);
    // Excursions equal to the gate are filtered too (strict "more than").
    let xs = [0.0, 1.0, 0.0, 1.0, 0.0];
    assert!(streaming(&xs, 1.0, ResidueMode::Half).is_empty());
    let counted: f64 = streaming(&xs, 0.99, ResidueMode::Half)
        .iter()
        .map(|c| c.count)
        .sum();
    assert_eq!(counted, 2.0);
}

#[test]
fn hysteresis_first_reversal_is_the_extreme_seen() {
    // Start drifts down 0 → -0.5 inside the gate, then rises: first reversal is the min -0.5.
    let mut rf = Rainflow::new(1.0).unwrap();
    for &x in &[0.0, -0.5, 0.2, 3.0] {
        rf.push(x, &mut |_| {});
    }
    assert_eq!(rf.residue(), &[-0.5, 3.0]);
}

#[test]
fn invalid_parameters_are_rejected() {
    assert!(matches!(
        Rainflow::new(-1.0),
        Err(RainflowError::InvalidHysteresis(_))
    ));
    assert!(Rainflow::new(f64::NAN).is_err());
    assert!(matches!(
        Rainflow::with_max_residue(0.0, 2),
        Err(RainflowError::InvalidMaxResidue(2))
    ));
}

#[test]
fn non_finite_samples_are_skipped_and_counted() {
    let xs = [
        -2.0,
        1.0,
        f64::NAN,
        -3.0,
        5.0,
        f64::INFINITY,
        -1.0,
        3.0,
        -4.0,
        4.0,
        -2.0,
    ];
    let mut rf = Rainflow::new(0.0).unwrap();
    let mut out = Vec::new();
    for &x in &xs {
        rf.push(x, &mut |c| out.push(c));
    }
    assert_eq!(rf.rejected_samples(), 2);
    rf.finish(ResidueMode::Half, &mut |c| out.push(c));
    let clean: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    assert_eq!(histogram(as_triples(&out)), histogram(brute_astm(&clean)));
}

#[test]
fn residue_cap_releases_oldest_and_counts_it() {
    // A converging spiral keeps every reversal in the residue.
    let xs: Vec<f64> = (0..100)
        .map(|i| {
            if i % 2 == 0 {
                1000.0 - i as f64
            } else {
                -1000.0 + i as f64
            }
        })
        .collect();
    let mut rf = Rainflow::with_max_residue(0.0, 16).unwrap();
    let mut released = Vec::new();
    for &x in &xs {
        rf.push(x, &mut |c| released.push(c));
        assert!(rf.residue().len() <= 16);
    }
    assert_eq!(rf.dropped_reversals() as usize, released.len());
    assert!(rf.dropped_reversals() > 80);
    assert!(released.iter().all(|c| c.count == 0.5));
    // Uncapped: nothing closes, all 100 points stay.
    let mut big = Rainflow::new(0.0).unwrap();
    for &x in &xs {
        big.push(x, &mut |_| panic!("a converging spiral closes no cycle"));
    }
    assert_eq!(big.residue().len(), 100);
    assert_eq!(big.dropped_reversals(), 0);
}

#[test]
fn clone_is_a_snapshot() {
    let xs: Vec<f64> = (0..200).map(|i| ((i * 37) % 23) as f64).collect();
    let mut rf = Rainflow::new(0.0).unwrap();
    let mut full = Vec::new();
    for &x in &xs[..120] {
        rf.push(x, &mut |c| full.push(c));
    }
    let mut snap = full.clone();
    rf.clone().finish(ResidueMode::Half, &mut |c| snap.push(c));
    assert_eq!(
        histogram(as_triples(&snap)),
        histogram(brute_astm(&xs[..120]))
    );
    for &x in &xs[120..] {
        rf.push(x, &mut |c| full.push(c));
    }
    rf.finish(ResidueMode::Half, &mut |c| full.push(c));
    assert_eq!(histogram(as_triples(&full)), histogram(brute_astm(&xs)));
}

fn small_int_sequence() -> impl Strategy<Value = Vec<f64>> {
    // Small alphabet → many repeats, plateaus, equal ranges (the tie cases of X ≥ Y).
    prop::collection::vec(-6i32..=6, 0..60).prop_map(|v| v.into_iter().map(f64::from).collect())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn half_mode_matches_brute_force_astm(xs in small_int_sequence()) {
        let got = streaming(&xs, 0.0, ResidueMode::Half);
        prop_assert_eq!(histogram(as_triples(&got)), histogram(brute_astm(&xs)));
        for c in &got {
            prop_assert!(c.count == 0.5 || c.count == 1.0);
            prop_assert_eq!(c.range, (c.from - c.to).abs());
        }
    }

    #[test]
    fn repeat_mode_matches_long_repetition(xs in small_int_sequence()) {
        let got = streaming(&xs, 0.0, ResidueMode::Repeat);
        prop_assert!(got.iter().all(|c| c.count == 1.0));
        prop_assert_eq!(histogram(as_triples(&got)), repeated_block_counts(&xs));
    }

    #[test]
    fn residue_is_bounded_for_quantized_data(xs in prop::collection::vec(-6i32..=6, 0..400)) {
        // Span R = 12, step q = 1: at most 2·R/q + 2 reversals (plus the pending point).
        let mut rf = Rainflow::new(0.0).unwrap();
        for &x in &xs {
            rf.push(f64::from(x), &mut |_| {});
            prop_assert!(rf.residue().len() <= 2 * 12 + 3, "{:?}", rf.residue());
        }
        prop_assert_eq!(rf.dropped_reversals(), 0);
    }

    #[test]
    fn gate_below_the_quantum_changes_nothing(xs in small_int_sequence()) {
        // Integer data: every reversal is ≥ 1, so a gate of 0.5 filters nothing.
        let a = streaming(&xs, 0.5, ResidueMode::Half);
        prop_assert_eq!(histogram(as_triples(&a)), histogram(brute_astm(&xs)));
    }

    #[test]
    fn gated_ranges_exceed_the_gate(xs in small_int_sequence(), h in 0.0f64..5.0) {
        for c in streaming(&xs, h, ResidueMode::Half) {
            prop_assert!(c.range > h, "range {} gate {}", c.range, h);
        }
        for c in streaming(&xs, h, ResidueMode::Repeat) {
            prop_assert!(c.range > h, "range {} gate {}", c.range, h);
        }
    }

    #[test]
    fn real_valued_sequences_match(xs in prop::collection::vec(-1.0e3f64..1.0e3, 0..200)) {
        let got = streaming(&xs, 0.0, ResidueMode::Half);
        prop_assert_eq!(histogram(as_triples(&got)), histogram(brute_astm(&xs)));
    }
}
