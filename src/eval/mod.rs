//! `sideslip eval`: the NNLI and the baselines on the same simulated maneuvers, scored
//! against the simulator's truth at every reference frame.
//!
//! The test set is the paper's single lane change and step steer (90 km/h, μ 0.4) and
//! the other built-in maneuvers at speeds (40–130 km/h) and frictions (0.3–1.0), each
//! with both tyre models as truth. None is a training drive (those are seeded random
//! multi-sine drives). Scores skip the first [`WARM_UP_S`] of a run, while the filters
//! and differentiators start.

pub mod plots;
pub mod report;

use serde::Serialize;

use crate::can::{Database, Frame, Timestamp};
use crate::estimator::baselines::{
    KinematicIntegrator, LinearBicycleKf, Measurements, Observer, TwoTrackEkf, ekf,
};
use crate::estimator::{Model, Pipeline, SignalMap};
use crate::recorded::{self, DriveFile, Window};
use crate::sim::{Scenario, SimSink, TruthRow};
use crate::vehicle::{TireModel, VehicleParams};

/// Seconds at the start of a run that are not scored.
pub const WARM_UP_S: f64 = 0.5;

/// Estimators in table order.
pub const ESTIMATORS: [&str; 4] = ["NNLI", "integrator", "linear KF", "two-track EKF"];

/// One test run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    /// Built-in maneuver name.
    pub maneuver: String,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Friction.
    pub mu: f64,
    /// Tyre model of the truth.
    pub tire: TireModel,
    /// One of the paper's two maneuvers.
    pub paper: bool,
}

impl Case {
    fn new(maneuver: &str, speed_kmh: f64, mu: f64, tire: TireModel, paper: bool) -> Case {
        Case {
            maneuver: maneuver.into(),
            speed_kmh,
            mu,
            tire,
            paper,
        }
    }

    /// e.g. `step-steer 90 km/h mu 0.4 dugoff`.
    pub fn label(&self) -> String {
        format!(
            "{} {:.0} km/h mu {} {}",
            self.maneuver, self.speed_kmh, self.mu, self.tire
        )
    }

    /// File-name stem.
    pub fn stem(&self) -> String {
        format!(
            "{}-{:.0}kmh-mu{}-{}",
            self.maneuver, self.speed_kmh, self.mu, self.tire
        )
    }
}

/// The paper's two maneuvers, both tyre models.
pub fn paper_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        v.push(Case::new("single-lane-change", 90.0, 0.4, tire, true));
        v.push(Case::new("step-steer", 90.0, 0.4, tire, true));
    }
    v
}

/// The whole test set.
pub fn all_cases() -> Vec<Case> {
    let mut v = paper_cases();
    let unseen: [(&str, f64, f64); 9] = [
        ("single-lane-change", 130.0, 0.7),
        ("step-steer", 40.0, 0.3),
        ("step-steer", 120.0, 1.0),
        ("double-lane-change", 80.0, 1.0),
        ("double-lane-change", 60.0, 0.3),
        ("sine-with-dwell", 100.0, 0.5),
        ("circle", 60.0, 0.8),
        ("circle", 110.0, 0.5),
        ("sweep", 70.0, 1.0),
    ];
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for (m, s, mu) in unseen {
            v.push(Case::new(m, s, mu, tire, false));
        }
    }
    v
}

/// Time series of one run, at the reference frames.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Trace {
    /// What the truth is, for the plot's legend.
    pub reference_label: String,
    /// Scored instants (after the warm-up; for recorded drives also: reference fresh,
    /// above the minimum speed).
    pub scored: Vec<bool>,
    /// Time since the first frame, s.
    pub t: Vec<f64>,
    /// True β, deg.
    pub truth: Vec<f64>,
    /// Estimates, deg, in [`ESTIMATORS`] order.
    pub estimates: [Vec<f64>; 4],
    /// NNLI ensemble spread, deg.
    pub sigma: Vec<f64>,
    /// NNLI VALID bit.
    pub valid: Vec<bool>,
    /// Steering-wheel angle (truth), deg.
    pub steering_wheel_deg: Vec<f64>,
}

/// Scores of one run.
#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    /// Table label.
    pub label: String,
    /// The simulated run (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case: Option<Case>,
    /// Largest |β| of the truth, deg.
    pub peak_beta_deg: f64,
    /// RMSE per estimator, deg (NaN, JSON null: not run).
    pub rmse_deg: [f64; 4],
    /// Max |error| per estimator, deg.
    pub max_error_deg: [f64; 4],
    /// Fraction of scored instants with the truth within ±2σ of the NNLI.
    pub within_2_sigma: f64,
    /// Fraction of scored instants with VALID set.
    pub valid_fraction: f64,
    /// Scored instants.
    pub samples: usize,
}

struct EvalSink {
    pipeline: Pipeline,
    observers: (KinematicIntegrator, LinearBicycleKf, TwoTrackEkf),
    pending: Option<(f64, [f64; 4], f64, bool)>,
    t0: Option<i64>,
    trace: Trace,
}

