//! `sideslip-sim`'s command line ([`crate::sim::command::run`] runs it).

use std::path::PathBuf;

use clap::{ArgGroup, Parser};

use crate::vehicle::TireModel;

/// `sideslip-sim`'s arguments.
#[derive(Parser, Debug)]
#[command(
    version,
    about = "Simulate the two-track EV and write its CAN frames (candump log) and truth (CSV)"
)]
#[command(allow_negative_numbers = true)]
#[command(group(ArgGroup::new("what").args(["maneuver", "maneuver_file", "list_maneuvers", "print_vehicle"]).required(true)))]
pub struct Args {
    /// Built-in maneuver (see --list-maneuvers).
    #[arg(long)]
    pub maneuver: Option<String>,
    /// Maneuver from CSV: t_s,steering_wheel_deg plus speed_kmh or torque_rl_nm,torque_rr_nm, optional mu.
    #[arg(long, value_name = "FILE")]
    pub maneuver_file: Option<PathBuf>,
    /// Speed, km/h (default: the maneuver's).
    #[arg(long, value_name = "KMH")]
    pub speed: Option<f64>,
    /// Tyre-road friction coefficient (default: the maneuver's).
    #[arg(long)]
    pub mu: Option<f64>,
    /// Tyre model of the truth.
    #[arg(long, value_enum, default_value_t = TireModel::Dugoff)]
    pub tire: TireModel,
    /// Seed for sensor noise/bias and the training drive or road course.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the sensor errors alone (default: --seed), to drive one random drive
    /// with many draws of biases, scale factors and wheel radii
    #[arg(long)]
    pub sensor_seed: Option<u64>,
    /// Length, s (default: the maneuver's).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Vehicle parameters (default: the shipped config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<PathBuf>,
    /// Sensor settings (default: the shipped config/sensors.toml).
    #[arg(long, value_name = "FILE")]
    pub sensors: Option<PathBuf>,
    /// Also send a reference slip-angle sensor's frames (REF_SENSOR, 100 Hz, with that
    /// sensor's noise; config/sensors.toml): the log is then a recorded drive with a
    /// measured beta.
    #[arg(long)]
    pub reference_sensor: bool,
    /// DBC to encode frames with (default: the shipped dbc/sideslip.dbc).
    #[arg(long, value_name = "FILE", conflicts_with = "config")]
    pub dbc: Option<PathBuf>,
    /// Speak a real car's bus: encode the sensors through this car profile's DBC files
    /// and signal map (units, quantisation, signs, quality values, counters, checksums).
    #[arg(long, value_name = "CAR.toml")]
    pub config: Option<PathBuf>,
    /// Send the frames live on this SocketCAN interface (e.g. vcan0), each at its simulated time.
    #[arg(long, value_name = "NAME")]
    pub interface: Option<String>,
    /// With --interface: run this many times faster than real time.
    #[arg(long, default_value_t = 1.0, value_name = "N")]
    pub speedup: f64,
    /// Interface name written in the log lines (default: --interface, else vcan0).
    #[arg(long, value_name = "NAME")]
    pub log_interface: Option<String>,
    /// Write the frames as a log here: Vector ASC when it ends in .asc, else candump.
    #[arg(long, value_name = "OUT.log")]
    pub log: Option<PathBuf>,
    /// Write the truth as CSV here.
    #[arg(long, value_name = "OUT.csv")]
    pub truth: Option<PathBuf>,
    /// List the built-in maneuvers and exit.
    #[arg(long)]
    pub list_maneuvers: bool,
    /// Print the vehicle parameters as JSON and exit.
    #[arg(long)]
    pub print_vehicle: bool,
}
