//! Training of the NNLI network: the training config, datasets from the simulator
//! through the estimator's own feature stage, the Levenberg–Marquardt trainer, the
//! ensemble, and the inputs' ablation.

pub mod ablation;
pub mod config;
pub mod coverage;
pub mod dataset;
pub mod ensemble;
pub mod lm;
pub mod sigma;
