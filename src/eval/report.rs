//! The eval table and the accuracy targets, checked on the results.

use std::fmt::Write;

use super::{CaseResult, ESTIMATORS};

/// The table: one row per run, RMSE and max |error| per estimator.
pub fn table(results: &[CaseResult]) -> String {
    let mut s = String::new();
    let _ = write!(s, "{:<44} {:>6}", "maneuver (truth tyre)", "peak");
    for e in ESTIMATORS {
        let _ = write!(s, " | {e:>13}");
    }
    let _ = writeln!(s, " | {:>5} {:>5}", "2sig", "valid");
    let _ = write!(s, "{:<44} {:>6}", "", "|b|deg");
    for _ in ESTIMATORS {
        let _ = write!(s, " | {:>6} {:>6}", "rmse", "max");
    }
    let _ = writeln!(s, " | {:>5} {:>5}", "%", "%");
    for r in results {
        let _ = write!(s, "{:<44} {:>6.2}", r.label, r.peak_beta_deg);
        for k in 0..ESTIMATORS.len() {
            if r.rmse_deg[k].is_nan() {
                let _ = write!(s, " | {:>6} {:>6}", "-", "-");
            } else {
                let _ = write!(s, " | {:>6.3} {:>6.2}", r.rmse_deg[k], r.max_error_deg[k]);
            }
        }
        let _ = writeln!(
            s,
            " | {:>5.1} {:>5.1}",
            100.0 * r.within_2_sigma,
            100.0 * r.valid_fraction
        );
    }
    s
}

/// One accuracy target and whether it was met.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Target {
    /// What it asks.
    pub name: String,
    /// Met.
    pub met: bool,
    /// The numbers behind it (the misses).
    pub detail: String,
}

fn miss(rs: &[&CaseResult], bad: &dyn Fn(&CaseResult) -> Option<String>) -> Vec<String> {
    rs.iter()
        .filter_map(|r| bad(r).map(|d| format!("{}: {d}", r.label)))
        .collect()
}

/// Best RMSE among the baselines that ran.
fn best_baseline(r: &CaseResult) -> f64 {
    r.rmse_deg[1..]
        .iter()
        .cloned()
        .filter(|v| !v.is_nan())
        .fold(f64::INFINITY, f64::min)
}

impl Target {
    /// A target met when nothing missed it.
    fn from_misses(name: &str, misses: Vec<String>) -> Target {
        Target {
            name: name.into(),
            met: misses.is_empty(),
            detail: misses.join("; "),
        }
    }
}

/// The miss of "NNLI below every baseline that ran", if it is one.
fn above_a_baseline(r: &CaseResult) -> Option<String> {
    let best = best_baseline(r);
    (r.rmse_deg[0] >= best).then(|| format!("NNLI {:.3} vs best baseline {best:.3}", r.rmse_deg[0]))
}

/// The targets of recorded drives (README, "Results on a real car"): below every
/// baseline that ran, VALID on at least 95 % of the scored instants.
pub fn recorded_targets(results: &[CaseResult]) -> Vec<Target> {
    let all: Vec<&CaseResult> = results.iter().collect();
    vec![
        Target::from_misses(
            "recorded drives: NNLI RMSE below every baseline",
            miss(&all, &above_a_baseline),
        ),
        Target::from_misses(
            "recorded drives: VALID on >= 95 % of the instants above the minimum speed",
            miss(&all, &|r| {
                (r.valid_fraction < 0.95)
                    .then(|| format!("VALID {:.1} %", 100.0 * r.valid_fraction))
            }),
        ),
    ]
}

/// The accuracy targets (README, Results) against these results.
pub fn targets(results: &[CaseResult]) -> Vec<Target> {
    let mut out = Vec::new();
    let paper: Vec<&CaseResult> = results
        .iter()
        .filter(|r| r.case.as_ref().is_some_and(|c| c.paper))
        .collect();
    let mut push = |name: &str, misses: Vec<String>| out.push(Target::from_misses(name, misses));
    push(
        "paper maneuvers: NNLI RMSE <= 0.15 deg and <= 10 % of peak |beta|, max |error| <= 0.5 deg",
        miss(&paper, &|r| {
            let (rmse, max) = (r.rmse_deg[0], r.max_error_deg[0]);
            (rmse > 0.15 || rmse > 0.1 * r.peak_beta_deg || max > 0.5).then(|| {
                format!(
                    "rmse {rmse:.3}, {:.0} % of peak, max {max:.2}",
                    100.0 * rmse / r.peak_beta_deg
                )
            })
        }),
    );
    let all: Vec<&CaseResult> = results.iter().collect();
    push(
        "every maneuver, either tyre: NNLI RMSE <= 0.3 deg",
        miss(&all, &|r| {
            (r.rmse_deg[0] > 0.3).then(|| format!("rmse {:.3}", r.rmse_deg[0]))
        }),
    );
    push(
        "NNLI RMSE below every baseline on every maneuver",
        miss(&all, &above_a_baseline),
    );
    let mu04: Vec<&CaseResult> = results
        .iter()
        .filter(|r| r.case.as_ref().is_some_and(|c| (c.mu - 0.4).abs() < 1e-9))
        .collect();
    push(
        "mu 0.4 maneuvers: NNLI RMSE <= half the linear KF's",
        miss(&mu04, &|r| {
            (r.rmse_deg[0] > 0.5 * r.rmse_deg[2]).then(|| {
                format!(
                    "NNLI {:.3} vs linear KF {:.3}",
                    r.rmse_deg[0], r.rmse_deg[2]
                )
            })
        }),
    );
    out
}
