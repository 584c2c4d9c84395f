//! Which derivatives feed the network: greedy forward selection. Starting from the
//! measured inputs (the config's value inputs: the paper's seven for our car, fewer for
//! a car without motor torques), each round trains one member per candidate set (same data,
//! seed and fold) and keeps the derivative that lowers the validation RMSE most.

use super::config::TrainConfig;
use super::dataset::Dataset;
use super::ensemble;
use crate::estimator::features::InputName;

/// One trained candidate.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Trial {
    /// Round (number of derivatives).
    pub round: usize,
    /// Input names.
    pub inputs: Vec<String>,
    /// Validation RMSE of the member, deg.
    pub val_rmse_deg: f64,
}

/// Runs `rounds` rounds from the inputs `start` on the samples of `all` (which must
/// hold every candidate derivative column: the derivative of each of `start`'s
/// channels); `log` gets each trial as it finishes.
pub fn forward_selection(
    base: &TrainConfig,
    start: &[InputName],
    all: &Dataset,
    rounds: usize,
    mut log: impl FnMut(&Trial),
) -> anyhow::Result<Vec<Trial>> {
    let mut chosen: Vec<InputName> = start.to_vec();
    let mut trials = Vec::new();
    for round in 1..=rounds {
        let mut best: Option<(f64, InputName)> = None;
        for c in start.iter().map(|n| n.channel) {
            let cand = InputName::rate(c);
            if chosen.contains(&cand) {
                continue;
            }
            let mut inputs = chosen.clone();
            inputs.push(cand);
            let cfg = TrainConfig {
                inputs: inputs.clone(),
                nets: 1,
                ..base.clone()
            };
            let data = select(all, &inputs);
            let t = ensemble::train(&cfg, &data, "ablation", |_, _, _, _| {})?;
            let trial = Trial {
                round,
                inputs: inputs.iter().map(|n| n.to_string()).collect(),
                val_rmse_deg: t.model.training.nets[0].val_rmse_deg,
            };
            log(&trial);
            if best.is_none_or(|(r, _)| trial.val_rmse_deg < r) {
                best = Some((trial.val_rmse_deg, cand));
            }
            trials.push(trial);
        }
        if let Some((_, c)) = best {
            chosen.push(c);
        }
    }
    Ok(trials)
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
    for i in 0..all.len() {
        let r = all.row(i);
        d.rows.extend(cols.iter().map(|&c| r[c]));
    }
    d
}
