//! The simulated car: parameters, tyre models and the two-track equations of motion.

pub mod model;
pub mod params;
pub mod tire;

pub use model::{Evaluation, Inputs, Road, State, Vehicle, idx, sideslip, speed};
pub use params::{G, VehicleParams};
pub use tire::TireModel;
