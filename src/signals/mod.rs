//! Signals: where each physical quantity lives on a car's bus. The signal map names,
//! per quantity, its DBC signal, unit and sign ([`map`]); a bus field reads and writes
//! one quantity in its message, with a sign bit, a fine part, a quality signal and
//! not-available values ([`field`]). The estimator reads a car's frames through it and
//! the simulator writes them through it, so the two cannot disagree.

pub mod error;
pub mod field;
pub mod map;
pub mod quantity;
pub mod source;

pub use map::SignalMap;
