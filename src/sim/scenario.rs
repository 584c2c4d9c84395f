//! A scenario as the user names it (maneuver, speed, friction, tyre, seed, files), built
//! into a ready [`Simulation`]. The CLI, the tests and dataset generation share it.

use std::path::PathBuf;

use anyhow::{Context, bail};

use super::{
    BusEncoder, CarEncoder, FrameEncoder, SimConfig, SimSink, Simulation, TruthRow, Variation,
};
use crate::can::{Database, Frame, Timestamp};
use crate::maneuver::{
    BuiltinKind, BuiltinManeuver, CourseDrive, CsvManeuver, Envelope, LIST, Maneuver, TrainingDrive,
};
use crate::sensors::{SensorConfig, SensorSuite};
use crate::vehicle::{TireModel, Vehicle, VehicleParams};

/// Largest sideslip a sized maneuver may reach, deg: beyond it the car is spinning,
/// which no estimator test wants by default.
pub const SIZING_MAX_BETA_DEG: f64 = 8.0;

/// Whether a truth-only run of `m` goes past the sizing limits: |ay| above
/// `target_ay` or |β| above [`SIZING_MAX_BETA_DEG`], at any instant. A run that fails
/// (the model diverges) counts as past them.
fn exceeds_limits(m: &BuiltinManeuver, vehicle: &Vehicle, target_ay: f64) -> bool {
    struct Limits {
        target_ay: f64,
    }
    impl SimSink for Limits {
        fn frame(&mut self, _: Timestamp, _: &Frame) -> anyhow::Result<()> {
            Ok(())
        }
        fn truth(&mut self, row: &TruthRow) -> anyhow::Result<()> {
            if row.ay_mps2.abs() > self.target_ay || row.beta_deg.abs() > SIZING_MAX_BETA_DEG {
                // Decided: the rest of the run cannot undo it, so it stops here (as an
                // error, the only way a sink ends a run).
                bail!("past the sizing limits");
            }
            Ok(())
        }
    }
    let mut sim =
        Simulation::truth_only(vehicle.clone(), Box::new(m.clone()), SimConfig::default());
    sim.run(&mut Limits { target_ay }).is_err()
}

/// Scales a built-in maneuver so its peak lateral acceleration, simulated on this very
/// car and tyre model, lands on the target (85 % of μ·g), the analytic first guess not
/// knowing the car's transient response, without the car spinning (|β| above
/// [`SIZING_MAX_BETA_DEG`]). Bisection on the scale factor; below saturation both peaks
/// grow monotonically with it. A run that fails (the model diverges) counts as too
/// large.
fn size_by_simulation(m: &mut BuiltinManeuver, vehicle: &Vehicle) -> anyhow::Result<()> {
    let target = m.target_ay();
    let (mut lo, mut hi) = (0.3f64, 3.0f64);
    let mut best = lo;
    for _ in 0..14 {
        let mid = (lo * hi).sqrt();
        let mut trial = m.clone();
        let uncapped = trial.scale(mid);
        let too_large = exceeds_limits(&trial, vehicle, target);
        if !uncapped && !too_large {
            best = mid;
            break; // ISO 3888-1 offset at its 3.5 m cap: keep it.
        }
        if too_large {
            hi = mid;
        } else {
            lo = mid;
            best = mid;
        }
    }
    m.scale(best);
    Ok(())
}

/// Which maneuver to drive.
#[derive(Clone, Debug, PartialEq)]
pub enum ManeuverSource {
    /// A built-in name (see [`LIST`]).
    Named(String),
    /// A CSV file.
    File(PathBuf),
}

/// Everything that defines a run.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The maneuver.
    pub maneuver: ManeuverSource,
    /// Speed override, km/h.
    pub speed_kmh: Option<f64>,
    /// Friction override.
    pub mu: Option<f64>,
    /// Tyre model.
    pub tire: TireModel,
    /// Seed for sensors and the training drive.
    pub seed: u64,
    /// Seed for the sensors alone (None: `seed`), so one drive can be driven with many
    /// sensor draws.
    pub sensor_seed: Option<u64>,
    /// Duration override, s.
    pub duration_s: Option<f64>,
    /// Vehicle parameter file (None: the shipped one).
    pub vehicle: Option<PathBuf>,
    /// Sensor file (None: the shipped one).
    pub sensors: Option<PathBuf>,
    /// DBC the frames are encoded with (None: the shipped one).
    pub dbc: Option<PathBuf>,
    /// A car profile whose bus the frames are encoded for, through its signal map
    /// (instead of `dbc`).
    pub car: Option<PathBuf>,
    /// Add the reference slip-angle sensor (REF_SENSOR frames) whatever the sensor
    /// file says.
    pub reference_sensor: bool,
    /// Truth rows per second (1000 gives one per simulator step, so truth exists at
    /// every frame's instant, as datasets need).
    pub truth_rate_hz: f64,
    /// A change of the car or its sensors from what the files say.
    pub variation: Variation,
}

