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
    /// The run.
    pub case: Case,
    /// Largest |β| of the truth, deg.
    pub peak_beta_deg: f64,
    /// RMSE per estimator, deg.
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

/// Simulates `case` and runs every estimator on its frames.
pub fn run_case(
    case: &Case,
    model: &Model,
    params: &VehicleParams,
    db: &Database,
    seed: u64,
) -> anyhow::Result<(CaseResult, Trace)> {
    let mut sc = Scenario::named(&case.maneuver);
    sc.speed_kmh = Some(case.speed_kmh);
    sc.mu = Some(case.mu);
    sc.tire = case.tire;
    sc.seed = seed;
    sc.truth_rate_hz = 1000.0;
    let mut sim = sc.build()?;
    let map = SignalMap::sideslip_dbc(params.steering_ratio);
    let mut sink = EvalSink {
        pipeline: Pipeline::new(model.clone(), &map, db)?,
        observers: (
            KinematicIntegrator::default(),
            LinearBicycleKf::new(params),
            TwoTrackEkf::new(params, ekf::NOMINAL_MU),
        ),
        pending: None,
        t0: None,
        trace: Trace::default(),
    };
    sim.run(&mut sink)?;
    let tr = sink.trace;
    Ok((score(case, &tr), tr))
}

fn score(case: &Case, tr: &Trace) -> CaseResult {
    let idx: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.t[i] >= WARM_UP_S).collect();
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
        case: case.clone(),
        peak_beta_deg: idx.iter().map(|&i| tr.truth[i].abs()).fold(0.0, f64::max),
        rmse_deg: rmse,
        max_error_deg: max,
        within_2_sigma: within,
        valid_fraction: idx.iter().filter(|&&i| tr.valid[i]).count() as f64 / n,
        samples: idx.len(),
    }
}
