//! sideslipd: the estimator as a service on a CAN bus.

pub mod config;
pub mod control;
pub mod metrics;
pub mod run;
pub mod state;
pub mod stats;

pub use config::{DaemonConfig, Loaded};
pub use control::Control;
pub use run::{run, serve};
pub use stats::RunStats;
