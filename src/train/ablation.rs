//! Which derivatives feed the network: greedy forward selection. Starting from the
//! measured inputs (the config's value inputs: the paper's seven for our car, fewer for
//! a car without motor torques), each round trains one candidate set per derivative
//! not yet chosen (same data, seed and folds) and keeps the one that lowers the
//! validation RMSE most; when none lowers it, the selection stops.
//!
//! With two or more recorded drives a candidate is scored across drives: one member
//! per left-out drive, the mean of their RMSEs on the drive each never saw. A
//! derivative that fits within a drive but does not carry over to another is rejected.

use super::config::TrainConfig;
use super::dataset::Dataset;
use super::ensemble::{self, FoldKind};
use crate::estimator::features::InputName;

/// One trained candidate.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Trial {
    /// Round (number of derivatives; 0: the measured inputs alone).
    pub round: usize,
    /// Input names.
    pub inputs: Vec<String>,
    /// Validation RMSE, deg: of the one member, or the mean over the left-out drives.
    pub val_rmse_deg: f64,
}

/// What the selection found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Selection {
    /// Every trial, in order.
    pub trials: Vec<Trial>,
    /// The inputs chosen.
    pub chosen: Vec<String>,
    /// How the trials validated.
    pub folds: FoldKind,
    /// The selection ended before its last round: no candidate lowered the RMSE.
    pub stopped_early: bool,
}

/// Runs up to `rounds` rounds from the inputs `start` on the samples of `all` (which
/// must hold every candidate derivative column: the derivative of each of `start`'s
/// channels); `log` gets each trial as it finishes.
pub fn forward_selection(
    base: &TrainConfig,
    start: &[InputName],
    all: &Dataset,
    rounds: usize,
    mut log: impl FnMut(&Trial),
) -> anyhow::Result<Selection> {
    let mut chosen: Vec<InputName> = start.to_vec();
    let mut trials = Vec::new();
    let (mut current, folds) = score(base, all, &chosen, 0)?;
    log(&current);
    trials.push(current.clone());
    let mut stopped_early = false;
    for round in 1..=rounds {
        let mut best: Option<(Trial, InputName)> = None;
        for c in start.iter().map(|n| n.channel) {
            let cand = InputName::rate(c);
            if chosen.contains(&cand) {
                continue;
            }
            let mut inputs = chosen.clone();
            inputs.push(cand);
            let (trial, _) = score(base, all, &inputs, round)?;
            log(&trial);
            if best
                .as_ref()
                .is_none_or(|(b, _)| trial.val_rmse_deg < b.val_rmse_deg)
            {
                best = Some((trial.clone(), cand));
            }
            trials.push(trial);
        }
        match best {
            Some((t, c)) if t.val_rmse_deg < current.val_rmse_deg => {
                chosen.push(c);
                current = t;
            }
            Some(_) => {
                stopped_early = true;
                break;
            }
            None => break,
        }
    }
    Ok(Selection {
        trials,
        chosen: chosen.iter().map(|n| n.to_string()).collect(),
        folds,
        stopped_early,
    })
}

/// Trains the candidate `inputs` and scores it: one member validated on fold 0, or with
/// recorded drives to leave out, one member per left-out drive and their mean RMSE.
fn score(
    base: &TrainConfig,
    all: &Dataset,
    inputs: &[InputName],
    round: usize,
) -> anyhow::Result<(Trial, FoldKind)> {
    let data = select(all, inputs);
    let probe = TrainConfig {
        inputs: inputs.to_vec(),
        nets: 1,
        // The trial scores the main members only.
        fallback: false,
        ..base.clone()
    };
    let nets = match ensemble::Folds::of(&data, &probe).kind {
        FoldKind::Drives { drives, .. } => drives,
        FoldKind::Blocks { .. } | FoldKind::Segments { .. } => 1,
    };
    let cfg = TrainConfig { nets, ..probe };
    let t = ensemble::train(&cfg, &data, "ablation", |_, _, _, _| {})?;
    let members = &t.model.training.nets;
    let rmse = members.iter().map(|n| n.val_rmse_deg).sum::<f64>() / members.len() as f64;
    let trial = Trial {
        round,
        inputs: inputs.iter().map(|n| n.to_string()).collect(),
        val_rmse_deg: rmse,
    };
    Ok((trial, t.folds))
}

