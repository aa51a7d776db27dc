//! Tests of the ride–durability network against independent references: finite differences,
//! a known generating network, NIST StRD Misra1a certified values, Rosenbrock's minimum,
//! hand-computed statistics and brute-force normal equations.
// Index loops mirror the formulas they check.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springride::model_file;
use springride::network::{
    fit_stats, parse_table, random_split, read_table, repeated_splits, train, Damping, Division,
    EpochOutcome, LeastSquares, LevenbergMarquardt, LifeTransform, LinearRegression, LmConfig,
    LmStop, Mlp, Model, NetworkError, Observation, StopReason, TableFormat, TrainConfig,
};
use std::path::Path;

fn paper_table() -> Vec<Observation> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper_table2.csv");
    read_table(&path).expect("fixture readable").observations
}

// ---------------------------------------------------------------- network function, Jacobian

#[test]
fn tansig_is_tanh_and_network_formula() {
    // One neuron, W2 = 1, b2 = 0: y = tansig(w·x + b) with tansig(n) = 2/(1 + e^(−2n)) − 1.
    let net = Mlp::from_layers(&[vec![0.7, -1.3]], &[0.2], &[1.0], 0.0).unwrap();
    for &(x0, x1) in &[(0.3, -0.4), (-1.0, 1.0), (2.0, 0.5)] {
        let n: f64 = 0.7 * x0 - 1.3 * x1 + 0.2;
        let tansig = 2.0 / (1.0 + (-2.0 * n).exp()) - 1.0;
        assert!((net.output(&[x0, x1]) - tansig).abs() < 1e-14);
    }
    // 2-2-1 by hand.
    let net = Mlp::from_layers(
        &[vec![1.0, 2.0], vec![-0.5, 0.25]],
        &[0.1, -0.2],
        &[3.0, -1.5],
        0.4,
    )
    .unwrap();
    let x = [0.6, -0.3];
    let expect = 3.0 * (1.0 * 0.6 + 2.0 * -0.3 + 0.1_f64).tanh()
        - 1.5 * (-0.5 * 0.6 + 0.25 * -0.3 - 0.2_f64).tanh()
        + 0.4;
    assert!((net.output(&x) - expect).abs() < 1e-14);
    assert_eq!(net.params().len(), 9);
}

#[test]
fn jacobian_matches_central_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for hidden in [1usize, 2, 3, 5] {
        let np = hidden * 4 + 1;
        let params: Vec<f64> = (0..np).map(|_| rng.random_range(-2.0..2.0)).collect();
        let net = Mlp::new(2, hidden, params.clone()).unwrap();
        for _ in 0..10 {
            let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let mut grad = vec![0.0; np];
            let y = net.output_and_gradient(&x, &mut grad);
            assert!((y - net.output(&x)).abs() < 1e-14);
            for k in 0..np {
                let h = 1e-6;
                let mut pp = params.clone();
                pp[k] += h;
                let yp = Mlp::new(2, hidden, pp.clone()).unwrap().output(&x);
                pp[k] -= 2.0 * h;
                let ym = Mlp::new(2, hidden, pp).unwrap().output(&x);
                let fd = (yp - ym) / (2.0 * h);
                assert!(
                    (grad[k] - fd).abs() < 1e-8 * (1.0 + fd.abs()),
                    "hidden {hidden} param {k}: analytic {} vs fd {fd}",
                    grad[k]
                );
            }
        }
    }
}

#[test]
fn nguyen_widrow_rows_have_magnitude_beta() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for hidden in [2usize, 4, 9] {
        let net = Mlp::nguyen_widrow(2, hidden, &mut rng).unwrap();
        let beta = 0.7 * (hidden as f64).sqrt();
        for (j, row) in net.w1().iter().enumerate() {
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - beta).abs() < 1e-12);
            let t = -1.0 + 2.0 * j as f64 / (hidden - 1) as f64;
            assert!((net.b1()[j].abs() - beta * t.abs()).abs() < 1e-12);
        }
    }
}

