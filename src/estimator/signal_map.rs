//! Which DBC signal feeds each measured quantity, with its conversion to SI units.
//!
//! A real car publishes wheel speeds, yaw rate and torques under its own IDs, names and
//! units; the map is how a user points the estimator at them. The default is the map
//! for our own dbc/sideslip.dbc (what sideslip-sim sends).

use serde::{Deserialize, Serialize};

use crate::can::{Database, Message};

/// A measured quantity, in SI units once converted (m/s, m/s², rad/s, rad, N·m).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Front-left wheel speed (angular speed × rolling radius), m/s.
    WheelFl,
    /// Front-right wheel speed, m/s.
    WheelFr,
    /// Rear-left wheel speed, m/s.
    WheelRl,
    /// Rear-right wheel speed, m/s.
    WheelRr,
    /// Longitudinal acceleration, m/s².
    Ax,
    /// Lateral acceleration, m/s².
    Ay,
    /// Yaw rate, rad/s.
    YawRate,
    /// Steering-wheel angle, rad.
    SteeringWheel,
    /// Rear-left motor torque at the wheel, N·m.
    TorqueRl,
    /// Rear-right motor torque at the wheel, N·m.
    TorqueRr,
}

/// Every quantity, in index order.
pub const QUANTITIES: [Quantity; 10] = [
    Quantity::WheelFl,
    Quantity::WheelFr,
    Quantity::WheelRl,
    Quantity::WheelRr,
    Quantity::Ax,
    Quantity::Ay,
    Quantity::YawRate,
    Quantity::SteeringWheel,
    Quantity::TorqueRl,
    Quantity::TorqueRr,
];

impl Quantity {
    /// Position in [`QUANTITIES`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The config key.
    pub fn key(self) -> &'static str {
        match self {
            Quantity::WheelFl => "wheel_fl",
            Quantity::WheelFr => "wheel_fr",
            Quantity::WheelRl => "wheel_rl",
            Quantity::WheelRr => "wheel_rr",
            Quantity::Ax => "ax",
            Quantity::Ay => "ay",
            Quantity::YawRate => "yaw_rate",
            Quantity::SteeringWheel => "steering_wheel",
            Quantity::TorqueRl => "torque_rl",
            Quantity::TorqueRr => "torque_rr",
        }
    }

    /// True for the four wheel speeds.
    pub fn is_wheel(self) -> bool {
        self.index() < 4
    }
}

/// Where one quantity comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalSource {
    /// `MESSAGE.SIGNAL` as named in the DBC.
    pub signal: String,
    /// SI value = DBC physical value × factor + offset.
    pub factor: f64,
    /// See `factor`.
    #[serde(default)]
    pub offset: f64,
    /// Older than this, the value is stale, ms.
    pub timeout_ms: f64,
}

impl SignalSource {
    fn new(signal: &str, factor: f64) -> SignalSource {
        SignalSource {
            signal: signal.to_owned(),
            factor,
            offset: 0.0,
            timeout_ms: DEFAULT_TIMEOUT_MS,
        }
    }
}

/// Staleness timeout of the default map: five periods of a 100 Hz signal.
pub const DEFAULT_TIMEOUT_MS: f64 = 50.0;

/// The whole map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalMap {
    /// The message whose arrival triggers an estimate (its timestamp is the estimate's).
    pub reference: String,
    /// Steering-wheel angle / road-wheel angle.
    pub steering_ratio: f64,
    /// Wheels whose mean speed is vx (the undriven front wheels by default: the rear
    /// ones carry motor torque and slip).
    pub vx_wheels: Vec<Quantity>,
    /// Counter and CRC signal names checked on every mapped message that has both.
    #[serde(default = "default_counter")]
    pub counter_signal: String,
    /// See `counter_signal`.
    #[serde(default = "default_crc")]
    pub crc_signal: String,
    /// Front-left wheel speed.
    pub wheel_fl: SignalSource,
    /// Front-right wheel speed.
    pub wheel_fr: SignalSource,
    /// Rear-left wheel speed.
    pub wheel_rl: SignalSource,
    /// Rear-right wheel speed.
    pub wheel_rr: SignalSource,
    /// Longitudinal acceleration.
    pub ax: SignalSource,
    /// Lateral acceleration.
    pub ay: SignalSource,
    /// Yaw rate.
    pub yaw_rate: SignalSource,
    /// Steering-wheel angle.
    pub steering_wheel: SignalSource,
    /// Rear-left motor torque.
    pub torque_rl: SignalSource,
    /// Rear-right motor torque.
    pub torque_rr: SignalSource,
}

fn default_counter() -> String {
    "COUNTER".into()
}
fn default_crc() -> String {
    "CRC".into()
}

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

