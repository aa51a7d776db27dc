//! `springride predict`: a_w from natural frequency and fatigue life with a trained network.
//!
//! Single mode prints the predicted a_w (m/s²). Batch mode (`--csv IN`) reads a CSV with columns
//! `natural_frequency_hz` and `blocks_to_failure` (or `life_blocks`), and writes it to stdout with
//! `aw_predicted_mps2` appended (and `aw_error_mps2` = aw_mps2 − predicted, paper Eq. 8, when the
//! input has `aw_mps2`). Rows with a bad field are skipped with a warning naming line and field.
//!
//! An input outside the model's training range (stored in the model at training) is an
//! extrapolation: a warning on stderr, `"extrapolated": true` with `--json`, and the batch
//! column `extrapolated`.

use crate::network::Model;
use anyhow::{bail, Context};

use std::path::PathBuf;

/// Arguments of `springride predict`.
#[derive(clap::Args, Debug)]
#[command(after_long_help = "Examples (one command per line):
  springride predict --model model.json --natural-frequency-hz 1.2 --life-blocks 1e5
  springride predict --model model.json --csv fixtures/paper_table2.csv")]
pub struct Args {
    /// Model JSON written by `springride train`.
    #[arg(long)]
    pub model: PathBuf,
    /// Suspension natural frequency f_n, Hz.
    #[arg(long, requires = "life_blocks", conflicts_with = "csv")]
    pub natural_frequency_hz: Option<f64>,
    /// Spring fatigue life, blocks to failure.
    #[arg(long, requires = "natural_frequency_hz", conflicts_with = "csv")]
    pub life_blocks: Option<f64>,
    /// Batch mode: CSV with `natural_frequency_hz` and `blocks_to_failure` (or `life_blocks`).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Single mode: print a JSON object (`aw_predicted_mps2`, `extrapolated`) instead of the
    /// number.
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
}

/// A warning naming which inputs lie outside the training range, if any.
fn extrapolation_warning(model: &Model, f: f64, n: f64) -> Option<String> {
    let x = model.extrapolation(f, n);
    if !x.any() {
        return None;
    }
    let mut parts = Vec::new();
    if let Some(t) = model.training_range() {
        if x.natural_frequency {
            parts.push(format!(
                "f_n {f} Hz outside the training range {}..{} Hz",
                t.natural_frequency_hz.min, t.natural_frequency_hz.max
            ));
        }
        if x.life {
            parts.push(format!(
                "life {n:e} blocks outside the training range {:e}..{:e}",
                t.blocks_to_failure.min, t.blocks_to_failure.max
            ));
        }
    } else {
        let r = model.input_ranges();
        if x.natural_frequency {
            parts.push(format!(
                "f_n {f} Hz outside the scaling range {}..{} Hz",
                r[0].min, r[0].max
            ));
        }
        if x.life {
            parts.push(format!(
                "life {n:e} blocks outside the scaling range {}..{} of {}",
                r[1].min,
                r[1].max,
                model.life_transform().describe()
            ));
        }
    }
    Some(format!(
        "extrapolation: {} — the network was not trained there",
        parts.join("; ")
    ))
}

/// Run `springride predict`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let model = crate::commands::shared::load_model_file(&args.model)?;
    match (args.csv, args.natural_frequency_hz, args.life_blocks) {
        (Some(path), _, _) => batch(&model, &path),
        (None, Some(f), Some(n)) => {
            let aw = model
                .try_predict_aw(f, n)
                .context("--natural-frequency-hz / --life-blocks")?;
            let warning = extrapolation_warning(&model, f, n);
            if let Some(w) = &warning {
                eprintln!("warning: {w}");
            }
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({
                        "natural_frequency_hz": f,
                        "life_blocks": n,
                        "aw_predicted_mps2": aw,
                        "extrapolated": warning.is_some(),
                    })
                );
            } else {
                println!("{aw:.6}");
            }
            Ok(())
        }
        _ => bail!("give --natural-frequency-hz and --life-blocks, or --csv FILE"),
    }
}

fn batch(model: &Model, path: &std::path::Path) -> anyhow::Result<()> {
    let mut rdr = csv::ReaderBuilder::new()
        .flexible(true)
        .trim(csv::Trim::All)
        .from_path(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let header = rdr
        .headers()
        .with_context(|| format!("{}: reading header", path.display()))?
        .clone();
    let col = |name: &str| header.iter().position(|h| h == name);
    let Some(fn_col) = col("natural_frequency_hz") else {
        bail!(
            "{}: header has no column `natural_frequency_hz`",
            path.display()
        );
    };
    let Some(life_col) = col("blocks_to_failure").or_else(|| col("life_blocks")) else {
        bail!(
            "{}: header has no column `blocks_to_failure` (or `life_blocks`)",
            path.display()
        );
    };
    let aw_col = col("aw_mps2");
    let mut out = csv::Writer::from_writer(std::io::stdout().lock());
    let mut head: Vec<&str> = header.iter().collect();
    head.push("aw_predicted_mps2");
    if aw_col.is_some() {
        head.push("aw_error_mps2");
    }
    head.push("extrapolated");
    out.write_record(&head)?;
    let mut skipped = 0usize;
    let mut written = 0usize;
    let mut extrapolated_rows = 0usize;
    for (i, rec) in rdr.records().enumerate() {
        let fallback = i as u64 + 2;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                let line = e.position().map_or(fallback, |p| p.line());
                tracing::warn!(file = %path.display(), line, "row skipped: {e}");
                skipped += 1;
                continue;
            }
        };
        let line = rec.position().map_or(fallback, |p| p.line());
        let field = |c: usize, name: &str| -> Result<f64, String> {
            let s = rec
                .get(c)
                .ok_or_else(|| format!("field `{name}` is missing"))?;
            s.parse::<f64>()
                .map_err(|_| format!("field `{name}` = {s:?} is not a number"))
        };
        let pred = field(fn_col, "natural_frequency_hz").and_then(|f| {
            let n = field(
                life_col,
                header.get(life_col).unwrap_or("blocks_to_failure"),
            )?;
            let aw = model.try_predict_aw(f, n).map_err(|e| e.to_string())?;
            Ok((aw, extrapolation_warning(model, f, n)))
        });
        let (aw, extrapolated) = match pred {
            Ok(aw) => aw,
            Err(reason) => {
                tracing::warn!(file = %path.display(), line, "row skipped: {reason}");
                eprintln!("{}: line {line}: skipped: {reason}", path.display());
                skipped += 1;
                continue;
            }
        };
        let mut row: Vec<String> = rec.iter().map(str::to_string).collect();
        row.resize(header.len(), String::new());
        row.push(format!("{aw:.6}"));
        if let Some(w) = &extrapolated {
            extrapolated_rows += 1;
            if extrapolated_rows <= 5 {
                eprintln!("{}: line {line}: warning: {w}", path.display());
            }
        }
        if let Some(c) = aw_col {
            row.push(match rec.get(c).and_then(|s| s.parse::<f64>().ok()) {
                Some(t) => format!("{:.6}", t - aw),
                None => String::new(),
            });
        }
        row.push(extrapolated.is_some().to_string());
        out.write_record(&row)?;
        written += 1;
    }
    out.flush()?;
    if extrapolated_rows > 0 {
        eprintln!(
            "{}: warning: {extrapolated_rows} of {written} predictions are extrapolations \
             (column `extrapolated`)",
            path.display()
        );
    }
    if skipped > 0 {
        eprintln!(
            "{}: {written} rows predicted, {skipped} skipped",
            path.display()
        );
    }
    Ok(())
}
