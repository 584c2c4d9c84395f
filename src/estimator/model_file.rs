//! The model file: everything the estimator needs to run a trained ensemble, as JSON.
//!
//! Format `sideslip-model`, version 1 (also described in README.md, "The model file"):
//! - `inputs`: the network inputs in order, each with its differentiator (derivatives)
//!   and its training-domain bounds `min`/`max` — which are also the mapminmax ranges;
//! - `output`: the target's name and range (mapminmax of β in degrees);
//! - `domain_margin`: fraction of each input's span it may leave its bounds before the
//!   out-of-domain flag is raised (and the value is clamped to that edge);
//! - `sigma_scale`: BETA_SIGMA is this times the members' spread;
//! - `nets`: the ensemble members (n_in, n_hidden, flat params w1, b1, w2, b2);
//! - `prior` (optional): the physical model the network corrects; the network's output
//!   (and `output`'s range) is then β − prior, and β = prior + the network's output;
//! - `novelty` (optional): a covering of the training rows' operating points, the
//!   joint training domain ([`super::novelty`]);
//! - `fallback` (optional): members that read the value inputs only, for when a
//!   derivative input leaves its domain ([`Fallback`]);
//! - `grip` (optional): the car's parameters for the friction estimator
//!   ([`super::grip`]);
//! - `published_sigma` (optional): BETA_SIGMA per situation ([`super::published_sigma`]);
//! - `training`: how it was trained (seed, data, settings, per-net report);
//! - `sha256`: hex SHA-256 of the compact JSON of everything else (keys sorted), checked
//!   on load, so a truncated or edited file is refused rather than silently run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::features::InputSpec;
use super::grip::GripParams;
use super::mlp::{MAX_HIDDEN, Mlp};
use super::novelty::Novelty;
use super::prior::Prior;
use super::published_sigma::SigmaModel;

/// Why training stopped.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stop {
    /// Training MSE reached the goal.
    Goal,
    /// Gradient below min_grad.
    MinGradient,
    /// μ exceeded μ_max: no step lowers the error.
    MuMax,
    /// Epoch limit.
    MaxEpochs,
    /// Validation error rose max_fail epochs in a row.
    ValidationStop,
}

/// The `format` field.
pub const FORMAT: &str = "sideslip-model";
/// The `version` this code reads and writes.
pub const VERSION: u32 = 1;

/// One input with its training domain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInput {
    /// Name and differentiator.
    #[serde(flatten)]
    pub spec: InputSpec,
    /// Smallest training value (SI units).
    pub min: f64,
    /// Largest training value.
    pub max: f64,
}

/// The output's name and range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelOutput {
    /// `beta_deg`, or `beta_residual_deg` with a prior.
    pub name: String,
    /// Smallest training target.
    pub min: f64,
    /// Largest training target.
    pub max: f64,
}

/// What training one member did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetReport {
    /// Seed of its initial weights and data fold.
    pub seed: u64,
    /// Epochs run.
    pub epochs: usize,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Why it stopped.
    pub stop: Stop,
    /// Training MSE, normalised units.
    pub train_mse: f64,
    /// Validation MSE, normalised units.
    pub val_mse: f64,
    /// Validation RMSE, degrees of β.
    pub val_rmse_deg: f64,
    /// Bayesian regularisation's effective number of parameters (of the network's);
    /// absent when trained without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_params: Option<f64>,
    /// Trainings again from other initial weights, after LM left it far behind the
    /// other members (its validation error; the kept one is the best).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub retrained: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// How the model was trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// Base seed.
    pub seed: u64,
    /// Where the samples came from.
    pub data: String,
    /// Samples used.
    pub samples: usize,
    /// Fraction held out for validation per member.
    pub validation_fraction: f64,
    /// Epoch limit.
    pub max_epochs: usize,
    /// One report per member.
    pub nets: Vec<NetReport>,
}

