//! A table row over many sensor seeds: every figure as its median and 90th percentile
//! over the runs (one draw of the sensor errors each), so one lucky or unlucky draw of
//! the biases does not make the row.

use serde::Serialize;

use super::friction::FrictionScore;
use super::score::{CaseResult, GRIP_FLAG_FROM_DEG, GRIP_LOST_DEG};

/// A figure over the runs of a row.
#[derive(Copy, Clone, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// Median (the mean of the middle two for an even count).
    pub median: f64,
    /// 90th percentile (nearest rank: the value 90 % of the runs are at or below).
    pub p90: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (NaN when any is NaN: an estimator that did not run).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Spread {
        let mut v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() || v.iter().any(|x| x.is_nan()) {
            return Spread {
                median: f64::NAN,
                p90: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
            };
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        let rank = (0.9 * n as f64).ceil() as usize;
        Spread {
            median,
            p90: v[rank.clamp(1, n) - 1],
            min: v[0],
            max: v[n - 1],
        }
    }
}

/// Loss of grip over a row's runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GripSummary {
    /// Runs in which |β| passed the loss-of-grip threshold.
    pub runs: usize,
    /// The smallest share of those instants with VALID clear, over those runs.
    pub worst_valid_clear_fraction: f64,
    /// The longest delay from |β| passing the flag threshold to VALID clear, s
    /// (None: some run never cleared VALID).
    pub worst_flag_delay_s: Option<f64>,
}

/// One row of the eval table.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// Label.
    pub label: String,
    /// The simulated case (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case: Option<super::cases::Case>,
    /// Sensor seeds of the runs (empty: a recorded drive).
    pub seeds: Vec<u64>,
    /// Largest |β| of the truth, deg.
    pub peak_beta_deg: Spread,
    /// RMSE per estimator (`ESTIMATORS` order), deg.
    pub rmse_deg: [Spread; 5],
    /// Max |error| per estimator, deg.
    pub max_error_deg: [Spread; 5],
    /// Jitter of the fused estimate and the network's, deg.
    pub jitter_deg: [Spread; 2],
    /// Share of instants within ±2σ of the fused estimate.
    pub within_2_sigma: Spread,
    /// The same for the network alone.
    pub nnli_within_2_sigma: Spread,
    /// Share of instants with VALID set.
    pub valid_fraction: Spread,
    /// Among VALID instants, the share with the fused error beyond 3σ.
    pub valid_beyond_3_sigma: Spread,
    /// Share of instants with the fused β outside the physical envelope.
    pub outside_envelope: Spread,
    /// Share of instants whose operating point is novel (outside the joint domain).
    pub novel_share: Spread,
    /// Share of instants whose β is the fallback members'.
    pub fallback_share: Spread,
    /// Max |error| of the fused estimate and the network's where the true |β| is small
    /// (below `SMALL_BETA_DEG`), deg.
    pub small_beta_max_error_deg: [Spread; 2],
    /// False loss-of-grip alarms over the runs that do not slide (None: every run slides).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_grip_alarms: Option<FalseAlarms>,
    /// Restarts of the fused filter by its time bound, summed over the runs.
    pub fusion_restarts: usize,
    /// Loss of grip (None: no run lost it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grip_loss: Option<GripSummary>,
    /// The friction estimate over the runs (None: the model has no grip estimate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionRow>,
    /// Every run.
    pub runs: Vec<CaseResult>,
}

/// False loss-of-grip alarms of a row's runs that do not slide.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FalseAlarms {
    /// LOST_GRIP onsets, summed over the runs.
    pub alarms: usize,
    /// Over this much scored driving, s.
    pub over_s: f64,
}

impl Row {
    /// The row of `runs` (at least one).
    pub fn of(runs: Vec<CaseResult>) -> Row {
        let first = &runs[0];
        let per = |f: &dyn Fn(&CaseResult) -> f64| Spread::of(runs.iter().map(f));
        let lost: Vec<_> = runs.iter().filter_map(|r| r.grip_loss.as_ref()).collect();
        let grip_loss = (!lost.is_empty()).then(|| GripSummary {
            runs: lost.len(),
            worst_valid_clear_fraction: lost
                .iter()
                .map(|g| g.valid_clear_fraction)
                .fold(1.0, f64::min),
            worst_flag_delay_s: lost
                .iter()
                .map(|g| g.flag_delay_s)
                .try_fold(0.0f64, |w, d| d.map(|d| w.max(d))),
        });
        Row {
            label: first.label.clone(),
            case: first.case.clone(),
            seeds: runs.iter().filter_map(|r| r.seed).collect(),
            peak_beta_deg: per(&|r| r.peak_beta_deg),
            rmse_deg: [0, 1, 2, 3, 4].map(|k| per(&|r| r.rmse_deg[k])),
            max_error_deg: [0, 1, 2, 3, 4].map(|k| per(&|r| r.max_error_deg[k])),
            jitter_deg: [0, 1].map(|k| per(&|r| r.jitter_deg[k])),
            within_2_sigma: per(&|r| r.within_2_sigma),
            nnli_within_2_sigma: per(&|r| r.nnli_within_2_sigma),
            valid_fraction: per(&|r| r.valid_fraction),
            valid_beyond_3_sigma: per(&|r| r.valid_beyond_3_sigma),
            outside_envelope: per(&|r| r.outside_envelope),
            novel_share: per(&|r| r.novel_share),
            fallback_share: per(&|r| r.fallback_share),
            small_beta_max_error_deg: [0, 1].map(|k| per(&|r| r.small_beta_max_error_deg[k])),
            fusion_restarts: runs.iter().map(|r| r.fusion_restarts).sum(),
            false_grip_alarms: runs
                .iter()
                .filter_map(|r| r.false_grip_alarms.map(|n| (n, r.scored_s)))
                .fold(None, |acc: Option<FalseAlarms>, (n, s)| {
                    let a = acc.unwrap_or_default();
                    Some(FalseAlarms {
                        alarms: a.alarms + n,
                        over_s: a.over_s + s,
                    })
                }),
            grip_loss,
            friction: FrictionRow::of(runs.iter().filter_map(|r| r.friction.as_ref())),
            runs,
        }
    }
}

