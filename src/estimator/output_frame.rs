//! Encodes estimates as SIDESLIP frames: BETA, BETA_SIGMA, VALID, STATUS, and our own
//! rolling COUNTER and CRC, as a production ECU protects a safety-relevant frame.

use crate::can::e2e::Protection;
use crate::can::{Database, Frame, Message};

use super::pipeline::Estimate;

/// The output message cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Not in the DBC.
    #[error("output message {0} is not in the DBC")]
    NoMessage(String),
    /// A required signal is missing.
    #[error("output message {message} has no signal {signal}")]
    NoSignal {
        /// Message.
        message: String,
        /// Signal.
        signal: &'static str,
    },
    /// Longer than a classic CAN frame.
    #[error(
        "output message {message} is {size} bytes: expected at most 8 (the estimate is sent as a classic CAN frame)"
    )]
    TooLong {
        /// Message.
        message: String,
        /// Its DBC size.
        size: usize,
    },
    /// Counter/CRC unusable.
    #[error(transparent)]
    Protection(#[from] crate::can::e2e::ProtectionError),
}

/// Builds SIDESLIP frames.
#[derive(Clone, Debug)]
pub struct OutputEncoder {
    message: Message,
    protection: Protection,
    /// BETA, BETA_SIGMA, VALID, STATUS.
    signals: [usize; 4],
    counter: u64,
    buf: Vec<u8>,
}

impl OutputEncoder {
    /// An encoder for message `name` of `db` (signals BETA, BETA_SIGMA, VALID, STATUS,
    /// COUNTER, CRC).
    pub fn new(db: &Database, name: &str) -> Result<OutputEncoder, OutputError> {
        let message = db
            .message_by_name(name)
            .ok_or_else(|| OutputError::NoMessage(name.to_owned()))?
            .clone();
        if message.size > 8 {
            return Err(OutputError::TooLong {
                message: name.to_owned(),
                size: message.size,
            });
        }
        let find = |signal: &'static str| {
            message
                .signal_index(signal)
                .ok_or_else(|| OutputError::NoSignal {
                    message: name.to_owned(),
                    signal,
                })
        };
        let signals = [
            find("BETA")?,
            find("BETA_SIGMA")?,
            find("VALID")?,
            find("STATUS")?,
        ];
        let protection = Protection::find(&message, "COUNTER", "CRC")?;
        Ok(OutputEncoder {
            buf: message.zeroed(),
            message,
            protection,
            signals,
            counter: 0,
        })
    }

    /// Goes on with `previous`'s rolling counter (a reload must not restart it: a
    /// consumer would see a counter error).
    pub fn continue_from(&mut self, previous: &OutputEncoder) {
        self.counter = previous.counter;
    }

    /// The frame for `e` (values beyond a signal's range are clamped to it).
    pub fn encode(&mut self, e: &Estimate) -> Frame {
        self.buf.fill(0);
        let finite = e.beta_deg.is_finite() && e.sigma_deg.is_finite();
        let (beta, sigma) = if finite {
            (e.beta_deg, e.sigma_deg)
        } else {
            (0.0, 0.0)
        };
        let valid = e.valid && finite;
        let values = [beta, sigma, f64::from(u8::from(valid)), f64::from(e.status)];
        for (idx, v) in self.signals.iter().zip(values) {
            // encode() clamps to the signal's range; an error cannot happen for these
            // finite values, and a frame is always sent.
            let _ = self.message.signals[*idx].encode(&mut self.buf, v);
        }
        self.protection
            .seal(&self.message, &mut self.buf, self.counter);
        self.counter = self.counter.wrapping_add(1);
        Frame::new(self.message.id, &self.buf).expect("checked in new: at most 8 bytes")
    }
}
