//! `sideslip calibrate`, and the last step of `sideslip train`: BETA_SIGMA per
//! situation ([`crate::estimator::published_sigma`]) fitted to a model's published
//! residuals on its training config's `[published_sigma]` drives, run through the same
//! eval code (simulator, car profile, fusion) as `sideslip eval`.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::cli::Summary;
use crate::cli::sideslip::CalibrateArgs;
use crate::estimator::Model;
use crate::estimator::pipeline::status;
use crate::estimator::published_sigma::SigmaModel;
use crate::eval::{Case, Estimator, FUSED};
use crate::train::config::TrainConfig;
use crate::train::sigma::{self, Residuals, SigmaConfig};

/// The published residuals of `model` on the drives of `sc`, with their situations:
/// every scored instant (after the warm-up) except where LOST_GRIP says β follows the
/// kinematics alone.
pub fn residuals(cfg: &TrainConfig, sc: &SigmaConfig, model: &Model) -> anyhow::Result<Residuals> {
    let (map, db) = cfg.bus()?;
    let fusion = cfg.fusion()?;
    let params = cfg.vehicle_params()?;
    // The filter's σ is what the fit reads: the model's own σ model, if any, is not.
    let mut bare = model.clone();
    bare.published_sigma = None;
    let est = Estimator {
        model: &bare,
        map: &map,
        db: &db,
        fusion: &fusion,
        car: cfg.car.as_deref(),
    };
    let tires = &cfg.data.tires;
    let list: Vec<Case> = (0..sc.drives)
        .map(|k| {
            Case::drive(
                sc.first_seed + k as u64,
                sc.drive_duration_s,
                tires[k % tires.len()],
            )
        })
        .collect();
    let seeds: Vec<u64> = (0..sc.sensor_draws as u64)
        .map(|j| sc.first_seed + j)
        .collect();
    let runs = super::eval::run_all(
        &list,
        &seeds,
        est,
        &params,
        cfg.vehicle.as_deref(),
        |_, _, tr| {
            let mut r = Residuals::default();
            for i in 0..tr.t.len() {
                if tr.scored[i] && tr.status[i] & status::LOST_GRIP == 0 {
                    r.situations.push(tr.situation[i]);
                    r.errors_deg.push(tr.estimates[FUSED][i] - tr.truth[i]);
                }
            }
            r
        },
    )?;
    let mut all = Residuals::default();
    for r in runs.into_iter().flatten() {
        all.situations.extend(r.situations);
        all.errors_deg.extend(r.errors_deg);
    }
    Ok(all)
}

/// The σ model of `model` fitted on the drives of `sc`.
pub fn fit(cfg: &TrainConfig, sc: &SigmaConfig, model: &Model) -> anyhow::Result<SigmaModel> {
    let res = residuals(cfg, sc, model)?;
    let drives = format!(
        "{} drives of {} s (seeds {}..), {} sensor draw(s) each",
        sc.drives, sc.drive_duration_s, sc.first_seed, sc.sensor_draws
    );
    sigma::fit(&res, &drives).map_err(anyhow::Error::msg)
}

/// What `calibrate` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CalibrateReport {
    /// The σ model.
    pub published_sigma: SigmaModel,
    /// The model file written.
    pub out: PathBuf,
}

impl fmt::Display for CalibrateReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", describe(&self.published_sigma))?;
        write!(f, "wrote {}", self.out.display())
    }
}

/// One line on a σ model: its data, coverage against the filter's, weights.
pub fn describe(m: &SigmaModel) -> String {
    let c = &m.calibration;
    format!(
        "published sigma: fitted on {} instants of {}: within 2/3 sigma {:.1}/{:.1} % (the filter's sigma {:.1}/{:.1} %); ln sigma = {:+.3} {}",
        c.samples,
        c.drives,
        100.0 * c.within_2_sigma,
        100.0 * c.within_3_sigma,
        100.0 * c.filter_within_2_sigma,
        100.0 * c.filter_within_3_sigma,
        m.weights[0],
        sigma::describe(m)
    )
}

/// Fits the σ model of the model file `model` with the training config `config` and
/// writes the model with it to `out`: the members are untouched.
pub fn calibrate(config: &Path, model: &Path, out: &Path) -> anyhow::Result<CalibrateReport> {
    let cfg = TrainConfig::load(config)?;
    let Some(sc) = &cfg.published_sigma else {
        anyhow::bail!(
            "{}: no [published_sigma] section: it names the drives the sigma model is fitted on",
            config.display()
        );
    };
    let mut m = Model::load(model)?;
    let names: Vec<String> = cfg.inputs.iter().map(|n| n.to_string()).collect();
    if m.input_names() != names {
        anyhow::bail!(
            "{} reads {}, but {} trains {}: calibrate a model with the config it was trained with",
            model.display(),
            m.input_names().join(","),
            config.display(),
            names.join(",")
        );
    }
    let s = fit(&cfg, sc, &m)?;
    m.published_sigma = Some(s.clone());
    m.save(out)?;
    Ok(CalibrateReport {
        published_sigma: s,
        out: out.to_owned(),
    })
}

/// `sideslip calibrate`.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<Summary> {
    let report = calibrate(&args.config, &args.model, &args.out)?;
    if args.json {
        return Summary::json(&report);
    }
    Ok(Summary::Stderr(report.to_string()))
}
