//! `sideslip eval`: the model and the baselines on the test maneuvers, with the table,
//! the targets and the plots.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::car::Car;
use crate::cli::Summary;
use crate::cli::sideslip::EvalArgs;
use crate::estimator::{FusionConfig, Model};
use crate::eval::report::{self, Target};
use crate::eval::rows::Row;
use crate::eval::{self as cases, Case, CaseResult, Estimator, Trace};
use crate::recorded::degrade::Degrade;
use crate::recorded::{DriveFile, Window};
use crate::signals::SignalMap;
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
    /// Recorded drives: read through worse sensors.
    pub degrade: Option<Degrade>,
    /// Only the paper's two maneuvers, both tyre models.
    pub paper: bool,
    /// The generalization suite instead of the test maneuvers.
    pub generalization: bool,
    /// The friction suite instead of the test maneuvers.
    pub friction: bool,
    /// Folder for the plots.
    pub plots: PathBuf,
    /// Sensor seeds: every simulated case is run once per seed.
    pub seeds: Vec<u64>,
}

/// The results.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EvalReport {
    /// The model file.
    pub model: PathBuf,
    /// One row per maneuver (simulated: over the sensor seeds).
    pub results: Vec<Row>,
    /// The accuracy targets, met or missed.
    pub targets: Vec<Target>,
    /// Plot files written.
    #[serde(skip)]
    pub plot_files: Vec<PathBuf>,
    #[serde(skip)]
    plots: PathBuf,
}

/// `sideslip eval`: [`evaluate`] with the options `args` give, the report as a table
/// or JSON.
pub fn run(args: &EvalArgs) -> anyhow::Result<Summary> {
    let first_seed = args.first_seed.unwrap_or(if args.generalization {
        *cases::GENERALIZATION_SEEDS.start()
    } else if args.friction {
        *cases::FRICTION_SEEDS.start()
    } else {
        *cases::DEFAULT_SEEDS.start()
    });
    let report = evaluate(&EvalOptions {
        model: args.model.clone(),
        config: args.config.clone(),
        vehicle: args.vehicle.clone(),
        window: args.drives.window()?,
        drives: args.drives.files(),
        min_speed_mps: args.min_speed,
        degrade: args.degrade,
        paper: args.paper,
        generalization: args.generalization,
        friction: args.friction,
        plots: args.plots.clone(),
        seeds: (first_seed..first_seed.saturating_add(args.seeds)).collect(),
    })?;
    if args.json {
        Summary::json(&report)
    } else {
        Ok(Summary::Stdout(report.to_string()))
    }
}

/// Runs the evaluation and writes the plots.
pub fn evaluate(opts: &EvalOptions) -> anyhow::Result<EvalReport> {
    let car = opts.config.as_deref().map(Car::load).transpose()?;
    for w in car.iter().flat_map(|c| &c.warnings) {
        eprintln!("sideslip: warning: {w}");
    }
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
    let fusion = car
        .as_ref()
        .map_or_else(FusionConfig::default, |c| c.profile.fusion.clone());
    let car_path = car.as_ref().map(|c| c.path.clone());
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
    let est = Estimator {
        car: car_path.as_deref(),
        model: &m,
        map: &map,
        db: &db,
        fusion: &fusion,
    };
    if !opts.drives.is_empty() {
        return evaluate_recorded(opts, est, params.as_ref(), model);
    }
    let params = params.unwrap_or_else(VehicleParams::default_sedan);
    if opts.degrade.is_some() {
        anyhow::bail!("--degrade applies to recorded drives (--csv)");
    }
    let list = if opts.paper {
        cases::paper_cases()
    } else if opts.generalization {
        cases::generalization_cases()
    } else if opts.friction {
        cases::friction_cases()
    } else {
        cases::all_cases()
    };
    if opts.seeds.is_empty() {
        anyhow::bail!("no sensor seeds to run the simulated cases with");
    }
    // Only the first seed's trace is kept (for the plots): the others are dropped as
    // their runs end, not held to the end.
    let runs = run_all(
        &list,
        &opts.seeds,
        est,
        &params,
        opts.vehicle.as_deref(),
        |k, r, tr| (r, (k == 0).then_some(tr)),
    )?;
    let mut results = Vec::new();
    let mut plot_files = Vec::new();
    for (case, runs) in list.iter().zip(runs) {
        let (runs, traces): (Vec<CaseResult>, Vec<Option<Trace>>) = runs.into_iter().unzip();
        let trace = traces.into_iter().flatten().next().unwrap_or_default();
        // The plot shows the first seed's run.
        plot_files.extend(crate::eval::plots::write(
            &opts.plots,
            &case.stem(),
            &trace,
            &format!("{} (sensor seed {})", case.label(), opts.seeds[0]),
        )?);
        results.push(Row::of(runs));
    }
    Ok(EvalReport {
        model,
        targets: if opts.generalization {
            report::generalization_targets(&results)
        } else if opts.friction {
            report::friction_targets(&results)
        } else {
            report::targets(&results)
        },
        results,
        plot_files,
        plots: opts.plots.clone(),
    })
}

