//! Training an ensemble from a config: the dataset from seeded simulator drives (or a
//! CSV), one normalisation for all members (it is the model's training domain), and
//! one LM-trained member per fold: the data are cut into blocks of consecutive samples
//! (neighbours are nearly equal, so a random split would validate on the training
//! data), the blocks shuffled into `nets` folds, and member k validated on fold k.
//! Then the spread's σ scale is calibrated on the out-of-fold errors and the model
//! assembled.

use rand::SeedableRng;
use rand::seq::SliceRandom;

use super::dataset::Dataset;
use super::lm::{self, LmReport, Samples};
use crate::estimator::features::InputName;
use crate::estimator::mlp::{MinMax, Mlp};
use crate::estimator::model_file::{
    self, Model, ModelInput, ModelOutput, NetReport, TrainingRecord,
};
use crate::estimator::prior::Prior;

pub use crate::train::config::{DataConfig, SHIPPED, TrainConfig};
pub use crate::train::dataset::simulate_dataset;

/// Consecutive samples per fold block (2 s at 100 Hz).
pub const FOLD_BLOCK: usize = 200;

/// What training produced, with the wall time.
pub struct Trained {
    /// The model.
    pub model: Model,
    /// Per-member LM reports (with timing).
    pub reports: Vec<LmReport>,
}

/// Trains the ensemble on `data`; `progress(member, epoch, mse, mu)` after every epoch.
pub fn train(
    cfg: &TrainConfig,
    data: &Dataset,
    data_description: &str,
    mut progress: impl FnMut(usize, usize, f64, f64),
) -> anyhow::Result<Trained> {
    check_data(cfg, data)?;
    let n_in = cfg.inputs.len();
    let norm = MinMax::fit((0..data.len()).map(|i| data.row(i)));
    let (prior, targets) = member_targets(cfg, data)?;
    let out = output_range(&targets);
    let (x, y) = normalised(data, &norm, &out, &targets);
    let fold = folds(data.len(), cfg);
    let mut nets = Vec::new();
    let mut reports = Vec::new();
    let mut net_reports = Vec::new();
    for k in 0..cfg.nets {
        let (tr, va) = fold_split(&x, &y, n_in, &fold, k);
        let (net, report, net_report) = train_member(cfg, k, &tr, &va, &out, &mut progress);
        net_reports.push(net_report);
        nets.push(net);
        reports.push(report);
    }
    let sigma_scale = calibrate_sigma(&nets, &x, n_in, &targets, &fold, &out);
    let record = TrainingRecord {
        seed: cfg.seed,
        data: data_description.to_owned(),
        samples: data.len(),
        validation_fraction: 1.0 / cfg.nets.max(2) as f64,
        max_epochs: cfg.lm.max_epochs,
        nets: net_reports,
    };
    let model = assemble(cfg, &norm, &out, prior, nets, sigma_scale, record);
    model.check().map_err(anyhow::Error::msg)?;
    Ok(Trained { model, reports })
}

/// The config is valid, the data's columns are its inputs, and there are enough
/// samples for its members.
fn check_data(cfg: &TrainConfig, data: &Dataset) -> anyhow::Result<()> {
    cfg.check().map_err(anyhow::Error::msg)?;
    if data.names != cfg.inputs {
        let names = |v: &[InputName]| {
            v.iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        anyhow::bail!(
            "the data's columns ({}) are not the config's inputs ({})",
            names(&data.names),
            names(&cfg.inputs)
        );
    }
    if data.len() < 10 * cfg.nets {
        anyhow::bail!(
            "{} samples are too few to train {} nets",
            data.len(),
            cfg.nets
        );
    }
    Ok(())
}

/// The members' target, deg: β, or what the config's prior misses of it (the prior,
/// returned too, then gets the data's β range).
fn member_targets(cfg: &TrainConfig, data: &Dataset) -> anyhow::Result<(Option<Prior>, Vec<f64>)> {
    let mut prior = cfg.prior()?;
    let targets: Vec<f64> = match &mut prior {
        None => data.targets.clone(),
        Some(p) => {
            let at =
                Prior::locate(&data.names).map_err(|n| anyhow::anyhow!("the prior needs {n}"))?;
            let (lo, hi) = data
                .targets
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                    (a.min(y), b.max(y))
                });
            (p.beta_min_deg, p.beta_max_deg) = (lo, hi);
            (0..data.len())
                .map(|i| data.targets[i] - p.of_row(data.row(i), &at))
                .collect()
        }
    };
    Ok((prior, targets))
}

/// The output map: the targets' range.
fn output_range(targets: &[f64]) -> MinMax {
    let (ymin, ymax) = targets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
            (a.min(y), b.max(y))
        });
    MinMax {
        min: vec![ymin],
        max: vec![ymax],
    }
}

/// Normalised copies of the inputs (row-major) and the targets, computed once.
fn normalised(
    data: &Dataset,
    norm: &MinMax,
    out: &MinMax,
    targets: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let mut x = Vec::with_capacity(data.rows.len());
    for i in 0..data.len() {
        x.extend(
            data.row(i)
                .iter()
                .enumerate()
                .map(|(c, v)| norm.apply(c, *v)),
        );
    }
    let y: Vec<f64> = targets.iter().map(|v| out.apply(0, *v)).collect();
    (x, y)
}

