//! sideslipd: the estimator as a service on a SocketCAN interface.

pub mod clock;
pub mod config;
pub mod metrics;
pub mod run;

pub use config::{DaemonConfig, Loaded};
pub use run::{RunStats, run};
