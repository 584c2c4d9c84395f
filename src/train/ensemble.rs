//! Training an ensemble from a config: the dataset from seeded simulator drives (or a
//! CSV), one normalisation for all members (it is the model's training domain), and
//! one LM-trained member per fold: the data are cut into blocks of consecutive samples
//! (neighbours are nearly equal, so a random split would validate on the training
//! data), the blocks shuffled into `nets` folds, and member k validated on fold k.
//! With two or more recorded drives, their rows fold by drive instead (leave one drive
//! out): a member is then stopped, and the ablation scores, on a drive it never saw,
//! so what does not carry over from one drive to the next (a speed signal that behaves
//! differently) fails validation instead of passing it. Then the spread's σ scale is calibrated on the out-of-fold errors and the model
//! assembled.

use rand::SeedableRng;
use rand::seq::SliceRandom;

use super::dataset::Dataset;
use super::lm::{self, LmReport, Samples};
use crate::estimator::features::InputName;
use crate::estimator::mlp::{MinMax, Mlp};
use crate::estimator::model_file::{
    self, Fallback, Model, ModelInput, ModelOutput, NetReport, TrainingRecord,
};
use crate::estimator::novelty::Novelty;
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
    /// How the rows were split into folds.
    pub folds: FoldKind,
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
    let fold = Folds::of(data, cfg);
    let (nets, mut reports, net_reports) =
        train_members(cfg, 0, &x, n_in, &y, &fold, &out, &mut progress);
    let sigma_scale = calibrate_sigma(&nets, &x, n_in, &targets, &fold, &out);
    let record = TrainingRecord {
        seed: cfg.seed,
        data: data_description.to_owned(),
        samples: data.len(),
        validation_fraction: fold.validation_fraction(cfg.nets),
        max_epochs: cfg.lm.max_epochs,
        nets: net_reports,
    };
    let mut model = assemble(cfg, &norm, &out, prior, nets, sigma_scale, record);
    model.novelty = joint_domain(cfg, data, &x, &fold);
    model.grip = cfg.grip()?;
    if cfg.trains_fallback() {
        let values = cfg.value_columns();
        let xs = columns(&x, n_in, &values);
        // Seeds after the main members'; progress numbers them on.
        let (fb_nets, fb_reports, fb_records) = train_members(
            cfg,
            cfg.nets,
            &xs,
            values.len(),
            &y,
            &fold,
            &out,
            &mut progress,
        );
        let fb_scale = calibrate_sigma(&fb_nets, &xs, values.len(), &targets, &fold, &out);
        reports.extend(fb_reports);
        model.fallback = Some(Fallback {
            inputs: values,
            sigma_scale: fb_scale,
            nets: fb_nets,
            reports: fb_records,
        });
    }
    model.check().map_err(anyhow::Error::msg)?;
    Ok(Trained {
        model,
        reports,
        folds: fold.kind,
    })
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
            let at = Prior::locate_for(p.kind, &data.names)
                .map_err(|n| anyhow::anyhow!("the prior needs {n}"))?;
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

/// How rows were dealt into folds.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case", tag = "by")]
pub enum FoldKind {
    /// Shuffled blocks of [`FOLD_BLOCK`] consecutive rows.
    Blocks {
        /// Folds.
        folds: usize,
    },
    /// One recorded drive cut into contiguous segments, one per fold (a shuffled 2 s
    /// block validates on the same stretch of road its neighbours trained on);
    /// simulated rows, if any, in blocks among the same folds.
    Segments {
        /// Folds (segments).
        folds: usize,
    },
    /// The recorded drives' rows by drive (leave one drive out); simulated rows, if
    /// any, in blocks among the same folds.
    Drives {
        /// Folds (at most one per recorded drive).
        folds: usize,
        /// Recorded drives.
        drives: usize,
    },
}

/// Every row's fold.
pub struct Folds {
    /// The fold of row i.
    pub of_row: Vec<usize>,
    /// How they were dealt.
    pub kind: FoldKind,
}