/// The fold of each [`FOLD_BLOCK`] of `n` samples: the blocks shuffled on the config's
/// seed and dealt into `nets` folds (2 for one net: it still validates on half).
fn folds(n: usize, cfg: &TrainConfig) -> Vec<usize> {
    let blocks = n.div_ceil(FOLD_BLOCK);
    let mut order: Vec<usize> = (0..blocks).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed));
    let mut fold = vec![0usize; blocks];
    for (pos, b) in order.iter().enumerate() {
        fold[*b] = pos % cfg.nets.max(2);
    }
    fold
}

/// Member `k`'s training samples (every fold but `k`) and validation samples (fold
/// `k`), in sample order.
fn fold_split(x: &[f64], y: &[f64], n_in: usize, fold: &[usize], k: usize) -> (Samples, Samples) {
    let (mut tr, mut va) = (Samples::default(), Samples::default());
    for i in 0..y.len() {
        let s = if fold[i / FOLD_BLOCK] == k {
            &mut va
        } else {
            &mut tr
        };
        s.inputs.extend_from_slice(&x[i * n_in..(i + 1) * n_in]);
        s.targets.push(y[i]);
    }
    (tr, va)
}

/// Member `k`: its initial weights from seed `cfg.seed + 1 + k`, trained by LM on `tr`
/// early-stopping on `va`; with its report and the model file's record of it.
fn train_member(
    cfg: &TrainConfig,
    k: usize,
    tr: &Samples,
    va: &Samples,
    out: &MinMax,
    progress: &mut impl FnMut(usize, usize, f64, f64),
) -> (Mlp, LmReport, NetReport) {
    let seed = cfg.seed + 1 + k as u64;
    let mut net = Mlp::random(
        cfg.inputs.len(),
        cfg.hidden,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
    );
    let report = lm::train(&mut net, tr, va, &cfg.lm, |e, mse, mu| {
        progress(k, e, mse, mu)
    });
    // Normalised MSE → degrees: the output map scales by (max − min)/2.
    let scale = 0.5 * (out.max[0] - out.min[0]);
    let net_report = NetReport {
        seed,
        epochs: report.epochs,
        best_epoch: report.best_epoch,
        stop: report.stop,
        train_mse: report.train_mse,
        val_mse: report.val_mse,
        val_rmse_deg: report.val_mse.sqrt() * scale,
    };
    (net, report, net_report)
}

/// The model file of the trained members: the inputs with their normalisation, the
/// output map, the σ scale, the prior and the training record.
fn assemble(
    cfg: &TrainConfig,
    norm: &MinMax,
    out: &MinMax,
    prior: Option<Prior>,
    nets: Vec<Mlp>,
    sigma_scale: f64,
    training: TrainingRecord,
) -> Model {
    let inputs = cfg
        .specs()
        .into_iter()
        .enumerate()
        .map(|(c, spec)| ModelInput {
            spec,
            min: norm.min[c],
            max: norm.max[c],
        })
        .collect();
    Model {
        format: model_file::FORMAT.into(),
        version: model_file::VERSION,
        description: format!(
            "NNLI sideslip estimator: {} x {}-{}-1 tanh/linear ensemble trained by Levenberg-Marquardt{}",
            cfg.nets,
            cfg.inputs.len(),
            cfg.hidden,
            match cfg.residual {
                Some(k) => format!(" on the residual of the {k:?} prior"),
                None => String::new(),
            }
        ),
        inputs,
        output: ModelOutput {
            name: if cfg.residual.is_some() {
                "beta_residual_deg"
            } else {
                "beta_deg"
            }
            .into(),
            min: out.min[0],
            max: out.max[0],
        },
        domain_margin: cfg.domain_margin,
        sigma_scale,
        nets,
        prior,
        training,
    }
}

/// The factor that makes ±2 × scale × spread cover 95 % of the members' out-of-fold
/// errors (each sample judged by the member that did not train on it; 1 for one net).
fn calibrate_sigma(
    nets: &[Mlp],
    x: &[f64],
    n_in: usize,
    targets_deg: &[f64],
    fold: &[usize],
    out: &MinMax,
) -> f64 {
    if nets.len() < 2 {
        return 1.0;
    }
    let n = x.len() / n_in;
    let mut ratios: Vec<f64> = Vec::with_capacity(n);
    let mut ys = vec![0.0; nets.len()];
    for i in 0..n {
        let xi = &x[i * n_in..(i + 1) * n_in];
        for (y, net) in ys.iter_mut().zip(nets) {
            *y = out.reverse(0, net.forward(xi));
        }
        let k = fold[i / FOLD_BLOCK];
        if k >= nets.len() {
            continue;
        }
        let mean = ys.iter().sum::<f64>() / ys.len() as f64;
        let var = ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / (ys.len() - 1) as f64;
        ratios.push((ys[k] - targets_deg[i]).abs() / var.sqrt().max(1e-6));
    }
    if ratios.is_empty() {
        return 1.0;
    }
    ratios.sort_by(f64::total_cmp);
    let q = ratios[((ratios.len() - 1) as f64 * 0.95) as usize];
    (q / 2.0).max(1.0)
}
