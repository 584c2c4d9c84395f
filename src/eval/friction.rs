//! Scoring the friction estimate ([`crate::estimator::grip`]) of a run against the
//! simulator's μ: where the tyres were worked, how close μ̂ came; where they were not,
//! whether MU_SIGMA said so; how fast μ̂ came back after a change of road.

use serde::Serialize;

use super::trace::Trace;

/// The true utilisation from which μ is observable, and how long it must last, s.
pub const WORKED_UTILISATION: f64 = 0.5;
/// See [`WORKED_UTILISATION`].
pub const WORKED_FOR_S: f64 = 1.0;
/// |μ̂ − μ| within this is right.
pub const MU_TOLERANCE: f64 = 0.1;
/// A change of the true μ by at least this between instants is a road change.
pub const MU_STEP: f64 = 0.1;

/// The friction scores of one run (None when the model has no grip estimate).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FrictionScore {
    /// Scored time inside stretches of true utilisation ≥ [`WORKED_UTILISATION`] that
    /// last ≥ [`WORKED_FOR_S`], s.
    pub worked_s: f64,
    /// Share of those instants with |μ̂ − μ| ≤ [`MU_TOLERANCE`] (NaN: none).
    pub worked_within: f64,
    /// RMS of μ̂ − μ over them (NaN: none).
    pub worked_rmse: f64,
    /// Share of scored instants with the GRIP frame's VALID set.
    pub observable_share: f64,
    /// Among those, the share with |μ̂ − μ| > [`MU_TOLERANCE`]: a wrong μ̂ said VALID
    /// (NaN: never VALID).
    pub valid_wrong: f64,
    /// Among the instants with VALID clear, the share whose true μ lies within μ̂ ± 2σ
    /// (NaN: always VALID).
    pub unobservable_in_2_sigma: f64,
    /// Per road change followed by a worked stretch (utilisation ≥
    /// [`WORKED_UTILISATION`] for ≥ [`WORKED_FOR_S`]) before the next change: from the
    /// stretch's start to the first instant with |μ̂ − μ| ≤ [`MU_TOLERANCE`], s (None:
    /// not before the next change or the run's end).
    pub reconverge_s: Vec<Option<f64>>,
    /// Recorded drives (no true μ): μ̂'s median over the VALID instants (NaN: never).
    pub median_valid_mu: f64,
    /// The published utilisation's 95th percentile.
    pub utilisation_p95: f64,
}

/// The friction scores of `tr` over its scored instants; None without a grip estimate.
pub fn score(tr: &Trace) -> Option<FrictionScore> {
    let f = &tr.friction;
    if f.mu.len() != tr.t.len() || f.mu.is_empty() {
        return None;
    }
    let idx: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.scored[i]).collect();
    let err = |i: usize| (f.mu[i] - f.truth[i]).abs();
    let share = |of: &[usize], pred: &dyn Fn(usize) -> bool| {
        if of.is_empty() {
            f64::NAN
        } else {
            of.iter().filter(|&&i| pred(i)).count() as f64 / of.len() as f64
        }
    };
    // The worked stretches over every instant (a change's reconvergence may start in
    // the warm-up), their scored instants for the shares.
    let all_worked = worked_instants(tr);
    let worked: Vec<usize> = all_worked
        .iter()
        .copied()
        .filter(|&i| tr.scored[i])
        .collect();
    let valid: Vec<usize> = idx.iter().copied().filter(|&i| f.valid[i]).collect();
    let unobservable: Vec<usize> = idx.iter().copied().filter(|&i| !f.valid[i]).collect();
    let rmse = if worked.is_empty() {
        f64::NAN
    } else {
        (worked.iter().map(|&i| err(i).powi(2)).sum::<f64>() / worked.len() as f64).sqrt()
    };
    let mut valid_mu: Vec<f64> = valid.iter().map(|&i| f.mu[i]).collect();
    let mut util: Vec<f64> = idx.iter().map(|&i| f.utilisation[i]).collect();
    let share_of_truth = |of: &[usize], pred: &dyn Fn(usize) -> bool| {
        // A recorded drive's μ is unknown: nothing to compare with.
        if f.truth.iter().any(|m| m.is_finite()) {
            share(of, pred)
        } else {
            f64::NAN
        }
    };
    Some(FrictionScore {
        worked_s: worked.len() as f64 * step_s(tr),
        worked_within: share(&worked, &|i| err(i) <= MU_TOLERANCE),
        worked_rmse: rmse,
        observable_share: share(&idx, &|i| f.valid[i]),
        valid_wrong: share_of_truth(&valid, &|i| err(i) > MU_TOLERANCE),
        unobservable_in_2_sigma: share_of_truth(&unobservable, &|i| err(i) <= 2.0 * f.sigma[i]),
        reconverge_s: reconvergence(tr, &all_worked),
        median_valid_mu: quantile(&mut valid_mu, 0.5),
        utilisation_p95: quantile(&mut util, 0.95),
    })
}

/// The typical step between instants, s.
fn step_s(tr: &Trace) -> f64 {
    match tr.t.len() {
        0 | 1 => 0.0,
        n => (tr.t[n - 1] - tr.t[0]) / (n - 1) as f64,
    }
}

