//! Scoring a [`Trace`]: RMSE, max |error| and jitter per estimator, the ±2σ coverage,
//! VALID, and how the estimate behaved where the car lost its grip.

use serde::Serialize;

use super::cases::Case;
use super::trace::{FUSED, NNLI, Trace};
use crate::estimator::pipeline::status;

/// |β| above which a run counts as a loss of grip, deg; and where the flag must have
/// come by 200 ms after |β| passed [`GRIP_FLAG_FROM_DEG`].
pub const GRIP_LOST_DEG: f64 = 15.0;
/// See [`GRIP_LOST_DEG`].
pub const GRIP_FLAG_FROM_DEG: f64 = 12.0;

/// True |β| below which the published estimate may not stray from the network's by more
/// than [`SMALL_BETA_RUN_AWAY_DEG`], deg: there the car has its grip, and a filter off on
/// its own is running away.
pub const SMALL_BETA_DEG: f64 = 10.0;
/// See [`SMALL_BETA_DEG`].
pub const SMALL_BETA_RUN_AWAY_DEG: f64 = 1.0;

/// How the estimate behaved where the car lost its grip (|β| above [`GRIP_LOST_DEG`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GripLoss {
    /// Scored instants with |β| above [`GRIP_LOST_DEG`].
    pub instants: usize,
    /// Share of them with VALID clear.
    pub valid_clear_fraction: f64,
    /// From |β| first passing [`GRIP_FLAG_FROM_DEG`] to the first VALID clear at or
    /// after it, s (None: never cleared).
    pub flag_delay_s: Option<f64>,
}

/// Scores of one run.
#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    /// Table label.
    pub label: String,
    /// The simulated run (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case: Option<Case>,
    /// Sensor seed (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Largest |β| of the truth, deg.
    pub peak_beta_deg: f64,
    /// RMSE per estimator, deg (NaN, JSON null: not run).
    pub rmse_deg: [f64; 5],
    /// Max |error| per estimator, deg.
    pub max_error_deg: [f64; 5],
    /// Jitter of the fused estimate and the network's: RMS of the change of the error
    /// from one estimate to the next, deg.
    pub jitter_deg: [f64; 2],
    /// Fraction of scored instants with the truth within ±2σ of the fused estimate.
    pub within_2_sigma: f64,
    /// The same for the network's β and spread.
    pub nnli_within_2_sigma: f64,
    /// Fraction of scored instants with VALID set.
    pub valid_fraction: f64,
    /// Among the scored instants with VALID set, the share whose published (fused)
    /// error is beyond 3σ (0 when VALID is never set). VALID promises ≤ 1 %.
    pub valid_beyond_3_sigma: f64,
    /// Share of scored instants whose operating point is novel: farther from the
    /// training rows than the model's flag distance (0 without a joint domain).
    pub novel_share: f64,
    /// Share of scored instants whose β is the model's fallback members' (a derivative
    /// input out of its domain; 0 without a fallback).
    pub fallback_share: f64,
    /// Share of scored instants whose fused β leaves the physical envelope,
    /// max(|prior|, |network|) + 5°, without LOST_GRIP (which says the kinematics alone
    /// are followed).
    pub outside_envelope: f64,
    /// Max |error| of the fused estimate and of the network's over the scored instants
    /// whose true |β| is below [`SMALL_BETA_DEG`], deg (0: no such instant).
    pub small_beta_max_error_deg: [f64; 2],
    /// A run whose true |β| stays below [`GRIP_FLAG_FROM_DEG`] (it does not slide): how
    /// often LOST_GRIP was raised, each a false alarm. None: the run slides.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_grip_alarms: Option<usize>,
    /// Restarts of the fused filter by its kinematics-only path's time bound, over the
    /// traced instants (a recorded drive: its window).
    pub fusion_restarts: usize,
    /// Scored time, s (the sum of the steps between neighbouring scored instants).
    pub scored_s: f64,
    /// Scored instants.
    pub samples: usize,
    /// Where the car lost its grip (None: it did not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grip_loss: Option<GripLoss>,
    /// Recorded drives: the inputs that left the range they had in training, and on
    /// what share of the scored instants (a drive unlike the training drives).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub out_of_training_range: Vec<OutOfRange>,
    /// The friction estimate against the true μ (None: the model has no grip estimate).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction: Option<super::friction::FrictionScore>,
}

/// An input outside its training range on part of a drive.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutOfRange {
    /// The model input, e.g. `d_vx`.
    pub input: String,
    /// Share of the scored instants.
    pub share: f64,
}

