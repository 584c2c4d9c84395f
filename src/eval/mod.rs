//! `sideslip eval`: the fused estimate, the NNLI alone and the baselines on the same
//! simulated maneuvers, scored against the simulator's truth at every reference frame.
//!
//! The test set is the paper's single lane change and step steer (90 km/h, μ 0.4), the
//! other built-in maneuvers at speeds (40–130 km/h) and frictions (0.3–1.0), two
//! losses of grip (a μ drop in a turn, power-on oversteer) and three 10-minute random
//! drives, each with both tyre models as truth, each over many sensor seeds (one draw
//! of the biases, scale factors and wheel radii each). None is a training drive (those
//! are seeded random drives on seeds 1000 and up). Scores skip the first [`WARM_UP_S`]
//! of a run, while the filters and differentiators start.

pub mod plots;
pub mod report;
pub mod rows;

use serde::Serialize;

use crate::can::{Database, Frame, Timestamp};
use crate::estimator::baselines::{
    KinematicIntegrator, LinearBicycleKf, Measurements, Observer, TwoTrackEkf, ekf,
};
use crate::estimator::{Estimate, FusionConfig, Model, Pipeline, Publish};
use crate::recorded::{self, DriveFile, Window};
use crate::signals::SignalMap;
use crate::sim::{Scenario, SimSink, TruthRow};
use crate::vehicle::{TireModel, VehicleParams};

/// Seconds at the start of a run that are not scored.
pub const WARM_UP_S: f64 = 0.5;

/// Estimators in table order: the published (fused) estimate, the network alone, the
/// three baselines.
pub const ESTIMATORS: [&str; 5] = ["fused", "NNLI", "integrator", "linear KF", "two-track EKF"];
/// Index of the fused estimate and of the network alone in [`ESTIMATORS`].
pub const FUSED: usize = 0;
/// See [`FUSED`].
pub const NNLI: usize = 1;
/// Index of the first baseline.
pub const BASELINES: usize = 2;
/// Sensor seeds of every simulated row (`--seeds`): none is a training drive's (those
/// start at 1000).
pub const DEFAULT_SEEDS: std::ops::RangeInclusive<u64> = 1..=20;
/// Drive seeds of the long test drives: random drives like the training drives, on
/// seeds far from theirs (1000 and up, one per drive).
pub const LONG_DRIVE_SEEDS: [u64; 3] = [90_001, 90_002, 90_003];
/// Length of a long drive, s.
pub const LONG_DRIVE_S: f64 = 600.0;
/// |β| above which a run counts as a loss of grip, deg; and where the flag must have
/// come by 200 ms after |β| passed [`GRIP_FLAG_FROM_DEG`].
pub const GRIP_LOST_DEG: f64 = 15.0;
/// See [`GRIP_LOST_DEG`].
pub const GRIP_FLAG_FROM_DEG: f64 = 12.0;

/// One test run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    /// Built-in maneuver name (`training` for a long drive).
    pub maneuver: String,
    /// Speed, km/h (long drives: 0, the drive chooses).
    pub speed_kmh: f64,
    /// Friction (long drives: 0, the drive chooses).
    pub mu: f64,
    /// Tyre model of the truth.
    pub tire: TireModel,
    /// One of the paper's two maneuvers.
    pub paper: bool,
    /// A long drive: its drive seed and length, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub long_drive: Option<(u64, f64)>,
}

impl Case {
    fn new(maneuver: &str, speed_kmh: f64, mu: f64, tire: TireModel, paper: bool) -> Case {
        Case {
            maneuver: maneuver.into(),
            speed_kmh,
            mu,
            tire,
            paper,
            long_drive: None,
        }
    }

    /// A long drive: the random drive of `seed`, [`LONG_DRIVE_S`] long.
    pub fn long(seed: u64, tire: TireModel) -> Case {
        Case {
            long_drive: Some((seed, LONG_DRIVE_S)),
            ..Case::new("training", 0.0, 0.0, tire, false)
        }
    }

