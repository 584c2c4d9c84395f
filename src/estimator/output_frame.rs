//! Encodes estimates as our own protected frames, as a production ECU protects a
//! safety-relevant frame: SIDESLIP (BETA, BETA_SIGMA, VALID, STATUS) and GRIP (MU,
//! MU_SIGMA, UTILISATION, VALID, STATUS), each with its rolling COUNTER and CRC.
//! Both are a [`ProtectedEncoder`]: the message's value signals, its counter and its
//! CRC-8/SAE-J1850.

use crate::can::e2e::Protection;
use crate::can::{Database, Frame, Message};

use super::grip::GripEstimate;
use super::pipeline::Estimate;

/// An output message cannot be used.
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

/// Builds the frames of one classic-CAN message of `N` value signals, protected by a
/// rolling COUNTER and a CRC-8/SAE-J1850 in CRC.
#[derive(Clone, Debug)]
pub struct ProtectedEncoder<const N: usize> {
    message: Message,
    protection: Protection,
    /// The value signals, in the order [`ProtectedEncoder::encode`] takes their values.
    signals: [usize; N],
    counter: u64,
    buf: Vec<u8>,
}

impl<const N: usize> ProtectedEncoder<N> {
    /// An encoder for message `name` of `db` with the value signals `signals` and
    /// COUNTER and CRC.
    pub fn new(
        db: &Database,
        name: &str,
        signals: [&'static str; N],
    ) -> Result<ProtectedEncoder<N>, OutputError> {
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
        let mut found = [0; N];
        for (idx, signal) in found.iter_mut().zip(signals) {
            *idx = message
                .signal_index(signal)
                .ok_or_else(|| OutputError::NoSignal {
                    message: name.to_owned(),
                    signal,
                })?;
        }
        let protection = Protection::find(&message, "COUNTER", "CRC")?;
        Ok(ProtectedEncoder {
            buf: message.zeroed(),
            message,
            protection,
            signals: found,
            counter: 0,
        })
    }

    /// Goes on with `previous`'s rolling counter (a reload must not restart it: a
    /// consumer would see a counter error).
    pub fn continue_from(&mut self, previous: &ProtectedEncoder<N>) {
        self.counter = previous.counter;
    }

    /// The frame carrying `values` (finite; each clamped to its signal's range), with
    /// the next counter value and its CRC.
    pub fn encode(&mut self, values: [f64; N]) -> Frame {
        self.buf.fill(0);
        for (idx, v) in self.signals.iter().zip(values) {
            // encode() clamps to the signal's range; an error cannot happen for the
            // finite values the callers pass, and a frame is always sent.
            let _ = self.message.signals[*idx].encode(&mut self.buf, v);
        }
        self.protection
            .seal(&self.message, &mut self.buf, self.counter);
        self.counter = self.counter.wrapping_add(1);
        Frame::new(self.message.id, &self.buf).expect("checked in new: at most 8 bytes")
    }
}

/// `values` when all are finite, else zeros; and whether they were.
fn finite_or_zero<const N: usize>(values: [f64; N]) -> ([f64; N], bool) {
    if values.iter().all(|v| v.is_finite()) {
        (values, true)
    } else {
        ([0.0; N], false)
    }
}

/// Builds SIDESLIP frames.
#[derive(Clone, Debug)]
pub struct OutputEncoder(ProtectedEncoder<4>);

impl OutputEncoder {
    /// An encoder for message `name` of `db` (signals BETA, BETA_SIGMA, VALID, STATUS,
    /// COUNTER, CRC).
    pub fn new(db: &Database, name: &str) -> Result<OutputEncoder, OutputError> {
        ProtectedEncoder::new(db, name, ["BETA", "BETA_SIGMA", "VALID", "STATUS"])
            .map(OutputEncoder)
    }

    /// Goes on with `previous`'s rolling counter (see [`ProtectedEncoder::continue_from`]).
    pub fn continue_from(&mut self, previous: &OutputEncoder) {
        self.0.continue_from(&previous.0);
    }

    /// The frame for `e` (values beyond a signal's range are clamped to it; BETA or
    /// BETA_SIGMA not a number: both 0 and VALID 0).
    pub fn encode(&mut self, e: &Estimate) -> Frame {
        let ([beta, sigma], finite) = finite_or_zero([e.beta_deg, e.sigma_deg]);
        let valid = e.valid && finite;
        self.0
            .encode([beta, sigma, f64::from(u8::from(valid)), f64::from(e.status)])
    }
}

/// Builds GRIP frames.
#[derive(Clone, Debug)]
pub struct GripEncoder(ProtectedEncoder<5>);

impl GripEncoder {
    /// An encoder for message `name` of `db` (signals MU, MU_SIGMA, UTILISATION, VALID,
    /// STATUS, COUNTER, CRC).
    pub fn new(db: &Database, name: &str) -> Result<GripEncoder, OutputError> {
        ProtectedEncoder::new(
            db,
            name,
            ["MU", "MU_SIGMA", "UTILISATION", "VALID", "STATUS"],
        )
        .map(GripEncoder)
    }

    /// Goes on with `previous`'s rolling counter (see [`ProtectedEncoder::continue_from`]).
    pub fn continue_from(&mut self, previous: &GripEncoder) {
        self.0.continue_from(&previous.0);
    }

