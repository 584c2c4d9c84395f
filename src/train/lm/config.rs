//! trainlm's settings ([`LmConfig`]), with its defaults, and the worker threads the
//! sums of an epoch run on.

use serde::{Deserialize, Serialize};

/// What the LM objective adds to the squared errors.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Regularisation {
    /// Nothing: the mean squared error, early stopping on the validation rows.
    #[default]
    None,
    /// β·Σe² + α·Σw², α and β re-estimated every epoch from the evidence (MacKay 1992;
    /// Foresee and Hagan 1997, MATLAB's trainbr).
    Bayesian,
}

/// trainlm's settings, with its defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmConfig {
    /// Initial μ.
    pub mu: f64,
    /// μ factor after a successful step.
    pub mu_dec: f64,
    /// μ factor after a failed step.
    pub mu_inc: f64,
    /// Largest μ before giving up.
    pub mu_max: f64,
    /// Stop when the training MSE reaches this.
    pub goal: f64,
    /// Stop when the gradient norm falls below this.
    pub min_grad: f64,
    /// Stop after this many epochs.
    pub max_epochs: usize,
    /// Stop after the validation error rose this many epochs in a row (not with
    /// `regularisation = "bayesian"`, which needs no early stopping).
    pub max_fail: usize,
    /// `none` (trainlm, early stopping on the validation rows) or `bayesian` (trainbr:
    /// MacKay's evidence framework sets the weight decay, no early stopping).
    pub regularisation: Regularisation,
    /// Worker threads of the per-epoch sums (0: one per core, the default). Results do
    /// not depend on it (see [`GROUPS`](super::parallel::GROUPS)). Not a config-file key:
    /// it is the command line's `--threads`.
    #[serde(skip)]
    pub threads: usize,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            mu: 1e-3,
            mu_dec: 0.1,
            mu_inc: 10.0,
            mu_max: 1e10,
            goal: 0.0,
            min_grad: 1e-7,
            max_epochs: 1000,
            max_fail: 6,
            regularisation: Regularisation::None,
            threads: 0,
        }
    }
}