/// The friction figures of a row over its runs.
#[derive(Clone, Debug, Serialize)]
pub struct FrictionRow {
    /// Worked time per run, s.
    pub worked_s: Spread,
    /// Share of the worked instants within [`super::friction::MU_TOLERANCE`]: its 10th percentile over
    /// the runs is the row's figure (the target is on 90 % of the runs).
    pub worked_within_p10: f64,
    /// RMS of μ̂ − μ where worked.
    pub worked_rmse: Spread,
    /// Share VALID.
    pub observable_share: Spread,
    /// Share of VALID instants wrong by more than [`super::friction::MU_TOLERANCE`].
    pub valid_wrong: Spread,
    /// Truth within ±2σ where not VALID: 10th percentile over the runs.
    pub unobservable_in_2_sigma_p10: f64,
    /// The slowest reconvergence over the runs' road changes, s (None: some change was
    /// never followed within its run, or the row has none).
    pub worst_reconverge_s: Option<f64>,
    /// Road changes over the runs.
    pub road_changes: usize,
    /// Recorded drives: μ̂'s median where VALID.
    pub median_valid_mu: Spread,
    /// The published utilisation's 95th percentile.
    pub utilisation_p95: Spread,
}

impl FrictionRow {
    /// The row of `runs` (None when none has a grip estimate).
    pub fn of<'a>(runs: impl IntoIterator<Item = &'a FrictionScore>) -> Option<FrictionRow> {
        let runs: Vec<&FrictionScore> = runs.into_iter().collect();
        if runs.is_empty() {
            return None;
        }
        let finite = |g: &dyn Fn(&FrictionScore) -> f64| {
            let v: Vec<f64> = runs
                .iter()
                .map(|r| g(r))
                .filter(|x| x.is_finite())
                .collect();
            if v.is_empty() {
                Spread::of([f64::NAN])
            } else {
                Spread::of(v)
            }
        };
        let p10 = |g: &dyn Fn(&FrictionScore) -> f64| {
            let mut v: Vec<f64> = runs.iter().map(|r| g(r)).collect();
            super::friction::quantile(&mut v, 0.1)
        };
        let changes: Vec<Option<f64>> = runs
            .iter()
            .flat_map(|r| r.reconverge_s.iter().copied())
            .collect();
        let worst = if changes.is_empty() || changes.iter().any(|c| c.is_none()) {
            None
        } else {
            changes.iter().flatten().copied().reduce(f64::max)
        };
        Some(FrictionRow {
            worked_s: finite(&|r| r.worked_s),
            worked_within_p10: p10(&|r| r.worked_within),
            worked_rmse: finite(&|r| r.worked_rmse),
            observable_share: finite(&|r| r.observable_share),
            valid_wrong: finite(&|r| r.valid_wrong),
            unobservable_in_2_sigma_p10: p10(&|r| r.unobservable_in_2_sigma),
            worst_reconverge_s: worst,
            road_changes: changes.len(),
            median_valid_mu: finite(&|r| r.median_valid_mu),
            utilisation_p95: finite(&|r| r.utilisation_p95),
        })
    }
}

/// What the loss-of-grip target asks, for the README and the table.
pub fn grip_target_text() -> String {
    format!(
        "loss of grip: where the true |beta| exceeds {GRIP_LOST_DEG} deg, VALID clear on >= 90 % of those instants and within 200 ms of |beta| first passing {GRIP_FLAG_FROM_DEG} deg"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_nearest_rank_percentile() {
        let s = Spread::of((1..=20).map(f64::from));
        assert_eq!((s.median, s.p90, s.min, s.max), (10.5, 18.0, 1.0, 20.0));
        let s = Spread::of([3.0, 1.0, 2.0]);
        assert_eq!((s.median, s.p90), (2.0, 3.0));
        assert!(Spread::of([1.0, f64::NAN]).median.is_nan());
    }
}