// ---------------------------------------------------------------- Levenberg–Marquardt

/// Rosenbrock as residuals: r1 = 10(x2 − x1²), r2 = 1 − x1 (minimum 0 at (1, 1)).
/// In model form e = y − ŷ with y = 0 and ŷ = −r, so J = ∂ŷ/∂p = −∂r/∂p.
struct Rosenbrock;
impl LeastSquares for Rosenbrock {
    fn n_params(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        2
    }
    fn residuals(&self, p: &DVector<f64>, e: &mut DVector<f64>) {
        e[0] = 10.0 * (p[1] - p[0] * p[0]);
        e[1] = 1.0 - p[0];
    }
    fn jacobian(&self, p: &DVector<f64>, j: &mut DMatrix<f64>) {
        j[(0, 0)] = 20.0 * p[0];
        j[(0, 1)] = -10.0;
        j[(1, 0)] = 1.0;
        j[(1, 1)] = 0.0;
    }
}

/// NIST StRD Misra1a: y = b1·(1 − exp(−b2·x)).
/// https://www.itl.nist.gov/div898/strd/nls/data/misra1a.shtml
struct Misra1a;
const MISRA_X: [f64; 14] = [
    77.6, 114.9, 141.1, 190.8, 239.9, 289.0, 332.8, 378.4, 434.8, 477.3, 536.8, 593.1, 689.1, 760.0,
];
const MISRA_Y: [f64; 14] = [
    10.07, 14.73, 17.94, 23.93, 29.61, 35.18, 40.02, 44.82, 50.76, 55.05, 61.01, 66.40, 75.47,
    81.78,
];
impl LeastSquares for Misra1a {
    fn n_params(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        14
    }
    fn residuals(&self, p: &DVector<f64>, e: &mut DVector<f64>) {
        for i in 0..14 {
            e[i] = MISRA_Y[i] - p[0] * (1.0 - (-p[1] * MISRA_X[i]).exp());
        }
    }
    fn jacobian(&self, p: &DVector<f64>, j: &mut DMatrix<f64>) {
        for i in 0..14 {
            let ex = (-p[1] * MISRA_X[i]).exp();
            j[(i, 0)] = 1.0 - ex;
            j[(i, 1)] = p[0] * MISRA_X[i] * ex;
        }
    }
}

fn lm_config(damping: Damping) -> LmConfig {
    LmConfig {
        damping,
        min_gradient: 0.0,
        ..LmConfig::default()
    }
}

#[test]
fn lm_reaches_rosenbrock_minimum() {
    for damping in [Damping::Levenberg, Damping::Marquardt] {
        let mut lm = LevenbergMarquardt::new(
            &Rosenbrock,
            DVector::from_vec(vec![-1.2, 1.0]),
            lm_config(damping),
        )
        .unwrap();
        let stop = lm.run(&Rosenbrock, 10_000);
        assert!(stop.is_some(), "{damping:?}: did not stop");
        let p = lm.params();
        assert!(
            (p[0] - 1.0).abs() < 1e-8 && (p[1] - 1.0).abs() < 1e-8,
            "{damping:?}: {p}"
        );
        assert!(lm.sse() < 1e-20);
    }
}

#[test]
fn lm_reaches_misra1a_certified_values() {
    let (b1, b2, rss) = (2.3894212918E+02, 5.5015643181E-04, 1.2455138894E-01);
    for damping in [Damping::Levenberg, Damping::Marquardt] {
        for start in [[500.0, 1e-4], [250.0, 5e-4]] {
            let mut lm = LevenbergMarquardt::new(
                &Misra1a,
                DVector::from_vec(start.to_vec()),
                lm_config(damping),
            )
            .unwrap();
            let stop = lm.run(&Misra1a, 20_000);
            assert!(stop.is_some(), "{damping:?} {start:?}: epoch limit");
            let p = lm.params();
            assert!(
                ((p[0] - b1) / b1).abs() < 1e-6,
                "{damping:?} {start:?}: b1 {}",
                p[0]
            );
            assert!(
                ((p[1] - b2) / b2).abs() < 1e-6,
                "{damping:?} {start:?}: b2 {}",
                p[1]
            );
            assert!(
                ((lm.sse() - rss) / rss).abs() < 1e-8,
                "{damping:?}: rss {}",
                lm.sse()
            );
        }
    }
}