/// The instants inside stretches of true utilisation ≥ [`WORKED_UTILISATION`] of at
/// least [`WORKED_FOR_S`], in order.
fn worked_instants(tr: &Trace) -> Vec<usize> {
    let u = &tr.friction.true_utilisation;
    let mut out = Vec::new();
    let mut start = 0;
    let n = tr.t.len();
    while start < n {
        if u[start].is_nan() || u[start] < WORKED_UTILISATION {
            start += 1;
            continue;
        }
        let mut end = start;
        while end + 1 < n && u[end + 1] >= WORKED_UTILISATION {
            end += 1;
        }
        if tr.t[end] - tr.t[start] >= WORKED_FOR_S {
            out.extend(start..=end);
        }
        start = end + 1;
    }
    out
}

/// See [`FrictionScore::reconverge_s`]; `worked` from [`worked_instants`]. A change followed by no worked stretch before the next one gave the
/// estimate nothing to learn from and is not counted.
fn reconvergence(tr: &Trace, worked: &[usize]) -> Vec<Option<f64>> {
    let f = &tr.friction;
    let n = tr.t.len();
    let steps: Vec<usize> = (1..n)
        .filter(|&i| (f.truth[i] - f.truth[i - 1]).abs() >= MU_STEP)
        .collect();
    steps
        .iter()
        .enumerate()
        .filter_map(|(k, &s)| {
            let end = steps.get(k + 1).copied().unwrap_or(n);
            let from = worked.iter().copied().find(|&i| i >= s && i < end)?;
            Some(
                (from..end)
                    .find(|&i| (f.mu[i] - f.truth[i]).abs() <= MU_TOLERANCE)
                    .map(|i| tr.t[i] - tr.t[from]),
            )
        })
        .collect()
}

/// The `q` quantile (nearest rank) of the finite values of `v` (NaN: none).
pub(super) fn quantile(v: &mut Vec<f64>, q: f64) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::rows::FrictionRow;
    use crate::eval::trace::FrictionTrace;

    /// A trace at 100 Hz: μ 0.9 then 0.4 from 5 s, the car using 80 % of it from 2 s
    /// on, and μ̂ following `mu_hat(t)` with σ 0.05 and VALID where σ would allow.
    fn trace(mu_hat: impl Fn(f64) -> f64) -> Trace {
        let mut tr = Trace::default();
        let mut f = FrictionTrace::default();
        for i in 0..1000 {
            let t = i as f64 * 0.01;
            let mu = if t < 5.0 { 0.9 } else { 0.4 };
            tr.t.push(t);
            tr.scored.push(t >= 0.5);
            f.truth.push(mu);
            f.true_utilisation.push(if t >= 2.0 { 0.8 } else { 0.1 });
            f.mu.push(mu_hat(t));
            f.sigma.push(0.05);
            f.valid.push(t >= 2.0);
            f.utilisation.push(0.5);
        }
        tr.friction = f;
        tr
    }

    #[test]
    fn a_road_change_is_timed_from_the_tyres_being_worked_again() {
        // μ̂ follows the new road 1.5 s late.
        let tr = trace(|t| if t < 6.5 { 0.9 } else { 0.4 });
        let s = score(&tr).unwrap();
        assert_eq!(s.reconverge_s.len(), 1);
        let r = s.reconverge_s[0].unwrap();
        assert!((r - 1.5).abs() < 0.011, "{r}");
        // Worked from 2 s to 10 s (8 s); wrong for 1.5 s of it, all VALID.
        assert!((s.worked_s - 8.0).abs() < 0.05, "{}", s.worked_s);
        assert!(
            (s.worked_within - 6.5 / 8.0).abs() < 0.01,
            "{}",
            s.worked_within
        );
        assert!(
            (s.valid_wrong - 1.5 / 8.0).abs() < 0.01,
            "{}",
            s.valid_wrong
        );
        // Never VALID before 2 s, and there the truth (0.9) is within 2σ of μ̂ (0.9).
        assert!((s.unobservable_in_2_sigma - 1.0).abs() < 1e-12);
        assert!((s.observable_share - 8.0 / 9.5).abs() < 0.01);
    }

    #[test]
    fn a_change_never_followed_is_none_and_makes_the_row_worst_none() {
        let tr = trace(|_| 0.9);
        let s = score(&tr).unwrap();
        assert_eq!(s.reconverge_s, vec![None]);
        let good = score(&trace(|t| if t < 5.2 { 0.9 } else { 0.4 })).unwrap();
        let row = FrictionRow::of([&s, &good]).unwrap();
        assert_eq!(row.worst_reconverge_s, None);
        assert_eq!(row.road_changes, 2);
        let row = FrictionRow::of([&good]).unwrap();
        assert!(
            row.worst_reconverge_s
                .is_some_and(|w| (w - 0.2).abs() < 0.011)
        );
    }

    #[test]
    fn short_bursts_of_utilisation_are_not_worked() {
        let mut tr = trace(|_| 0.9);
        for (i, u) in tr.friction.true_utilisation.iter_mut().enumerate() {
            // 0.5 s bursts.
            *u = if (i / 50) % 2 == 0 { 0.8 } else { 0.1 };
        }
        assert_eq!(score(&tr).unwrap().worked_s, 0.0);
        assert!(score(&tr).unwrap().worked_within.is_nan());
    }
}
