//! The classic observers the NNLI is compared with, run on the same assembled signals
//! at the same reference instants: integration of β̇, a linear bicycle-model Kalman
//! filter, and an EKF on the two-track model with Dugoff tyres at a fixed nominal μ.

pub mod ekf;
pub mod integrator;
pub mod linear_kf;

pub use ekf::TwoTrackEkf;
pub use integrator::KinematicIntegrator;
pub use linear_kf::LinearBicycleKf;

/// What the baselines see at a reference instant (SI units).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Measurements {
    /// Time, s (any origin; only differences matter).
    pub t: f64,
    /// Speed from the vx wheels, m/s.
    pub vx: f64,
    /// Longitudinal acceleration, m/s².
    pub ax: f64,
    /// Lateral acceleration, m/s².
    pub ay: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Road-wheel steering angle, rad.
    pub delta: f64,
    /// Rear-left and rear-right motor torque, N·m.
    pub torque: [f64; 2],
    /// Wheel speeds FL, FR, RL, RR, m/s.
    pub wheel: [f64; 4],
}

/// A sideslip observer.
pub trait Observer {
    /// Short name for tables.
    fn name(&self) -> &'static str;
    /// Takes the measurements of one instant; returns β, deg.
    fn update(&mut self, m: &Measurements) -> f64;
}

/// Time step from the previous instant, None for the first one or a bad gap (the
/// filters then only re-seed their clock, as the differentiators do).
pub(crate) fn step(last: &mut Option<f64>, t: f64) -> Option<f64> {
    let dt = last.map(|t0| t - t0);
    *last = Some(t);
    dt.filter(|d| *d > 0.0 && *d <= super::differentiator::MAX_DT_S)
}

/// Speed below which β is not observed (the filters hold β at 0).
pub(crate) const MIN_SPEED_MPS: f64 = 3.0;