/// A linear problem ŷ = a + b·x: LM from any start reaches the normal-equations solution.
struct Line {
    x: Vec<f64>,
    y: Vec<f64>,
}
impl LeastSquares for Line {
    fn n_params(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        self.x.len()
    }
    fn residuals(&self, p: &DVector<f64>, e: &mut DVector<f64>) {
        for i in 0..self.x.len() {
            e[i] = self.y[i] - (p[0] + p[1] * self.x[i]);
        }
    }
    fn jacobian(&self, _p: &DVector<f64>, j: &mut DMatrix<f64>) {
        for i in 0..self.x.len() {
            j[(i, 0)] = 1.0;
            j[(i, 1)] = self.x[i];
        }
    }
}

#[test]
fn lm_mu_schedule_and_stop_at_mu_max() {
    let line = Line {
        x: vec![0.0, 1.0, 2.0, 3.0],
        y: vec![1.0, 2.9, 5.2, 6.8],
    };
    let mut lm = LevenbergMarquardt::new(
        &line,
        DVector::from_vec(vec![0.0, 0.0]),
        lm_config(Damping::Levenberg),
    )
    .unwrap();
    assert_eq!(lm.mu(), 1e-3);
    assert!(matches!(lm.epoch(&line), EpochOutcome::Step { .. }));
    assert!(
        (lm.mu() - 1e-4).abs() < 1e-18,
        "μ after a success: {}",
        lm.mu()
    );
    let stop = lm.run(&line, 1000);
    assert_eq!(stop, Some(LmStop::MuMax));
    assert!(
        lm.mu() > 1e10 && lm.mu() <= 1e11 * 1.000001,
        "μ at stop: {}",
        lm.mu()
    );
    // Least squares by the closed form: b = Sxy/Sxx, a = ȳ − b·x̄.
    let (xm, ym) = (1.5, (1.0 + 2.9 + 5.2 + 6.8) / 4.0);
    let sxy: f64 = line
        .x
        .iter()
        .zip(&line.y)
        .map(|(x, y)| (x - xm) * (y - ym))
        .sum();
    let sxx: f64 = line.x.iter().map(|x| (x - xm).powi(2)).sum();
    let b = sxy / sxx;
    let a = ym - b * xm;
    assert!((lm.params()[0] - a).abs() < 1e-9 && (lm.params()[1] - b).abs() < 1e-9);
}

#[test]
fn lm_rejects_bad_config() {
    let bad = LmConfig {
        mu_increase: 0.5,
        ..LmConfig::default()
    };
    let err = LevenbergMarquardt::new(&Rosenbrock, DVector::zeros(2), bad).unwrap_err();
    assert!(err.to_string().contains("mu_increase"), "{err}");
}

// ---------------------------------------------------------------- statistics, MLR, split

#[test]
fn fit_stats_against_hand_computation() {
    let t = [1.0, 2.0, 3.0, 4.0];
    let y = [1.1, 1.9, 3.2, 3.8];
    let s = fit_stats(&t, &y);
    assert_eq!(s.n, 4);
    // SS_res = 0.10, SS_tot = 5 → R² = 0.98; MSE = 0.025; errors t − y in [−0.2, 0.2].
    assert!((s.r2.unwrap() - 0.98).abs() < 1e-12);
    assert!((s.mse.unwrap() - 0.025).abs() < 1e-12);
    assert!((s.error_min.unwrap() + 0.2).abs() < 1e-12);
    assert!((s.error_max.unwrap() - 0.2).abs() < 1e-12);
    // r = S_ty/√(S_tt·S_yy) = 4.7/√(5·4.5).
    assert!((s.pearson_r2.unwrap() - 4.7 * 4.7 / 22.5).abs() < 1e-12);
    // Perfectly correlated but biased outputs: r² = 1 while R² is negative.
    let y2: Vec<f64> = t.iter().map(|v| 2.0 * v + 1.0).collect();
    let s2 = fit_stats(&t, &y2);
    assert!((s2.pearson_r2.unwrap() - 1.0).abs() < 1e-12);
    assert!(s2.r2.unwrap() < 0.0);
    // Undefined cases.
    assert_eq!(fit_stats(&[], &[]).r2, None);
    assert_eq!(fit_stats(&[2.0, 2.0], &[1.0, 3.0]).r2, None);
}

