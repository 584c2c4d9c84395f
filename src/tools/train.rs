//! `sideslip dataset`, `train` and `ablation`: the training config's drives simulated
//! through the estimator's feature stage, and the ensemble trained on them.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use crate::car::Car;
use crate::cli::Summary;
use crate::cli::sideslip::{AblationArgs, DatasetArgs, TrainArgs};
use crate::estimator::Model;
use crate::estimator::features::InputName;
use crate::estimator::model_file::NetReport;
use crate::train::ablation::{self, Trial};
use crate::train::coverage::Coverage;
use crate::train::dataset::{self, Dataset};
use crate::train::ensemble::{self, FoldKind, TrainConfig, simulate_dataset};

/// Every training drive of `cfg` (simulated, then recorded) through the feature stage,
/// and a line saying what they were.
pub fn training_data(cfg: &TrainConfig) -> anyhow::Result<(Dataset, String)> {
    let (map, db) = cfg.bus()?;
    let mut all = Dataset::new(cfg.inputs.clone());
    let mut what = Vec::new();
    if cfg.data.drives > 0 {
        all.extend(&simulate_dataset(cfg, &map, &db)?);
        what.push(format!(
            "{} training drives of {} s, seeds {}.., tyres {:?}, every {} IMU frame(s)",
            cfg.data.drives,
            cfg.data.drive_duration_s,
            cfg.data.first_seed,
            cfg.data.tires,
            cfg.data.every
        ));
    }
    let specs = cfg.specs();
    for (k, r) in cfg.data.recorded.iter().enumerate() {
        let (file, window) = (
            r.file().map_err(anyhow::Error::msg)?,
            r.window().map_err(anyhow::Error::msg)?,
        );
        let own;
        let (m, d) = match &r.car {
            Some(p) => {
                own = Car::load(p)?;
                (&own.profile.signals, &own.db)
            }
            None => (&map, &db),
        };
        let how = dataset::RecordedRows {
            every: r.every.unwrap_or(1),
            degrade: r.degrade().map_err(anyhow::Error::msg)?,
            mu: r.mu().map_err(anyhow::Error::msg)?,
            ..dataset::RecordedRows::new(window, cfg.data.min_speed_mps)
        };
        let rows = dataset::from_recorded(&file, &how, &specs, m, d)
            .with_context(|| format!("data.recorded[{k}]"))?;
        what.push(format!(
            "{} rows of {} ({}..{} s{})",
            rows.len(),
            file.path().display(),
            window.from_s,
            window.to_s,
            r.degrade
                .as_ref()
                .map(|d| format!(", degraded {d}"))
                .unwrap_or_default()
        ));
        all.extend(&rows);
    }
    Ok((all, what.join(" + ")))
}

/// What `dataset` wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DatasetReport {
    /// Rows.
    pub rows: usize,
    /// Inputs per row.
    pub inputs: usize,
    /// The CSV.
    pub out: PathBuf,
    /// Wall time, s.
    pub seconds: f64,
    /// Where the rows are in the operating envelope.
    pub coverage: Option<Coverage>,
}

impl fmt::Display for DatasetReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} rows of {} inputs written to {} in {:.1} s",
            self.rows,
            self.inputs,
            self.out.display(),
            self.seconds
        )?;
        if let Some(c) = &self.coverage {
            write!(f, "\n{c}")?;
        }
        Ok(())
    }
}

/// The training config at `config`, its vehicle file replaced by `vehicle` if given.
fn load(config: &Path, vehicle: Option<&Path>) -> anyhow::Result<TrainConfig> {
    let mut cfg = TrainConfig::load(config)?;
    if let Some(v) = vehicle {
        cfg.vehicle = Some(v.to_owned());
    }
    Ok(cfg)
}

/// The drives of the training config at `config` (on `vehicle` if given) through the
/// feature stage, written to the CSV `out`.
pub fn dataset(config: &Path, vehicle: Option<&Path>, out: &Path) -> anyhow::Result<DatasetReport> {
    let cfg = load(config, vehicle)?;
    let t = Instant::now();
    let (d, _) = training_data(&cfg)?;
    d.write_csv(out)?;
    Ok(DatasetReport {
        rows: d.len(),
        inputs: d.names.len(),
        out: out.to_owned(),
        seconds: t.elapsed().as_secs_f64(),
        coverage: d.coverage(),
    })
}

/// Overrides of the training config.
#[derive(Clone, Debug, Default)]
pub struct TrainOverrides {
    /// lm.max_epochs.
    pub epochs: Option<usize>,
    /// hidden.
    pub hidden: Option<usize>,
    /// nets.
    pub nets: Option<usize>,
    /// seed.
    pub seed: Option<u64>,
    /// Worker threads (not a config setting: the result is the same for any count).
    pub threads: Option<usize>,
    /// Vehicle file of the simulated drives (instead of the config's `vehicle`).
    pub vehicle: Option<std::path::PathBuf>,
}

