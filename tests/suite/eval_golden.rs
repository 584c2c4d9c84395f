//! The results table of docs/RESULTS.md is what the eval computes: `sideslip eval --paper
//! --json` for the paper's four rows, the library's evaluation for every row, every cell
//! within the rounding it is printed with (RMSE to 0.001°, peaks and max errors to 0.01°,
//! percentages to 0.1 %). Each simulated row is the median and 90th percentile over the
//! default 20 sensor seeds. A change that moves the accuracy fails here until the table
//! is updated with the new figures.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use sideslip::eval::DEFAULT_SEEDS;
use sideslip::recorded::{MIN_SPEED_MPS, Window};
use sideslip::tools::eval::{EvalOptions, evaluate};

/// One row of docs/RESULTS.md's table: median peak, then per estimator (RMSE median,
/// RMSE 90th percentile, max |error| 90th percentile), then the median shares in ±2σ and
/// VALID (percent).
#[derive(Debug)]
struct Row {
    peak: f64,
    est: [[f64; 3]; 5],
    within_2_sigma_pct: f64,
    valid_pct: f64,
}

fn is_row(line: &str) -> bool {
    line.starts_with("| ") && (line.contains(" km/h mu ") || line.contains("| long drive "))
}

fn results_rows() -> HashMap<String, Row> {
    let text = std::fs::read_to_string("docs/RESULTS.md").unwrap();
    // The eval table's section only: the generalization suite's table has rows too.
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with("Results on simulated maneuvers"))
        .expect("docs/RESULTS.md has its eval section");
    let mut rows = HashMap::new();
    for line in section.lines().filter(|l| is_row(l)) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 9, "docs/RESULTS.md row: {line}");
        let triple = |c: &str| -> [f64; 3] {
            let v: Vec<f64> = c
                .split(" / ")
                .map(|x| x.parse().unwrap_or_else(|_| panic!("{c} in {line}")))
                .collect();
            assert_eq!(v.len(), 3, "{c} in {line}");
            [v[0], v[1], v[2]]
        };
        let pct = |c: &str| -> f64 { c.trim_end_matches(" %").parse().unwrap() };
        rows.insert(
            cells[0].to_owned(),
            Row {
                peak: cells[1].parse().unwrap(),
                est: [0, 1, 2, 3, 4].map(|k| triple(cells[2 + k])),
                within_2_sigma_pct: pct(cells[7]),
                valid_pct: pct(cells[8]),
            },
        );
    }
    rows
}

/// Checks one computed row against docs/RESULTS.md's, each cell to its printed rounding.
fn check(label: &str, row: &Row, got: &Row) {
    let near = |what: &str, got: f64, quoted: f64, half_ulp: f64| {
        assert!(
            (got - quoted).abs() <= half_ulp + 1e-9,
            "{label}: {what} is {got}, docs/RESULTS.md says {quoted}"
        );
    };
    near("peak |beta|", got.peak, row.peak, 0.005);
    for k in 0..5 {
        near(
            &format!("RMSE median of estimator {k}"),
            got.est[k][0],
            row.est[k][0],
            0.0005,
        );
        near(
            &format!("RMSE p90 of estimator {k}"),
            got.est[k][1],
            row.est[k][1],
            0.0005,
        );
        near(
            &format!("max p90 of estimator {k}"),
            got.est[k][2],
            row.est[k][2],
            0.005,
        );
    }
    near(
        "in 2 sigma",
        got.within_2_sigma_pct,
        row.within_2_sigma_pct,
        0.05,
    );
    near("VALID", got.valid_pct, row.valid_pct, 0.05);
}

fn from_json(r: &serde_json::Value) -> Row {
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    Row {
        peak: f(&r["peak_beta_deg"]["median"]),
        est: [0, 1, 2, 3, 4].map(|k| {
            [
                f(&r["rmse_deg"][k]["median"]),
                f(&r["rmse_deg"][k]["p90"]),
                f(&r["max_error_deg"][k]["p90"]),
            ]
        }),
        within_2_sigma_pct: 100.0 * f(&r["within_2_sigma"]["median"]),
        valid_pct: 100.0 * f(&r["valid_fraction"]["median"]),
    }
}