#[test]
fn linear_regression_matches_normal_equations() {
    // Exact plane.
    let x: Vec<Vec<f64>> = (0..10)
        .map(|i| vec![i as f64 * 0.3, ((i * 7) % 5) as f64])
        .collect();
    let y: Vec<f64> = x.iter().map(|r| 1.0 + 2.0 * r[0] - 3.0 * r[1]).collect();
    let m = LinearRegression::fit(&x, &y).unwrap();
    assert!((m.intercept - 1.0).abs() < 1e-10);
    assert!((m.coefficients[0] - 2.0).abs() < 1e-10 && (m.coefficients[1] + 3.0).abs() < 1e-10);
    // Noisy: compare with (AᵀA) c = Aᵀy solved by Cramer's rule.
    let y: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, v)| v + ((i * 13) % 7) as f64 * 0.1)
        .collect();
    let m = LinearRegression::fit(&x, &y).unwrap();
    let rows: Vec<[f64; 3]> = x.iter().map(|r| [1.0, r[0], r[1]]).collect();
    let mut ata = [[0.0; 3]; 3];
    let mut aty = [0.0; 3];
    for (r, yi) in rows.iter().zip(&y) {
        for i in 0..3 {
            aty[i] += r[i] * yi;
            for j in 0..3 {
                ata[i][j] += r[i] * r[j];
            }
        }
    }
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(ata);
    let got = [m.intercept, m.coefficients[0], m.coefficients[1]];
    for k in 0..3 {
        let mut mk = ata;
        for i in 0..3 {
            mk[i][k] = aty[i];
        }
        let c = det(mk) / d;
        assert!(
            (got[k] - c).abs() < 1e-9 * (1.0 + c.abs()),
            "coef {k}: {} vs {c}",
            got[k]
        );
    }
}

#[test]
fn split_is_14_3_3_disjoint_and_seeded() {
    let div = Division::default();
    assert_eq!(div.counts(20), (14, 3, 3));
    assert_eq!(div.counts(100), (70, 15, 15));
    let a = random_split(20, &div, &mut ChaCha8Rng::seed_from_u64(1));
    let b = random_split(20, &div, &mut ChaCha8Rng::seed_from_u64(1));
    let c = random_split(20, &div, &mut ChaCha8Rng::seed_from_u64(2));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mut all: Vec<usize> = a
        .train
        .iter()
        .chain(&a.validation)
        .chain(&a.test)
        .copied()
        .collect();
    all.sort_unstable();
    assert_eq!(all, (0..20).collect::<Vec<_>>());
    assert_eq!(
        (a.train.len(), a.validation.len(), a.test.len()),
        (14, 3, 3)
    );
    let bad = Division {
        train: 0.7,
        validation: 0.2,
        test: 0.2,
    };
    assert!(bad.validate().unwrap_err().to_string().contains("division"));
}

// ---------------------------------------------------------------- table reading