/// One progress report: member `net` (from 0) at `epoch`, its MSE and μ.
#[derive(Copy, Clone, Debug)]
pub struct Progress {
    /// Member.
    pub net: usize,
    /// Members in all.
    pub nets: usize,
    /// Epoch.
    pub epoch: usize,
    /// Epochs at most.
    pub max_epochs: usize,
    /// Training MSE.
    pub mse: f64,
    /// LM damping.
    pub mu: f64,
}

/// A trained model with what went into it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainReport {
    /// The model (written by the caller).
    #[serde(skip)]
    pub model: Model,
    /// Where the samples came from.
    pub data: String,
    /// Samples.
    pub samples: usize,
    /// Time to make the data, s.
    pub data_seconds: f64,
    /// Wall time in all, s.
    pub seconds: f64,
    /// How the members' validation folds were cut.
    pub folds: FoldKind,
    /// Per member: epochs, stop, MSEs, validation RMSE.
    pub nets: Vec<NetReport>,
    /// Where the rows are in the operating envelope (not known for a CSV).
    pub coverage: Option<Coverage>,
}

impl fmt::Display for TrainReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} samples ({}) in {:.1} s",
            self.samples, self.data, self.data_seconds
        )?;
        match &self.coverage {
            Some(c) => writeln!(f, "{c}")?,
            None => writeln!(f, "coverage: not known (a CSV keeps no drive conditions)")?,
        }
        match self.folds {
            FoldKind::Blocks { folds } => writeln!(
                f,
                "folds: {folds}, of shuffled {} s blocks",
                ensemble::FOLD_BLOCK / 100
            )?,
            FoldKind::Segments { folds } => writeln!(
                f,
                "folds: {folds}, contiguous segments of the recorded drive (member k validates on segment k mod {folds})"
            )?,
            FoldKind::Drives { folds, drives } => writeln!(
                f,
                "folds: {folds}, by recorded drive ({drives} drives; member k validates on drive k mod {folds})"
            )?,
        }
        for (k, r) in self.nets.iter().enumerate() {
            writeln!(
                f,
                "net {}: {} epochs ({:?}, best {}), training MSE {:.4e}, validation MSE {:.4e} (RMSE {:.3} deg){}",
                k + 1,
                r.epochs,
                r.stop,
                r.best_epoch,
                r.train_mse,
                r.val_mse,
                r.val_rmse_deg,
                r.effective_params.map_or(String::new(), |g| format!(
                    ", {g:.1} effective parameters (Bayesian regularisation)"
                )) + &match r.retrained {
                    0 => String::new(),
                    n => format!(
                        "; trained {} times (left far behind the others), kept seed {}",
                        n + 1,
                        r.seed
                    ),
                }
            )?;
        }
        match &self.model.novelty {
            Some(n) => writeln!(
                f,
                "joint domain: {} points over {} inputs, covering radius {:.3}, flag distance {:.3} (normalised units)",
                n.points.len() / n.inputs.len(),
                n.inputs.len(),
                n.radius,
                n.flag_distance
            )?,
            None => writeln!(f, "joint domain: none (novelty.points = 0)")?,
        }
        if let Some(fb) = &self.model.fallback {
            let names: Vec<String> = fb
                .inputs
                .iter()
                .map(|&c| self.model.inputs[c].spec.name.to_string())
                .collect();
            let rmse: Vec<String> = fb
                .reports
                .iter()
                .map(|r| format!("{:.3}", r.val_rmse_deg))
                .collect();
            writeln!(
                f,
                "fallback: {} members on {} (no derivative), validation RMSE {} deg, sigma scale {:.2}",
                fb.nets.len(),
                names.join(","),
                rmse.join(" "),
                fb.sigma_scale
            )?;
        }
        if let Some(s) = &self.model.published_sigma {
            writeln!(f, "{}", super::calibrate::describe(s))?;
        }
        write!(f, "trained in {:.1} s wall time", self.seconds)
    }
}

/// Trains on the CSV `data`, or on the config's simulated drives.
pub fn train(
    config: &Path,
    data: Option<&Path>,
    overrides: &TrainOverrides,
    mut progress: impl FnMut(Progress),
) -> anyhow::Result<TrainReport> {
    let mut cfg = load(config, overrides.vehicle.as_deref())?;
    if let Some(e) = overrides.epochs {
        cfg.lm.max_epochs = e;
    }
    if let Some(h) = overrides.hidden {
        cfg.hidden = h;
    }
    if let Some(n) = overrides.nets {
        cfg.nets = n;
    }
    if let Some(s) = overrides.seed {
        cfg.seed = s;
    }
    cfg.lm.threads = overrides.threads.unwrap_or(0);
    let t = Instant::now();
    let (d, what) = match data {
        Some(p) => (Dataset::read_csv(p)?, format!("CSV {}", p.display())),
        None => training_data(&cfg)?,
    };
    let data_seconds = t.elapsed().as_secs_f64();
    // The fallback's members follow the main ones in the progress.
    let members = cfg.nets * (1 + cfg.trains_fallback() as usize);
    let (nets, max_epochs) = (members, cfg.lm.max_epochs);
    let mut trained = ensemble::train(&cfg, &d, &what, |net, epoch, mse, mu| {
        progress(Progress {
            net,
            nets,
            epoch,
            max_epochs,
            mse,
            mu,
        })
    })?;
    if let Some(sc) = &cfg.published_sigma {
        trained.model.published_sigma = Some(super::calibrate::fit(&cfg, sc, &trained.model)?);
    }
    Ok(TrainReport {
        nets: trained.model.training.nets.clone(),
        model: trained.model,
        data: what,
        samples: d.len(),
        data_seconds,
        seconds: t.elapsed().as_secs_f64(),
        folds: trained.folds,
        coverage: d.coverage(),
    })
}