impl Scenario {
    /// A built-in maneuver with every default.
    pub fn named(name: &str) -> Scenario {
        Scenario {
            maneuver: ManeuverSource::Named(name.to_owned()),
            speed_kmh: None,
            mu: None,
            tire: TireModel::Dugoff,
            seed: 1,
            sensor_seed: None,
            duration_s: None,
            vehicle: None,
            sensors: None,
            dbc: None,
            car: None,
            reference_sensor: false,
            truth_rate_hz: 100.0,
            variation: Variation::Nominal,
        }
    }

    /// Builds the simulation, reporting which file or value is wrong.
    pub fn build(&self) -> anyhow::Result<Simulation> {
        self.build_for_sensor_seeds(&[self.sensor_seed.unwrap_or(self.seed)])
    }

    /// Builds one drive (of `seed`) with a sensor cluster per seed of `sensor_seeds`, in
    /// lockstep ([`Simulation::with_buses`]): sink `i` of the run gets what `build` with
    /// `sensor_seed = Some(sensor_seeds[i])` would give, while the maneuver is sized and
    /// the vehicle model run once.
    pub fn build_for_sensor_seeds(&self, sensor_seeds: &[u64]) -> anyhow::Result<Simulation> {
        if sensor_seeds.is_empty() {
            bail!("no sensor seeds to simulate");
        }
        let params = self.variation.vehicle(match &self.vehicle {
            Some(p) => VehicleParams::load(p)?,
            None => VehicleParams::default_sedan(),
        });
        let config = SimConfig {
            duration_s: self.duration_s,
            truth_rate_hz: self.truth_rate_hz,
            ..SimConfig::default()
        };
        let sensors = match &self.sensors {
            Some(p) => SensorConfig::load(p, config.step_ns)?,
            None => SensorConfig::default(),
        };
        let sensors = SensorConfig {
            reference_sensor: sensors.reference_sensor || self.reference_sensor,
            ..self.variation.sensors(sensors)
        };
        if let Some(mu) = self.mu
            && !(mu > 0.0 && mu <= 2.0)
        {
            bail!("--mu {mu}: friction must be in (0, 2]");
        }
        if let Some(v) = self.speed_kmh
            && !(20.0..=300.0).contains(&v)
        {
            bail!(
                "--speed {v}: speed must be 20 to 300 km/h (the model is not meant for slower driving)"
            );
        }
        if let Some(d) = self.duration_s
            && !(d > 0.0 && d.is_finite())
        {
            bail!("--duration {d}: must be a positive number of seconds");
        }
        let maneuver = self.maneuver(&params)?;
        let encoder: BusEncoder = match (&self.dbc, &self.car) {
            (Some(_), Some(_)) => {
                bail!("--dbc and --config: give one (a car profile names its own DBC files)")
            }
            (Some(p), None) => FrameEncoder::new(Database::load(p)?)?.into(),
            (None, Some(c)) => BusEncoder::Car(Box::new(CarEncoder::new(
                crate::car::Car::load(c)?,
                params.steering_ratio,
            )?)),
            (None, None) => FrameEncoder::builtin().into(),
        };
        let vehicle = Vehicle::new(params, self.tire);
        let buses = sensor_seeds
            .iter()
            .map(|&seed| (SensorSuite::new(sensors.clone(), seed), encoder.clone()))
            .collect();
        Ok(Simulation::with_buses(vehicle, maneuver, buses, config))
    }

    /// The maneuver this scenario names, sized where it is a sized built-in.
    fn maneuver(&self, params: &VehicleParams) -> anyhow::Result<Box<dyn Maneuver>> {
        Ok(match &self.maneuver {
            // `training-envelope` (not in LIST: the training config selects it, see
            // maneuver::training) is the drive over the full envelope.
            ManeuverSource::Named(name) if name == "training" || name == "training-envelope" => {
                let duration = self.duration_s.unwrap_or(600.0);
                let envelope = if name == "training" {
                    Envelope::Classic
                } else {
                    Envelope::Full
                };
                Box::new(TrainingDrive::with_envelope(
                    self.seed,
                    duration,
                    self.mu,
                    self.speed_kmh,
                    params,
                    envelope,
                ))
            }
            ManeuverSource::Named(name) if name == "course" => Box::new(CourseDrive::new(
                self.seed,
                self.duration_s.unwrap_or(300.0),
                self.mu,
                self.speed_kmh,
                params,
            )),
            ManeuverSource::Named(name) => {
                let kind = BuiltinKind::by_name(name).with_context(|| {
                    let names: Vec<&str> = LIST.iter().map(|e| e.name).collect();
                    format!(
                        "unknown maneuver `{name}`; expected one of: {}",
                        names.join(", ")
                    )
                })?;
                let mut m = BuiltinManeuver::new(kind, self.speed_kmh, self.mu, params);
                if !matches!(
                    kind,
                    BuiltinKind::RampSteer | BuiltinKind::MuDrop | BuiltinKind::PowerOversteer
                ) {
                    // Sized over the maneuver's own length: --duration never changes the size.
                    size_by_simulation(&mut m, &Vehicle::new(params.clone(), self.tire))?;
                }
                Box::new(m)
            }
            ManeuverSource::File(path) => Box::new(CsvManeuver::load(
                path,
                self.mu.unwrap_or(1.0),
                self.speed_kmh.unwrap_or(90.0),
            )?),
        })
    }
}