impl SignalMap {
    /// The map for dbc/sideslip.dbc with the given steering ratio.
    pub fn sideslip_dbc(steering_ratio: f64) -> SignalMap {
        let kmh = 1.0 / 3.6;
        let deg = std::f64::consts::PI / 180.0;
        SignalMap {
            reference: "IMU".into(),
            steering_ratio,
            vx_wheels: vec![Quantity::WheelFl, Quantity::WheelFr],
            counter_signal: default_counter(),
            crc_signal: default_crc(),
            wheel_fl: SignalSource::new("WHEEL_SPEEDS.WS_FL", kmh),
            wheel_fr: SignalSource::new("WHEEL_SPEEDS.WS_FR", kmh),
            wheel_rl: SignalSource::new("WHEEL_SPEEDS.WS_RL", kmh),
            wheel_rr: SignalSource::new("WHEEL_SPEEDS.WS_RR", kmh),
            ax: SignalSource::new("IMU.AX", 1.0),
            ay: SignalSource::new("IMU.AY", 1.0),
            yaw_rate: SignalSource::new("IMU.YAW_RATE", deg),
            steering_wheel: SignalSource::new("STEERING.STEER_ANGLE", deg),
            torque_rl: SignalSource::new("INVERTER_RL.TORQUE", 1.0),
            torque_rr: SignalSource::new("INVERTER_RR.TORQUE", 1.0),
        }
    }

    /// The source of `q`.
    pub fn source(&self, q: Quantity) -> &SignalSource {
        match q {
            Quantity::WheelFl => &self.wheel_fl,
            Quantity::WheelFr => &self.wheel_fr,
            Quantity::WheelRl => &self.wheel_rl,
            Quantity::WheelRr => &self.wheel_rr,
            Quantity::Ax => &self.ax,
            Quantity::Ay => &self.ay,
            Quantity::YawRate => &self.yaw_rate,
            Quantity::SteeringWheel => &self.steering_wheel,
            Quantity::TorqueRl => &self.torque_rl,
            Quantity::TorqueRr => &self.torque_rr,
        }
    }

    /// Every problem of the map against `db` (empty when it fits).
    pub fn problems(&self, db: &Database) -> Vec<MapError> {
        let mut out = Vec::new();
        if db.message_by_name(&self.reference).is_none() {
            out.push(MapError::NoMessage {
                key: "reference".into(),
                message: self.reference.clone(),
            });
        }
        if !(self.steering_ratio.is_finite() && self.steering_ratio > 0.0) {
            out.push(MapError::Invalid {
                key: "steering_ratio".into(),
                problem: format!("must be a positive number, got {}", self.steering_ratio),
            });
        }
        if self.vx_wheels.is_empty() || self.vx_wheels.iter().any(|q| !q.is_wheel()) {
            out.push(MapError::Invalid {
                key: "vx_wheels".into(),
                problem: "must list one or more of wheel_fl, wheel_fr, wheel_rl, wheel_rr".into(),
            });
        }
        for q in QUANTITIES {
            let s = self.source(q);
            let key = q.key().to_owned();
            if !(s.factor.is_finite() && s.factor != 0.0 && s.offset.is_finite()) {
                out.push(MapError::Invalid {
                    key: key.clone(),
                    problem: "factor must be a non-zero number and offset a number".into(),
                });
            }
            if !(s.timeout_ms.is_finite() && s.timeout_ms > 0.0) {
                out.push(MapError::Invalid {
                    key: key.clone(),
                    problem: format!("timeout_ms must be positive, got {}", s.timeout_ms),
                });
            }
            if let Err(e) = self.resolve(q, db) {
                out.push(e);
            }
        }
        out
    }

    /// The message and signal index of `q` in `db`.
    pub fn resolve<'a>(
        &self,
        q: Quantity,
        db: &'a Database,
    ) -> Result<(&'a Message, usize), MapError> {
        let s = self.source(q);
        let key = q.key().to_owned();
        let (m, sig) = s
            .signal
            .split_once('.')
            .ok_or_else(|| MapError::Malformed {
                key: key.clone(),
                signal: s.signal.clone(),
            })?;
        let message = db.message_by_name(m).ok_or_else(|| MapError::NoMessage {
            key: key.clone(),
            message: m.to_owned(),
        })?;
        let idx = message
            .signal_index(sig)
            .ok_or_else(|| MapError::NoSignal {
                key,
                message: m.to_owned(),
                signal: sig.to_owned(),
            })?;
        Ok((message, idx))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_map_fits_the_shipped_dbc_and_errors_name_the_key() {
        let db = Database::parse(crate::assets::SIDESLIP_DBC, "sideslip.dbc").unwrap();
        assert_eq!(SignalMap::sideslip_dbc(16.0).problems(&db), vec![]);
        let mut bad = SignalMap::sideslip_dbc(16.0);
        bad.ay.signal = "IMU.LAT".into();
        bad.yaw_rate.signal = "YAW".into();
        bad.steering_ratio = 0.0;
        let p: Vec<String> = bad.problems(&db).iter().map(|e| e.to_string()).collect();
        assert!(
            p.contains(&"ay: message IMU has no signal LAT".to_string()),
            "{p:?}"
        );
        assert!(
            p.iter().any(|e| e.starts_with("yaw_rate: signal \"YAW\"")),
            "{p:?}"
        );
        assert!(p.iter().any(|e| e.starts_with("steering_ratio")), "{p:?}");
    }
}
