//! `sideslip eval`: the model and the baselines on the test maneuvers, with the table,
//! the targets and the plots.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::estimator::Model;
use crate::eval::report::{self, Target};
use crate::eval::{self as cases, CaseResult};
use crate::vehicle::VehicleParams;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Model file.
    pub model: PathBuf,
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
    let m = Model::load(&opts.model)?;
    let params = VehicleParams::default_sedan();
    let db = crate::assets::sideslip_db();
    let list = if opts.paper {
        cases::paper_cases()
    } else {
        cases::all_cases()
    };
    let mut results = Vec::new();
    let mut plot_files = Vec::new();
    for case in &list {
        let (r, trace) = cases::run_case(case, &m, &params, &db, opts.seed)?;
        plot_files.extend(crate::eval::plots::write(
            &opts.plots,
            &case.stem(),
            &trace,
            &case.label(),
        )?);
        results.push(r);
    }
    Ok(EvalReport {
        model: opts.model.clone(),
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
