//! Running the estimators: every one of them on a simulated [`Case`] (its frames through
//! the pipeline and the baselines, scored against the simulator's truth) or on a
//! recorded drive (scored against its reference sensor).

use super::cases::Case;
use super::score::{CaseResult, OutOfRange, score};
use super::trace::{Trace, WARM_UP_S};
use crate::can::{Database, Frame, Timestamp};
use crate::estimator::baselines::{
    KinematicIntegrator, LinearBicycleKf, Observer, TwoTrackEkf, ekf,
};
use crate::estimator::{Estimate, FusionConfig, Model, Pipeline, Publish};
use crate::recorded::degrade::Degrade;
use crate::recorded::{self, DriveFile, Window};
use crate::signals::SignalMap;
use crate::sim::{SimSink, TruthRow};
use crate::vehicle::VehicleParams;

/// The simulator's sink of a run: frames through the pipeline and the baselines, each
/// estimate paired with the truth row that follows it.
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
            let m = self.pipeline.stage().measurements(t);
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
            self.trace
                .friction
                .push(&e, row.mu, row.ax_mps2, row.ay_mps2);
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
    let mut runs = run_case_seeds(case, est, params, vehicle_file, &[seed])?;
    Ok(runs.pop().expect("one run per seed"))
}

/// [`run_case`] for each of `seeds`, in seed order: one drive of the vehicle model with
/// a sensor cluster per seed. A case's seed draws its sensors alone (a long drive's
/// drive has its own seed, a built-in maneuver takes none), so the drive is the same
/// for every seed.
pub fn run_case_seeds(
    case: &Case,
    est: Estimator<'_>,
    params: &VehicleParams,
    vehicle_file: Option<&std::path::Path>,
    seeds: &[u64],
) -> anyhow::Result<Vec<(CaseResult, Trace)>> {
    let Some(&first) = seeds.first() else {
        return Ok(Vec::new());
    };
    let mut sc = case.scenario(first);
    sc.vehicle = vehicle_file.map(|p| p.to_owned());
    sc.car = est.car.map(|p| p.to_owned());
    sc.truth_rate_hz = 1000.0;
    let mut sim = sc.build_for_sensor_seeds(seeds)?;
    let mut sinks = seeds
        .iter()
        .map(|_| {
            Ok(EvalSink {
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
            })
        })
        .collect::<anyhow::Result<Vec<EvalSink>>>()?;
    let mut refs: Vec<&mut dyn SimSink> = sinks.iter_mut().map(|s| s as &mut dyn SimSink).collect();
    sim.run_each(&mut refs)?;
    Ok(sinks
        .into_iter()
        .zip(seeds)
        .map(|(sink, &seed)| {
            let tr = sink.trace;
            let mut r = score(case.label(), Some(case.clone()), &tr);
            r.seed = Some(seed);
            (r, tr)
        })
        .collect())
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
    degrade: Option<Degrade>,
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
    let inputs = &est.model.inputs;
    let mut outside = vec![0usize; inputs.len()];
    let mut scored = 0usize;
    recorded::walk(
        file,
        map,
        window,
        min_speed_mps,
        degrade,
        &mut pipeline,
        |i| {
            let m = i.stage.measurements(i.t);
            if i.scored {
                scored += 1;
                let features = i.stage.features().iter().zip(inputs);
                for (n, (x, input)) in outside.iter_mut().zip(features) {
                    *n += usize::from(!(*x >= input.min && *x <= input.max));
                }
            }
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
                tr.friction.push(&i.out, f64::NAN, f64::NAN, f64::NAN);
            }
            Ok(())
        },
    )?;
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
    let mut r = score(label, None, &tr);
    r.out_of_training_range = inputs
        .iter()
        .zip(&outside)
        .filter(|&(_, &n)| n > 0)
        .map(|(input, &n)| OutOfRange {
            input: input.spec.name.to_string(),
            share: n as f64 / scored.max(1) as f64,
        })
        .collect();
    Ok((r, tr))
}
