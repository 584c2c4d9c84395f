//! Why the simulator cannot speak a DBC or car profile.

use crate::can::dbc::EncodeError;
use crate::can::e2e::ProtectionError;
use crate::can::frame::FrameError;

/// A DBC that lacks what the simulator sends.
#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// Message missing.
    #[error("{dbc}: no message {message} (the simulator sends it)")]
    MissingMessage {
        /// DBC path.
        dbc: String,
        /// Message name.
        message: &'static str,
    },
    /// Signal missing.
    #[error("{dbc}: message {message} has no signal {signal}")]
    MissingSignal {
        /// DBC path.
        dbc: String,
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
    },
    /// Counter/CRC unusable.
    #[error("{dbc}: {source}")]
    Protection {
        /// DBC path.
        dbc: String,
        /// Cause.
        source: ProtectionError,
    },
    /// A car profile without bus signals (measurement files only).
    #[error("{car}: the car profile maps no bus signal, so there is nothing to send")]
    NoBus {
        /// The profile.
        car: String,
    },
    /// A value could not be written.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// The message size does not make a frame.
    #[error(transparent)]
    Frame(#[from] FrameError),
}
