//! The estimator side: the NNLI soft sensor and the baselines it is compared with.
//!
//! frames → [`assembler`] (latest values, counters, CRC) → [`features`] (channels and
//! [`differentiator`]s) → normalisation → [`mlp`] ensemble and [`novelty`] → β, σ, status → [`fusion`]
//! with the kinematics ([`pipeline`]), the road's friction ([`grip`]) → the published σ ([`published_sigma`]) → SIDESLIP frame ([`output_frame`]);
//! [`frame_step`] is one frame in, the output frame out, as the daemon and replay run it.

pub mod assembler;
pub mod baselines;
pub mod differentiator;
pub mod features;
pub mod frame_step;
pub mod fusion;
pub mod grip;
pub mod mlp;
pub mod model_file;
pub mod noise;
pub mod novelty;
pub mod output_frame;
pub mod physical;
pub mod pipeline;
pub mod prior;
pub mod published_sigma;

pub use fusion::FusionConfig;
pub use model_file::Model;
pub use pipeline::{Estimate, FeatureStage, Pipeline, Publish};