    /// e.g. `step-steer 90 km/h mu 0.4 dugoff`, `long drive 90001 600 s dugoff`.
    pub fn label(&self) -> String {
        match self.long_drive {
            Some((seed, len)) => format!("long drive {seed} {len:.0} s {}", self.tire),
            None => format!(
                "{} {:.0} km/h mu {} {}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        }
    }

    /// File-name stem.
    pub fn stem(&self) -> String {
        match self.long_drive {
            Some((seed, _)) => format!("long-drive-{seed}-{}", self.tire),
            None => format!(
                "{}-{:.0}kmh-mu{}-{}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        }
    }

    /// The scenario of this case with sensor seed `seed`.
    pub fn scenario(&self, seed: u64) -> Scenario {
        let mut sc = Scenario::named(&self.maneuver);
        match self.long_drive {
            Some((drive, len)) => {
                sc.seed = drive;
                sc.sensor_seed = Some(seed);
                sc.duration_s = Some(len);
            }
            None => {
                sc.speed_kmh = Some(self.speed_kmh);
                sc.mu = Some(self.mu);
                sc.seed = seed;
            }
        }
        sc.tire = self.tire;
        sc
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

/// The whole test set: the paper's maneuvers, the other built-ins, the loss-of-grip
/// maneuvers and the long drives, each with both tyre models as truth.
pub fn all_cases() -> Vec<Case> {
    let mut v = paper_cases();
    let unseen: [(&str, f64, f64); 11] = [
        ("single-lane-change", 130.0, 0.7),
        ("step-steer", 40.0, 0.3),
        ("step-steer", 120.0, 1.0),
        ("double-lane-change", 80.0, 1.0),
        ("double-lane-change", 60.0, 0.3),
        ("sine-with-dwell", 100.0, 0.5),
        ("circle", 60.0, 0.8),
        ("circle", 110.0, 0.5),
        ("sweep", 70.0, 1.0),
        ("mu-drop", 50.0, 0.8),
        ("power-oversteer", 60.0, 0.6),
    ];
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for (m, s, mu) in unseen {
            v.push(Case::new(m, s, mu, tire, false));
        }
    }
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for seed in LONG_DRIVE_SEEDS {
            v.push(Case::long(seed, tire));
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
    pub estimates: [Vec<f64>; 5],
    /// The fused estimate's σ, deg.
    pub sigma: Vec<f64>,
    /// The ensemble's spread, deg.
    pub nnli_sigma: Vec<f64>,
    /// VALID bit.
    pub valid: Vec<bool>,
    /// Steering-wheel angle (truth), deg.
    pub steering_wheel_deg: Vec<f64>,
}

impl Trace {
    fn push(&mut self, scored: bool, t: f64, truth: f64, est: [f64; 5], e: &Estimate, sw_deg: f64) {
        self.scored.push(scored);
        self.t.push(t);
        self.truth.push(truth);
        for (v, x) in self.estimates.iter_mut().zip(est) {
            v.push(x);
        }
        self.sigma.push(e.fused_sigma_deg);
        self.nnli_sigma.push(e.nnli_sigma_deg);
        self.valid.push(e.valid);
        self.steering_wheel_deg.push(sw_deg);
    }
}

/// How the estimate behaved where the car lost its grip (|β| above [`GRIP_LOST_DEG`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GripLoss {
    /// Scored instants with |β| above [`GRIP_LOST_DEG`].
    pub instants: usize,
    /// Share of them with VALID clear.
    pub valid_clear_fraction: f64,
    /// From |β| first passing [`GRIP_FLAG_FROM_DEG`] to the first VALID clear at or
    /// after it, s (None: never cleared).
    pub flag_delay_s: Option<f64>,
}

/// Scores of one run.
#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    /// Table label.
    pub label: String,
    /// The simulated run (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub case: Option<Case>,
    /// Sensor seed (None: a recorded drive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Largest |β| of the truth, deg.
    pub peak_beta_deg: f64,
    /// RMSE per estimator, deg (NaN, JSON null: not run).
    pub rmse_deg: [f64; 5],
    /// Max |error| per estimator, deg.
    pub max_error_deg: [f64; 5],
    /// Jitter of the fused estimate and the network's: RMS of the change of the error
    /// from one estimate to the next, deg.
    pub jitter_deg: [f64; 2],
    /// Fraction of scored instants with the truth within ±2σ of the fused estimate.
    pub within_2_sigma: f64,
    /// The same for the network's β and spread.
    pub nnli_within_2_sigma: f64,
    /// Fraction of scored instants with VALID set.
    pub valid_fraction: f64,
    /// Scored instants.
    pub samples: usize,
    /// Where the car lost its grip (None: it did not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grip_loss: Option<GripLoss>,
}

struct EvalSink {
    pipeline: Pipeline,
    observers: (KinematicIntegrator, LinearBicycleKf, TwoTrackEkf),
    pending: Option<(f64, [f64; 5], Estimate)>,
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
                e.fused_beta_deg,
                e.nnli_beta_deg,
                self.observers.0.update(&m),
                self.observers.1.update(&m),
                self.observers.2.update(&m),
            ];
            self.pending = Some((t, est, e));
        }
        Ok(())
    }

    fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
        if let Some((t, est, e)) = self.pending.take() {
            self.trace.push(
                t >= WARM_UP_S,
                t,
                row.beta_deg,
                est,
                &e,
                row.steering_wheel_deg,
            );
        }
        Ok(())
    }
}

/// What the estimator runs with: the model, the car's map and DBC, the fusion settings.
#[derive(Copy, Clone, Debug)]
pub struct Estimator<'a> {
    /// The network.
    pub model: &'a Model,
    /// The signal map.
    pub map: &'a SignalMap,
    /// The DBC.
    pub db: &'a Database,
    /// The fused estimate's settings.
    pub fusion: &'a FusionConfig,
    /// The car profile `map` and `db` come from, if any: simulated drives then speak
    /// that car's bus (sideslip-sim --config); None: dbc/sideslip.dbc.
    pub car: Option<&'a std::path::Path>,
}

