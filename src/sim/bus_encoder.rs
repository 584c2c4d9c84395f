//! The simulator's ECUs on one bus: our own DBC's messages or a car profile's.

use super::car_frames::CarEncoder;
use super::encode_error::EncoderError;
use super::frames::FrameEncoder;
use crate::can::frame::Frame;
use crate::sensors::Reading;

/// What the simulated ECUs speak: our own DBC, or a real car's bus through its profile.
#[derive(Clone, Debug)]
pub enum BusEncoder {
    /// dbc/sideslip.dbc (or a DBC with its message names).
    Sideslip(Box<FrameEncoder>),
    /// A car profile's DBC and signal map.
    Car(Box<CarEncoder>),
}

impl From<FrameEncoder> for BusEncoder {
    fn from(e: FrameEncoder) -> BusEncoder {
        BusEncoder::Sideslip(Box::new(e))
    }
}

impl BusEncoder {
    /// Takes `reading` and appends the frames it sends to `out`.
    pub fn encode(&mut self, reading: &Reading, out: &mut Vec<Frame>) -> Result<(), EncoderError> {
        match self {
            BusEncoder::Sideslip(e) => {
                out.push(e.encode(reading)?);
                Ok(())
            }
            BusEncoder::Car(e) => e.encode(reading, out),
        }
    }
}
