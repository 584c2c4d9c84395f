//! config/train.toml: the ensemble's shape, its inputs and their differentiators, the
//! residual prior, the Levenberg–Marquardt settings and where the training data come
//! from ([`DataConfig`]); loading (paths relative to the file) and range checks.

use std::path::Path;

use serde::Deserialize;

use super::lm::LmConfig;
use crate::estimator::differentiator::DifferentiatorSpec;
use crate::estimator::features::{InputName, InputSpec};
use crate::estimator::grip::GripParams;
use crate::estimator::mlp::MAX_HIDDEN;
use crate::estimator::novelty::NoveltyConfig;
use crate::estimator::prior::{Prior, PriorKind};
use crate::vehicle::{TireModel, VehicleParams};

/// Where training data come from: simulated drives, recorded drives, or both.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Number of simulated training drives (0: recorded drives only).
    #[serde(default)]
    pub drives: usize,
    /// Length of each, s.
    #[serde(default = "default_duration")]
    pub drive_duration_s: f64,
    /// Seed of the first drive (drive k uses first_seed + k).
    #[serde(default = "default_first_seed")]
    pub first_seed: u64,
    /// Tyre models, used in turn by the drives.
    #[serde(default = "default_tires")]
    pub tires: Vec<TireModel>,
    /// Which driving envelope the simulated drives cover ("classic", the default, or
    /// "full": also low-speed tight turns, up to 160 km/h and speed changes in turns;
    /// see maneuver::training).
    #[serde(default)]
    pub envelope: crate::maneuver::Envelope,
    /// Sensor files of the simulated drives, used in turn like `tires`, relative to
    /// the training config (empty: the shipped config/sensors.toml for every drive):
    /// e.g. wider errors than the eval's, or a raw vibrating accelerometer
    /// (`accel_noise_mps2`), to train on worse sensors too.
    #[serde(default)]
    pub sensors: Vec<std::path::PathBuf>,
    /// Keep every n-th reference frame of the simulated drives.
    #[serde(default = "default_every")]
    pub every: usize,
    /// Rows of recorded drives below this speed are left out (β is undefined), m/s.
    #[serde(default = "default_min_speed")]
    pub min_speed_mps: f64,
    /// Recorded drives (candump logs or measurement CSVs) with a reference β.
    #[serde(default)]
    pub recorded: Vec<crate::recorded::RecordedDrive>,
    /// With the input `mu_hat`: the model file whose own friction estimate (its
    /// pipeline run on each simulated drive) fills that input's column, relative to
    /// this file. Never the true μ: the network learns the μ̂ it will be given.
    #[serde(default)]
    pub mu_hat_reference: Option<std::path::PathBuf>,
}

fn default_duration() -> f64 {
    300.0
}
fn default_first_seed() -> u64 {
    1000
}
fn default_tires() -> Vec<TireModel> {
    vec![TireModel::Dugoff, TireModel::MagicFormula]
}
fn default_every() -> usize {
    1
}
fn default_min_speed() -> f64 {
    crate::recorded::MIN_SPEED_MPS
}

/// config/train.toml.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Car profile (its DBC and signal map read the drives); relative to this file.
    /// Absent: the simulated car (dbc/sideslip.dbc with its default map).
    #[serde(default)]
    pub car: Option<std::path::PathBuf>,
    /// Vehicle file of the simulated drives (and of the car profile's simulated car);
    /// relative to this file. Absent: the shipped config/vehicle.toml.
    #[serde(default)]
    pub vehicle: Option<std::path::PathBuf>,
    /// Base seed of the members' initial weights and of the fold split.
    pub seed: u64,
    /// Ensemble members.
    pub nets: usize,
    /// Hidden neurons per member.
    pub hidden: usize,
    /// Inputs in network order.
    pub inputs: Vec<InputName>,
    /// Differentiator of every derivative input...
    pub differentiator: DifferentiatorSpec,
    /// ...except those named here (input name → differentiator; names not among the
    /// inputs are allowed, so the ablation can use them).
    #[serde(default)]
    pub differentiator_overrides: std::collections::BTreeMap<String, DifferentiatorSpec>,
    /// Out-of-domain margin (fraction of each input's span).
    pub domain_margin: f64,
    /// Train the members on the residual of this physical model (its parameters from
    /// the `vehicle` file); absent: on β itself.
    #[serde(default)]
    pub residual: Option<PriorKind>,
    /// The joint training domain stored in the model (absent: the defaults).
    #[serde(default)]
    pub novelty: NoveltyConfig,
    /// Also train members on the value inputs alone (the model's `fallback`), which
    /// stand in when a derivative input leaves its training domain.
    #[serde(default)]
    pub fallback: bool,
    /// Levenberg–Marquardt settings.
    pub lm: LmConfig,
    /// Training data.
    pub data: DataConfig,
    /// The drives BETA_SIGMA per situation is fitted on (absent: BETA_SIGMA is the
    /// filter's σ); see [`crate::train::sigma`].
    #[serde(default)]
    pub published_sigma: Option<crate::train::sigma::SigmaConfig>,
}

