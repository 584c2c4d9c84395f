//! Which DBC signal feeds each measured quantity, with its conversion to SI units.
//!
//! A real car publishes wheel speeds, yaw rate and torques under its own IDs, names and
//! units; the map is how a user points the estimator at them. The default is the map
//! for our own dbc/sideslip.dbc (what sideslip-sim sends).

use serde::{Deserialize, Serialize};

pub use super::error::MapError;
use super::field::{BusField, lookup};
pub use super::quantity::{QUANTITIES, Quantity};
pub use super::source::{DEFAULT_TIMEOUT_MS, NotAvailable, Quality, SignalSource};
pub use crate::can::e2e::{E2eProfile, E2eSpec};
use crate::can::{Database, Message};

/// The whole map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalMap {
    /// The message whose arrival triggers an estimate (its timestamp is the estimate's).
    /// Needed on a bus; measurement files give an estimate per row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// Steering-wheel angle / road-wheel angle (1.0 when the signal is the road-wheel
    /// angle).
    pub steering_ratio: f64,
    /// Wheels whose mean speed is vx (the undriven front wheels of our car: the rear
    /// ones carry motor torque and slip). Empty when `vx` names a speed signal.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vx_wheels: Vec<Quantity>,
    /// Header of the time column (s) in measurement files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_column: Option<String>,
    /// Protection of every message a mapped signal is in (message name → spec).
    #[serde(default)]
    pub e2e: std::collections::BTreeMap<String, E2eSpec>,
    /// Vehicle speed signal (instead of `vx_wheels`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vx: Option<SignalSource>,
    /// Front-left wheel speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_fl: Option<SignalSource>,
    /// Front-right wheel speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_fr: Option<SignalSource>,
    /// Rear-left wheel speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_rl: Option<SignalSource>,
    /// Rear-right wheel speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_rr: Option<SignalSource>,
    /// Longitudinal acceleration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ax: Option<SignalSource>,
    /// Lateral acceleration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ay: Option<SignalSource>,
    /// Yaw rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rate: Option<SignalSource>,
    /// Steering-wheel (or road-wheel) angle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steering_wheel: Option<SignalSource>,
    /// Rear-left motor torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_rl: Option<SignalSource>,
    /// Rear-right motor torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_rr: Option<SignalSource>,
    /// Reference sensor's sideslip, deg after factor/offset (offline only: eval,
    /// training on recorded drives, identify).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_reference: Option<SignalSource>,
}

impl SignalMap {
    /// The map for dbc/sideslip.dbc with the given steering ratio.
    pub fn sideslip_dbc(steering_ratio: f64) -> SignalMap {
        let kmh = 1.0 / 3.6;
        let deg = std::f64::consts::PI / 180.0;
        let crc8 = E2eSpec::crc8("COUNTER", "CRC");
        let e2e = [
            "WHEEL_SPEEDS",
            "IMU",
            "STEERING",
            "INVERTER_RL",
            "INVERTER_RR",
        ]
        .into_iter()
        .map(|m| (m.to_owned(), crc8.clone()))
        .collect();
        SignalMap {
            reference: Some("IMU".into()),
            steering_ratio,
            vx_wheels: vec![Quantity::WheelFl, Quantity::WheelFr],
            time_column: None,
            e2e,
            vx: None,
            wheel_fl: Some(SignalSource::new("WHEEL_SPEEDS.WS_FL", kmh)),
            wheel_fr: Some(SignalSource::new("WHEEL_SPEEDS.WS_FR", kmh)),
            wheel_rl: Some(SignalSource::new("WHEEL_SPEEDS.WS_RL", kmh)),
            wheel_rr: Some(SignalSource::new("WHEEL_SPEEDS.WS_RR", kmh)),
            ax: Some(SignalSource::new("IMU.AX", 1.0)),
            ay: Some(SignalSource::new("IMU.AY", 1.0)),
            yaw_rate: Some(SignalSource::new("IMU.YAW_RATE", deg)),
            steering_wheel: Some(SignalSource::new("STEERING.STEER_ANGLE", deg)),
            torque_rl: Some(SignalSource::new("INVERTER_RL.TORQUE", 1.0)),
            torque_rr: Some(SignalSource::new("INVERTER_RR.TORQUE", 1.0)),
            beta_reference: None,
        }
    }

