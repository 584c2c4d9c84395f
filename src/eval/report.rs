//! The eval table and the accuracy targets, checked on the rows.

use std::fmt::Write;

use super::rows::{Row, grip_target_text};
use super::score::{
    ENVELOPE_MARGIN_DEG, GRIP_FLAG_FROM_DEG, SMALL_BETA_DEG, SMALL_BETA_RUN_AWAY_DEG,
};
use super::trace::{BASELINES, ESTIMATORS, FUSED, NNLI};

/// The table: one row per case, per estimator the median and 90th-percentile RMSE and
/// the 90th-percentile max |error| over the sensor seeds.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = write!(s, "{:<46} {:>6}", "maneuver (truth tyre)", "peak");
    for e in ESTIMATORS {
        let _ = write!(s, " | {e:>20}");
    }
    let _ = writeln!(s, " | {:>5} {:>5} {:>5}", "2sig", "2sig", "valid");
    let _ = write!(s, "{:<46} {:>6}", "", "|b|deg");
    for _ in ESTIMATORS {
        let _ = write!(s, " | {:>6} {:>6} {:>6}", "rmse50", "rmse90", "max90");
    }
    let _ = writeln!(s, " | {:>5} {:>5} {:>5}", "fused", "nnli", "%");
    for r in rows {
        let label = if r.seeds.len() > 1 {
            format!("{} x{}", r.label, r.seeds.len())
        } else {
            r.label.clone()
        };
        let _ = write!(s, "{label:<46} {:>6.2}", r.peak_beta_deg.median);
        for k in 0..ESTIMATORS.len() {
            if r.rmse_deg[k].median.is_nan() {
                let _ = write!(s, " | {:>6} {:>6} {:>6}", "-", "-", "-");
            } else {
                let _ = write!(
                    s,
                    " | {:>6.3} {:>6.3} {:>6.2}",
                    r.rmse_deg[k].median, r.rmse_deg[k].p90, r.max_error_deg[k].p90
                );
            }
        }
        let _ = writeln!(
            s,
            " | {:>5.1} {:>5.1} {:>5.1}",
            100.0 * r.within_2_sigma.median,
            100.0 * r.nnli_within_2_sigma.median,
            100.0 * r.valid_fraction.median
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

fn miss(rs: &[&Row], bad: &dyn Fn(&Row) -> Option<String>) -> Vec<String> {
    rs.iter()
        .filter_map(|r| bad(r).map(|d| format!("{}: {d}", r.label)))
        .collect()
}

/// Best 90th-percentile RMSE among the baselines that ran.
fn best_baseline(r: &Row) -> f64 {
    r.rmse_deg[BASELINES..]
        .iter()
        .map(|s| s.p90)
        .filter(|v| !v.is_nan())
        .fold(f64::INFINITY, f64::min)
}

/// The miss of "fused no worse than the best baseline" (`factor` 1), or "at most
/// `factor` of it".
fn above_best_baseline(r: &Row, factor: f64) -> Option<String> {
    let best = best_baseline(r);
    let fused = r.rmse_deg[FUSED].p90;
    (fused > factor * best).then(|| format!("fused {fused:.3} vs best baseline {best:.3}"))
}

fn coverage(r: &Row) -> Option<String> {
    let w = r.within_2_sigma.median;
    (!(0.90..=0.98).contains(&w)).then(|| format!("{:.1} %", 100.0 * w))
}

fn grip(r: &Row) -> Option<String> {
    let g = r.grip_loss.as_ref()?;
    let late = g.worst_flag_delay_s.is_none_or(|d| d > 0.2);
    (g.worst_valid_clear_fraction < 0.9 || late).then(|| {
        format!(
            "VALID clear on {:.1} % (worst run), flagged after {}",
            100.0 * g.worst_valid_clear_fraction,
            g.worst_flag_delay_s
                .map_or("never".to_owned(), |d| format!("{:.0} ms", 1e3 * d))
        )
    })
}

/// What VALID and the published β promise on every row, simulated or recorded (the
/// 90th percentile over the seeds): VALID means the error is within 3σ (on ≥ 99 % of
/// the VALID instants), the fused β stays within the physical envelope unless LOST_GRIP
/// says the kinematics alone are followed, and the fusion never makes the network's
/// estimate much worse.
pub fn honesty_targets(rows: &[Row]) -> Vec<Target> {
    let all: Vec<&Row> = rows.iter().collect();
    vec![
        Target::from_misses(
            "VALID means it: fused |error| <= 3 sigma on >= 99 % of the VALID instants",
            miss(&all, &|r| {
                let v = r.valid_beyond_3_sigma.p90;
                (v > 0.01).then(|| format!("{:.1} % beyond 3 sigma", 100.0 * v))
            }),
        ),
        Target::from_misses(
            &format!(
                "physical envelope: fused |beta| <= max(|prior|, |NNLI|) + {ENVELOPE_MARGIN_DEG} deg unless LOST_GRIP"
            ),
            miss(&all, &|r| {
                let v = r.outside_envelope.p90;
                (v > 0.0).then(|| format!("outside on {:.2} %", 100.0 * v))
            }),
        ),
        Target::from_misses(
            "no run-away: fused RMSE <= 1.1 x the NNLI's",
            miss(&all, &|r| {
                let (f, n) = (r.rmse_deg[FUSED].p90, r.rmse_deg[NNLI].p90);
                (f > 1.1 * n).then(|| format!("fused {f:.3} vs NNLI {n:.3}"))
            }),
        ),
        Target::from_misses(
            &format!(
                "no run-away where |beta| < {SMALL_BETA_DEG} deg: fused max |error| <= the NNLI's + {SMALL_BETA_RUN_AWAY_DEG} deg"
            ),
            miss(&all, &|r| {
                let [f, n] = r.small_beta_max_error_deg.each_ref().map(|s| s.p90);
                (f > n + SMALL_BETA_RUN_AWAY_DEG)
                    .then(|| format!("fused max {f:.2} vs NNLI {n:.2}"))
            }),
        ),
        Target::from_misses(
            &format!(
                "no false alarm: LOST_GRIP never raised on a run whose true |beta| stays below {GRIP_FLAG_FROM_DEG} deg"
            ),
            miss(&all, &|r| {
                r.false_grip_alarms
                    .as_ref()
                    .filter(|a| a.alarms > 0)
                    .map(|a| format!("{} alarms over {:.1} min", a.alarms, a.over_s / 60.0))
            }),
        ),
    ]
}

/// The targets of the generalization suite (`--generalization`).
pub fn generalization_targets(rows: &[Row]) -> Vec<Target> {
    let all: Vec<&Row> = rows.iter().collect();
    let mut out = vec![
        Target::from_misses(
            "generalization: fused RMSE <= 0.40 deg on every row",
            miss(&all, &|r| {
                let v = r.rmse_deg[FUSED].p90;
                (v > 0.40).then(|| format!("rmse {v:.3}"))
            }),
        ),
        Target::from_misses(
            "generalization: fused RMSE no worse than the best baseline",
            miss(&all, &|r| above_best_baseline(r, 1.0)),
        ),
    ];
    out.extend(honesty_targets(rows));
    out
}

/// The friction table: per row, where the tyres were worked how close μ̂ came, how
/// much of the time μ was observed (GRIP VALID), whether MU_SIGMA covered the truth
/// where it was not, the slowest return after a change of road, the utilisation and
/// μ̂ where VALID (all a recorded drive, whose μ is unknown, can show).
pub fn friction_table(rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<46} | {:>6} {:>7} {:>6} | {:>5} {:>6} | {:>6} | {:>8} | {:>5} {:>6}",
        "friction (mu-hat against the truth)",
        "worked",
        "in 0.1",
        "rmse",
        "valid",
        "wrong",
        "2sig",
        "reconv.",
        "util",
        "mu-hat"
    );
    let _ = writeln!(
        s,
        "{:<46} | {:>6} {:>7} {:>6} | {:>5} {:>6} | {:>6} | {:>8} | {:>5} {:>6}",
        "", "s", "p10 %", "median", "%", "%", "p10 %", "worst s", "p95", "valid"
    );
    let pct = |v: f64| {
        if v.is_nan() {
            "-".to_owned()
        } else {
            format!("{:.1}", 100.0 * v)
        }
    };
    let num = |v: f64, d: usize| {
        if v.is_nan() {
            "-".to_owned()
        } else {
            format!("{v:.d$}")
        }
    };
    for r in rows {
        let Some(f) = &r.friction else { continue };
        let label = if r.seeds.len() > 1 {
            format!("{} x{}", r.label, r.seeds.len())
        } else {
            r.label.clone()
        };
        let reconverge = match (f.road_changes, f.worst_reconverge_s) {
            (0, _) => "-".to_owned(),
            (_, Some(w)) => format!("{w:.2}"),
            (_, None) => "never".to_owned(),
        };
        let _ = writeln!(
            s,
            "{label:<46} | {:>6} {:>7} {:>6} | {:>5} {:>6} | {:>6} | {:>8} | {:>5} {:>6}",
            num(f.worked_s.median, 1),
            pct(f.worked_within_p10),
            num(f.worked_rmse.median, 3),
            pct(f.observable_share.median),
            pct(f.valid_wrong.median),
            pct(f.unobservable_in_2_sigma_p10),
            reconverge,
            num(f.utilisation_p95.median, 2),
            num(f.median_valid_mu.median, 2),
        );
    }
    if rows
        .iter()
        .any(|r| r.friction.is_some() && r.case.is_none())
    {
        let _ = writeln!(
            s,
            "(a recorded drive's mu is unknown: only GRIP VALID, the utilisation and mu-hat where VALID are shown)"
        );
    }
    s
}