#[test]
fn reads_paper_table_exactly() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper_table2.csv");
    let t = read_table(&path).unwrap();
    assert_eq!(t.format, TableFormat::Paper);
    assert_eq!(t.observations.len(), 20);
    assert!(t.skipped.is_empty());
    let first = &t.observations[0];
    assert_eq!(
        (
            first.natural_frequency_hz,
            first.aw_mps2,
            first.blocks_to_failure
        ),
        (0.92, 0.504, 8.47e5)
    );
    assert_eq!(first.road, "residential");
    let rural_first = &t.observations[10];
    assert_eq!(
        (rural_first.aw_mps2, rural_first.blocks_to_failure),
        (0.274, 8.33e8)
    );
    let last = &t.observations[19];
    assert_eq!(
        (
            last.natural_frequency_hz,
            last.aw_mps2,
            last.blocks_to_failure,
            last.road.as_str()
        ),
        (1.45, 0.401, 4.93e3, "rural")
    );
    assert_eq!(t.observations[9].blocks_to_failure, 4.92e2);
    assert_eq!(t.observations[9].aw_mps2, 0.731);
}

#[test]
fn reads_analyze_csv_and_skips_bad_rows() {
    let csv =
        "segment,label,stiffness_n_per_mm,natural_frequency_hz,aw_mps2,vdv,blocks_to_failure\n\
               0,res,20,1.2,0.66,1.0,4.1e3\n\
               0,res,22,abc,0.67,1.0,3e3\n\
               0,res,24,1.3,0.70,1.0,inf\n\
               0,res,26,1.35,0.71,1.0,-5\n\
               0,res,28,1.4\n\
               1,rural,20,1.2,0.34,0.5,8.2e4\n";
    let t = parse_table(csv.as_bytes(), "analyze.csv").unwrap();
    assert_eq!(t.format, TableFormat::Analyze);
    assert_eq!(t.observations.len(), 2);
    assert_eq!(t.observations[1].road, "rural");
    assert_eq!(t.observations[1].blocks_to_failure, 8.2e4);
    let lines: Vec<u64> = t.skipped.iter().map(|s| s.line).collect();
    assert_eq!(lines, vec![3, 4, 5, 6]);
    assert!(
        t.skipped[0].reason.contains("natural_frequency_hz"),
        "{:?}",
        t.skipped[0]
    );
    assert!(
        t.skipped[1].reason.contains("blocks_to_failure"),
        "{:?}",
        t.skipped[1]
    );
    assert!(
        t.skipped[2].reason.contains("blocks_to_failure"),
        "{:?}",
        t.skipped[2]
    );
    assert!(
        t.skipped[3].reason.contains("aw_mps2"),
        "{:?}",
        t.skipped[3]
    );

    let err = parse_table(
        "natural_frequency_hz,road,aw_mps2\n1,r,0.5\n".as_bytes(),
        "x.csv",
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            NetworkError::MissingColumn {
                column: "blocks_to_failure",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("x.csv"));
    let err = parse_table(
        "natural_frequency_hz,aw_mps2,blocks_to_failure\n".as_bytes(),
        "y.csv",
    )
    .unwrap_err();
    assert!(err.to_string().contains("label"), "{err}");
}

// ---------------------------------------------------------------- training

/// The generating network: a_w = 0.5 + 0.2·tanh(3(f − 1.2) − 0.5(L − 5.5)) − 0.1·tanh(0.8(L − 5.5) + 1).
/// Min–max scaling is affine, so an exact 2-2-1 representation exists in scaled units.
fn known_network_data(n: usize, seed: u64) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let f: f64 = rng.random_range(0.9..1.5);
            let l: f64 = rng.random_range(2.0..9.0);
            let aw = 0.5 + 0.2 * (3.0 * (f - 1.2) - 0.5 * (l - 5.5)).tanh()
                - 0.1 * (0.8 * (l - 5.5) + 1.0).tanh();
            Observation {
                natural_frequency_hz: f,
                road: "synthetic".into(),
                aw_mps2: aw,
                blocks_to_failure: 10f64.powf(l),
            }
        })
        .collect()
}

