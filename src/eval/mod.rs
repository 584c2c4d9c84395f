//! `sideslip eval`: the fused estimate, the NNLI alone and the baselines on the same
//! simulated maneuvers, scored against the simulator's truth at every reference frame.
//!
//! The test set is the paper's single lane change and step steer (90 km/h, μ 0.4), the
//! other built-in maneuvers at speeds (40–130 km/h) and frictions (0.3–1.0), two
//! losses of grip (a μ drop in a turn, power-on oversteer) and three 10-minute random
//! drives, each with both tyre models as truth, each over many sensor seeds (one draw
//! of the biases, scale factors and wheel radii each). None is a training drive (those
//! are seeded random drives on seeds 1000 and up). Scores skip the first [`WARM_UP_S`]
//! of a run, while the filters and differentiators start.

pub mod cases;
pub mod friction;
pub mod plots;
pub mod report;
pub mod rows;
pub mod run;
pub mod score;
pub mod trace;

pub use cases::{
    Case, DEFAULT_SEEDS, FRICTION_SEEDS, GENERALIZATION_SEEDS, LONG_DRIVE_S, LONG_DRIVE_SEEDS,
    all_cases, friction_cases, generalization_cases, paper_cases,
};
pub use run::{Estimator, run_case, run_case_seeds, run_recorded};
pub use score::{CaseResult, GRIP_FLAG_FROM_DEG, GRIP_LOST_DEG, GripLoss};
pub use trace::{BASELINES, ESTIMATORS, FUSED, NNLI, Trace, WARM_UP_S};