/// The scores of `tr` over its scored instants, labelled `label`.
pub(super) fn score(label: String, case: Option<Case>, tr: &Trace) -> CaseResult {
    let idx: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.scored[i]).collect();
    let n = idx.len().max(1) as f64;
    let mut rmse = [0.0; 5];
    let mut max = [0.0f64; 5];
    for k in 0..5 {
        let mut s2 = 0.0;
        for &i in &idx {
            let e = tr.estimates[k][i] - tr.truth[i];
            s2 += e * e;
            max[k] = max[k].max(e.abs());
        }
        rmse[k] = (s2 / n).sqrt();
    }
    let jitter = [FUSED, NNLI].map(|k| {
        let err = |i: usize| tr.estimates[k][i] - tr.truth[i];
        let d: Vec<f64> = idx
            .windows(2)
            .filter(|w| w[1] == w[0] + 1)
            .map(|w| err(w[1]) - err(w[0]))
            .collect();
        (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt()
    });
    let within = |k: usize, sigma: &[f64]| {
        idx.iter()
            .filter(|&&i| (tr.estimates[k][i] - tr.truth[i]).abs() <= 2.0 * sigma[i])
            .count() as f64
            / n
    };
    let peak_beta_deg = idx.iter().map(|&i| tr.truth[i].abs()).fold(0.0, f64::max);
    CaseResult {
        label,
        case,
        seed: None,
        peak_beta_deg,
        rmse_deg: rmse,
        max_error_deg: max,
        jitter_deg: jitter,
        within_2_sigma: within(FUSED, &tr.sigma),
        nnli_within_2_sigma: within(NNLI, &tr.nnli_sigma),
        valid_fraction: idx.iter().filter(|&&i| tr.valid[i]).count() as f64 / n,
        valid_beyond_3_sigma: valid_beyond_3_sigma(tr, &idx),
        novel_share: idx
            .iter()
            .filter(|&&i| tr.novelty.get(i).is_some_and(|&s| s > 1.0))
            .count() as f64
            / n,
        fallback_share: idx
            .iter()
            .filter(|&&i| tr.status[i] & status::FALLBACK != 0)
            .count() as f64
            / n,
        outside_envelope: outside_envelope(tr, &idx) as f64 / n,
        small_beta_max_error_deg: [FUSED, NNLI].map(|k| {
            idx.iter()
                .filter(|&&i| tr.truth[i].abs() < SMALL_BETA_DEG)
                .map(|&i| (tr.estimates[k][i] - tr.truth[i]).abs())
                .fold(0.0, f64::max)
        }),
        false_grip_alarms: (peak_beta_deg <= GRIP_FLAG_FROM_DEG).then(|| grip_onsets(tr, &idx)),
        fusion_restarts: tr.restarted.iter().filter(|&&r| r).count(),
        scored_s: idx
            .windows(2)
            .filter(|w| w[1] == w[0] + 1)
            .map(|w| tr.t[w[1]] - tr.t[w[0]])
            .sum(),
        samples: idx.len(),
        grip_loss: grip_loss(tr, &idx),
        out_of_training_range: Vec::new(),
        friction: super::friction::score(tr),
    }
}

/// Margin of the physical envelope beyond max(|prior|, |network|), deg.
pub const ENVELOPE_MARGIN_DEG: f64 = 5.0;

fn valid_beyond_3_sigma(tr: &Trace, idx: &[usize]) -> f64 {
    let valid: Vec<usize> = idx.iter().copied().filter(|&i| tr.valid[i]).collect();
    let beyond = valid
        .iter()
        .filter(|&&i| (tr.estimates[FUSED][i] - tr.truth[i]).abs() > 3.0 * tr.sigma[i])
        .count();
    beyond as f64 / valid.len().max(1) as f64
}

fn outside_envelope(tr: &Trace, idx: &[usize]) -> usize {
    use crate::estimator::pipeline::status::LOST_GRIP;
    idx.iter()
        .filter(|&&i| {
            let prior = if tr.prior[i].is_nan() {
                0.0
            } else {
                tr.prior[i]
            };
            let bound = prior.abs().max(tr.estimates[NNLI][i].abs()) + ENVELOPE_MARGIN_DEG;
            tr.estimates[FUSED][i].abs() > bound && tr.status[i] & LOST_GRIP == 0
        })
        .count()
}

