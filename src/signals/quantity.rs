//! The quantities a car's bus carries for the estimator, in SI units, and their order.

use serde::{Deserialize, Serialize};

/// A measured quantity, in SI units once converted (m/s, m/s², rad/s, rad, N·m), and
/// the offline reference β (deg).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Front-left wheel speed (angular speed × rolling radius), m/s.
    WheelFl,
    /// Front-right wheel speed, m/s.
    WheelFr,
    /// Rear-left wheel speed, m/s.
    WheelRl,
    /// Rear-right wheel speed, m/s.
    WheelRr,
    /// Longitudinal acceleration, m/s².
    Ax,
    /// Lateral acceleration, m/s².
    Ay,
    /// Yaw rate, rad/s.
    YawRate,
    /// Steering-wheel angle (or the road-wheel angle with `steering_ratio = 1`), rad.
    SteeringWheel,
    /// Rear-left motor torque at the wheel, N·m.
    TorqueRl,
    /// Rear-right motor torque at the wheel, N·m.
    TorqueRr,
    /// Vehicle speed from one signal (instead of the mean of `vx_wheels`), m/s.
    Vx,
    /// Measured sideslip of a reference sensor, deg: the target offline, never an input.
    BetaReference,
}

/// Every quantity, in index order.
pub const QUANTITIES: [Quantity; 12] = [
    Quantity::WheelFl,
    Quantity::WheelFr,
    Quantity::WheelRl,
    Quantity::WheelRr,
    Quantity::Ax,
    Quantity::Ay,
    Quantity::YawRate,
    Quantity::SteeringWheel,
    Quantity::TorqueRl,
    Quantity::TorqueRr,
    Quantity::Vx,
    Quantity::BetaReference,
];

impl Quantity {
    /// Position in [`QUANTITIES`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Its bit in quantity masks.
    pub fn bit(self) -> u16 {
        1 << self.index()
    }

    /// The config key.
    pub fn key(self) -> &'static str {
        match self {
            Quantity::WheelFl => "wheel_fl",
            Quantity::WheelFr => "wheel_fr",
            Quantity::WheelRl => "wheel_rl",
            Quantity::WheelRr => "wheel_rr",
            Quantity::Ax => "ax",
            Quantity::Ay => "ay",
            Quantity::YawRate => "yaw_rate",
            Quantity::SteeringWheel => "steering_wheel",
            Quantity::TorqueRl => "torque_rl",
            Quantity::TorqueRr => "torque_rr",
            Quantity::Vx => "vx",
            Quantity::BetaReference => "beta_reference",
        }
    }

    /// True for the four wheel speeds.
    pub fn is_wheel(self) -> bool {
        self.index() < 4
    }
}

/// One sample of every quantity, in SI units, in [`QUANTITIES`] order (None: no sample).
pub type Values = [Option<f64>; QUANTITIES.len()];
