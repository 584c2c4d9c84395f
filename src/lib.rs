//! sideslip: a soft sensor for a car's body sideslip angle β from ordinary CAN signals.
//!
//! The truth side ([`vehicle`], [`maneuver`], [`sensors`], [`sim`]) simulates an electric
//! car with independently driven rear wheels and puts what its sensors report on a CAN
//! bus: frames and the DBC codec are [`can`], where each quantity sits on a car's bus
//! [`signals`], bus log files [`logs`], live buses [`bus`]. The estimator side
//! ([`estimator`]) reads those frames back and estimates β.
#![deny(missing_docs)]

pub mod assets;
pub mod bus;
pub mod can;
pub mod car;
pub mod cli;
pub mod config_file;
pub mod daemon;
pub mod estimator;
pub mod eval;
#[doc(hidden)]
pub mod fuzzing;
pub mod logs;
pub mod maneuver;
pub mod output;
pub mod recorded;
pub mod sensors;
pub mod signals;
pub mod sim;
pub mod tools;
pub mod train;
pub mod vehicle;
