//! Training of the NNLI network: datasets from the simulator through the estimator's own
//! feature stage, the Levenberg–Marquardt trainer, and the ensemble.

pub mod ablation;
pub mod dataset;
pub mod ensemble;
pub mod lm;
