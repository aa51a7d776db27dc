//! `springride train` / `springride predict` end to end on fixtures/paper_table2.csv.

use std::path::{Path, PathBuf};

use crate::common::{output_ok, springride};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/paper_table2.csv")
}

fn train_model(dir: &Path) -> (PathBuf, String) {
    let model = dir.join("model.json");
    let out = springride()
        .args(["train"])
        .arg(fixture())
        .arg("--out")
        .arg(&model)
        .args(["--seed", "3", "--restarts", "3", "--repeats", "5"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "train failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (model, String::from_utf8(out.stdout).unwrap())
}

#[test]
fn train_writes_model_and_prints_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let (model_path, stdout) = train_model(dir.path());
    for needle in [
        "train",
        "validation",
        "test",
        "R²",
        "r²",
        "MSE",
        "MLR R²",
        "best epoch",
        "20 rows used",
        "repeated splits: 5",
    ] {
        assert!(stdout.contains(needle), "missing {needle:?} in:\n{stdout}");
    }
    // Split sizes 14/3/3 in the table rows.
    let row_n = |name: &str| -> usize {
        let line = stdout.lines().find(|l| l.starts_with(name)).unwrap();
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    assert_eq!(
        (row_n("train "), row_n("validation "), row_n("test ")),
        (14, 3, 3)
    );
    let text = std::fs::read_to_string(&model_path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "springride-ann/1");
    assert_eq!(v["training"]["seed"], 3);
    assert_eq!(v["weights"]["w1"].as_array().unwrap().len(), 2);
    // The printed train R² equals the stored one (4 decimals).
    let r2 = v["training"]["network"]["train"]["r2"].as_f64().unwrap();
    let line = stdout.lines().find(|l| l.starts_with("train ")).unwrap();
    assert!(line.contains(&format!("{r2:.4}")), "{line} vs {r2}");
}

#[test]
fn predict_single_and_batch() {
    let dir = tempfile::tempdir().unwrap();
    let (model_path, _) = train_model(dir.path());
    let model = springride::model_file::load(&model_path).unwrap();

    let out = output_ok(
        springride()
            .arg("predict")
            .arg("--model")
            .arg(&model_path)
            .args(["--natural-frequency-hz", "1.2", "--life-blocks", "1e4"]),
    );
    let printed: f64 = String::from_utf8(out.stdout)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!((printed - model.predict_aw(1.2, 1e4)).abs() < 1e-6);
    assert!(printed > 0.2 && printed < 0.9, "a_w {printed}");

    // Batch over the fixture itself: 20 rows, predicted and error columns.
    let out = output_ok(
        springride()
            .arg("predict")
            .arg("--model")
            .arg(&model_path)
            .arg("--csv")
            .arg(fixture()),
    );
    let mut rdr = csv::Reader::from_reader(out.stdout.as_slice());
    let header = rdr.headers().unwrap().clone();
    assert_eq!(header.get(5), Some("aw_error_mps2"));
    // Last: whether the input lies outside the training range (Table 2 itself: never).
    assert_eq!(header.iter().next_back(), Some("extrapolated"));
    assert!(header.iter().any(|h| h == "aw_predicted_mps2"));
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 20);
    for r in &rows {
        let f: f64 = r[0].parse().unwrap();
        let aw: f64 = r[2].parse().unwrap();
        let n: f64 = r[3].parse().unwrap();
        let pred: f64 = r[4].parse().unwrap();
        let err: f64 = r[5].parse().unwrap();
        assert!((pred - model.predict_aw(f, n)).abs() < 1e-6);
        assert!((err - (aw - pred)).abs() < 2e-6);
        assert_eq!(&r[6], "false");
    }

    // A bad row is skipped and named.
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "natural_frequency_hz,life_blocks\n1.2,1e4\n1.3,oops\n",
    )
    .unwrap();
    let out = springride()
        .arg("predict")
        .arg("--model")
        .arg(&model_path)
        .arg("--csv")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 2, "{stdout}");
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("line 3") && stderr.contains("life_blocks"),
        "{stderr}"
    );
}

#[test]
fn predict_errors_name_the_field_or_file() {
    let dir = tempfile::tempdir().unwrap();
    let (model_path, _) = train_model(dir.path());
    let out = springride()
        .arg("predict")
        .arg("--model")
        .arg(&model_path)
        .args(["--natural-frequency-hz", "1.2", "--life-blocks", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("life_blocks"));

    let out = springride()
        .arg("predict")
        .arg("--model")
        .arg(dir.path().join("nope.json"))
        .args(["--natural-frequency-hz", "1.2", "--life-blocks", "10"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.json"));

    let bad_table = dir.path().join("t.csv");
    std::fs::write(&bad_table, "natural_frequency_hz,road,aw_mps2\n1,r,0.5\n").unwrap();
    let out = springride()
        .arg("train")
        .arg(&bad_table)
        .arg("--out")
        .arg(dir.path().join("m.json"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("blocks_to_failure"));
}
