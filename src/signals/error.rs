//! A signal map that does not fit its DBC.

/// A map that does not fit its DBC.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// `signal` is not `MESSAGE.SIGNAL`.
    #[error("{key}: signal {signal:?} is not of the form MESSAGE.SIGNAL")]
    Malformed {
        /// Map key.
        key: String,
        /// The value.
        signal: String,
    },
    /// The message is not in the DBC.
    #[error("{key}: message {message} is not in the DBC")]
    NoMessage {
        /// Map key.
        key: String,
        /// Message name.
        message: String,
    },
    /// The signal is not in its message.
    #[error("{key}: message {message} has no signal {signal}")]
    NoSignal {
        /// Map key.
        key: String,
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
    /// A value is out of its range.
    #[error("{key}: {problem}")]
    Invalid {
        /// Map key.
        key: String,
        /// What is wrong.
        problem: String,
    },
}