/// A trained ensemble.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// Free text.
    pub description: String,
    /// Inputs in network order.
    pub inputs: Vec<ModelInput>,
    /// The output.
    pub output: ModelOutput,
    /// See the module doc.
    pub domain_margin: f64,
    /// BETA_SIGMA = sigma_scale × the members' spread: fit at training so that ±2σ
    /// covers 95 % of the members' out-of-fold errors (raw spread is overconfident).
    pub sigma_scale: f64,
    /// Ensemble members.
    pub nets: Vec<Mlp>,
    /// The physical model the members correct; absent in a model of β itself (and
    /// then absent from the file, so the hashes of such files are unchanged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<Prior>,
    /// The joint training domain; absent in older files (and then absent from the file,
    /// so their hashes are unchanged): no joint check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub novelty: Option<Novelty>,
    /// Members without the derivative inputs; absent in older files (and then absent
    /// from the file, so their hashes are unchanged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback: Option<Fallback>,
    /// The car's parameters for the friction estimator ([`super::grip`]); absent in
    /// older files (and then absent from the file): no GRIP estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grip: Option<GripParams>,
    /// BETA_SIGMA per situation ([`super::published_sigma`]); absent in older files
    /// (and then absent from the file): BETA_SIGMA is the filter's σ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub published_sigma: Option<SigmaModel>,
    /// Provenance.
    pub training: TrainingRecord,
}

/// Members that read the value inputs only (no derivative), trained on the same rows
/// and target as the main members. When a derivative input leaves its training domain
/// while every value input is inside it (a speed signal whose derivative behaves
/// unlike the training drives', an accelerometer's noise in `d_ay`), the estimate is
/// theirs, flagged FALLBACK, instead of the main members' clamped extrapolation: one bad
/// derivative does not take the whole estimate with it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fallback {
    /// The model inputs the members read, as indices into `inputs`, in their order.
    pub inputs: Vec<usize>,
    /// BETA_SIGMA = sigma_scale × these members' spread (calibrated like the model's).
    pub sigma_scale: f64,
    /// The members.
    pub nets: Vec<Mlp>,
    /// Per-member training report.
    pub reports: Vec<NetReport>,
}

/// A model file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// I/O.
    #[error("cannot read model file {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not JSON (e.g. truncated).
    #[error("model file {path} is not valid JSON (truncated?): {source}")]
    Json {
        /// File.
        path: PathBuf,
        /// Cause, with line and column.
        source: serde_json::Error,
    },
    /// JSON, but not a model of this version.
    #[error("model file {path}: {problem}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The hash does not match the content.
    #[error(
        "model file {path}: SHA-256 mismatch (file says {stored}, content hashes to {actual}): the file was edited or corrupted"
    )]
    HashMismatch {
        /// File.
        path: PathBuf,
        /// Stored hash.
        stored: String,
        /// Computed hash.
        actual: String,
    },
}

/// Checks each of `nets` (named `what` in errors) for `n` inputs.
fn check_nets(what: &str, nets: &[Mlp], n: usize) -> Result<(), String> {
    for (k, net) in nets.iter().enumerate() {
        if net.n_in != n {
            return Err(format!(
                "{what}[{k}]: {} inputs, but it reads {n}",
                net.n_in
            ));
        }
        if net.n_hidden == 0 || net.n_hidden > MAX_HIDDEN {
            return Err(format!(
                "{what}[{k}]: {} hidden neurons (1..={MAX_HIDDEN})",
                net.n_hidden
            ));
        }
        let want = Mlp::count(net.n_in, net.n_hidden);
        if net.params.len() != want {
            return Err(format!(
                "{what}[{k}]: {} parameters, a {}-{}-1 net has {want}",
                net.params.len(),
                net.n_in,
                net.n_hidden
            ));
        }
        if let Some(j) = net.params.iter().position(|w| !w.is_finite()) {
            return Err(format!("{what}[{k}]: parameter {j} is not a finite number"));
        }
    }
    Ok(())
}

