//! Training an ensemble from a config: the dataset from seeded simulator drives (or a
//! CSV), one normalisation for all members (it is the model's training domain), and
//! one LM-trained member per fold: the data are cut into blocks of consecutive samples
//! (neighbours are nearly equal, so a random split would validate on the training
//! data), the blocks shuffled into `nets` folds, and member k validated on fold k.

use std::path::Path;

use anyhow::Context;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::Deserialize;

use super::dataset::{self, Dataset};
use super::lm::{self, LmConfig, LmReport, Samples};
use crate::can::Database;
use crate::estimator::differentiator::DifferentiatorSpec;
use crate::estimator::features::{InputName, InputSpec};
use crate::estimator::mlp::{MAX_HIDDEN, MinMax, Mlp};
use crate::estimator::model_file::{
    self, Model, ModelInput, ModelOutput, NetReport, TrainingRecord,
};
use crate::estimator::prior::{Prior, PriorKind};
use crate::signals::SignalMap;
use crate::sim::Scenario;
use crate::vehicle::{TireModel, VehicleParams};

/// Consecutive samples per fold block (2 s at 100 Hz).
pub const FOLD_BLOCK: usize = 200;

/// Where training data come from: simulated drives, recorded drives, or both.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Number of simulated training drives (0: recorded drives only).
    #[serde(default)]
    pub drives: usize,
    /// Length of each, s.
    #[serde(default = "default_duration")]
    pub drive_duration_s: f64,
    /// Seed of the first drive (drive k uses first_seed + k).
    #[serde(default = "default_first_seed")]
    pub first_seed: u64,
    /// Tyre models, used in turn by the drives.
    #[serde(default = "default_tires")]
    pub tires: Vec<TireModel>,
    /// Keep every n-th reference frame of the simulated drives.
    #[serde(default = "default_every")]
    pub every: usize,
    /// Rows of recorded drives below this speed are left out (β is undefined), m/s.
    #[serde(default = "default_min_speed")]
    pub min_speed_mps: f64,
    /// Recorded drives (candump logs or measurement CSVs) with a reference β.
    #[serde(default)]
    pub recorded: Vec<crate::recorded::RecordedDrive>,
}

fn default_duration() -> f64 {
    300.0
}
fn default_first_seed() -> u64 {
    1000
}
fn default_tires() -> Vec<TireModel> {
    vec![TireModel::Dugoff, TireModel::MagicFormula]
}
fn default_every() -> usize {
    1
}
fn default_min_speed() -> f64 {
    crate::recorded::MIN_SPEED_MPS
}

/// config/train.toml.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Car profile (its DBC and signal map read the drives); relative to this file.
    /// Absent: the simulated car (dbc/sideslip.dbc with its default map).
    #[serde(default)]
    pub car: Option<std::path::PathBuf>,
    /// Vehicle file of the simulated drives (and of the car profile's simulated car);
    /// relative to this file. Absent: the shipped config/vehicle.toml.
    #[serde(default)]
    pub vehicle: Option<std::path::PathBuf>,
    /// Base seed of the members' initial weights and of the fold split.
    pub seed: u64,
    /// Ensemble members.
    pub nets: usize,
    /// Hidden neurons per member.
    pub hidden: usize,
    /// Inputs in network order.
    pub inputs: Vec<InputName>,
    /// Differentiator of every derivative input...
    pub differentiator: DifferentiatorSpec,
    /// ...except those named here (input name → differentiator; names not among the
    /// inputs are allowed, so the ablation can use them).
    #[serde(default)]
    pub differentiator_overrides: std::collections::BTreeMap<String, DifferentiatorSpec>,
    /// Out-of-domain margin (fraction of each input's span).
    pub domain_margin: f64,
    /// Train the members on the residual of this physical model (its parameters from
    /// the `vehicle` file); absent: on β itself.
    #[serde(default)]
    pub residual: Option<PriorKind>,
    /// Levenberg–Marquardt settings.
    pub lm: LmConfig,
    /// Training data.
    pub data: DataConfig,
}