/// The friction estimate's targets (issue 24), on every row of the friction suite.
pub fn friction_targets(rows: &[Row]) -> Vec<Target> {
    let with: Vec<&Row> = rows.iter().filter(|r| r.friction.is_some()).collect();
    let f = |r: &Row| r.friction.clone().expect("filtered");
    vec![
        Target::from_misses(
            "friction: where the true utilisation is >= 50 % for >= 1 s, |mu-hat - mu| <= 0.1 on >= 90 % of the instants (10th percentile over the seeds)",
            miss(&with, &|r| {
                let v = f(r).worked_within_p10;
                (v < 0.9).then(|| format!("{:.1} %", 100.0 * v))
            }),
        ),
        Target::from_misses(
            "friction: after a change of road, within 0.1 again at most 2 s after the tyres are next worked to >= 50 %",
            miss(&with, &|r| {
                let g = f(r);
                match (g.road_changes, g.worst_reconverge_s) {
                    (0, _) => None,
                    (_, Some(w)) if w <= 2.0 => None,
                    (_, Some(w)) => Some(format!("{w:.2} s")),
                    (_, None) => Some("not within the run".to_owned()),
                }
            }),
        ),
        Target::from_misses(
            "friction: where GRIP VALID is clear, the true mu within mu-hat +- 2 MU_SIGMA on >= 90 % (10th percentile over the seeds)",
            miss(&with, &|r| {
                let v = f(r).unobservable_in_2_sigma_p10;
                (v < 0.9).then(|| format!("{:.1} %", 100.0 * v))
            }),
        ),
        Target::from_misses(
            "friction: with GRIP VALID set, |mu-hat - mu| > 0.1 on <= 5 % of the instants (90th percentile over the seeds)",
            miss(&with, &|r| {
                let v = f(r).valid_wrong.p90;
                (v > 0.05).then(|| format!("{:.1} %", 100.0 * v))
            }),
        ),
    ]
}