/// Scored instants where LOST_GRIP is raised: set there, clear at the instant before (or
/// set on the first scored instant).
fn grip_onsets(tr: &Trace, idx: &[usize]) -> usize {
    use crate::estimator::pipeline::status::LOST_GRIP;
    let lost = |i: usize| tr.status[i] & LOST_GRIP != 0;
    idx.iter()
        .filter(|&&i| lost(i) && (i == idx[0] || !lost(i - 1)))
        .count()
}

fn grip_loss(tr: &Trace, idx: &[usize]) -> Option<GripLoss> {
    let lost: Vec<usize> = idx
        .iter()
        .copied()
        .filter(|&i| tr.truth[i].abs() > GRIP_LOST_DEG)
        .collect();
    if lost.is_empty() {
        return None;
    }
    let cleared = lost.iter().filter(|&&i| !tr.valid[i]).count();
    let from = idx
        .iter()
        .copied()
        .find(|&i| tr.truth[i].abs() > GRIP_FLAG_FROM_DEG)?;
    let flag_delay_s = (from..tr.t.len())
        .find(|&i| !tr.valid[i])
        .map(|i| tr.t[i] - tr.t[from]);
    Some(GripLoss {
        instants: lost.len(),
        valid_clear_fraction: cleared as f64 / lost.len() as f64,
        flag_delay_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::pipeline::status::LOST_GRIP;

    /// A trace of 100 scored instants at 100 Hz: truth `truth(i)`, the network exact,
    /// the fused estimate `fused(i)`, LOST_GRIP where `lost(i)`.
    fn trace(
        truth: &dyn Fn(usize) -> f64,
        fused: &dyn Fn(usize) -> f64,
        lost: &dyn Fn(usize) -> bool,
    ) -> Trace {
        let mut tr = Trace::default();
        for i in 0..100 {
            tr.scored.push(true);
            tr.t.push(i as f64 * 0.01);
            tr.truth.push(truth(i));
            tr.estimates[FUSED].push(fused(i));
            tr.estimates[NNLI].push(truth(i));
            for k in 2..5 {
                tr.estimates[k].push(truth(i));
            }
            tr.sigma.push(0.5);
            tr.nnli_sigma.push(0.5);
            tr.valid.push(!lost(i));
            tr.status.push(if lost(i) { LOST_GRIP } else { 0 });
            tr.prior.push(f64::NAN);
            tr.steering_wheel_deg.push(0.0);
            tr.novelty.push(f64::NAN);
        }
        tr
    }

    #[test]
    fn the_novel_share_counts_scores_past_the_flag() {
        let mut tr = trace(&|_| 2.0, &|_| 2.0, &|_| false);
        assert_eq!(score("t".into(), None, &tr).novel_share, 0.0);
        for (i, s) in tr.novelty.iter_mut().enumerate() {
            *s = if i < 25 { 1.5 } else { 1.0 };
        }
        assert_eq!(score("t".into(), None, &tr).novel_share, 0.25);
    }

    #[test]
    fn run_away_counts_only_where_the_car_has_its_grip() {
        // 5 deg off while |beta| is 20 deg, 2 deg off once it is back at 3 deg.
        let tr = trace(
            &|i| if i < 50 { 20.0 } else { 3.0 },
            &|i| if i < 50 { 25.0 } else { 5.0 },
            &|_| false,
        );
        let r = score("t".into(), None, &tr);
        assert_eq!(r.small_beta_max_error_deg, [2.0, 0.0]);
        assert_eq!(r.max_error_deg[FUSED], 5.0);
        assert!((r.scored_s - 0.99).abs() < 1e-9, "{}", r.scored_s);
    }

    #[test]
    fn a_grip_flag_on_a_drive_that_does_not_slide_is_a_false_alarm_per_onset() {
        // Raised twice (10..20 and 60..70) while |beta| never passes 12 deg.
        let calm = trace(&|_| 2.0, &|_| 2.0, &|i| {
            (10..20).contains(&i) || (60..70).contains(&i)
        });
        assert_eq!(score("t".into(), None, &calm).false_grip_alarms, Some(2));
        let quiet = trace(&|_| 2.0, &|_| 2.0, &|_| false);
        assert_eq!(score("t".into(), None, &quiet).false_grip_alarms, Some(0));
        // A drive that slides is not asked.
        let slide = trace(&|i| i as f64 * 0.3, &|i| i as f64 * 0.3, &|i| i > 40);
        assert_eq!(score("t".into(), None, &slide).false_grip_alarms, None);
    }
}
