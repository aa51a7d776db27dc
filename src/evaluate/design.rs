//! The design answer as a decision: which (spring, damper) variant to build, the ride–life
//! trade-off per road label (Pareto front), and why every other variant was rejected.
//!
//! A variant is **feasible** when
//! 1. its fatigue life reaches the target on every road label (`blocks_to_failure ≥ target`,
//!    a block being all segments of the label; and/or, with a target in km,
//!    `km_to_failure ≥ life_target_km` on every label whose distance is known — labels without
//!    one are listed in `labels_without_distance`, not checked against it), and
//! 2. it stays within the suspension travel: the static sag `m·g/k` (spring compressed by the
//!    corner's weight, at the wheel) plus the largest dynamic compression measured over the
//!    evaluated segments (when travel data exists) does not exceed the travel limit (the stroke
//!    from the spring's free length to bump-stop contact), and no segment had a bump-stop
//!    contact (sag + deflection beyond the limit: one of them is enough to reject).
//!
//! Among feasible variants the **chosen** one has the lowest ride a_w, taken as the mean of the
//! labels' a_w (ties: the earlier variant in sweep order). A variant is on a label's **Pareto
//! front** when no other variant has both a lower-or-equal a_w and a higher-or-equal life with
//! at least one strictly better (ISO 2631-1 a_w lower is better; life higher is better).
//!
//! That front is often one point (the softest spring both rides best and lives longest); what
//! it pays with is travel. The **three-objective front** of a label (`pareto_aw_life_travel`)
//! takes the travel used as a third objective, minimised: `static_sag_mm + max(0, largest
//! dynamic compression over the evaluated segments)` ([`Candidate::travel_used_mm`], the
//! travel the variant needs over the drive, the same on every label), with a_w and life of the
//! label; a variant is on it when no other is at least as good in all three and strictly
//! better in one.

use serde::Serialize;

use crate::quarter_car::STANDARD_GRAVITY_MPS2;

/// What the decision needs to know about one variant.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub sprung_mass_kg: f64,
    /// Per road label (same order as `labels`): a_w, m/s².
    pub aw_mps2: Vec<f64>,
    /// Per road label: blocks to failure.
    pub blocks_to_failure: Vec<f64>,
    /// Per road label: kilometres of that road to failure (`None`: distance unknown).
    pub km_to_failure: Vec<Option<f64>>,
    /// Largest dynamic spring compression over the evaluated segments, mm (positive = towards the bump
    /// stop), when the evaluation measured travel; `None` = only the static check applies.
    pub max_compression_mm: Option<f64>,
    /// Bump-stop contacts over the drive, when measured.
    pub bump_stop_contacts: Option<u64>,
}

/// Static sag of the spring under the corner's weight, `m·g/k`, mm (k in N/mm).
pub fn static_sag_mm(sprung_mass_kg: f64, stiffness_n_per_mm: f64) -> f64 {
    sprung_mass_kg * STANDARD_GRAVITY_MPS2 / stiffness_n_per_mm
}

impl Candidate {
    /// Static sag `m·g/k`, mm.
    pub fn static_sag_mm(&self) -> f64 {
        static_sag_mm(self.sprung_mass_kg, self.stiffness_n_per_mm)
    }

    /// Travel used from the free length: sag plus the measured dynamic compression (≥ 0), mm.
    pub fn travel_used_mm(&self) -> f64 {
        self.static_sag_mm() + self.max_compression_mm.unwrap_or(0.0).max(0.0)
    }

    fn mean_aw_mps2(&self) -> f64 {
        self.aw_mps2.iter().sum::<f64>() / self.aw_mps2.len().max(1) as f64
    }
}

/// Why a variant was not chosen (one variant can have several).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Rejection {
    /// Life below the target on this label.
    LifeBelowTarget {
        label: String,
        blocks_to_failure: f64,
        life_target_blocks: f64,
    },
    /// Life in km below the km target on this label.
    KmBelowTarget {
        label: String,
        km_to_failure: f64,
        life_target_km: f64,
    },
    /// Static sag (plus dynamic compression where measured) beyond the travel limit.
    BeyondTravel {
        static_sag_mm: f64,
        travel_used_mm: f64,
        travel_limit_mm: f64,
    },
    /// The drive hit the bump stop.
    BumpStopContacts { contacts: u64 },
    /// Feasible, but another feasible variant rides better.
    WorseRide {
        mean_aw_mps2: f64,
        chosen_mean_aw_mps2: f64,
    },
}