#[test]
fn recovers_a_known_2_2_1_network() {
    let obs = known_network_data(200, 11);
    let config = TrainConfig {
        restarts: 8,
        seed: 5,
        ..TrainConfig::default()
    };
    let report = train(&obs, &config).unwrap();
    let s = &report.record.network;
    for (name, st) in [
        ("train", s.train),
        ("validation", s.validation),
        ("test", s.test),
    ] {
        assert!(st.r2.unwrap() > 0.999, "{name} R² = {:?}", st.r2);
    }
    // Fresh points from the same network, predicted through the public Model API.
    let fresh = known_network_data(100, 99);
    let t: Vec<f64> = fresh.iter().map(|o| o.aw_mps2).collect();
    let y: Vec<f64> = fresh
        .iter()
        .map(|o| {
            report
                .model
                .predict_aw(o.natural_frequency_hz, o.blocks_to_failure)
        })
        .collect();
    let fresh_r2 = fit_stats(&t, &y).r2.unwrap();
    assert!(fresh_r2 > 0.999, "fresh R² = {fresh_r2}");
    // The MLR baseline cannot represent the tanh surface as well.
    assert!(report.record.mlr.test.r2.unwrap() < fresh_r2);
}

#[test]
fn same_seed_same_model_bit_for_bit() {
    let obs = paper_table();
    let config = TrainConfig {
        seed: 42,
        ..TrainConfig::default()
    };
    let a = train(&obs, &config).unwrap();
    let b = train(&obs, &config).unwrap();
    let bits = |m: &Model| -> Vec<u64> {
        let w = m.weights();
        w.w1.iter()
            .flatten()
            .chain(&w.b1)
            .chain(&w.w2)
            .chain(std::iter::once(&w.b2))
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&a.model), bits(&b.model));
    assert_eq!(model_file::to_json(&a.model), model_file::to_json(&b.model));
    let c = train(
        &obs,
        &TrainConfig {
            seed: 43,
            ..config.clone()
        },
    )
    .unwrap();
    assert_ne!(bits(&a.model), bits(&c.model));
}

#[test]
fn early_stopping_keeps_best_validation_epoch_and_stats_match_model() {
    let obs = paper_table();
    for seed in 0..5u64 {
        let config = TrainConfig {
            seed,
            ..TrainConfig::default()
        };
        let rep = train(&obs, &config).unwrap();
        let r = &rep.record;
        assert!(r.best_epoch <= r.epochs);
        if r.stop == StopReason::ValidationFailures {
            assert!(
                r.epochs >= r.best_epoch + 6,
                "epochs {} best {}",
                r.epochs,
                r.best_epoch
            );
        }
        assert_eq!(
            (
                r.split.train.len(),
                r.split.validation.len(),
                r.split.test.len()
            ),
            (14, 3, 3)
        );
        // Statistics recomputed through Model::predict_aw equal the training path's.
        for (idx, st) in [
            (&r.split.train, r.network.train),
            (&r.split.test, r.network.test),
        ] {
            let t: Vec<f64> = idx.iter().map(|&i| obs[i].aw_mps2).collect();
            let y: Vec<f64> = idx
                .iter()
                .map(|&i| {
                    rep.model
                        .predict_aw(obs[i].natural_frequency_hz, obs[i].blocks_to_failure)
                })
                .collect();
            let again = fit_stats(&t, &y);
            assert!((again.mse.unwrap() - st.mse.unwrap()).abs() < 1e-12);
        }
    }
}

