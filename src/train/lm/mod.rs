//! Levenberg–Marquardt training of an [`Mlp`](crate::estimator::mlp::Mlp), as MATLAB's
//! trainlm does it, in three parts: the generic LM [`solver`] (damping μ up and down,
//! stopping rules) over a least-squares [`problem`] (parameters, residuals, Jacobian),
//! and the network's problem ([`mlp`]).
//!
//! Each epoch: the Jacobian J of the outputs with respect to the parameters (by
//! back-propagation, one row per sample), JᵀJ and Jᵀe accumulated in chunks on all cores,
//! then steps (JᵀJ + μI)·dw = Jᵀe solved by Cholesky, μ divided by 10 after a step that
//! lowers the error and multiplied by 10 until one does. Stops on the goal MSE, a
//! gradient below min_grad, μ above μ_max, max epochs, or validation error rising
//! max_fail epochs in a row (the best-validation weights are kept). Not converging is a
//! [`Stop`] reason in the report, not an error.

pub mod config;
pub mod mlp;
pub mod parallel;
pub mod problem;
pub mod report;
pub mod samples;
pub mod solver;

pub use crate::estimator::model_file::Stop;
pub use config::LmConfig;
pub use mlp::{MlpProblem, train};
pub use problem::LeastSquaresProblem;
pub use report::{LmReport, LmTiming};
pub use samples::Samples;
pub use solver::solve;