impl SimSink for EvalSink {
    fn frame(&mut self, timestamp: Timestamp, frame: &Frame) -> anyhow::Result<()> {
        let t0 = *self.t0.get_or_insert(timestamp.0);
        if let Some(e) = self.pipeline.push(timestamp, frame) {
            let t = (timestamp.0 - t0) as f64 * 1e-9;
            let m = Measurements::from_stage(t, self.pipeline.stage());
            let est = [
                e.beta_deg,
                self.observers.0.update(&m),
                self.observers.1.update(&m),
                self.observers.2.update(&m),
            ];
            self.pending = Some((t, est, e.sigma_deg, e.valid));
        }
        Ok(())
    }

    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        if let Some((t, est, sigma, valid)) = self.pending.take() {
            let tr = &mut self.trace;
            tr.scored.push(t >= WARM_UP_S);
            tr.t.push(t);
            tr.truth.push(row.beta_deg);
            for (v, e) in tr.estimates.iter_mut().zip(est) {
                v.push(e);
            }
            tr.sigma.push(sigma);
            tr.valid.push(valid);
            tr.steering_wheel_deg.push(row.steering_wheel_deg);
        }
        Ok(())
    }
}

/// Simulates `case` (on `vehicle_file`, default the shipped sedan, whose parameters
/// `params` the baselines get) and runs every estimator on its frames.
pub fn run_case(
    case: &Case,
    model: &Model,
    params: &VehicleParams,
    vehicle_file: Option<&std::path::Path>,
    map: &SignalMap,
    db: &Database,
    seed: u64,
) -> anyhow::Result<(CaseResult, Trace)> {
    let mut sc = Scenario::named(&case.maneuver);
    sc.speed_kmh = Some(case.speed_kmh);
    sc.mu = Some(case.mu);
    sc.tire = case.tire;
    sc.seed = seed;
    sc.vehicle = vehicle_file.map(|p| p.to_owned());
    sc.truth_rate_hz = 1000.0;
    let mut sim = sc.build()?;
    let mut sink = EvalSink {
        pipeline: Pipeline::new(model.clone(), map, db)?,
        observers: (
            KinematicIntegrator::default(),
            LinearBicycleKf::new(params),
            TwoTrackEkf::new(params, ekf::NOMINAL_MU),
        ),
        pending: None,
        t0: None,
        trace: Trace {
            reference_label: "truth (simulator)".into(),
            ..Trace::default()
        },
    };
    sim.run(&mut sink)?;
    let tr = sink.trace;
    Ok((score(case.label(), Some(case.clone()), &tr), tr))
}

/// Runs the model and the baselines over a recorded drive (a candump log or a
/// measurement CSV read through `map` on `db`) and scores them against its reference
/// β inside `window`. The linear KF and the EKF need `params`; without them their
/// columns are NaN. The integrator starts at the reference β of the window's first
/// scored instant (from 0 it would carry the drift of everything before the window).
pub fn run_recorded(
    file: &DriveFile,
    window: Window,
    model: &Model,
    map: &SignalMap,
    db: &Database,
    params: Option<&VehicleParams>,
    min_speed_mps: f64,
) -> anyhow::Result<(CaseResult, Trace)> {
    let mut pipeline = Pipeline::new(model.clone(), map, db)?;
    let mut integrator = KinematicIntegrator::default();
    let mut kf = params.map(LinearBicycleKf::new);
    let mut ekf = params.map(|p| TwoTrackEkf::new(p, ekf::NOMINAL_MU));
    let mut started = false;
    let mut tr = Trace {
        reference_label: "reference sensor".into(),
        ..Trace::default()
    };
    let ratio = map.steering_ratio;
    recorded::walk(file, map, window, min_speed_mps, &mut pipeline, |i| {
        let m = Measurements::from_stage(i.t, i.stage);
        if i.scored && !started {
            integrator.reset(i.beta_reference_deg);
            started = true;
        }
        let est = [
            i.out.beta_deg,
            integrator.update(&m),
            kf.as_mut().map_or(f64::NAN, |o| o.update(&m)),
            ekf.as_mut().map_or(f64::NAN, |o| o.update(&m)),
        ];
        if i.t >= window.from_s {
            tr.scored.push(i.scored);
            tr.t.push(i.t);
            tr.truth.push(i.beta_reference_deg);
            for (v, e) in tr.estimates.iter_mut().zip(est) {
                v.push(e);
            }
            tr.sigma.push(i.out.sigma_deg);
            tr.valid.push(i.out.valid);
            tr.steering_wheel_deg.push((m.delta * ratio).to_degrees());
        }
        Ok(())
    })?;
    let end = tr.t.last().copied().unwrap_or(window.from_s);
    let label = format!(
        "{} {:.0}-{:.0} s",
        file.path()
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        window.from_s,
        end
    );
    Ok((score(label, None, &tr), tr))
}

fn score(label: String, case: Option<Case>, tr: &Trace) -> CaseResult {
    let idx: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.scored[i]).collect();
    let n = idx.len().max(1) as f64;
    let mut rmse = [0.0; 4];
    let mut max = [0.0f64; 4];
    for k in 0..4 {
        let mut s2 = 0.0;
        for &i in &idx {
            let e = tr.estimates[k][i] - tr.truth[i];
            s2 += e * e;
            max[k] = max[k].max(e.abs());
        }
        rmse[k] = (s2 / n).sqrt();
    }
    let within = idx
        .iter()
        .filter(|&&i| (tr.estimates[0][i] - tr.truth[i]).abs() <= 2.0 * tr.sigma[i])
        .count() as f64
        / n;
    CaseResult {
        label,
        case,
        peak_beta_deg: idx.iter().map(|&i| tr.truth[i].abs()).fold(0.0, f64::max),
        rmse_deg: rmse,
        max_error_deg: max,
        within_2_sigma: within,
        valid_fraction: idx.iter().filter(|&&i| tr.valid[i]).count() as f64 / n,
        samples: idx.len(),
    }
}
