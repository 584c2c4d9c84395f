//! What the driver does: steering, speed or torque demands, and the road's friction.
//!
//! A [`Maneuver`] is asked for a [`Command`] at each simulation step. Built-in maneuvers
//! size their steering amplitude from the speed and friction so that the peak lateral
//! acceleration reaches about 85 % of μ·g (the nonlinear tyre region the paper
//! targets); user maneuvers come from CSV files; `training` is a seeded random drive.

mod builtin;
mod course;
mod csv_file;
mod speed_control;
mod training;

pub use builtin::{BuiltinKind, BuiltinManeuver, Iso3888Path, LIST, ManeuverInfo};
pub use course::CourseDrive;
pub use csv_file::{CsvManeuver, CsvManeuverError};
pub use speed_control::SpeedController;
pub use training::{Envelope, TrainingDrive};

use crate::vehicle::State;

/// How the rear motors are driven.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Drive {
    /// Hold this speed (m/s) with the speed controller; `yaw_torque_nm` is added to the
    /// right motor and taken from the left (a direct yaw moment, left/right difference).
    TargetSpeed {
        /// Target speed, m/s.
        speed_mps: f64,
        /// Half the right-minus-left torque difference, N·m.
        yaw_torque_nm: f64,
    },
    /// Keep the total torque the speed controller last asked for, as a driver holding the
    /// accelerator still (ISO 7401, ISO 3888-1); `yaw_torque_nm` as above.
    HoldTorque {
        /// Half the right-minus-left torque difference, N·m.
        yaw_torque_nm: f64,
    },
    /// Apply these rear-left / rear-right torques directly, N·m.
    Torques {
        /// Rear left.
        rl: f64,
        /// Rear right.
        rr: f64,
    },
}

/// The driver's and road's inputs at one instant.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Command {
    /// Steering-wheel angle, rad (positive left).
    pub steering_wheel_rad: f64,
    /// Motor demand.
    pub drive: Drive,
    /// Tyre–road friction coefficient.
    pub mu: f64,
    /// The road's slopes under the car.
    pub road: Road,
}

pub use crate::vehicle::Road;

/// A driving scenario.
pub trait Maneuver: Send {
    /// The command at time `t` (s since start) for the car in state `x`.
    fn command(&mut self, t: f64, x: &State) -> Command;
    /// Default length, s.
    fn duration(&self) -> f64;
    /// Speed at t = 0, m/s.
    fn initial_speed(&self) -> f64;
    /// A one-line description (what `--list-maneuvers` and logs print).
    fn describe(&self) -> String;
}