/// One variant's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    pub stiffness_n_per_mm: f64,
    pub damping_ns_per_m: f64,
    pub static_sag_mm: f64,
    /// The candidate's largest dynamic compression, mm (compression positive), when measured.
    pub max_compression_mm: Option<f64>,
    /// Static sag plus the dynamic compression (≥ 0), mm.
    pub travel_used_mm: f64,
    /// Bump-stop contacts over the evaluated segments, when measured.
    pub bump_stop_contacts: Option<u64>,
    pub mean_aw_mps2: f64,
    pub feasible: bool,
    pub chosen: bool,
    /// Empty for the chosen variant.
    pub rejected_because: Vec<Rejection>,
}

/// A label's Pareto front (a_w against life), as variant indices in sweep order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParetoFront {
    pub label: String,
    pub variants: Vec<usize>,
}

/// The design decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decision {
    /// The life target in blocks (null when only a km target was set).
    pub life_target_blocks: Option<f64>,
    /// The life target in km of each road (omitted when not set).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub life_target_km: Option<f64>,
    /// With a km target: the labels whose distance is unknown (not checked against it).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub labels_without_distance: Vec<String>,
    pub travel_limit_mm: f64,
    /// Index (sweep order) of the chosen variant; `None` when no variant is feasible.
    pub chosen: Option<usize>,
    pub chosen_stiffness_n_per_mm: Option<f64>,
    pub chosen_damping_ns_per_m: Option<f64>,
    pub chosen_mean_aw_mps2: Option<f64>,
    pub verdicts: Vec<Verdict>,
    pub pareto: Vec<ParetoFront>,
    /// Per label: the front over a_w (min), life (max) and travel used (min).
    pub pareto_aw_life_travel: Vec<ParetoFront>,
    /// Segments left out of the decision: flagged `qa_failed` by the load-data quality checks
    /// (omitted when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub left_out_segments: Vec<u64>,
}

impl Decision {
    /// The life target in words: `1.000e4 blocks`, `20000 km`, or both joined by `and`.
    pub fn target_text(&self) -> String {
        let blocks = self.life_target_blocks.map(|b| format!("{b:.3e} blocks"));
        let km = self.life_target_km.map(|k| format!("{k} km"));
        match (blocks, km) {
            (Some(b), Some(k)) => format!("{b} and {k}"),
            (Some(t), None) | (None, Some(t)) => t,
            (None, None) => "no life target".to_string(),
        }
    }
}

/// Indices of the variants on the (a_w ↓, life ↑) Pareto front of one label.
pub fn pareto_front(aw_mps2: &[f64], blocks_to_failure: &[f64]) -> Vec<usize> {
    let n = aw_mps2.len();
    (0..n)
        .filter(|&i| {
            !(0..n).any(|j| {
                j != i
                    && aw_mps2[j] <= aw_mps2[i]
                    && blocks_to_failure[j] >= blocks_to_failure[i]
                    && (aw_mps2[j] < aw_mps2[i] || blocks_to_failure[j] > blocks_to_failure[i])
            })
        })
        .collect()
}

/// Indices of the variants on the (a_w ↓, life ↑, travel used ↓) Pareto front of one label.
pub fn pareto_front_3(aw_mps2: &[f64], blocks_to_failure: &[f64], travel_mm: &[f64]) -> Vec<usize> {
    let n = aw_mps2.len();
    // j dominates i: no worse in every objective, better in one.
    let dominates = |j: usize, i: usize| {
        let no_worse = aw_mps2[j] <= aw_mps2[i]
            && blocks_to_failure[j] >= blocks_to_failure[i]
            && travel_mm[j] <= travel_mm[i];
        no_worse
            && (aw_mps2[j] < aw_mps2[i]
                || blocks_to_failure[j] > blocks_to_failure[i]
                || travel_mm[j] < travel_mm[i])
    };
    (0..n)
        .filter(|&i| !(0..n).any(|j| j != i && dominates(j, i)))
        .collect()
}

