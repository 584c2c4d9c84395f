//! The files shipped with the repository that the tools compile in, so they work from any
//! directory: the DBC of the simulated car and the sideslip output, the training config,
//! the vehicle and the sensor parameters. One place, so no module owns another's file.

use crate::can::Database;

/// `dbc/sideslip.dbc`: the simulated car's frames and the SIDESLIP and GRIP output messages.
pub const SIDESLIP_DBC: &str = include_str!("../dbc/sideslip.dbc");
/// `config/train.toml`.
pub const TRAIN_TOML: &str = include_str!("../config/train.toml");
/// `config/vehicle.toml`: the mid-size sedan.
pub const VEHICLE_TOML: &str = include_str!("../config/vehicle.toml");
/// `config/sensors.toml`.
pub const SENSORS_TOML: &str = include_str!("../config/sensors.toml");

/// The shipped DBC, compiled.
pub fn sideslip_db() -> Database {
    Database::parse(SIDESLIP_DBC, "dbc/sideslip.dbc").expect("the shipped DBC is valid (tested)")
}