impl TrainConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> anyhow::Result<TrainConfig> {
        let (mut c, _): (TrainConfig, _) = crate::config_file::read_toml(path)?;
        c.check()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        // Paths are relative to this file's folder, not the working directory.
        let fix = |p: &mut Option<std::path::PathBuf>| {
            if let Some(x) = p {
                *x = crate::car::resolve(path, x);
            }
        };
        fix(&mut c.car);
        fix(&mut c.vehicle);
        fix(&mut c.data.mu_hat_reference);
        for p in &mut c.data.sensors {
            *p = crate::car::resolve(path, p);
        }
        for (k, r) in c.data.recorded.iter_mut().enumerate() {
            r.check()
                .map_err(|e| anyhow::anyhow!("{}: data.recorded[{k}]: {e}", path.display()))?;
            fix(&mut r.car);
            fix(&mut r.log);
            fix(&mut r.csv);
        }
        Ok(c)
    }

    /// The shipped config/train.toml. Its `car` and `vehicle` files are the shipped
    /// ones, compiled in, so they are left unset (the built-in defaults) instead of
    /// being looked up relative to a folder that may not exist.
    pub fn shipped() -> TrainConfig {
        let mut c: TrainConfig =
            crate::config_file::parse_toml(SHIPPED, Path::new("config/train.toml"))
                .expect("shipped config/train.toml parses");
        c.car = None;
        c.vehicle = None;
        c.check().expect("shipped config/train.toml is valid");
        c
    }

    /// Range checks; the first problem.
    pub fn check(&self) -> Result<(), String> {
        if self.nets == 0 || self.nets > 64 {
            return Err(format!("nets = {}: expected 1..=64", self.nets));
        }
        if self.hidden == 0 || self.hidden > MAX_HIDDEN {
            return Err(format!(
                "hidden = {}: expected 1..={MAX_HIDDEN}",
                self.hidden
            ));
        }
        if self.inputs.is_empty() {
            return Err("inputs: empty".into());
        }
        for (i, n) in self.inputs.iter().enumerate() {
            if self.inputs[..i].contains(n) {
                return Err(format!("inputs: {n} is listed twice"));
            }
        }
        for name in self.differentiator_overrides.keys() {
            match name.parse::<InputName>() {
                Ok(n) if n.derivative => {}
                _ => {
                    return Err(format!(
                        "differentiator_overrides: {name} is not a derivative input name (d_...)"
                    ));
                }
            }
        }
        if let Some(kind) = self.residual {
            Prior::locate_for(kind, &self.inputs).map_err(|missing| {
                format!(
                    "residual = {kind:?}: the prior reads the input {missing}; add it to inputs"
                )
            })?;
        }
        self.novelty.check()?;
        if !(self.domain_margin >= 0.0 && self.domain_margin.is_finite()) {
            return Err(format!(
                "domain_margin = {}: expected >= 0",
                self.domain_margin
            ));
        }
        let d = &self.data;
        if d.drives == 0 && d.recorded.is_empty() {
            return Err(
                "data: no training data: set drives (simulated) or list [[data.recorded]] drives"
                    .into(),
            );
        }
        if !(d.drive_duration_s > 0.0 && d.drive_duration_s.is_finite())
            || d.every == 0
            || d.tires.is_empty()
        {
            return Err(
                "data: drive_duration_s and every must be positive and tires non-empty".into(),
            );
        }
        if !(d.min_speed_mps >= 0.0 && d.min_speed_mps.is_finite()) {
            return Err(format!(
                "data: min_speed_mps = {}: expected >= 0",
                d.min_speed_mps
            ));
        }
        let mu_hat = self
            .inputs
            .iter()
            .any(|n| n.channel == crate::estimator::features::Channel::MuHat);
        match (mu_hat, &d.mu_hat_reference) {
            (true, None) => {
                return Err(
                    "inputs: mu_hat needs data.mu_hat_reference, the model whose friction estimate fills it"
                        .into(),
                );
            }
            (false, Some(_)) => {
                return Err("data.mu_hat_reference is set, but no input is mu_hat".into());
            }
            (true, Some(_)) if !d.recorded.is_empty() => {
                return Err(
                    "inputs: mu_hat is filled on simulated drives only; [[data.recorded]] drives cannot have it yet"
                        .into(),
                );
            }
            _ => {}
        }
        if let Some(p) = &self.published_sigma {
            p.check(d.first_seed..d.first_seed + d.drives as u64)?;
        }
        Ok(())
    }

    /// The input specs (derivatives get the configured differentiator).
    pub fn specs(&self) -> Vec<InputSpec> {
        self.inputs
            .iter()
            .map(|&name| InputSpec {
                name,
                differentiator: name.derivative.then(|| {
                    self.differentiator_overrides
                        .get(&name.to_string())
                        .copied()
                        .unwrap_or(self.differentiator)
                }),
            })
            .collect()
    }
}