/// The columns `names` of `all`.
pub fn select(all: &Dataset, names: &[InputName]) -> Dataset {
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            all.names
                .iter()
                .position(|m| m == n)
                .expect("column present")
        })
        .collect();
    let mut d = Dataset::new(names.to_vec());
    d.targets = all.targets.clone();
    d.origins = all.origins.clone();
    for i in 0..all.len() {
        let r = all.row(i);
        d.rows.extend(cols.iter().map(|&c| r[c]));
    }
    d
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::estimator::features::Channel;
    use crate::train::coverage::Conditions;
    use crate::train::dataset::Origin;

    /// Two drives where β follows ay in both, and d_vx too, but with opposite signs: a
    /// network that also sees vx (the drives' speeds differ) fits both, yet what it
    /// learns of d_vx on one drive is wrong on the other.
    fn two_drives(recorded: bool) -> Dataset {
        let names = [Channel::Vx, Channel::Ay]
            .into_iter()
            .flat_map(|c| [InputName::value(c), InputName::rate(c)])
            .collect();
        let mut d = Dataset::new(names);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for drive in 0..2u32 {
            let sign = if drive == 0 { 1.0 } else { -1.0 };
            for _ in 0..1200 {
                let vx = 10.0 + 10.0 * drive as f64 + rng.random_range(0.0..10.0);
                let ay: f64 = rng.random_range(-5.0..5.0);
                let (d_vx, d_ay) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                d.rows.extend([vx, d_vx, ay, d_ay]);
                d.targets.push(0.5 * ay + sign * d_vx);
                d.origins.push(Origin {
                    drive,
                    recorded,
                    conditions: Conditions {
                        speed_mps: vx,
                        ax_mps2: 0.0,
                        ay_mps2: ay,
                        delta_deg: 0.0,
                        mu: None,
                    },
                });
            }
        }
        d
    }

    fn select_on(data: &Dataset) -> Selection {
        let mut cfg = TrainConfig::shipped();
        cfg.residual = None;
        cfg.hidden = 6;
        cfg.lm.max_epochs = 60;
        let start = [InputName::value(Channel::Vx), InputName::value(Channel::Ay)];
        cfg.inputs = start.to_vec();
        forward_selection(&cfg, &start, data, 2, |_| {}).unwrap()
    }

    #[test]
    fn a_derivative_that_does_not_carry_over_between_drives_is_rejected() {
        let across = select_on(&two_drives(true));
        assert_eq!(
            across.folds,
            FoldKind::Drives {
                folds: 2,
                drives: 2
            }
        );
        let d_vx = "d_vx".to_string();
        assert!(!across.chosen.contains(&d_vx), "{:?}", across.trials);
        assert!(across.stopped_early, "{:?}", across.trials);
        let with_d_vx = |s: &Selection| {
            s.trials
                .iter()
                .find(|t| t.round == 1 && t.inputs.contains(&d_vx))
                .map(|t| t.val_rmse_deg)
                .unwrap()
        };
        // On the drive it never saw, d_vx makes the fit worse than no derivative.
        assert!(with_d_vx(&across) > across.trials[0].val_rmse_deg);
        // The same rows as one pool (simulated drives fold by blocks): d_vx fits.
        let pooled = select_on(&two_drives(false));
        assert_eq!(pooled.folds, FoldKind::Blocks { folds: 2 });
        assert_eq!(pooled.chosen[2], d_vx, "{:?}", pooled.trials);
        assert!(with_d_vx(&pooled) < 0.5 * pooled.trials[0].val_rmse_deg);
    }
}