impl TrainConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> anyhow::Result<TrainConfig> {
        let (mut c, _): (TrainConfig, _) = crate::config_file::read_toml(path)?;
        c.check()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        // Paths are relative to this file's folder, not the working directory.
        let fix = |p: &mut Option<std::path::PathBuf>| {
            if let Some(x) = p {
                *x = crate::car::resolve(path, x);
            }
        };
        fix(&mut c.car);
        fix(&mut c.vehicle);
        for (k, r) in c.data.recorded.iter_mut().enumerate() {
            r.file()
                .and_then(|_| r.window().map(|_| ()))
                .map_err(|e| anyhow::anyhow!("{}: data.recorded[{k}]: {e}", path.display()))?;
            fix(&mut r.car);
            fix(&mut r.log);
            fix(&mut r.csv);
        }
        Ok(c)
    }

    /// The shipped config/train.toml. Its `car` and `vehicle` files are the shipped
    /// ones, compiled in, so they are left unset (the built-in defaults) instead of
    /// being looked up relative to a folder that may not exist.
    pub fn shipped() -> TrainConfig {
        let mut c: TrainConfig =
            crate::config_file::parse_toml(SHIPPED, Path::new("config/train.toml"))
                .expect("shipped config/train.toml parses");
        c.car = None;
        c.vehicle = None;
        c.check().expect("shipped config/train.toml is valid");
        c
    }

    /// Range checks; the first problem.
    pub fn check(&self) -> Result<(), String> {
        if self.nets == 0 || self.nets > 64 {
            return Err(format!("nets = {}: expected 1..=64", self.nets));
        }
        if self.hidden == 0 || self.hidden > MAX_HIDDEN {
            return Err(format!(
                "hidden = {}: expected 1..={MAX_HIDDEN}",
                self.hidden
            ));
        }
        if self.inputs.is_empty() {
            return Err("inputs: empty".into());
        }
        for (i, n) in self.inputs.iter().enumerate() {
            if self.inputs[..i].contains(n) {
                return Err(format!("inputs: {n} is listed twice"));
            }
        }
        for name in self.differentiator_overrides.keys() {
            match name.parse::<InputName>() {
                Ok(n) if n.derivative => {}
                _ => {
                    return Err(format!(
                        "differentiator_overrides: {name} is not a derivative input name (d_...)"
                    ));
                }
            }
        }
        if let Some(kind) = self.residual {
            Prior::locate(&self.inputs).map_err(|missing| {
                format!(
                    "residual = {kind:?}: the prior reads the input {missing}; add it to inputs"
                )
            })?;
        }
        if !(self.domain_margin >= 0.0 && self.domain_margin.is_finite()) {
            return Err(format!(
                "domain_margin = {}: expected >= 0",
                self.domain_margin
            ));
        }
        let d = &self.data;
        if d.drives == 0 && d.recorded.is_empty() {
            return Err(
                "data: no training data: set drives (simulated) or list [[data.recorded]] drives"
                    .into(),
            );
        }
        if !(d.drive_duration_s > 0.0 && d.drive_duration_s.is_finite())
            || d.every == 0
            || d.tires.is_empty()
        {
            return Err(
                "data: drive_duration_s and every must be positive and tires non-empty".into(),
            );
        }
        if !(d.min_speed_mps >= 0.0 && d.min_speed_mps.is_finite()) {
            return Err(format!(
                "data: min_speed_mps = {}: expected >= 0",
                d.min_speed_mps
            ));
        }
        Ok(())
    }

    /// The input specs (derivatives get the configured differentiator).
    pub fn specs(&self) -> Vec<InputSpec> {
        self.inputs
            .iter()
            .map(|&name| InputSpec {
                name,
                differentiator: name.derivative.then(|| {
                    self.differentiator_overrides
                        .get(&name.to_string())
                        .copied()
                        .unwrap_or(self.differentiator)
                }),
            })
            .collect()
    }
}

impl TrainConfig {
    /// The physical model of `residual`, with the parameters of the `vehicle` file.
    pub fn prior(&self) -> anyhow::Result<Option<Prior>> {
        let Some(kind) = self.residual else {
            return Ok(None);
        };
        let params = match &self.vehicle {
            Some(v) => VehicleParams::load(v)?,
            None => VehicleParams::default_sedan(),
        };
        Ok(Some(Prior::for_vehicle(kind, &params)))
    }
}

/// The shipped training config.
pub use crate::assets::TRAIN_TOML as SHIPPED;