impl Folds {
    /// The folds of `data` for `cfg`'s members: blocks of [`FOLD_BLOCK`] rows shuffled
    /// on the config's seed and dealt into `nets` folds (2 for one net: it still
    /// validates on half); one recorded drive in `nets` contiguous segments; with two
    /// or more recorded drives, recorded drive j's rows in fold j mod `nets` (as many
    /// folds as drives when there are fewer).
    pub fn of(data: &Dataset, cfg: &TrainConfig) -> Folds {
        let n = data.len();
        let recorded = recorded_drives(data);
        let count = if recorded.len() >= 2 {
            recorded.len().min(cfg.nets.max(2))
        } else {
            cfg.nets.max(2)
        };
        let blocks = n.div_ceil(FOLD_BLOCK);
        let mut order: Vec<usize> = (0..blocks).collect();
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed));
        let mut block_fold = vec![0usize; blocks];
        for (pos, b) in order.iter().enumerate() {
            block_fold[*b] = pos % count;
        }
        let mut of_row: Vec<usize> = (0..n).map(|i| block_fold[i / FOLD_BLOCK]).collect();
        if recorded.is_empty() {
            return Folds {
                of_row,
                kind: FoldKind::Blocks { folds: count },
            };
        }
        if recorded.len() == 1 {
            // The drive's rows are in time order: segment j is the j-th of `count`
            // equal runs of them (the race car's 330 s: five of 66 s).
            let rows: Vec<usize> = (0..n).filter(|&i| data.origins[i].recorded).collect();
            for (pos, &i) in rows.iter().enumerate() {
                of_row[i] = pos * count / rows.len();
            }
            return Folds {
                of_row,
                kind: FoldKind::Segments { folds: count },
            };
        }
        for (i, o) in data.origins.iter().enumerate() {
            if let Some(j) = recorded.iter().position(|&d| d == o.drive) {
                of_row[i] = j % count;
            }
        }
        Folds {
            of_row,
            kind: FoldKind::Drives {
                folds: count,
                drives: recorded.len(),
            },
        }
    }

    /// Number of folds.
    pub fn count(&self) -> usize {
        match self.kind {
            FoldKind::Blocks { folds }
            | FoldKind::Segments { folds }
            | FoldKind::Drives { folds, .. } => folds,
        }
    }

    /// The fold member `k` validates on (members beyond the folds start over).
    pub fn validated_by(&self, k: usize) -> usize {
        k % self.count()
    }

    /// The share of rows a member validates on, averaged over `nets` members (for
    /// blocks, the nominal 1/folds the model file has always recorded).
    fn validation_fraction(&self, nets: usize) -> f64 {
        match self.kind {
            FoldKind::Blocks { folds } => 1.0 / folds as f64,
            FoldKind::Segments { .. } | FoldKind::Drives { .. } => {
                let rows = self.of_row.len().max(1) as f64;
                (0..nets.max(1))
                    .map(|k| {
                        let f = self.validated_by(k);
                        self.of_row.iter().filter(|&&r| r == f).count() as f64 / rows
                    })
                    .sum::<f64>()
                    / nets.max(1) as f64
            }
        }
    }
}

/// The recorded drives of `data`, by drive number, in order.
fn recorded_drives(data: &Dataset) -> Vec<u32> {
    let mut d: Vec<u32> = data
        .origins
        .iter()
        .filter(|o| o.recorded)
        .map(|o| o.drive)
        .collect();
    d.dedup();
    d.sort_unstable();
    d.dedup();
    d
}

/// Member `k`'s training samples (every fold but `va_fold`) and validation samples
/// (fold `va_fold`), in sample order.
fn fold_split(
    x: &[f64],
    y: &[f64],
    n_in: usize,
    fold: &[usize],
    va_fold: usize,
) -> (Samples, Samples) {
    let (mut tr, mut va) = (Samples::default(), Samples::default());
    for i in 0..y.len() {
        let s = if fold[i] == va_fold { &mut va } else { &mut tr };
        s.inputs.extend_from_slice(&x[i * n_in..(i + 1) * n_in]);
        s.targets.push(y[i]);
    }
    (tr, va)
}

/// The columns `cols` of the row-major `x` with `n_in` columns.
fn columns(x: &[f64], n_in: usize, cols: &[usize]) -> Vec<f64> {
    x.chunks(n_in)
        .flat_map(|row| cols.iter().map(|&c| row[c]))
        .collect()
}

