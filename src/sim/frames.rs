//! Sensor readings to CAN frames, through the DBC: what the car's ECUs put on the bus.

use super::encode_error::EncoderError;
use crate::can::dbc::{Database, Message};
use crate::can::e2e::Protection;
use crate::can::frame::Frame;
use crate::sensors::Reading;

#[derive(Clone, Debug)]
struct Slot {
    message: usize,
    signals: Vec<usize>,
    protection: Protection,
    counter: u64,
}

/// Encodes [`Reading`]s as frames with rolling counters and CRCs.
#[derive(Clone, Debug)]
pub struct FrameEncoder {
    db: Database,
    wheel: Slot,
    steering: Slot,
    imu: Slot,
    inverters: [Slot; 2],
    /// REF_SENSOR, when the DBC has it (only a run with a reference sensor needs it).
    reference: Option<Slot>,
}

impl FrameEncoder {
    /// An encoder for the messages of `db` (names as in `dbc/sideslip.dbc`).
    pub fn new(db: Database) -> Result<FrameEncoder, EncoderError> {
        let dbc = db.path.display().to_string();
        let slot =
            |message: &'static str, signals: &[&'static str]| -> Result<Slot, EncoderError> {
                let (mi, m) = db
                    .messages()
                    .iter()
                    .enumerate()
                    .find(|(_, m)| m.name == message)
                    .ok_or_else(|| EncoderError::MissingMessage {
                        dbc: dbc.clone(),
                        message,
                    })?;
                let signals = signals
                    .iter()
                    .map(|s| {
                        m.signal_index(s)
                            .ok_or_else(|| EncoderError::MissingSignal {
                                dbc: dbc.clone(),
                                message,
                                signal: s,
                            })
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                let protection = Protection::find(m, "COUNTER", "CRC").map_err(|source| {
                    EncoderError::Protection {
                        dbc: dbc.clone(),
                        source,
                    }
                })?;
                Ok(Slot {
                    message: mi,
                    signals,
                    protection,
                    counter: 0,
                })
            };
        Ok(FrameEncoder {
            wheel: slot("WHEEL_SPEEDS", &["WS_FL", "WS_FR", "WS_RL", "WS_RR"])?,
            steering: slot("STEERING", &["STEER_ANGLE", "STEER_RATE"])?,
            imu: slot("IMU", &["YAW_RATE", "AX", "AY"])?,
            inverters: [
                slot("INVERTER_RL", &["TORQUE", "SPEED"])?,
                slot("INVERTER_RR", &["TORQUE", "SPEED"])?,
            ],
            reference: slot("REF_SENSOR", &["BETA"]).ok(),
            db,
        })
    }

    /// The encoder for the shipped DBC.
    pub fn builtin() -> FrameEncoder {
        let db = Database::parse(crate::assets::SIDESLIP_DBC, "dbc/sideslip.dbc")
            .expect("shipped DBC is valid");
        FrameEncoder::new(db).expect("shipped DBC has every simulated message")
    }

    /// The database in use.
    pub fn database(&self) -> &Database {
        &self.db
    }

    /// The frame carrying `reading`.
    pub fn encode(&mut self, reading: &Reading) -> Result<Frame, EncoderError> {
        let (slot, values): (&mut Slot, [f64; 4]) = match *reading {
            Reading::WheelSpeeds(ws) => (&mut self.wheel, ws),
            Reading::Steering {
                angle_deg,
                rate_dps,
            } => (&mut self.steering, [angle_deg, rate_dps, 0.0, 0.0]),
            Reading::Imu {
                yaw_rate_dps,
                ax,
                ay,
            } => (&mut self.imu, [yaw_rate_dps, ax, ay, 0.0]),
            Reading::Inverter {
                side,
                torque_nm,
                speed_rpm,
            } => (
                &mut self.inverters[side.min(1)],
                [torque_nm, speed_rpm, 0.0, 0.0],
            ),
            Reading::Reference { beta_deg } => (
                self.reference
                    .as_mut()
                    .ok_or_else(|| EncoderError::MissingMessage {
                        dbc: self.db.path.display().to_string(),
                        message: "REF_SENSOR",
                    })?,
                [beta_deg, 0.0, 0.0, 0.0],
            ),
        };
        let m: &Message = &self.db.messages()[slot.message];
        let mut data = [0u8; 64];
        let payload = &mut data[..m.size];
        for (k, &si) in slot.signals.iter().enumerate() {
            m.signals[si].encode(payload, values[k])?;
        }
        slot.protection.seal(m, payload, slot.counter);
        slot.counter = slot.counter.wrapping_add(1);
        let frame = if m.size > 8 {
            Frame::new_fd(m.id, 0, payload)?
        } else {
            Frame::new(m.id, payload)?
        };
        Ok(frame)
    }
}
