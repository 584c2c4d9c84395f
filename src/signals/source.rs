//! Where one quantity comes from (a DBC signal, a measurement-file column, or both),
//! how it converts to SI units, and how its source says it is not valid.

use serde::{Deserialize, Serialize};

/// Where one quantity comes from: a DBC signal on the bus, a column of the car's
/// measurement files (CSV exports), or both.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalSource {
    /// `MESSAGE.SIGNAL` as named in the DBC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    /// Column header in measurement files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub column: Option<String>,
    /// SI value = physical value (DBC or column) × factor + offset.
    #[serde(default = "one")]
    pub factor: f64,
    /// See `factor`.
    #[serde(default)]
    pub offset: f64,
    /// Older than this, the value is stale, ms.
    #[serde(default = "default_timeout")]
    pub timeout_ms: f64,
    /// Sign of a sign-magnitude pair: a one-bit `MESSAGE.SIGNAL` of the value's message,
    /// 1 = negative (VW's `Yaw_Rate_Sign`, `LWI_VZ_Lenkradwinkel`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sign: Option<String>,
    /// A signal of the same message added to the value before factor and offset: the
    /// fine part of a coarse/fine pair (Toyota's `STEER_FRACTION`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plus: Option<String>,
    /// The source ECU's quality/status signal and its valid raw values.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
    /// Raw values (or value-table labels) that mean "signal not available".
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_available: Vec<NotAvailable>,
    /// A first-order low-pass at this corner frequency on every sample, Hz: for raw
    /// signals noisier than the car's ECUs usually send (an unfiltered, vibrating
    /// accelerometer). Training, replay and the daemon all read through it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowpass_hz: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn default_timeout() -> f64 {
    DEFAULT_TIMEOUT_MS
}

impl SignalSource {
    /// `signal` × `factor`, with the default timeout and nothing else.
    pub fn new(signal: &str, factor: f64) -> SignalSource {
        SignalSource {
            signal: Some(signal.to_owned()),
            column: None,
            factor,
            offset: 0.0,
            timeout_ms: DEFAULT_TIMEOUT_MS,
            sign: None,
            plus: None,
            quality: None,
            not_available: Vec::new(),
            lowpass_hz: None,
        }
    }
}

/// Staleness timeout of the default map: five periods of a 100 Hz signal.
pub const DEFAULT_TIMEOUT_MS: f64 = 50.0;

/// The source ECU's own verdict on a value: a status signal of the same message and the
/// raw values of it that mean "valid" (e.g. Hyundai's `IMU_YawSigSta`, valid = [0]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quality {
    /// `MESSAGE.SIGNAL`, in the value's message.
    pub signal: String,
    /// Raw values that mean the value is valid; any other makes it invalid.
    pub valid: Vec<u64>,
}

/// A raw value that means "signal not available": the number, or its label in the
/// DBC's value table (`VAL_`), such as VW's "Init" and "Fehler".
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NotAvailable {
    /// The raw value.
    Raw(i64),
    /// A value-table label of the signal.
    Label(String),
}