    /// The frame for `g` (values beyond a signal's range are clamped to it; MU or
    /// MU_SIGMA not a number: both 0 and VALID 0; UTILISATION not a number: 0 and
    /// VALID 0).
    pub fn encode(&mut self, g: &GripEstimate) -> Frame {
        let ([mu, sigma], mu_finite) = finite_or_zero([g.mu, g.mu_sigma]);
        let ([utilisation], u_finite) = finite_or_zero([g.utilisation]);
        let valid = g.valid && mu_finite && u_finite;
        self.0.encode([
            mu,
            sigma,
            utilisation,
            f64::from(u8::from(valid)),
            f64::from(g.status),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::grip::status;

    fn grip(mu: f64, mu_sigma: f64, utilisation: f64, valid: bool, status: u8) -> GripEstimate {
        GripEstimate {
            mu,
            mu_sigma,
            utilisation,
            valid,
            status,
            fresh: true,
        }
    }

    /// MU, MU_SIGMA, UTILISATION, VALID, STATUS, COUNTER of a GRIP frame, by our own
    /// DBC decoder; and whether its CRC is right.
    fn decode(db: &Database, f: &Frame) -> ([f64; 6], bool) {
        let m = db.message_by_name("GRIP").unwrap();
        assert_eq!(f.id(), m.id);
        let d = f.data();
        let v = [
            "MU",
            "MU_SIGMA",
            "UTILISATION",
            "VALID",
            "STATUS",
            "COUNTER",
        ]
        .map(|s| m.signal(s).unwrap().decode(d).unwrap());
        let crc = m.signal("CRC").unwrap().decode(d).unwrap();
        let p = Protection::find(m, "COUNTER", "CRC").unwrap();
        (v, p.expected(m, d) == Some(crc as u64))
    }

    #[test]
    fn a_grip_frame_decodes_to_its_estimate_within_one_step() {
        let db = crate::assets::sideslip_db();
        let mut e = GripEncoder::new(&db, "GRIP").unwrap();
        let f = e.encode(&grip(0.8137, 0.0423, 0.6611, true, 0));
        assert_eq!(f.id().raw(), 0x2B1);
        assert_eq!(f.len(), 8);
        let (v, crc_ok) = decode(&db, &f);
        assert!(crc_ok);
        assert!((v[0] - 0.8137).abs() <= 0.002, "{v:?}");
        assert!((v[1] - 0.0423).abs() <= 0.001, "{v:?}");
        assert!((v[2] - 0.6611).abs() <= 0.005, "{v:?}");
        assert_eq!(&v[3..], &[1.0, 0.0, 0.0]);
        // Status bits go out as they are; VALID follows the estimate.
        let s = status::UNOBSERVABLE | status::LOW_SPEED;
        let (v, _) = decode(&db, &e.encode(&grip(1.1, 0.3, 0.2, false, s)));
        assert_eq!(v[3], 0.0);
        assert_eq!(v[4], f64::from(s));
        assert_eq!(v[5], 1.0);
        // Beyond the ranges: clamped, not wrapped.
        let close =
            |v: &[f64], want: [f64; 4]| v.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9);
        let (v, _) = decode(&db, &e.encode(&grip(3.0, 2.0, 9.0, true, 0)));
        assert!(close(&v, [2.046, 1.023, 1.275, 1.0]), "{v:?}");
        let (v, _) = decode(&db, &e.encode(&grip(-0.5, -1.0, -2.0, true, 0)));
        assert!(close(&v, [0.0, 0.0, 0.0, 1.0]), "{v:?}");
    }

    #[test]
    fn a_grip_value_that_is_not_a_number_goes_out_as_zero_with_valid_clear() {
        let db = crate::assets::sideslip_db();
        let mut e = GripEncoder::new(&db, "GRIP").unwrap();
        for (mu, sigma, u, want) in [
            (f64::NAN, 0.05, 0.5, [0.0, 0.0, 0.5]),
            (0.9, f64::NAN, 0.5, [0.0, 0.0, 0.5]),
            (0.9, f64::INFINITY, 0.5, [0.0, 0.0, 0.5]),
            (0.9, 0.05, f64::NAN, [0.9, 0.05, 0.0]),
        ] {
            let (v, crc_ok) = decode(&db, &e.encode(&grip(mu, sigma, u, true, 0)));
            assert!(crc_ok);
            for k in 0..3 {
                assert!((v[k] - want[k]).abs() < 1e-9, "{mu} {sigma} {u}: {v:?}");
            }
            assert_eq!(v[3], 0.0, "{mu} {sigma} {u}: VALID");
        }
    }

    #[test]
    fn the_grip_counter_rolls_over_and_goes_on_across_a_new_encoder() {
        let db = crate::assets::sideslip_db();
        let mut e = GripEncoder::new(&db, "GRIP").unwrap();
        let g = grip(0.5, 0.05, 0.5, true, 0);
        let counters: Vec<f64> = (0..20)
            .map(|_| {
                let (v, crc_ok) = decode(&db, &e.encode(&g));
                assert!(crc_ok);
                v[5]
            })
            .collect();
        let want: Vec<f64> = (0..20).map(|k| f64::from(k % 16)).collect();
        assert_eq!(counters, want);
        let mut reloaded = GripEncoder::new(&db, "GRIP").unwrap();
        reloaded.continue_from(&e);
        assert_eq!(decode(&db, &reloaded.encode(&g)).0[5], 4.0);
    }

    #[test]
    fn a_grip_message_without_its_signals_or_not_in_the_dbc_is_an_error_naming_it() {
        let db = crate::assets::sideslip_db();
        let e = GripEncoder::new(&db, "GRIPX").unwrap_err();
        assert_eq!(e.to_string(), "output message GRIPX is not in the DBC");
        let e = GripEncoder::new(&db, "SIDESLIP").unwrap_err();
        assert_eq!(e.to_string(), "output message SIDESLIP has no signal MU");
    }
}
