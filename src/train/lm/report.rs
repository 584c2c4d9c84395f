//! What a Levenberg–Marquardt run did ([`LmReport`]) and where its time went
//! ([`LmTiming`]).

use serde::{Deserialize, Serialize};

use crate::estimator::model_file::Stop;

/// What training did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LmReport {
    /// Epochs run.
    pub epochs: usize,
    /// Final training MSE (normalised units).
    pub train_mse: f64,
    /// Validation MSE of the kept weights.
    pub val_mse: f64,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Why it stopped.
    pub stop: Stop,
    /// (epoch, training MSE, validation MSE, μ) per epoch.
    pub history: Vec<(usize, f64, f64, f64)>,
    /// trainbr's effective number of parameters γ at the end (None: trainlm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_params: Option<f64>,
    /// Where the time went (not part of the model file: it differs run to run).
    #[serde(skip)]
    pub timing: LmTiming,
}

/// CPU time of one epoch's parts, s (summed over threads).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LmTiming {
    /// Back-propagating the Jacobian rows.
    pub jacobian_s: f64,
    /// Accumulating JᵀJ and Jᵀe.
    pub jtj_s: f64,
    /// Cholesky solves and the trial-step errors (wall time).
    pub solve_s: f64,
}
