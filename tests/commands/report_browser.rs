//! The HTML report in a real browser (Debian `chromium` headless, driven by `playwright-core`
//! from tests/browser, both installed by .ci/test): the page loads with no console error, every
//! figure has drawn data, text is ≥ 11 px, no legend covers data; a full-page screenshot is kept
//! in $SPRINGRIDE_ARTEFACTS (default target/ci-artefacts), not committed.
//! Also: the report's rainflow matrix counts exactly the whole drive's cycles of its variant.

use std::path::PathBuf;
use std::process::Command;

use assert_cmd::prelude::*;
use springride::evaluate::report::html::FIGURES;

use crate::common::{repo, springride};

#[test]
fn report_loads_in_chromium_with_every_figure_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    springride()
        .arg("analyze")
        .arg(repo("fixtures/residential.mcap"))
        .arg(repo("fixtures/rural.mcap"))
        .args(["--segment", "20", "--life-target-blocks", "1e4"])
        .args(["--damping-ns-per-m", "1556.4,3000", "--spectra", "--out"])
        .arg(&out)
        .arg("--html")
        .assert()
        .success();
    let html = out.join("report.html");
    let text = std::fs::read_to_string(&html).unwrap();
    // Self-contained: no script, no external resource.
    assert!(!text.contains("<script"), "the report has a script");
    assert!(
        !text.contains("http://")
            || text.matches("http://").count()
                == text.matches("xmlns=\"http://www.w3.org/2000/svg\"").count()
    );
    assert!(text.contains("residential.mcap") && text.contains("SHA-256"));

    let artefacts = std::env::var_os("SPRINGRIDE_ARTEFACTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo("target/ci-artefacts"));
    std::fs::create_dir_all(&artefacts).unwrap();
    let shot = artefacts.join("report.png");
    let _ = std::fs::remove_file(&shot);
    let browser = repo("tests/browser");
    assert!(
        browser.join("node_modules/playwright-core").exists(),
        "playwright-core missing: run `npm ci` in tests/browser (as .ci/test does)"
    );
    let o = Command::new("node")
        .current_dir(&browser)
        .arg("check_report.mjs")
        .arg(&html)
        .arg(&shot)
        .args(FIGURES)
        .output()
        .unwrap_or_else(|e| panic!("cannot run node ({e})"));
    assert!(
        o.status.success(),
        "browser check failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    let result: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for id in FIGURES {
        let f = &result["figures"][id];
        assert_eq!(f["present"], true, "{id}");
        assert!(f["drawn_marks"].as_u64().unwrap() > 0, "{id}: {f}");
    }
    // 10 springs × 2 dampers, 2 road labels: the travel figure draws every variant's
    // deflection range and static sag (and the variants that touched the stop); the Annex C
    // figure its six overlapping ranges and every variant's a_w on each label.
    let classes = |id: &str, class: &str| {
        result["figures"][id]["classes"][class]
            .as_u64()
            .unwrap_or(0)
    };
    assert_eq!(classes("fig-travel", "travel-range"), 20, "{result}");
    assert_eq!(classes("fig-travel", "travel-sag"), 20, "{result}");
    assert!(classes("fig-travel", "travel-contact") > 0, "{result}");
    assert_eq!(classes("fig-comfort-bands", "comfort-band"), 6, "{result}");
    assert_eq!(classes("fig-comfort-bands", "comfort-aw"), 40, "{result}");
    // The travel bars' tooltips carry the JSON's numbers: every variant's sag.
    for k in [14.0, 32.0] {
        let sag = 350.0 * 9.80665 / k;
        assert!(
            text.contains(&format!("{k} N/mm / 1556.4 N·s/m: sag {sag:.1} mm")),
            "no travel tooltip for {k} N/mm"
        );
    }
    assert!(
        std::fs::metadata(&shot).unwrap().len() > 10_000,
        "no screenshot"
    );
}

#[test]
fn detail_matrix_counts_the_drive_cycles_of_its_variant() {
    use springride::config::Config;
    use springride::evaluate::detail::DetailPass;
    use springride::evaluate::evaluator::Evaluator;
    use springride::event::SourceEvent;
    use springride::sources::replay::open_file;
    let mut cfg = Config::default();
    cfg.analysis.stiffness_n_per_mm = vec![18.0, 26.0];
    cfg.analysis.damping_ns_per_m = vec![1556.4, 700.0];
    let opts = cfg.replay_options();
    let fs = 1000.0;
    let mut eval = Evaluator::new(&cfg.analysis, fs, None, None).unwrap();
    let mut passes: Vec<DetailPass> = (0..4)
        .map(|i| DetailPass::new(&cfg.analysis, i, fs).unwrap())
        .collect();
    for f in ["residential.mcap", "rural.mcap"] {
        eval.begin_input(f);
        open_file(&repo(&format!("fixtures/{f}")), &opts)
            .unwrap()
            .for_each_event(|ev| {
                eval.push_event(ev);
                if let SourceEvent::Sample(s) = ev {
                    passes.iter_mut().for_each(|p| p.push(s.az_mps2));
                }
            })
            .unwrap();
    }
    let (_, summary) = eval.finish();
    for (i, p) in passes.into_iter().enumerate() {
        let d = p.finish();
        let cells: f64 = d.matrix.cells.iter().map(|c| c.1).sum();
        assert_eq!(d.matrix.cycles, summary.drive[i].cycles, "variant {i}");
        assert_eq!(cells, d.matrix.cycles);
        assert!(d.mtvv_mps2 > 0.0);
        let rmax = d.running_rms.iter().map(|r| r.1).fold(0.0, f64::max);
        assert_eq!(
            rmax, d.mtvv_mps2,
            "the kept running r.m.s. keeps its maximum"
        );
    }
}