/// Simulates the configured training drives on the bus of the config's car profile
/// (their frames read with `map` on `db`) and collects the dataset.
pub fn simulate_dataset(
    cfg: &TrainConfig,
    map: &SignalMap,
    db: &Database,
) -> anyhow::Result<Dataset> {
    let specs = cfg.specs();
    let mut all = Dataset::new(cfg.inputs.clone());
    for k in 0..cfg.data.drives {
        let mut sc = Scenario::named("training");
        sc.seed = cfg.data.first_seed + k as u64;
        sc.duration_s = Some(cfg.data.drive_duration_s);
        sc.tire = cfg.data.tires[k % cfg.data.tires.len()];
        sc.vehicle = cfg.vehicle.clone();
        // The drives speak the car profile's bus (sideslip-sim --config), so a car's
        // model trains on its own DBC's quantisation.
        sc.car = cfg.car.clone();
        let d = dataset::from_scenario(&sc, &specs, map, db, cfg.data.every)
            .with_context(|| format!("training drive {k} (seed {})", sc.seed))?;
        if d.is_empty() {
            anyhow::bail!(
                "training drive {k} (seed {}) gave no rows: the car profile's signal map reads none of the simulated frames; set data.drives = 0 for a car known only from recorded drives",
                sc.seed
            );
        }
        all.extend(&d);
    }
    Ok(all)
}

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
    let n_in = cfg.inputs.len();
    if data.len() < 10 * cfg.nets {
        anyhow::bail!(
            "{} samples are too few to train {} nets",
            data.len(),
            cfg.nets
        );
    }
    let norm = MinMax::fit((0..data.len()).map(|i| data.row(i)));
    // The members' target: β, or what the prior misses of it.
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
    let (ymin, ymax) = targets
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
            (a.min(y), b.max(y))
        });
    let out = MinMax {
        min: vec![ymin],
        max: vec![ymax],
    };
    // Normalised copies, computed once.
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
    // Fold of each block.
    let blocks = data.len().div_ceil(FOLD_BLOCK);
    let mut order: Vec<usize> = (0..blocks).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed));
    let mut fold = vec![0usize; blocks];
    for (pos, b) in order.iter().enumerate() {
        fold[*b] = pos % cfg.nets.max(2);
    }
    let mut nets = Vec::new();
    let mut reports = Vec::new();
    let mut net_reports = Vec::new();
    for k in 0..cfg.nets {
        let (mut tr, mut va) = (Samples::default(), Samples::default());
        for i in 0..data.len() {
            let s = if fold[i / FOLD_BLOCK] == k {
                &mut va
            } else {
                &mut tr
            };
            s.inputs.extend_from_slice(&x[i * n_in..(i + 1) * n_in]);
            s.targets.push(y[i]);
        }
        let seed = cfg.seed + 1 + k as u64;
        let mut net = Mlp::random(
            n_in,
            cfg.hidden,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        );
        let lm_cfg = cfg.lm.clone();
        let report = lm::train(&mut net, &tr, &va, &lm_cfg, |e, mse, mu| {
            progress(k, e, mse, mu)
        });
        // Normalised MSE → degrees: the output map scales by (max − min)/2.
        let scale = 0.5 * (ymax - ymin);
        net_reports.push(NetReport {
            seed,
            epochs: report.epochs,
            best_epoch: report.best_epoch,
            stop: report.stop,
            train_mse: report.train_mse,
            val_mse: report.val_mse,
            val_rmse_deg: report.val_mse.sqrt() * scale,
        });
        nets.push(net);
        reports.push(report);
    }
    let sigma_scale = calibrate_sigma(&nets, &x, n_in, &targets, &fold, &out);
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
    let model = Model {
        format: model_file::FORMAT.into(),
        version: model_file::VERSION,
        description: format!(
            "NNLI sideslip estimator: {} x {}-{}-1 tanh/linear ensemble trained by Levenberg-Marquardt{}",
            cfg.nets,
            n_in,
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
            min: ymin,
            max: ymax,
        },
        domain_margin: cfg.domain_margin,
        sigma_scale,
        nets,
        prior,
        training: TrainingRecord {
            seed: cfg.seed,
            data: data_description.to_owned(),
            samples: data.len(),
            validation_fraction: 1.0 / cfg.nets.max(2) as f64,
            max_epochs: cfg.lm.max_epochs,
            nets: net_reports,
        },
    };
    model.check().map_err(anyhow::Error::msg)?;
    Ok(Trained { model, reports })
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