/// The targets of recorded drives (README, "Results on a real car").
pub fn recorded_targets(rows: &[Row]) -> Vec<Target> {
    let all: Vec<&Row> = rows.iter().collect();
    let mut out = vec![
        Target::from_misses(
            "recorded drives: fused RMSE <= 0.30 deg",
            miss(&all, &|r| {
                let v = r.rmse_deg[FUSED].p90;
                (v > 0.30).then(|| format!("fused {v:.3}"))
            }),
        ),
        Target::from_misses(
            "recorded drives: fused RMSE below every baseline",
            miss(&all, &|r| above_best_baseline(r, 1.0)),
        ),
        Target::from_misses(
            "recorded drives: VALID on >= 95 % of the instants above the minimum speed",
            miss(&all, &|r| {
                let v = r.valid_fraction.median;
                (v < 0.95).then(|| format!("VALID {:.1} %", 100.0 * v))
            }),
        ),
        Target::from_misses(
            "recorded drives: +-2 sigma covers the truth on 90-98 % of the instants",
            miss(&all, &coverage),
        ),
    ];
    out.extend(honesty_targets(rows));
    out
}

/// The accuracy targets (README, Results) against these rows; every RMSE and max is
/// the 90th percentile over the sensor seeds.
pub fn targets(rows: &[Row]) -> Vec<Target> {
    let mut out = Vec::new();
    let select = |f: &dyn Fn(&super::cases::Case) -> bool| -> Vec<&Row> {
        rows.iter()
            .filter(|r| r.case.as_ref().is_some_and(f))
            .collect()
    };
    let paper = select(&|c| c.paper);
    let long = select(&|c| c.long_drive.is_some());
    let all: Vec<&Row> = rows.iter().collect();
    let mut push = |name: &str, misses: Vec<String>| out.push(Target::from_misses(name, misses));
    push(
        "paper maneuvers: fused RMSE <= 0.10 deg and <= 5 % of peak |beta|, max |error| <= 0.3 deg",
        miss(&paper, &|r| {
            let (rmse, max) = (r.rmse_deg[FUSED].p90, r.max_error_deg[FUSED].p90);
            let peak = r.peak_beta_deg.median;
            (rmse > 0.10 || rmse > 0.05 * peak || max > 0.3).then(|| {
                format!(
                    "rmse {rmse:.3}, {:.1} % of peak, max {max:.2}",
                    100.0 * rmse / peak
                )
            })
        }),
    );
    push(
        "every simulated row: fused RMSE <= 0.2 deg",
        miss(&all, &|r| {
            let v = r.rmse_deg[FUSED].p90;
            (v > 0.2).then(|| format!("rmse {v:.3}"))
        }),
    );
    push(
        "every simulated row: fused RMSE no worse than the best baseline",
        miss(&all, &|r| above_best_baseline(r, 1.0)),
    );
    push(
        "long drives: fused RMSE at most half the best baseline's",
        miss(&long, &|r| above_best_baseline(r, 0.5)),
    );
    push(
        "every row: +-2 sigma covers the truth on 90-98 % of the instants (median over seeds)",
        miss(&all, &coverage),
    );
    push(&grip_target_text(), miss(&all, &grip));
    out.extend(honesty_targets(rows));
    out
}