/// `sideslip eval ARGS --json` (plots to a temporary folder), parsed.
fn eval_json(args: &[&str]) -> serde_json::Value {
    let plots = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .arg("eval")
        .args(args)
        .args(["--json", "--plots"])
        .arg(plots.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn eval_paper_json_matches_the_readme_table() {
    let rows = results_rows();
    assert_eq!(rows.len(), 32, "the docs/RESULTS.md table has 32 rows");
    let v = eval_json(&["--paper"]);
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        let label = r["label"].as_str().unwrap();
        assert_eq!(r["seeds"].as_array().unwrap().len(), 20, "{label}");
        assert_eq!(
            r["runs"].as_array().unwrap().len(),
            20,
            "{label}: every run listed"
        );
        let row = rows
            .get(label)
            .unwrap_or_else(|| panic!("no docs/RESULTS.md row {label}"));
        check(label, row, &from_json(r));
    }
    assert!(v["targets"].as_array().is_some_and(|t| !t.is_empty()));
}

#[test]
fn every_row_of_the_readme_table_is_what_eval_computes() {
    let rows = results_rows();
    let plots = tempfile::tempdir().unwrap();
    let report = evaluate(&EvalOptions {
        model: Some(Path::new("models/default.json").to_owned()),
        config: None,
        vehicle: None,
        drives: Vec::new(),
        window: Window::all(),
        min_speed_mps: MIN_SPEED_MPS,
        degrade: None,
        paper: false,
        generalization: false,
        friction: false,
        plots: plots.path().to_owned(),
        seeds: DEFAULT_SEEDS.collect(),
    })
    .unwrap();
    assert_eq!(report.results.len(), rows.len());
    for r in &report.results {
        let row = rows
            .get(&r.label)
            .unwrap_or_else(|| panic!("no docs/RESULTS.md row {}", r.label));
        let v = serde_json::to_value(r).unwrap();
        check(&r.label, row, &from_json(&v));
    }
}

/// `sideslip eval --generalization --json` on its default 20 sensor seeds, run once for
/// the tests that read it.
fn generalization_json() -> &'static serde_json::Value {
    static RUN: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    RUN.get_or_init(|| eval_json(&["--generalization"]))
}

/// docs/RESULTS.md's generalization table, each cell to its printed rounding: label →
/// peak, five (RMSE median, RMSE p90, max p90), VALID median, beyond 3σ p90, outside
/// the envelope p90 (the last three in percent).
fn generalization_rows() -> Vec<(String, Vec<f64>)> {
    let text = std::fs::read_to_string("docs/RESULTS.md").unwrap();
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with("The generalization suite"))
        .expect("docs/RESULTS.md has its generalization section");
    let header = "| row (truth tyre) | peak";
    let table = &section[section.find(header).expect("the generalization table")..];
    table
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with("| "))
        .map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 10, "docs/RESULTS.md row: {line}");
            let numbers = cells[1..]
                .iter()
                .flat_map(|c| c.split(" / "))
                .map(|x| {
                    x.trim_end_matches(" %")
                        .parse()
                        .unwrap_or_else(|_| panic!("{x} in {line}"))
                })
                .collect();
            (cells[0].to_owned(), numbers)
        })
        .collect()
}

/// The generalization table of docs/RESULTS.md is what the suite computes, row for row
/// and cell for cell.
#[test]
fn the_generalization_table_is_what_the_suite_computes() {
    let v = generalization_json();
    let quoted = generalization_rows();
    let results = v["results"].as_array().unwrap();
    let labels: Vec<&str> = results
        .iter()
        .map(|r| r["label"].as_str().unwrap())
        .collect();
    let rows: Vec<&str> = quoted.iter().map(|(l, _)| l.as_str()).collect();
    assert_eq!(rows, labels, "docs/RESULTS.md's generalization rows");
    for (r, (label, want)) in results.iter().zip(&quoted) {
        let est = |k: usize, key: &str, stat: &str| r[key][k][stat].as_f64().unwrap();
        let mut got = vec![r["peak_beta_deg"]["median"].as_f64().unwrap()];
        let mut half = vec![0.005];
        for k in 0..5 {
            got.extend([
                est(k, "rmse_deg", "median"),
                est(k, "rmse_deg", "p90"),
                est(k, "max_error_deg", "p90"),
            ]);
            half.extend([0.0005, 0.0005, 0.005]);
        }
        got.extend([
            100.0 * r["valid_fraction"]["median"].as_f64().unwrap(),
            100.0 * r["valid_beyond_3_sigma"]["p90"].as_f64().unwrap(),
            100.0 * r["outside_envelope"]["p90"].as_f64().unwrap(),
        ]);
        half.extend([0.05, 0.05, 0.005]);
        assert_eq!(got.len(), want.len(), "{label}");
        for (i, ((g, w), h)) in got.iter().zip(want).zip(&half).enumerate() {
            assert!(
                (g - w).abs() <= h + 1e-9,
                "{label}: cell {i} is {g}, docs/RESULTS.md says {w}"
            );
        }
    }
}

