//! `sideslip eval`: the model and the baselines on the test maneuvers, with the table,
//! the targets and the plots.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::car::Car;
use crate::estimator::{Model, SignalMap};
use crate::eval::report::{self, Target};
use crate::eval::{self as cases, CaseResult};
use crate::recorded::{DriveFile, Window};
use crate::vehicle::VehicleParams;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Model file (None: the car profile's `model`, or models/default.json).
    pub model: Option<PathBuf>,
    /// Car profile (None: the simulated car, dbc/sideslip.dbc and its default map).
    pub config: Option<PathBuf>,
    /// Vehicle file (None: the shipped sedan for simulated runs; for recorded drives
    /// the linear KF and EKF are then not run).
    pub vehicle: Option<PathBuf>,
    /// Recorded drives: when given, these are scored instead of the simulated maneuvers.
    pub drives: Vec<DriveFile>,
    /// Scored window of each recorded drive.
    pub window: Window,
    /// Minimum speed of scored instants of recorded drives, m/s.
    pub min_speed_mps: f64,
    /// Only the paper's two maneuvers, both tyre models.
    pub paper: bool,
    /// Folder for the plots.
    pub plots: PathBuf,
    /// Sensor-noise seed.
    pub seed: u64,
}

/// The results.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EvalReport {
    /// The model file.
    pub model: PathBuf,
    /// One row per maneuver.
    pub results: Vec<CaseResult>,
    /// The accuracy targets, met or missed.
    pub targets: Vec<Target>,
    /// Plot files written.
    #[serde(skip)]
    pub plot_files: Vec<PathBuf>,
    #[serde(skip)]
    plots: PathBuf,
}

/// Runs the evaluation and writes the plots.
pub fn evaluate(opts: &EvalOptions) -> anyhow::Result<EvalReport> {
    let car = opts.config.as_deref().map(Car::load).transpose()?;
    let model = match (&opts.model, &car) {
        (Some(m), _) => m.clone(),
        (None, Some(c)) => c.profile.model.clone(),
        (None, None) => PathBuf::from("models/default.json"),
    };
    let m = Model::load(&model)?;
    let params = opts
        .vehicle
        .as_deref()
        .map(VehicleParams::load)
        .transpose()?;
    let (map, db) = match car {
        Some(c) => (c.profile.signals, c.db),
        None => (
            SignalMap::sideslip_dbc(
                params
                    .as_ref()
                    .map_or(VehicleParams::default_sedan().steering_ratio, |p| {
                        p.steering_ratio
                    }),
            ),
            crate::assets::sideslip_db(),
        ),
    };
    if !opts.drives.is_empty() {
        let mut results = Vec::new();
        let mut plot_files = Vec::new();
        for (k, file) in opts.drives.iter().enumerate() {
            let (r, trace) = cases::run_recorded(
                file,
                opts.window,
                &m,
                &map,
                &db,
                params.as_ref(),
                opts.min_speed_mps,
            )?;
            plot_files.extend(crate::eval::plots::write(
                &opts.plots,
                &format!("recorded-{}", k + 1),
                &trace,
                &r.label,
            )?);
            results.push(r);
        }
        return Ok(EvalReport {
            model,
            targets: report::recorded_targets(&results),
            results,
            plot_files,
            plots: opts.plots.clone(),
        });
    }
    let params = params.unwrap_or_else(VehicleParams::default_sedan);
    let list = if opts.paper {
        cases::paper_cases()
    } else {
        cases::all_cases()
    };
    let mut results = Vec::new();
    let mut plot_files = Vec::new();
    for case in &list {
        let (r, trace) = cases::run_case(
            case,
            &m,
            &params,
            opts.vehicle.as_deref(),
            &map,
            &db,
            opts.seed,
        )?;
        plot_files.extend(crate::eval::plots::write(
            &opts.plots,
            &case.stem(),
            &trace,
            &case.label(),
        )?);
        results.push(r);
    }
    Ok(EvalReport {
        model,
        targets: report::targets(&results),
        results,
        plot_files,
        plots: opts.plots.clone(),
    })
}

impl EvalReport {
    /// The plots' folder.
    pub fn plots(&self) -> &Path {
        &self.plots
    }
}

/// The table, the targets and where the plots went.
impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", report::table(&self.results))?;
        writeln!(f)?;
        for t in &self.targets {
            if t.met {
                writeln!(f, "[met] {}", t.name)?;
            } else {
                writeln!(f, "[MISSED] {}: {}", t.name, t.detail)?;
            }
        }
        writeln!(
            f,
            "\nplots: {} files in {}",
            self.plot_files.len(),
            self.plots.display()
        )
    }
}