impl Estimator<'_> {
    fn pipeline(&self) -> anyhow::Result<Pipeline> {
        Ok(Pipeline::new(self.model.clone(), self.map, self.db)?
            .with_fusion(self.fusion.clone(), Publish::Fused))
    }
}

/// Simulates `case` with sensor seed `seed` (on `vehicle_file`, default the shipped
/// sedan, whose parameters `params` the baselines get) and runs every estimator on its
/// frames.
pub fn run_case(
    case: &Case,
    est: Estimator<'_>,
    params: &VehicleParams,
    vehicle_file: Option<&std::path::Path>,
    seed: u64,
) -> anyhow::Result<(CaseResult, Trace)> {
    let mut sc = case.scenario(seed);
    sc.vehicle = vehicle_file.map(|p| p.to_owned());
    sc.car = est.car.map(|p| p.to_owned());
    sc.truth_rate_hz = 1000.0;
    let mut sim = sc.build()?;
    let mut sink = EvalSink {
        pipeline: est.pipeline()?,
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
    let mut r = score(case.label(), Some(case.clone()), &tr);
    r.seed = Some(seed);
    Ok((r, tr))
}

/// Runs the model and the baselines over a recorded drive (a candump log or a
/// measurement CSV read through `map` on `db`) and scores them against its reference
/// β inside `window`. The linear KF and the EKF need `params`; without them their
/// columns are NaN. The integrator starts at the reference β of the window's first
/// scored instant (from 0 it would carry the drift of everything before the window).
pub fn run_recorded(
    file: &DriveFile,
    window: Window,
    est: Estimator<'_>,
    params: Option<&VehicleParams>,
    min_speed_mps: f64,
) -> anyhow::Result<(CaseResult, Trace)> {
    let map = est.map;
    let mut pipeline = est.pipeline()?;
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
            i.out.fused_beta_deg,
            i.out.nnli_beta_deg,
            integrator.update(&m),
            kf.as_mut().map_or(f64::NAN, |o| o.update(&m)),
            ekf.as_mut().map_or(f64::NAN, |o| o.update(&m)),
        ];
        if i.t >= window.from_s {
            tr.push(
                i.scored,
                i.t,
                i.beta_reference_deg,
                est,
                &i.out,
                (m.delta * ratio).to_degrees(),
            );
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
    let mut rmse = [0.0; 5];
    let mut max = [0.0f64; 5];
    for k in 0..5 {
        let mut s2 = 0.0;
        for &i in &idx {
            let e = tr.estimates[k][i] - tr.truth[i];
            s2 += e * e;
            max[k] = max[k].max(e.abs());
        }
        rmse[k] = (s2 / n).sqrt();
    }
    let jitter = [FUSED, NNLI].map(|k| {
        let err = |i: usize| tr.estimates[k][i] - tr.truth[i];
        let d: Vec<f64> = idx
            .windows(2)
            .filter(|w| w[1] == w[0] + 1)
            .map(|w| err(w[1]) - err(w[0]))
            .collect();
        (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt()
    });
    let within = |k: usize, sigma: &[f64]| {
        idx.iter()
            .filter(|&&i| (tr.estimates[k][i] - tr.truth[i]).abs() <= 2.0 * sigma[i])
            .count() as f64
            / n
    };
    CaseResult {
        label,
        case,
        seed: None,
        peak_beta_deg: idx.iter().map(|&i| tr.truth[i].abs()).fold(0.0, f64::max),
        rmse_deg: rmse,
        max_error_deg: max,
        jitter_deg: jitter,
        within_2_sigma: within(FUSED, &tr.sigma),
        nnli_within_2_sigma: within(NNLI, &tr.nnli_sigma),
        valid_fraction: idx.iter().filter(|&&i| tr.valid[i]).count() as f64 / n,
        samples: idx.len(),
        grip_loss: grip_loss(tr, &idx),
    }
}

fn grip_loss(tr: &Trace, idx: &[usize]) -> Option<GripLoss> {
    let lost: Vec<usize> = idx
        .iter()
        .copied()
        .filter(|&i| tr.truth[i].abs() > GRIP_LOST_DEG)
        .collect();
    if lost.is_empty() {
        return None;
    }
    let cleared = lost.iter().filter(|&&i| !tr.valid[i]).count();
    let from = idx
        .iter()
        .copied()
        .find(|&i| tr.truth[i].abs() > GRIP_FLAG_FROM_DEG)?;
    let flag_delay_s = (from..tr.t.len())
        .find(|&i| !tr.valid[i])
        .map(|i| tr.t[i] - tr.t[from]);
    Some(GripLoss {
        instants: lost.len(),
        valid_clear_fraction: cleared as f64 / lost.len() as f64,
        flag_delay_s,
    })
}