/// Greedy forward selection of `rounds` derivative inputs (README: the ablation), each
/// candidate trained for `epochs` when given (else the config's lm.max_epochs).
pub fn ablation(
    config: &Path,
    vehicle: Option<&Path>,
    epochs: Option<usize>,
    rounds: usize,
    on_round: impl FnMut(&Trial),
) -> anyhow::Result<(usize, ablation::Selection)> {
    let mut cfg = load(config, vehicle)?;
    if let Some(e) = epochs {
        cfg.lm.max_epochs = e;
    }
    // The measured inputs are the config's value inputs; the candidates their derivatives.
    let mut start: Vec<InputName> = cfg
        .inputs
        .iter()
        .copied()
        .filter(|n| !n.derivative)
        .collect();
    // A residual's prior reads its inputs in every trial, derivatives too.
    if cfg.residual.is_some() {
        for n in crate::estimator::prior::PRIOR_INPUTS {
            if !start.contains(&n) {
                start.push(n);
            }
        }
    }
    cfg.inputs = start.clone();
    for n in &start {
        let d = InputName::rate(n.channel);
        if !cfg.inputs.contains(&d) {
            cfg.inputs.push(d);
        }
    }
    let (all, _) = training_data(&cfg)?;
    let selection = ablation::forward_selection(&cfg, &start, &all, rounds, on_round)?;
    Ok((all.len(), selection))
}

/// `sideslip dataset`: [`dataset`] of the files `args` name.
pub fn run_dataset(args: &DatasetArgs) -> anyhow::Result<Summary> {
    let report = dataset(&args.config, args.vehicle.as_deref(), &args.out)?;
    if args.json {
        return Summary::json(&report);
    }
    Ok(Summary::Stderr(report.to_string()))
}

/// `sideslip train`: [`train`] with `args`' overrides and a progress bar of the
/// members' epochs on standard error, the model written to `out`.
pub fn run_train(args: &TrainArgs) -> anyhow::Result<Summary> {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} epochs {msg}",
        )?
        .progress_chars("=> "),
    );
    let overrides = TrainOverrides {
        epochs: args.epochs,
        hidden: args.hidden,
        nets: args.nets,
        seed: args.seed,
        threads: args.threads,
        vehicle: args.vehicle.clone(),
    };
    let report = train(&args.config, args.data.as_deref(), &overrides, |p| {
        bar.set_length((p.nets * p.max_epochs) as u64);
        bar.set_position((p.net * p.max_epochs + p.epoch) as u64);
        bar.set_message(format!(
            "net {}/{}: epoch {}, mse {:.3e}, mu {:.0e}",
            p.net + 1,
            p.nets,
            p.epoch,
            p.mse,
            p.mu
        ));
    })?;
    bar.finish_and_clear();
    report.model.save(&args.out)?;
    if args.json {
        return Summary::json(&report);
    }
    Ok(Summary::Stderr(format!(
        "{report}\nwrote {}",
        args.out.display()
    )))
}

/// `sideslip ablation`: [`ablation`] with each round printed on standard output as it
/// is chosen.
pub fn run_ablation(args: &AblationArgs) -> anyhow::Result<Summary> {
    let (samples, s) = ablation(
        &args.config,
        args.vehicle.as_deref(),
        args.epochs,
        args.rounds,
        |t| match t.round {
            0 => println!(
                "round 0: val RMSE {:.4} deg with {}",
                t.val_rmse_deg,
                t.inputs.join(",")
            ),
            r => println!(
                "round {r}: val RMSE {:.4} deg with +{}",
                t.val_rmse_deg,
                t.inputs.last().map(String::as_str).unwrap_or("")
            ),
        },
    )?;
    let how = match s.folds {
        FoldKind::Blocks { .. } => "one member per candidate, fold 0 validation".to_string(),
        FoldKind::Segments { .. } => {
            "one member per candidate, validated on the recorded drive's first half".to_string()
        }
        FoldKind::Drives { drives, .. } => format!(
            "one member per left-out drive ({drives} recorded drives), mean validation RMSE"
        ),
    };
    let end = if s.stopped_early {
        "; stopped: no derivative lowered the validation RMSE"
    } else {
        ""
    };
    Ok(Summary::Stderr(format!(
        "{samples} samples; {how}\nchosen: {}{end}",
        s.chosen.join(",")
    )))
}
