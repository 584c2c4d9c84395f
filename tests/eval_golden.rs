//! The README's results table is what the eval computes: `sideslip eval --paper --json`
//! for the paper's four rows, the library's evaluation for all 22, every cell within the
//! rounding it is printed with (RMSE to 0.001°, peaks and max errors to 0.01°,
//! percentages to 0.1 %). A change that moves the accuracy fails here until the table
//! is updated with the new figures.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use sideslip::recorded::{MIN_SPEED_MPS, Window};
use sideslip::tools::eval::{EvalOptions, evaluate};

/// One README row: peak, then (rmse, max) for the NNLI and the three baselines, then
/// in ±2σ and VALID (percent).
#[derive(Debug)]
struct Row {
    peak: f64,
    rmse: [f64; 4],
    max: [f64; 4],
    within_2_sigma_pct: f64,
    valid_pct: f64,
}

fn readme_rows() -> HashMap<String, Row> {
    let text = std::fs::read_to_string("README.md").unwrap();
    let mut rows = HashMap::new();
    for line in text
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(" km/h mu "))
    {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 8, "README row: {line}");
        let pair = |c: &str| -> (f64, f64) {
            let (a, b) = c
                .split_once(" / ")
                .unwrap_or_else(|| panic!("{c} in {line}"));
            (a.parse().unwrap(), b.parse().unwrap())
        };
        let pct = |c: &str| -> f64 { c.trim_end_matches(" %").parse().unwrap() };
        let est: Vec<(f64, f64)> = cells[2..6].iter().map(|c| pair(c)).collect();
        rows.insert(
            cells[0].to_owned(),
            Row {
                peak: cells[1].parse().unwrap(),
                rmse: [0, 1, 2, 3].map(|k| est[k].0),
                max: [0, 1, 2, 3].map(|k| est[k].1),
                within_2_sigma_pct: pct(cells[6]),
                valid_pct: pct(cells[7]),
            },
        );
    }
    rows
}

/// Checks one computed row against the README's, each cell to its printed rounding.
fn check(label: &str, row: &Row, peak: f64, rmse: [f64; 4], max: [f64; 4], w2s: f64, valid: f64) {
    let near = |what: &str, got: f64, quoted: f64, half_ulp: f64| {
        assert!(
            (got - quoted).abs() <= half_ulp + 1e-9,
            "{label}: {what} is {got}, the README says {quoted}"
        );
    };
    near("peak |beta|", peak, row.peak, 0.005);
    for k in 0..4 {
        near(
            &format!("RMSE of estimator {k}"),
            rmse[k],
            row.rmse[k],
            0.0005,
        );
        near(
            &format!("max error of estimator {k}"),
            max[k],
            row.max[k],
            0.005,
        );
    }
    near("in 2 sigma", 100.0 * w2s, row.within_2_sigma_pct, 0.05);
    near("VALID", 100.0 * valid, row.valid_pct, 0.05);
}

#[test]
fn eval_paper_json_matches_the_readme_table() {
    let rows = readme_rows();
    assert_eq!(rows.len(), 22, "the README table has 22 rows");
    let plots = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_sideslip"))
        .args(["eval", "--paper", "--json", "--plots"])
        .arg(plots.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    let four = |x: &serde_json::Value| -> [f64; 4] {
        let a = x.as_array().unwrap();
        [f(&a[0]), f(&a[1]), f(&a[2]), f(&a[3])]
    };
    for r in results {
        let c = &r["case"];
        let label = format!(
            "{} {:.0} km/h mu {} {}",
            c["maneuver"].as_str().unwrap(),
            f(&c["speed_kmh"]),
            f(&c["mu"]),
            c["tire"].as_str().unwrap()
        );
        let row = rows
            .get(&label)
            .unwrap_or_else(|| panic!("no README row {label}"));
        check(
            &label,
            row,
            f(&r["peak_beta_deg"]),
            four(&r["rmse_deg"]),
            four(&r["max_error_deg"]),
            f(&r["within_2_sigma"]),
            f(&r["valid_fraction"]),
        );
    }
    assert!(v["targets"].as_array().is_some_and(|t| !t.is_empty()));
}

#[test]
fn every_row_of_the_readme_table_is_what_eval_computes() {
    let rows = readme_rows();
    let plots = tempfile::tempdir().unwrap();
    let report = evaluate(&EvalOptions {
        model: Some(Path::new("models/default.json").to_owned()),
        config: None,
        vehicle: None,
        drives: Vec::new(),
        window: Window::all(),
        min_speed_mps: MIN_SPEED_MPS,
        paper: false,
        plots: plots.path().to_owned(),
        seed: 7,
    })
    .unwrap();
    assert_eq!(report.results.len(), rows.len());
    for r in &report.results {
        let label = r.label.clone();
        let row = rows
            .get(&label)
            .unwrap_or_else(|| panic!("no README row {label}"));
        check(
            &label,
            row,
            r.peak_beta_deg,
            r.rmse_deg,
            r.max_error_deg,
            r.within_2_sigma,
            r.valid_fraction,
        );
    }
}