impl TrainConfig {
    /// The simulated car: the `vehicle` file's, or the shipped sedan.
    pub fn vehicle_params(&self) -> anyhow::Result<VehicleParams> {
        match &self.vehicle {
            Some(v) => Ok(VehicleParams::load(v)?),
            None => Ok(VehicleParams::default_sedan()),
        }
    }

    /// The signal map and DBC that read the drives: the car profile's, or the
    /// simulated car's (dbc/sideslip.dbc, steering ratio of the vehicle file).
    pub fn bus(&self) -> anyhow::Result<(crate::signals::SignalMap, crate::can::Database)> {
        match &self.car {
            Some(p) => {
                let car = crate::car::Car::load(p)?;
                Ok((car.profile.signals, car.db))
            }
            None => Ok((
                crate::signals::SignalMap::sideslip_dbc(self.vehicle_params()?.steering_ratio),
                crate::assets::sideslip_db(),
            )),
        }
    }

    /// The fused estimate's settings the drives are estimated with: the car profile's
    /// `[fusion]`, or the defaults.
    pub fn fusion(&self) -> anyhow::Result<crate::estimator::FusionConfig> {
        match &self.car {
            Some(p) => Ok(crate::car::CarProfile::read(p)?.fusion),
            None => Ok(crate::estimator::FusionConfig::default()),
        }
    }

    /// The physical model of `residual`, with the parameters of the `vehicle` file.
    pub fn prior(&self) -> anyhow::Result<Option<Prior>> {
        let Some(kind) = self.residual else {
            return Ok(None);
        };
        Ok(Some(Prior::for_vehicle(kind, &self.vehicle_params()?)))
    }

    /// The friction estimator's parameters, from the `vehicle` file (absent: the
    /// shipped car's when every drive is simulated; with recorded drives a car's
    /// parameters are not guessed, and the model has no grip estimate).
    pub fn grip(&self) -> anyhow::Result<Option<GripParams>> {
        if self.vehicle.is_none() && !self.data.recorded.is_empty() {
            return Ok(None);
        }
        Ok(Some(GripParams::for_vehicle(&self.vehicle_params()?)))
    }

    /// The inputs without a derivative, as column indices: what the joint domain and
    /// the fallback members read.
    pub fn value_columns(&self) -> Vec<usize> {
        (0..self.inputs.len())
            .filter(|&c| !self.inputs[c].derivative)
            .collect()
    }

    /// Training makes fallback members: asked for, and there is a derivative to do
    /// without.
    pub fn trains_fallback(&self) -> bool {
        self.fallback && self.inputs.iter().any(|i| i.derivative)
    }
}

/// The shipped training config.
pub use crate::assets::TRAIN_TOML as SHIPPED;
