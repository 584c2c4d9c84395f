//! Sensor readings to a real car's frames, through its car profile: the same signal map
//! (and [`BusField`] conversion) the estimator reads the car with, run backwards, with
//! the car's DBC, units, quantisation, sign bits, coarse/fine pairs, quality values,
//! counters and checksums.
//!
//! A car message goes out with the reading of the first quantity it carries (in
//! [`QUANTITIES`] order), so it keeps that sensor's rate in config/sensors.toml (opendbc's
//! DBCs state no cycle times); the reference message without a mapped quantity goes with
//! the IMU's. Its other quantities are the latest values of their own readings.

use crate::can::e2e::Protection;
use crate::can::frame::Frame;
use crate::car::Car;
use crate::sensors::Reading;
use crate::signals::field::BusField;
use crate::signals::map::{QUANTITIES, Quantity};

use super::encode_error::EncoderError;

/// Which reading a quantity comes from.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Source {
    Wheels,
    Imu,
    Steering,
    Inverter(usize),
    Reference,
}

fn source_of(q: Quantity) -> Source {
    match q {
        Quantity::WheelFl
        | Quantity::WheelFr
        | Quantity::WheelRl
        | Quantity::WheelRr
        | Quantity::Vx => Source::Wheels,
        Quantity::Ax | Quantity::Ay | Quantity::YawRate => Source::Imu,
        Quantity::SteeringWheel => Source::Steering,
        Quantity::TorqueRl => Source::Inverter(0),
        Quantity::TorqueRr => Source::Inverter(1),
        Quantity::BetaReference => Source::Reference,
    }
}

#[derive(Clone, Debug)]
struct CarMessage {
    message: usize,
    fields: Vec<BusField>,
    protection: Option<Protection>,
    counter: u64,
    sent_with: Source,
}

/// Encodes readings as a car's frames.
#[derive(Clone, Debug)]
pub struct CarEncoder {
    car: Car,
    messages: Vec<CarMessage>,
    /// Latest SI value of each quantity.
    values: [f64; QUANTITIES.len()],
    /// Car steering ratio / simulated vehicle's: the car's steering signal shows the
    /// simulated road-wheel angle times the car's ratio.
    steering_scale: f64,
}

impl CarEncoder {
    /// An encoder for `car` simulated with a vehicle of steering ratio `vehicle_ratio`.
    pub fn new(car: Car, vehicle_ratio: f64) -> Result<CarEncoder, EncoderError> {
        let map = car.map();
        let db = &car.db;
        let mut messages: Vec<CarMessage> = Vec::new();
        let slot = |messages: &mut Vec<CarMessage>, name: &str, source: Source| -> usize {
            if let Some(i) = messages
                .iter()
                .position(|m| db.messages()[m.message].name == name)
            {
                return i;
            }
            let (index, m) = db
                .messages()
                .iter()
                .enumerate()
                .find(|(_, m)| m.name == name)
                .expect("checked by Car::load");
            let spec = map.e2e.get(name).expect("checked by Car::load");
            messages.push(CarMessage {
                message: index,
                fields: Vec::new(),
                protection: Protection::from_spec(m, spec).expect("checked by Car::load"),
                counter: 0,
                sent_with: source,
            });
            messages.len() - 1
        };
        for q in map.on_bus() {
            let (m, field) = map
                .field(q, db)
                .expect("checked by Car::load: every bus signal resolves");
            let i = slot(&mut messages, &m.name, source_of(q));
            messages[i].fields.push(field);
        }
        if let Some(r) = &map.reference {
            slot(&mut messages, r, Source::Imu);
        }
        if map.on_bus().next().is_none() {
            return Err(EncoderError::NoBus {
                car: car.path.display().to_string(),
            });
        }
        Ok(CarEncoder {
            steering_scale: map.steering_ratio / vehicle_ratio,
            car,
            messages,
            values: [f64::NAN; QUANTITIES.len()],
        })
    }

    /// The car.
    pub fn car(&self) -> &Car {
        &self.car
    }

    /// Takes `reading` and appends the frames it sends to `out`.
    pub fn encode(&mut self, reading: &Reading, out: &mut Vec<Frame>) -> Result<(), EncoderError> {
        let kmh = 1.0 / 3.6;
        let mut set = |q: Quantity, v: f64| self.values[q.index()] = v;
        let source = match *reading {
            Reading::WheelSpeeds(ws) => {
                set(Quantity::WheelFl, ws[0] * kmh);
                set(Quantity::WheelFr, ws[1] * kmh);
                set(Quantity::WheelRl, ws[2] * kmh);
                set(Quantity::WheelRr, ws[3] * kmh);
                // A speed signal: the ESC's vehicle speed, from the undriven wheels.
                set(Quantity::Vx, 0.5 * (ws[0] + ws[1]) * kmh);
                Source::Wheels
            }
            Reading::Imu {
                yaw_rate_dps,
                ax,
                ay,
            } => {
                set(Quantity::YawRate, yaw_rate_dps.to_radians());
                set(Quantity::Ax, ax);
                set(Quantity::Ay, ay);
                Source::Imu
            }
            Reading::Steering { angle_deg, .. } => {
                set(
                    Quantity::SteeringWheel,
                    angle_deg.to_radians() * self.steering_scale,
                );
                Source::Steering
            }
            Reading::Inverter {
                side, torque_nm, ..
            } => {
                let q = [Quantity::TorqueRl, Quantity::TorqueRr][side.min(1)];
                set(q, torque_nm);
                Source::Inverter(side.min(1))
            }
            Reading::Reference { beta_deg } => {
                set(Quantity::BetaReference, beta_deg);
                Source::Reference
            }
        };
        let db = &self.car.db;
        for cm in self.messages.iter_mut().filter(|m| m.sent_with == source) {
            let m = &db.messages()[cm.message];
            let mut data = [0u8; 64];
            let payload = &mut data[..m.size];
            for f in &cm.fields {
                let v = self.values[f.quantity.index()];
                // A quantity whose sensor has not spoken yet is left at zero.
                if v.is_finite() {
                    f.write(m, payload, v)?;
                }
            }
            if let Some(p) = &cm.protection {
                p.seal(m, payload, cm.counter);
            }
            cm.counter = cm.counter.wrapping_add(1);
            out.push(if m.size > 8 {
                Frame::new_fd(m.id, 0, payload)?
            } else {
                Frame::new(m.id, payload)?
            });
        }
        Ok(())
    }
}