/// `cfg.nets` members on the row-major `x` of `n_in` columns, member k validated on
/// fold k and numbered `first + k` (its seed and its progress).
#[allow(clippy::too_many_arguments)]
fn train_members(
    cfg: &TrainConfig,
    first: usize,
    x: &[f64],
    n_in: usize,
    y: &[f64],
    fold: &Folds,
    out: &MinMax,
    progress: &mut impl FnMut(usize, usize, f64, f64),
) -> (Vec<Mlp>, Vec<LmReport>, Vec<NetReport>) {
    let (mut nets, mut reports, mut records) = (Vec::new(), Vec::new(), Vec::new());
    let splits: Vec<_> = (0..cfg.nets)
        .map(|k| fold_split(x, y, n_in, &fold.of_row, fold.validated_by(k)))
        .collect();
    for (k, (tr, va)) in splits.iter().enumerate() {
        let (net, report, record) = train_member(cfg, n_in, first + k, tr, va, out, progress);
        nets.push(net);
        reports.push(report);
        records.push(record);
    }
    // A member LM left far behind the others (stopped early in a poor minimum) is
    // trained again from other initial weights, on the same fold: its error is not the
    // ensemble's, and its spread is what the filter reads as the network's σ.
    for k in 0..cfg.nets {
        for attempt in 1..=RETRAIN_ATTEMPTS {
            if !left_behind(&records, k) {
                break;
            }
            let (tr, va) = &splits[k];
            let seed_k = first + k + attempt * RETRAIN_SEED_STRIDE;
            // The progress shows it as the member it stands in for.
            let mut shown = |_: usize, e: usize, m: f64, u: f64| progress(first + k, e, m, u);
            let (net, report, mut record) =
                train_member(cfg, n_in, seed_k, tr, va, out, &mut shown);
            record.retrained = records[k].retrained + 1;
            if record.val_mse < records[k].val_mse {
                (nets[k], reports[k], records[k]) = (net, report, record);
            } else {
                records[k].retrained = record.retrained;
            }
        }
    }
    (nets, reports, records)
}

/// A member whose validation MSE is more than this many times the median member's is
/// left behind. The shipped models' members are within 1.54× (default.json), and the
/// one seen left behind was 4.1× (the race car's bus log, stopped at epoch 9).
const LEFT_BEHIND: f64 = 3.0;
/// Trainings of a member left behind, at most, after its first.
const RETRAIN_ATTEMPTS: usize = 3;
/// Seed offset of a retraining (far beyond any member's seed).
const RETRAIN_SEED_STRIDE: usize = 1000;

/// Member `k`'s validation MSE is more than [`LEFT_BEHIND`] times the median's.
fn left_behind(records: &[NetReport], k: usize) -> bool {
    let mut v: Vec<f64> = records.iter().map(|r| r.val_mse).collect();
    v.sort_by(f64::total_cmp);
    let median = v[v.len() / 2];
    records.len() >= 3 && records[k].val_mse > LEFT_BEHIND * median
}

/// Member `k` of `n_in` inputs: its initial weights from seed `cfg.seed + 1 + k`,
/// trained by LM on `tr` early-stopping on `va`; with its report and the model file's
/// record of it.
fn train_member(
    cfg: &TrainConfig,
    n_in: usize,
    k: usize,
    tr: &Samples,
    va: &Samples,
    out: &MinMax,
    progress: &mut impl FnMut(usize, usize, f64, f64),
) -> (Mlp, LmReport, NetReport) {
    let seed = cfg.seed + 1 + k as u64;
    let mut net = Mlp::random(
        n_in,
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
        effective_params: report.effective_params,
        retrained: 0,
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
        novelty: None,
        fallback: None,
        grip: None,
        published_sigma: None,
        training,
    }
}

/// The covering of the training rows' operating points (the inputs without a
/// derivative), on the config's seed; its flag distance from every fifth drive held
/// out, or with fewer than five drives from the first fold.
fn joint_domain(cfg: &TrainConfig, data: &Dataset, x: &[f64], fold: &Folds) -> Option<Novelty> {
    let values = cfg.value_columns();
    let held_out: Vec<bool> = if data.drives() >= 5 {
        data.origins.iter().map(|o| o.drive % 5 == 0).collect()
    } else {
        fold.of_row.iter().map(|&f| f == 0).collect()
    };
    Novelty::build(
        x,
        cfg.inputs.len(),
        values,
        &held_out,
        &cfg.novelty,
        cfg.seed,
    )
}