#[test]
fn model_json_round_trip_and_errors() {
    let obs = paper_table();
    let rep = train(&obs, &TrainConfig::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    model_file::save(&rep.model, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "springride-ann/1");
    assert_eq!(v["hidden"], 2);
    assert_eq!(v["life_transform"], "log10");
    assert!(v["training"]["network"]["test"]["r2"].is_number());
    let back = model_file::load(&path).unwrap();
    assert_eq!(back.hidden(), 2);
    assert_eq!(back.training().unwrap().split, rep.record.split);
    // serde_json without `float_roundtrip` may parse a float 1 ULP off: compare closely.
    for o in &obs {
        let a = rep
            .model
            .predict_aw(o.natural_frequency_hz, o.blocks_to_failure);
        let b = back.predict_aw(o.natural_frequency_hz, o.blocks_to_failure);
        assert!(a.is_finite() && (a - b).abs() < 1e-12, "{a} vs {b}");
    }
    assert!(back.predict_aw(1.2, 0.0).is_nan());
    let err = back.try_predict_aw(1.2, -3.0).unwrap_err();
    assert!(err.to_string().contains("life_blocks"), "{err}");

    let wrong = text.replace("springride-ann/1", "springride-ann/9");
    let err = model_file::from_json(&wrong).unwrap_err();
    assert!(
        matches!(err.model_error(), Some(NetworkError::Format { .. })),
        "{err}"
    );
    let short = text.replacen("\"b1\": [", "\"b1\": [0.5, ", 1);
    let err = model_file::from_json(&short).unwrap_err();
    assert!(err.to_string().contains("weights.b1"), "{err}");
    let err = model_file::load(dir.path().join("missing.json")).unwrap_err();
    assert!(err.to_string().contains("missing.json"), "{err}");
}

#[test]
fn raw_life_and_marquardt_options_train() {
    let obs = paper_table();
    let mut config = TrainConfig {
        life_transform: LifeTransform::Raw,
        ..TrainConfig::default()
    };
    config.lm.damping = Damping::Marquardt;
    let rep = train(&obs, &config).unwrap();
    assert_eq!(rep.model.life_transform(), LifeTransform::Raw);
    assert_eq!(rep.record.damping, Damping::Marquardt);
    // Raw N: the input range is the raw life range.
    assert_eq!(rep.model.input_ranges()[1].max, 8.33e8);
    assert!(rep.model.predict_aw(1.2, 1e4).is_finite());
    assert!(rep.record.network.train.mse.unwrap().is_finite());
}

#[test]
fn too_few_points_and_bad_config_are_errors() {
    let obs = paper_table();
    assert!(matches!(
        train(&obs[..2], &TrainConfig::default()),
        Err(NetworkError::TooFewObservations { found: 2, .. })
    ));
    let err = train(
        &obs,
        &TrainConfig {
            restarts: 0,
            ..TrainConfig::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("restarts"));
}

/// Floors from measurement (default config, seed 0, 50 splits, 5 restarts each): median test
/// R² 0.6646 (IQR 0.26..0.88, min −177), median test r² 0.958, median train R² 0.971, MLR
/// median test R² 0.401. With 3 test points one split's R² means little; the median is the stable figure.
const PAPER_MEDIAN_TEST_R2_FLOOR: f64 = 0.5;

#[test]
fn paper_table_repeated_split_median_test_r2() {
    let obs = paper_table();
    let config = TrainConfig::default();
    let rep = repeated_splits(&obs, &config, 50).unwrap();
    assert_eq!(rep.network.len(), 50);
    let test_r2 = rep.network_summary(|s| s.test.r2).unwrap();
    let test_pr2 = rep.network_summary(|s| s.test.pearson_r2).unwrap();
    let train_r2 = rep.network_summary(|s| s.train.r2).unwrap();
    let mlr = rep.mlr_summary(|s| s.test.r2).unwrap();
    println!(
        "paper table, 50 splits: network test R² median {:.4} (q1 {:.4}, q3 {:.4}, min {:.4}, max {:.4}); \
         test r² median {:.4}; train R² median {:.4}; MLR test R² median {:.4}",
        test_r2.median, test_r2.q1, test_r2.q3, test_r2.min, test_r2.max, test_pr2.median, train_r2.median, mlr.median
    );
    assert!(
        test_r2.median > PAPER_MEDIAN_TEST_R2_FLOOR,
        "median test R² {}",
        test_r2.median
    );
    assert!(test_r2.q1 <= test_r2.median && test_r2.median <= test_r2.q3);
    assert!(train_r2.median > 0.8, "train R² median {}", train_r2.median);
    assert!(test_pr2.median > 0.9, "test r² median {}", test_pr2.median);
    assert!(
        test_r2.median > mlr.median,
        "network {} vs MLR {}",
        test_r2.median,
        mlr.median
    );
}