/// The recorded drives of `opts`, each against its reference β.
fn evaluate_recorded(
    opts: &EvalOptions,
    est: Estimator<'_>,
    params: Option<&VehicleParams>,
    model: PathBuf,
) -> anyhow::Result<EvalReport> {
    let mut results = Vec::new();
    let mut plot_files = Vec::new();
    for (k, file) in opts.drives.iter().enumerate() {
        let (mut r, trace) = cases::run_recorded(
            file,
            opts.window,
            est,
            params,
            opts.min_speed_mps,
            opts.degrade,
        )?;
        if opts.degrade.is_some() {
            r.label.push_str(", degraded");
        }
        plot_files.extend(crate::eval::plots::write(
            &opts.plots,
            &format!("recorded-{}", k + 1),
            &trace,
            &r.label,
        )?);
        results.push(Row::of(vec![r]));
    }
    Ok(EvalReport {
        model,
        targets: report::recorded_targets(&results),
        results,
        plot_files,
        plots: opts.plots.clone(),
    })
}

/// Seeds one job runs in lockstep on one drive of the vehicle model: the model's cost
/// shared by this many, the traces of this many held at once.
const SEEDS_PER_JOB: usize = 10;

/// Every case over every seed, on all cores: per case, `keep(seed index, result,
/// trace)` of its runs in seed order (each trace is handed over as soon as its run ends,
/// so a caller keeping few does not hold them all).
pub(crate) fn run_all<T: Send>(
    list: &[Case],
    seeds: &[u64],
    est: Estimator<'_>,
    params: &VehicleParams,
    vehicle: Option<&Path>,
    keep: impl Fn(usize, CaseResult, Trace) -> T + Sync,
) -> anyhow::Result<Vec<Vec<T>>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    // (case, index of its first seed), in case order then seed order.
    let jobs: Vec<(usize, usize)> = (0..list.len())
        .flat_map(|c| (0..seeds.len()).step_by(SEEDS_PER_JOB).map(move |k| (c, k)))
        .collect();
    let chunk = |k: usize| &seeds[k..seeds.len().min(k + SEEDS_PER_JOB)];
    type Slot<T> = Option<anyhow::Result<Vec<T>>>;
    let slots: Vec<Mutex<Slot<T>>> = jobs.iter().map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|scope| {
        for _ in 0..workers.min(jobs.len()) {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(c, k)) = jobs.get(j) else { break };
                    let out = cases::run_case_seeds(&list[c], est, params, vehicle, chunk(k)).map(
                        |runs| {
                            runs.into_iter()
                                .enumerate()
                                .map(|(i, (r, tr))| keep(k + i, r, tr))
                                .collect()
                        },
                    );
                    *slots[j].lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
                }
            });
        }
    });
    let mut out: Vec<Vec<T>> = (0..list.len())
        .map(|_| Vec::with_capacity(seeds.len()))
        .collect();
    for (j, slot) in slots.into_iter().enumerate() {
        let (c, k) = jobs[j];
        let chunk = chunk(k);
        let runs = slot
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .expect("every job ran")
            .map_err(|e| {
                e.context(format!(
                    "{} (sensor seeds {}..={})",
                    list[c].label(),
                    chunk[0],
                    chunk[chunk.len() - 1]
                ))
            })?;
        out[c].extend(runs);
    }
    Ok(out)
}

/// An input outside its training range on more than this share of a recorded drive's
/// scored instants is a warning: the network extrapolates there.
pub const OUT_OF_RANGE_WARNING_SHARE: f64 = 0.01;

impl EvalReport {
    /// The recorded drives' inputs that left their training range, and their operating
    /// points that left the joint training domain, on more than
    /// [`OUT_OF_RANGE_WARNING_SHARE`] of the scored instants, as sentences.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for run in self.results.iter().flat_map(|r| &r.runs) {
            if run.case.is_none() && run.novel_share > OUT_OF_RANGE_WARNING_SHARE {
                out.push(format!(
                    "{}: the operating point is farther from every training row than the model's flag distance on {:.1} % of the scored instants (a combination of inputs the training drives do not have)",
                    run.label,
                    100.0 * run.novel_share
                ));
            }
            for o in &run.out_of_training_range {
                if o.share > OUT_OF_RANGE_WARNING_SHARE {
                    out.push(format!(
                        "{}: {} is outside its training range on {:.1} % of the scored instants (the drive leaves the training domain)",
                        run.label,
                        o.input,
                        100.0 * o.share
                    ));
                }
            }
        }
        out
    }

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
        if self.results.iter().any(|r| r.friction.is_some()) {
            write!(f, "{}", report::friction_table(&self.results))?;
            writeln!(f)?;
        }
        for w in self.warnings() {
            writeln!(f, "warning: {w}")?;
        }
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