fn hash_of(value: &serde_json::Value) -> String {
    // serde_json's Map is ordered by key, so this text is canonical.
    let text = serde_json::to_string(value).expect("a JSON value serialises");
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Sets the `sha256` field of JSON object text to the hash of the rest, so a test or
/// fuzzer can edit a model file and reach the checks behind the hash; `None` if the
/// text is not a JSON object. Not part of the API: a model's hash is made by `save`.
#[doc(hidden)]
pub fn rehash(text: &str) -> Option<String> {
    let mut v: serde_json::Value = serde_json::from_str(text).ok()?;
    let obj = v.as_object_mut()?;
    obj.remove("sha256");
    let h = hash_of(&v);
    v.as_object_mut()?.insert("sha256".into(), h.into());
    serde_json::to_string(&v).ok()
}

impl Model {
    /// The file text: pretty JSON with the hash.
    pub fn to_json(&self) -> String {
        let mut v = serde_json::to_value(self).expect("a model serialises");
        let h = hash_of(&v);
        v.as_object_mut()
            .expect("a model is an object")
            .insert("sha256".into(), h.into());
        let mut s = serde_json::to_string_pretty(&v).expect("a JSON value serialises");
        s.push('\n');
        s
    }

    /// Writes the file (atomically: a failed write leaves an old file intact).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let f = crate::output::AtomicFile::create(path)?;
        let mut w = f.writer()?;
        std::io::Write::write_all(&mut w, self.to_json().as_bytes())?;
        crate::output::flush(&mut w, path)?;
        f.commit()
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })?;
        Model::parse(&text, path)
    }

    /// Parses and checks model text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Model, ModelError> {
        let invalid = |problem: String| ModelError::Invalid {
            path: path.to_owned(),
            problem,
        };
        let mut v: serde_json::Value =
            serde_json::from_str(text).map_err(|source| ModelError::Json {
                path: path.to_owned(),
                source,
            })?;
        let obj = v
            .as_object_mut()
            .ok_or_else(|| invalid("expected a JSON object".into()))?;
        match obj.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            other => {
                return Err(invalid(format!(
                    "format is {other:?}, expected \"{FORMAT}\" (is this a sideslip model file?)"
                )));
            }
        }
        match obj.get("version").and_then(|f| f.as_u64()) {
            Some(v) if v == VERSION as u64 => {}
            other => {
                return Err(invalid(format!(
                    "version is {other:?}; this build reads version {VERSION}"
                )));
            }
        }
        let stored = match obj.remove("sha256") {
            Some(serde_json::Value::String(s)) => s,
            _ => return Err(invalid("missing the sha256 field".into())),
        };
        let actual = hash_of(&v);
        if stored != actual {
            return Err(ModelError::HashMismatch {
                path: path.to_owned(),
                stored,
                actual,
            });
        }
        let model: Model = serde_json::from_value(v).map_err(|e| invalid(e.to_string()))?;
        model.check().map_err(invalid)?;
        Ok(model)
    }

    /// Checks shapes and values; the first problem found.
    pub fn check(&self) -> Result<(), String> {
        let n = self.inputs.len();
        if n == 0 {
            return Err("inputs: empty".into());
        }
        for (i, inp) in self.inputs.iter().enumerate() {
            let name = inp.spec.name;
            if !(inp.min.is_finite() && inp.max.is_finite() && inp.min <= inp.max) {
                return Err(format!(
                    "inputs[{i}] ({name}): bounds {}..{} are not finite with min <= max",
                    inp.min, inp.max
                ));
            }
            if name.derivative != inp.spec.differentiator.is_some() {
                return Err(format!(
                    "inputs[{i}] ({name}): a derivative needs a differentiator and a value must not have one"
                ));
            }
            if self.inputs[..i].iter().any(|o| o.spec.name == name) {
                return Err(format!("inputs[{i}]: {name} is listed twice"));
            }
        }
        let o = &self.output;
        if !(o.min.is_finite() && o.max.is_finite() && o.min < o.max) {
            return Err(format!(
                "output: range {}..{} is not finite with min < max",
                o.min, o.max
            ));
        }
        if !(self.sigma_scale.is_finite() && self.sigma_scale > 0.0) {
            return Err(format!("sigma_scale {} must be > 0", self.sigma_scale));
        }
        if !(self.domain_margin.is_finite() && self.domain_margin >= 0.0) {
            return Err(format!("domain_margin {} must be >= 0", self.domain_margin));
        }
        if self.nets.is_empty() {
            return Err("nets: empty".into());
        }
        if let Some(p) = &self.prior {
            p.check()?;
            let names: Vec<_> = self.inputs.iter().map(|i| i.spec.name).collect();
            Prior::locate_for(p.kind, &names).map_err(|missing| {
                format!(
                    "prior: {:?} reads the input {missing}, which the input list lacks",
                    p.kind
                )
            })?;
        }
        if let Some(nov) = &self.novelty {
            nov.check(n).map_err(|e| format!("novelty: {e}"))?;
            if let Some(c) = nov
                .inputs
                .iter()
                .find(|&&c| self.inputs[c].spec.name.derivative)
            {
                return Err(format!(
                    "novelty: reads {}, a derivative (only values span the operating point)",
                    self.inputs[*c].spec.name
                ));
            }
        }
        check_nets("nets", &self.nets, n)?;
        if let Some(fb) = &self.fallback {
            self.check_fallback(fb)?;
        }
        if let Some(g) = &self.grip {
            g.check()?;
        }
        if let Some(p) = &self.published_sigma {
            p.check()?;
        }
        let mu_hat = self
            .inputs
            .iter()
            .any(|i| i.spec.name.channel == super::features::Channel::MuHat);
        if mu_hat && self.grip.is_none() {
            return Err(
                "inputs: mu_hat is the friction estimate, but the model has no grip parameters"
                    .into(),
            );
        }
        Ok(())
    }

    /// The fallback members fit the inputs: value inputs, in order, with their nets.
    fn check_fallback(&self, fb: &Fallback) -> Result<(), String> {
        let n = self.inputs.len();
        if fb.inputs.is_empty() || fb.inputs.windows(2).any(|w| w[0] >= w[1]) {
            return Err("fallback: inputs must be increasing indices, at least one".into());
        }
        if let Some(&c) = fb.inputs.iter().find(|&&c| c >= n) {
            return Err(format!("fallback: input {c} (the list has {n})"));
        }
        if let Some(&c) = fb
            .inputs
            .iter()
            .find(|&&c| self.inputs[c].spec.name.derivative)
        {
            return Err(format!(
                "fallback: reads {}, a derivative (it stands in when a derivative is out)",
                self.inputs[c].spec.name
            ));
        }
        if !(fb.sigma_scale.is_finite() && fb.sigma_scale > 0.0) {
            return Err(format!(
                "fallback: sigma_scale {} must be > 0",
                fb.sigma_scale
            ));
        }
        if fb.nets.is_empty() {
            return Err("fallback: nets: empty".into());
        }
        check_nets("fallback: nets", &fb.nets, fb.inputs.len())
    }

    /// The input list as names (for comparing with a config).
    pub fn input_names(&self) -> Vec<String> {
        self.inputs
            .iter()
            .map(|i| i.spec.name.to_string())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::differentiator::DifferentiatorSpec;
    use crate::estimator::features::{Channel, InputName};
    use rand::SeedableRng;

    fn model() -> Model {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        Model {
            format: FORMAT.into(),
            version: VERSION,
            description: "test".into(),
            inputs: vec![
                ModelInput {
                    spec: InputSpec {
                        name: InputName::value(Channel::Ay),
                        differentiator: None,
                    },
                    min: -8.0,
                    max: 8.0,
                },
                ModelInput {
                    spec: InputSpec {
                        name: InputName::rate(Channel::YawRate),
                        differentiator: Some(DifferentiatorSpec::FilteredDifference {
                            tau_s: 0.02,
                        }),
                    },
                    min: -1.0,
                    max: 1.0,
                },
            ],
            output: ModelOutput {
                name: "beta_deg".into(),
                min: -5.0,
                max: 5.0,
            },
            domain_margin: 0.05,
            sigma_scale: 1.0,
            nets: vec![Mlp::random(2, 3, &mut rng), Mlp::random(2, 3, &mut rng)],
            prior: None,
            novelty: None,
            fallback: None,
            grip: None,
            published_sigma: None,
            training: TrainingRecord {
                seed: 1,
                data: "test".into(),
                samples: 0,
                validation_fraction: 0.2,
                max_epochs: 0,
                nets: vec![],
            },
        }
    }

    #[test]
    fn round_trips_exactly_and_refuses_damage() {
        let m = model();
        let text = m.to_json();
        let p = Path::new("m.json");
        assert_eq!(Model::parse(&text, p).unwrap(), m);
        let e = Model::parse(&text[..text.len() / 2], p).unwrap_err();
        assert!(matches!(e, ModelError::Json { .. }), "{e}");
        assert!(e.to_string().contains("m.json"), "{e}");
        // One weight edited: hash mismatch.
        let w = m.nets[0].params[0];
        let edited = text.replacen(&format!("{w}"), &format!("{}", w + 0.5), 1);
        assert_ne!(edited, text);
        let e = Model::parse(&edited, p).unwrap_err();
        assert!(matches!(e, ModelError::HashMismatch { .. }), "{e}");
        // NaN weights in a correctly hashed file: refused by the checks.
        let mut bad = m.clone();
        bad.nets[1].params[2] = f64::NAN;
        assert!(bad.check().unwrap_err().contains("nets[1]: parameter 2"));
        let mut bad = m.clone();
        bad.nets[0].n_in = 3;
        let e = Model::parse(&bad.to_json(), p).unwrap_err();
        assert!(e.to_string().contains("nets[0]: 3 inputs"), "{e}");
        // A prior whose inputs the model lacks, or with a mass of zero.
        let mut bad = m.clone();
        let params = crate::vehicle::VehicleParams::default_sedan();
        bad.prior = Some(Prior::for_vehicle(
            super::super::prior::PriorKind::RearAxle,
            &params,
        ));
        let e = Model::parse(&bad.to_json(), p).unwrap_err();
        assert!(e.to_string().contains("reads the input vx"), "{e}");
        bad.prior.as_mut().unwrap().mass_kg = 0.0;
        assert!(bad.check().unwrap_err().contains("prior.mass_kg"));
    }

    /// Fallback members round-trip; reading a derivative, an index past the inputs or
    /// nets of the wrong width is refused with the reason.
    #[test]
    fn fallback_members_are_checked() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut m = model();
        m.fallback = Some(Fallback {
            inputs: vec![0],
            sigma_scale: 2.0,
            nets: vec![Mlp::random(1, 3, &mut rng)],
            reports: vec![],
        });
        let p = Path::new("m.json");
        assert_eq!(Model::parse(&m.to_json(), p).unwrap(), m);
        let edit = |f: &dyn Fn(&mut Fallback)| {
            let mut bad = m.clone();
            f(bad.fallback.as_mut().unwrap());
            bad.check().unwrap_err()
        };
        assert!(edit(&|f| f.inputs = vec![1]).contains("reads d_yaw_rate, a derivative"));
        assert!(edit(&|f| f.inputs = vec![5]).contains("fallback: input 5"));
        assert!(edit(&|f| f.nets[0].n_in = 2).contains("fallback: nets[0]: 2 inputs"));
        assert!(edit(&|f| f.sigma_scale = 0.0).contains("fallback: sigma_scale"));
    }
}