/// No generalization row reaches the kinematics-only path's time bound, the raw
/// accelerometer included (docs/RESULTS.md: "no time-bound restart"; 166 before the
/// fused filter measured its sensors' noise).
#[test]
fn no_generalization_row_reaches_the_fused_filters_time_bound() {
    let v = generalization_json();
    let text = std::fs::read_to_string("docs/RESULTS.md").unwrap();
    assert!(text.contains("no LOST_GRIP and no time-bound restart"));
    for r in v["results"].as_array().unwrap() {
        let label = r["label"].as_str().unwrap();
        assert_eq!(r["fusion_restarts"].as_u64(), Some(0), "{label}");
    }
}

/// `sideslip eval --generalization`: its rows are none of the eval table's, it runs on
/// its own sensor seeds (201 on), and it checks its own targets and what VALID promises.
#[test]
fn the_generalization_suite_runs_cases_and_seeds_no_eval_row_has() {
    let table = results_rows();
    let v = generalization_json();
    let results = v["results"].as_array().unwrap();
    let labels: Vec<&str> = results
        .iter()
        .map(|r| r["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels.len(), sideslip::eval::generalization_cases().len());
    for (r, label) in results.iter().zip(&labels) {
        assert!(!table.contains_key(*label), "{label} is an eval table row");
        let seeds: Vec<u64> = (201..=220).collect();
        assert_eq!(r["seeds"], serde_json::json!(seeds), "{label}");
        for key in ["valid_beyond_3_sigma", "outside_envelope"] {
            let p90 = r[key]["p90"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&p90), "{label}: {key} {p90}");
        }
    }
    for want in [
        "drive 95001 120 s dugoff",
        "drive 95001 120 s dugoff, mass +25 %",
        "drive 95001 120 s dugoff, raw accelerometer 2 m/s2 RMS",
        "circle 25 km/h mu 0.6 dugoff",
        "brake-in-turn 80 km/h mu 0.8 dugoff",
        "course 96001 180 s dugoff",
    ] {
        assert!(labels.contains(&want), "no row {want}: {labels:?}");
    }
    let targets: Vec<&str> = v["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    for want in [
        "generalization: fused RMSE <= 0.40 deg on every row",
        "VALID means it: fused |error| <= 3 sigma on >= 99 % of the VALID instants",
        "no run-away: fused RMSE <= 1.1 x the NNLI's",
    ] {
        assert!(targets.contains(&want), "no target {want}: {targets:?}");
    }
    // The honesty targets see what docs/RESULTS.md says of them: the 25 km/h circle
    // runs away where the car keeps its grip (the network is off there and the fused
    // estimate further), the raw accelerometer no longer does, and no run that does
    // not slide raises LOST_GRIP.
    let target = |name: &str| {
        v["targets"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == name)
            .unwrap_or_else(|| panic!("no target {name}"))
            .clone()
    };
    for name in [
        "no run-away: fused RMSE <= 1.1 x the NNLI's",
        "no run-away where |beta| < 10 deg: fused max |error| <= the NNLI's + 1 deg",
    ] {
        let t = target(name);
        let detail = t["detail"].as_str().unwrap();
        assert!(
            t["met"] == false
                && detail.contains("circle 25 km/h")
                && !detail.contains("raw accelerometer"),
            "{t}"
        );
    }
    let t = target(
        "no false alarm: LOST_GRIP never raised on a run whose true |beta| stays below 12 deg",
    );
    assert_eq!(t["met"], true, "{t}");
}