/// The life targets of a decision: in blocks, in km of each road, or both.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LifeTarget {
    pub blocks: Option<f64>,
    pub km: Option<f64>,
}

/// Decide among `candidates` (sweep order) for road `labels`.
pub fn decide(
    labels: &[String],
    candidates: &[Candidate],
    target: LifeTarget,
    travel_limit_mm: f64,
) -> Decision {
    let mut verdicts: Vec<Verdict> = candidates
        .iter()
        .map(|c| {
            let mut why = Vec::new();
            for (l, &b) in labels.iter().zip(&c.blocks_to_failure) {
                let Some(life_target_blocks) = target.blocks else {
                    break;
                };
                // NaN life (nothing evaluated) is not ≥ the target: rejected.
                if b.partial_cmp(&life_target_blocks).is_none_or(|o| o.is_lt()) {
                    why.push(Rejection::LifeBelowTarget {
                        label: l.clone(),
                        blocks_to_failure: b,
                        life_target_blocks,
                    });
                }
            }
            for (l, km) in labels.iter().zip(&c.km_to_failure) {
                let (Some(life_target_km), Some(km)) = (target.km, km) else {
                    continue;
                };
                if km.partial_cmp(&life_target_km).is_none_or(|o| o.is_lt()) {
                    why.push(Rejection::KmBelowTarget {
                        label: l.clone(),
                        km_to_failure: *km,
                        life_target_km,
                    });
                }
            }
            let used = c.travel_used_mm();
            if used > travel_limit_mm {
                why.push(Rejection::BeyondTravel {
                    static_sag_mm: c.static_sag_mm(),
                    travel_used_mm: used,
                    travel_limit_mm,
                });
            }
            if let Some(n) = c.bump_stop_contacts.filter(|&n| n > 0) {
                why.push(Rejection::BumpStopContacts { contacts: n });
            }
            Verdict {
                stiffness_n_per_mm: c.stiffness_n_per_mm,
                damping_ns_per_m: c.damping_ns_per_m,
                static_sag_mm: c.static_sag_mm(),
                max_compression_mm: c.max_compression_mm,
                travel_used_mm: used,
                bump_stop_contacts: c.bump_stop_contacts,
                mean_aw_mps2: c.mean_aw_mps2(),
                feasible: why.is_empty(),
                chosen: false,
                rejected_because: why,
            }
        })
        .collect();
    let mut chosen: Option<usize> = None;
    for (i, v) in verdicts.iter().enumerate() {
        if v.feasible && chosen.is_none_or(|c| v.mean_aw_mps2 < verdicts[c].mean_aw_mps2) {
            chosen = Some(i);
        }
    }
    if let Some(c) = chosen {
        let best = verdicts[c].mean_aw_mps2;
        for (i, v) in verdicts.iter_mut().enumerate() {
            if i == c {
                v.chosen = true;
            } else if v.feasible {
                v.rejected_because.push(Rejection::WorseRide {
                    mean_aw_mps2: v.mean_aw_mps2,
                    chosen_mean_aw_mps2: best,
                });
            }
        }
    }
    let pareto = labels
        .iter()
        .enumerate()
        .map(|(li, l)| {
            let aw: Vec<f64> = candidates.iter().map(|c| c.aw_mps2[li]).collect();
            let life: Vec<f64> = candidates.iter().map(|c| c.blocks_to_failure[li]).collect();
            ParetoFront {
                label: l.clone(),
                variants: pareto_front(&aw, &life),
            }
        })
        .collect();
    let travel: Vec<f64> = candidates.iter().map(|c| c.travel_used_mm()).collect();
    let pareto_aw_life_travel = labels
        .iter()
        .enumerate()
        .map(|(li, l)| {
            let aw: Vec<f64> = candidates.iter().map(|c| c.aw_mps2[li]).collect();
            let life: Vec<f64> = candidates.iter().map(|c| c.blocks_to_failure[li]).collect();
            ParetoFront {
                label: l.clone(),
                variants: pareto_front_3(&aw, &life, &travel),
            }
        })
        .collect();
    let labels_without_distance = match target.km {
        Some(_) => labels
            .iter()
            .enumerate()
            .filter(|(li, _)| {
                candidates
                    .first()
                    .is_some_and(|c| c.km_to_failure.get(*li).copied().flatten().is_none())
            })
            .map(|(_, l)| l.clone())
            .collect(),
        None => Vec::new(),
    };
    Decision {
        life_target_blocks: target.blocks,
        life_target_km: target.km,
        labels_without_distance,
        travel_limit_mm,
        chosen,
        chosen_stiffness_n_per_mm: chosen.map(|c| candidates[c].stiffness_n_per_mm),
        chosen_damping_ns_per_m: chosen.map(|c| candidates[c].damping_ns_per_m),
        chosen_mean_aw_mps2: chosen.map(|c| verdicts[c].mean_aw_mps2),
        verdicts,
        pareto,
        pareto_aw_life_travel,
        left_out_segments: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: `i` is on the front iff no `j` is ≤ in a_w, ≥ in life, ≤ in travel with
    /// the three not all equal — written from the definition, over every pair.
    fn brute(aw: &[f64], life: &[f64], travel: &[f64]) -> Vec<usize> {
        let mut on = Vec::new();
        'outer: for i in 0..aw.len() {
            for j in 0..aw.len() {
                let weakly = aw[j] <= aw[i] && life[j] >= life[i] && travel[j] <= travel[i];
                let same = aw[j] == aw[i] && life[j] == life[i] && travel[j] == travel[i];
                if j != i && weakly && !same {
                    continue 'outer;
                }
            }
            on.push(i);
        }
        on
    }

    #[test]
    fn the_three_objective_front_is_the_brute_force_one() {
        let mut s = 7u64;
        let mut next = |levels: u64| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((s >> 33) % levels) as f64
        };
        for n in [1, 2, 5, 10, 30] {
            for _ in 0..200 {
                // Few levels, so ties are common.
                let aw: Vec<f64> = (0..n).map(|_| next(4)).collect();
                let life: Vec<f64> = (0..n).map(|_| next(4)).collect();
                let travel: Vec<f64> = (0..n).map(|_| next(4)).collect();
                assert_eq!(
                    pareto_front_3(&aw, &life, &travel),
                    brute(&aw, &life, &travel)
                );
            }
        }
        // The fixtures' shape: the softest spring best in a_w and life, worst in travel.
        let aw = [0.5, 0.6, 0.7];
        let life = [1e6, 1e5, 1e4];
        let travel = [260.0, 220.0, 190.0];
        assert_eq!(pareto_front(&aw, &life), vec![0]);
        assert_eq!(pareto_front_3(&aw, &life, &travel), vec![0, 1, 2]);
    }

    #[test]
    fn the_decision_gives_both_fronts() {
        let c = |k: f64, aw: f64, life: f64, comp: f64| Candidate {
            stiffness_n_per_mm: k,
            damping_ns_per_m: 1556.4,
            sprung_mass_kg: 350.0,
            aw_mps2: vec![aw],
            blocks_to_failure: vec![life],
            km_to_failure: vec![None],
            max_compression_mm: Some(comp),
            bump_stop_contacts: Some(0),
        };
        let cands = [
            c(14.0, 0.5, 1e6, 40.0),
            c(20.0, 0.6, 1e5, 30.0),
            c(26.0, 0.7, 1e4, 20.0),
            // Worse than 20 N/mm in every objective.
            c(21.0, 0.65, 5e4, 45.0),
        ];
        let d = decide(
            &["rural".to_string()],
            &cands,
            LifeTarget {
                blocks: Some(1.0),
                km: None,
            },
            300.0,
        );
        assert_eq!(d.pareto[0].variants, vec![0]);
        assert_eq!(d.pareto_aw_life_travel[0].variants, vec![0, 1, 2]);
    }
}