    /// The source of `q`, if mapped.
    pub fn source(&self, q: Quantity) -> Option<&SignalSource> {
        match q {
            Quantity::WheelFl => self.wheel_fl.as_ref(),
            Quantity::WheelFr => self.wheel_fr.as_ref(),
            Quantity::WheelRl => self.wheel_rl.as_ref(),
            Quantity::WheelRr => self.wheel_rr.as_ref(),
            Quantity::Ax => self.ax.as_ref(),
            Quantity::Ay => self.ay.as_ref(),
            Quantity::YawRate => self.yaw_rate.as_ref(),
            Quantity::SteeringWheel => self.steering_wheel.as_ref(),
            Quantity::TorqueRl => self.torque_rl.as_ref(),
            Quantity::TorqueRr => self.torque_rr.as_ref(),
            Quantity::Vx => self.vx.as_ref(),
            Quantity::BetaReference => self.beta_reference.as_ref(),
        }
    }

    /// The quantities mapped to a bus signal.
    pub fn on_bus(&self) -> impl Iterator<Item = Quantity> + '_ {
        QUANTITIES
            .into_iter()
            .filter(|q| self.source(*q).is_some_and(|s| s.signal.is_some()))
    }

    /// The quantities that `channel`-level vx is computed from.
    pub fn vx_sources(&self) -> Vec<Quantity> {
        if self.vx.is_some() {
            vec![Quantity::Vx]
        } else {
            self.vx_wheels.clone()
        }
    }

    /// Every problem of the map against `db` (empty when it fits). Sources that are
    /// only measurement-file columns are not looked up in `db`.
    pub fn problems(&self, db: &Database) -> Vec<MapError> {
        let mut out = Vec::new();
        let invalid = |key: &str, problem: String| MapError::Invalid {
            key: key.into(),
            problem,
        };
        let bus = self.on_bus().next().is_some();
        match &self.reference {
            Some(r) if db.message_by_name(r).is_none() => out.push(MapError::NoMessage {
                key: "reference".into(),
                message: r.clone(),
            }),
            None if bus => out.push(invalid(
                "reference",
                "missing: the message whose arrival triggers an estimate (e.g. the IMU's)".into(),
            )),
            _ => {}
        }
        if !(self.steering_ratio.is_finite() && self.steering_ratio > 0.0) {
            out.push(invalid(
                "steering_ratio",
                format!("must be a positive number, got {}", self.steering_ratio),
            ));
        }
        if self.vx.is_some() && !self.vx_wheels.is_empty() {
            out.push(invalid(
                "vx_wheels",
                "give either vx (a speed signal) or vx_wheels, not both".into(),
            ));
        }
        for q in &self.vx_wheels {
            if !q.is_wheel() {
                out.push(invalid(
                    "vx_wheels",
                    format!(
                        "{} is not one of wheel_fl, wheel_fr, wheel_rl, wheel_rr",
                        q.key()
                    ),
                ));
            } else if self.source(*q).is_none() {
                out.push(invalid(
                    "vx_wheels",
                    format!("lists {} but the map has no {} source", q.key(), q.key()),
                ));
            }
        }
        for q in QUANTITIES {
            let Some(s) = self.source(q) else { continue };
            let key = q.key().to_owned();
            if !(s.factor.is_finite() && s.factor != 0.0 && s.offset.is_finite()) {
                out.push(invalid(
                    &key,
                    "factor must be a non-zero number and offset a number".into(),
                ));
            }
            if let Some(hz) = s.lowpass_hz
                && !(hz.is_finite() && hz > 0.0)
            {
                out.push(invalid(
                    &key,
                    format!("lowpass_hz must be a positive frequency, got {hz}"),
                ));
            }
            if !(s.timeout_ms.is_finite() && s.timeout_ms > 0.0) {
                out.push(invalid(
                    &key,
                    format!("timeout_ms must be positive, got {}", s.timeout_ms),
                ));
            }
            if s.signal.is_none() && s.column.is_none() {
                out.push(invalid(
                    &key,
                    "needs a signal (MESSAGE.SIGNAL on the bus) or a column (measurement files)"
                        .into(),
                ));
            }
            if s.signal.is_some()
                && let Err(e) = BusField::resolve(&key, q, s, db)
            {
                out.extend(e);
            }
            if s.signal.is_none()
                && (s.sign.is_some()
                    || s.plus.is_some()
                    || s.quality.is_some()
                    || !s.not_available.is_empty())
            {
                out.push(invalid(
                    &key,
                    "sign, plus, quality and not_available describe a bus signal; this source has none".into(),
                ));
            }
        }
        out.extend(self.e2e_problems(db));
        out
    }

    /// The e2e table against the mapped messages: every message a bus signal (or the
    /// reference) is in needs an entry, and each entry must fit its message.
    fn e2e_problems(&self, db: &Database) -> Vec<MapError> {
        let mut out = Vec::new();
        for name in self.bus_messages(db) {
            let key = format!("e2e.{name}");
            match self.e2e.get(&name) {
                None => out.push(MapError::Invalid {
                    key: "e2e".into(),
                    problem: format!(
                        "message {name} carries a mapped signal but has no entry: expected {name} = {{ profile = \"none\" }} or {{ profile = \"crc8-sae-j1850\", counter = \"...\", crc = \"...\" }}"
                    ),
                }),
                Some(spec) => {
                    let m = db.message_by_name(&name).expect("a mapped message");
                    if let Err(p) = crate::can::e2e::Protection::from_spec(m, spec) {
                        out.push(MapError::Invalid {
                            key,
                            problem: p.to_string(),
                        });
                    }
                }
            }
        }
        for name in self.e2e.keys() {
            if db.message_by_name(name).is_none() {
                out.push(MapError::NoMessage {
                    key: format!("e2e.{name}"),
                    message: name.clone(),
                });
            }
        }
        out
    }

    /// Names of the DBC messages the map reads on a bus (resolvable ones), in DBC order.
    pub fn bus_messages(&self, db: &Database) -> Vec<String> {
        let mut names: Vec<String> = self
            .on_bus()
            .filter_map(|q| self.resolve(q, db).ok())
            .map(|(m, _)| m.name.clone())
            .chain(
                self.reference
                    .iter()
                    .filter(|r| db.message_by_name(r).is_some())
                    .cloned(),
            )
            .collect();
        names.sort();
        names.dedup();
        names
    }

    /// The message and signal index of `q`'s bus signal in `db`.
    pub fn resolve<'a>(
        &self,
        q: Quantity,
        db: &'a Database,
    ) -> Result<(&'a Message, usize), MapError> {
        let key = q.key().to_owned();
        let signal = self
            .source(q)
            .and_then(|s| s.signal.as_deref())
            .ok_or_else(|| MapError::Invalid {
                key: key.clone(),
                problem: "no bus signal mapped".into(),
            })?;
        lookup(&key, signal, db)
    }

    /// `q`'s bus signals resolved in its message (see [`BusField`]).
    pub fn field<'a>(
        &self,
        q: Quantity,
        db: &'a Database,
    ) -> Result<(&'a Message, BusField), Vec<MapError>> {
        let source = self.source(q).ok_or_else(|| {
            vec![MapError::Invalid {
                key: q.key().into(),
                problem: "not mapped".into(),
            }]
        })?;
        BusField::resolve(q.key(), q, source, db)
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
        bad.ay.as_mut().unwrap().signal = Some("IMU.LAT".into());
        bad.yaw_rate.as_mut().unwrap().signal = Some("YAW".into());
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