/// The factor that makes ±2 × scale × spread cover 95 % of the members' out-of-fold
/// errors (each sample judged by the member that did not train on it; 1 for one net).
fn calibrate_sigma(
    nets: &[Mlp],
    x: &[f64],
    n_in: usize,
    targets_deg: &[f64],
    fold: &Folds,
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
        // The first member that validated on this row's fold did not train on it.
        let k = fold.of_row[i];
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::coverage::Conditions;
    use crate::train::dataset::Origin;

    fn rows(drives: &[(u32, bool, usize)]) -> Dataset {
        let mut d = Dataset::new(vec![]);
        for &(drive, recorded, n) in drives {
            for _ in 0..n {
                d.targets.push(0.0);
                d.origins.push(Origin {
                    drive,
                    recorded,
                    conditions: Conditions {
                        speed_mps: 20.0,
                        ax_mps2: 0.0,
                        ay_mps2: 0.0,
                        delta_deg: 0.0,
                        mu: None,
                    },
                });
            }
        }
        d
    }

    #[test]
    fn recorded_drives_fold_by_drive_or_segment_and_simulated_rows_by_block() {
        let cfg = TrainConfig::shipped();
        assert_eq!(cfg.nets, 5);
        // Simulated drives alone: shuffled blocks.
        let sim_only = Folds::of(&rows(&[(0, false, 1000)]), &cfg);
        assert_eq!(sim_only.kind, FoldKind::Blocks { folds: 5 });
        assert!(
            sim_only.of_row[..200]
                .iter()
                .all(|&k| k == sim_only.of_row[0])
        );
        assert_ne!(sim_only.of_row[..200], sim_only.of_row[200..400]);
        // One recorded drive: five contiguous segments, in order.
        let one = Folds::of(&rows(&[(0, true, 1000)]), &cfg);
        assert_eq!(one.kind, FoldKind::Segments { folds: 5 });
        for j in 0..5 {
            assert!(one.of_row[j * 200..(j + 1) * 200].iter().all(|&k| k == j));
        }
        // After simulated rows, which keep their blocks.
        let mixed = Folds::of(&rows(&[(0, false, 1000), (1, true, 500)]), &cfg);
        assert_eq!(mixed.kind, FoldKind::Segments { folds: 5 });
        assert!(mixed.of_row[1000..1100].iter().all(|&k| k == 0));
        assert!(mixed.of_row[1400..].iter().all(|&k| k == 4));
        // Three recorded drives after a simulated one: three folds, one per drive, and
        // the simulated rows dealt in blocks among them.
        let d = rows(&[
            (0, false, 2000),
            (1, true, 300),
            (2, true, 500),
            (3, true, 400),
        ]);
        let f = Folds::of(&d, &cfg);
        assert_eq!(
            f.kind,
            FoldKind::Drives {
                folds: 3,
                drives: 3
            }
        );
        assert!(f.of_row[2000..2300].iter().all(|&k| k == 0));
        assert!(f.of_row[2300..2800].iter().all(|&k| k == 1));
        assert!(f.of_row[2800..].iter().all(|&k| k == 2));
        let sim: std::collections::BTreeSet<usize> = f.of_row[..2000].iter().copied().collect();
        assert_eq!(sim.into_iter().collect::<Vec<_>>(), [0, 1, 2]);
        // Members 4 and 5 validate on the first two drives again.
        assert_eq!(
            (0..5).map(|k| f.validated_by(k)).collect::<Vec<_>>(),
            [0, 1, 2, 0, 1]
        );
        // Seven recorded drives, five members: drive j in fold j mod 5.
        let many: Vec<(u32, bool, usize)> = (0..7).map(|j| (j, true, 100)).collect();
        let f = Folds::of(&rows(&many), &cfg);
        assert_eq!(
            f.kind,
            FoldKind::Drives {
                folds: 5,
                drives: 7
            }
        );
        assert_eq!(f.of_row[650], 1);
    }
}
