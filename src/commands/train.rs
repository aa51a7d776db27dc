//! `springride train`: fit the ride–durability network to a table of (f_n, N, a_w), write the
//! model JSON and print the statistics per split, the MLR baseline and a repeated-split summary.

use crate::network::{
    read_table, repeated_splits, train, Damping, FitStats, LifeTransform, RepeatSummary,
    SplitStats, Summary, TableFormat, TrainConfig,
};
use anyhow::Context;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `springride train`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride train fixtures/paper_table2.csv --out model.json
  springride analyze fixtures/residential.mcap fixtures/rural.mcap --out report
  springride train report/segments.csv --out model.json --seed 1")]
pub struct Args {
    /// Table CSV: the paper shape (`natural_frequency_hz,road,aw_mps2,blocks_to_failure`, e.g.
    /// fixtures/paper_table2.csv) or the long CSV `analyze` writes (with `label`).
    pub table: PathBuf,
    /// Where to write the model JSON.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the division and the initial weights.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Random restarts (Nguyen–Widrow starts); the lowest train+validation MSE wins.
    #[arg(long, default_value_t = 5)]
    pub restarts: usize,
    /// Seeded splits for the repeated-split summary (0 = skip it).
    #[arg(long, default_value_t = 50)]
    pub repeats: usize,
    /// Hidden tansig neurons.
    #[arg(long, default_value_t = 2)]
    pub hidden: usize,
    /// Feed raw N instead of log10(N).
    #[arg(long)]
    pub raw_life: bool,
    /// Marquardt's diagonal scaling (paper Eq. 4) instead of μ·I (Eq. 3).
    #[arg(long)]
    pub marquardt: bool,
    /// Epoch limit per restart.
    #[arg(long, default_value_t = 1000)]
    pub max_epochs: usize,
}

/// Run `springride train`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let table = read_table(&args.table)
        .with_context(|| format!("reading table {}", args.table.display()))?;
    for s in &table.skipped {
        tracing::warn!(file = %args.table.display(), line = s.line, reason = %s.reason, "row skipped");
    }
    let mut config = TrainConfig {
        hidden: args.hidden,
        restarts: args.restarts,
        seed: args.seed,
        max_epochs: args.max_epochs,
        life_transform: if args.raw_life {
            LifeTransform::Raw
        } else {
            LifeTransform::Log10
        },
        ..TrainConfig::default()
    };
    if args.marquardt {
        config.lm.damping = Damping::Marquardt;
    }
    let report = train(&table.observations, &config).context("training the network")?;
    crate::model_file::save(&report.model, &args.out)
        .with_context(|| format!("writing model {}", args.out.display()))?;
    let repeats = if args.repeats > 0 {
        Some(
            repeated_splits(&table.observations, &config, args.repeats)
                .context("repeated-split training")?,
        )
    } else {
        None
    };

    let mut o = String::new();
    let fmt_name = match table.format {
        TableFormat::Paper => "paper table",
        TableFormat::Analyze => "analyze output",
    };
    let r = &report.record;
    let _ = writeln!(
        o,
        "table {} ({fmt_name}): {} rows used, {} skipped",
        args.table.display(),
        table.observations.len(),
        table.skipped.len()
    );
    let _ = writeln!(
        o,
        "network 2-{}-1 tansig/linear, input life as {}, {:?} damping, seed {}, restart {} of {} chosen",
        config.hidden,
        config.life_transform.describe(),
        config.lm.damping,
        config.seed,
        r.chosen_restart + 1,
        config.restarts
    );
    let _ = writeln!(
        o,
        "epochs {}, best epoch {} (stopped: {})",
        r.epochs, r.best_epoch, r.stop
    );
    let _ = writeln!(o);
    o.push_str(&split_table(&r.network, &r.mlr));
    let _ = writeln!(
        o,
        "R² = 1 − SS_res/SS_tot; r² = squared Pearson r (the paper's \"R²\" 0.88/0.98/0.96 are r² of one split);"
    );
    let _ = writeln!(
        o,
        "error = target − output (paper Eq. 8), m/s²; MSE in (m/s²)²."
    );
    if let Some(rep) = &repeats {
        let _ = writeln!(o);
        o.push_str(&repeat_table(rep, config.restarts));
    }
    let _ = writeln!(o);
    let _ = writeln!(o, "model written to {}", args.out.display());
    print!("{o}");
    Ok(())
}

fn cell(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "—".to_string(), |x| format!("{x:.prec$}"))
}

fn split_table(net: &SplitStats, mlr: &SplitStats) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{:<11} {:>3} {:>8} {:>8} {:>10} {:>9} {:>9} {:>8} {:>8}",
        "split", "n", "R²", "r²", "MSE", "err min", "err max", "MLR R²", "MLR r²"
    );
    let row = |o: &mut String, name: &str, s: &FitStats, m: &FitStats| {
        let _ = writeln!(
            o,
            "{:<11} {:>3} {:>8} {:>8} {:>10} {:>9} {:>9} {:>8} {:>8}",
            name,
            s.n,
            cell(s.r2, 4),
            cell(s.pearson_r2, 4),
            s.mse
                .map_or_else(|| "—".to_string(), |x| format!("{x:.3e}")),
            cell(s.error_min, 4),
            cell(s.error_max, 4),
            cell(m.r2, 4),
            cell(m.pearson_r2, 4),
        );
    };
    row(&mut o, "train", &net.train, &mlr.train);
    row(&mut o, "validation", &net.validation, &mlr.validation);
    row(&mut o, "test", &net.test, &mlr.test);
    o
}

fn repeat_table(rep: &RepeatSummary, restarts: usize) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "repeated splits: {} seeded divisions, {} restarts each (test-set statistics)",
        rep.seeds.len(),
        restarts
    );
    let _ = writeln!(
        o,
        "{:<18} {:>3} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "statistic", "n", "median", "q1", "q3", "min", "max"
    );
    let row = |o: &mut String, name: &str, s: Option<Summary>| match s {
        Some(s) => {
            let _ = writeln!(
                o,
                "{:<18} {:>3} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
                name, s.count, s.median, s.q1, s.q3, s.min, s.max
            );
        }
        None => {
            let _ = writeln!(o, "{name:<18}   0 (undefined)");
        }
    };
    row(
        &mut o,
        "network test R²",
        rep.network_summary(|s| s.test.r2),
    );
    row(
        &mut o,
        "network test r²",
        rep.network_summary(|s| s.test.pearson_r2),
    );
    row(
        &mut o,
        "network train R²",
        rep.network_summary(|s| s.train.r2),
    );
    row(&mut o, "MLR test R²", rep.mlr_summary(|s| s.test.r2));
    row(
        &mut o,
        "MLR test r²",
        rep.mlr_summary(|s| s.test.pearson_r2),
    );
    o
}
