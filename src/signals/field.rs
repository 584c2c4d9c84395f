//! One mapped quantity resolved against its DBC message: where its value, its sign, its
//! fine part and its source's quality sit, and which raw values mean "not available".
//! The assembler reads frames through it and the simulator writes a car's frames
//! through it, so both sides of the bus use the same conversion.

use crate::can::dbc::{EncodeError, Raw};
use crate::can::{Database, Message, Signal};

use super::error::MapError;
use super::quantity::Quantity;
use super::source::{NotAvailable, Quality, SignalSource};

/// What a frame says about a quantity.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum FieldValue {
    /// A value in SI units.
    Value(f64),
    /// The quality signal says the source is not valid (failure, initialising).
    Invalid,
    /// The raw value is one that means "not available".
    NotAvailable,
    /// The value is NaN or infinite after scaling (or the payload is too short).
    NotFinite,
    /// A multiplexed signal not on this page.
    Absent,
}

/// A quantity's signals, resolved to indices in its message.
#[derive(Clone, Debug, PartialEq)]
pub struct BusField {
    /// The quantity.
    pub quantity: Quantity,
    /// Value signal.
    pub signal: usize,
    /// One-bit sign signal (1 = negative).
    pub sign: Option<usize>,
    /// Signal added to the value (fine part).
    pub plus: Option<usize>,
    /// Quality signal and its valid raw values.
    pub quality: Option<(usize, Vec<u64>)>,
    /// Raw values of `signal` meaning "not available".
    pub not_available: Vec<i64>,
    /// SI value = physical × factor + offset.
    pub factor: f64,
    /// See `factor`.
    pub offset: f64,
}

fn raw_int(r: Raw) -> Option<i64> {
    match r {
        Raw::Unsigned(v) => i64::try_from(v).ok(),
        Raw::Signed(v) => Some(v),
        Raw::Float(_) => None,
    }
}

impl BusField {
    /// Resolves `source` (the map's entry for `quantity`, key `key`) against `db`.
    pub fn resolve<'a>(
        key: &str,
        quantity: Quantity,
        source: &SignalSource,
        db: &'a Database,
    ) -> Result<(&'a Message, BusField), Vec<MapError>> {
        let signal = source.signal.as_deref().ok_or_else(|| {
            vec![MapError::Invalid {
                key: key.into(),
                problem: "no bus signal mapped".into(),
            }]
        })?;
        let (message, idx) = lookup(key, signal, db).map_err(|e| vec![e])?;
        let mut problems = Vec::new();
        let mut companion = Companions {
            key,
            db,
            message,
            problems: &mut problems,
        };
        let sign = source.sign.as_deref().and_then(|s| companion.sign(s));
        let plus = source
            .plus
            .as_deref()
            .and_then(|s| companion.find("plus", s));
        let quality = source.quality.as_ref().and_then(|q| companion.quality(q));
        let sig = &message.signals[idx];
        let not_available =
            not_available_raws(key, signal, sig, &source.not_available, &mut problems);
        if !problems.is_empty() {
            return Err(problems);
        }
        Ok((
            message,
            BusField {
                quantity,
                signal: idx,
                sign,
                plus,
                quality,
                not_available,
                factor: source.factor,
                offset: source.offset,
            },
        ))
    }

    /// Every signal index the field reads.
    pub fn signals(&self) -> impl Iterator<Item = usize> + '_ {
        std::iter::once(self.signal)
            .chain(self.sign)
            .chain(self.plus)
            .chain(self.quality.as_ref().map(|q| q.0))
    }

    /// The quantity in `data`, a frame of `message`.
    #[inline]
    pub fn read(&self, message: &Message, data: &[u8]) -> FieldValue {
        if !message.is_active(self.signal, data) {
            return FieldValue::Absent;
        }
        if let Some((qi, valid)) = &self.quality {
            match message.signals[*qi].layout.extract(data) {
                Some(q) if valid.contains(&q) => {}
                _ => return FieldValue::Invalid,
            }
        }
        let sig = &message.signals[self.signal];
        let Some(raw) = sig.decode_raw(data) else {
            return FieldValue::NotFinite;
        };
        if !self.not_available.is_empty()
            && raw_int(raw).is_some_and(|r| self.not_available.contains(&r))
        {
            return FieldValue::NotAvailable;
        }
        let mut v = sig.scale(raw);
        if let Some(pi) = self.plus {
            match message.signals[pi].decode(data) {
                Some(p) => v += p,
                None => return FieldValue::NotFinite,
            }
        }
        if let Some(si) = self.sign {
            match message.signals[si].layout.extract(data) {
                Some(1) => v = -v,
                Some(_) => {}
                None => return FieldValue::NotFinite,
            }
        }
        let v = v * self.factor + self.offset;
        if v.is_finite() {
            FieldValue::Value(v)
        } else {
            FieldValue::NotFinite
        }
    }

    /// Writes `si` (SI units) into `data` as the car's ECU would: sign and magnitude,
    /// coarse value and fine remainder, and a valid quality value. Clamped only to what
    /// the bits hold.
    pub fn write(&self, message: &Message, data: &mut [u8], si: f64) -> Result<(), EncodeError> {
        let mut phys = (si - self.offset) / self.factor;
        if let Some(si) = self.sign {
            message.signals[si]
                .layout
                .insert(data, u64::from(phys < 0.0));
            phys = phys.abs();
        }
        let sig = &message.signals[self.signal];
        sig.encode_in_bits(data, phys)?;
        if let Some(pi) = self.plus {
            let coarse = sig.decode(data).unwrap_or(0.0);
            message.signals[pi].encode_in_bits(data, phys - coarse)?;
        }
        if let Some((qi, valid)) = &self.quality {
            message.signals[*qi].layout.insert(data, valid[0]);
        }
        Ok(())
    }
}

/// The signals beside a value in its own message (sign, fine part, quality), resolved
/// with every problem collected.
struct Companions<'a, 'p> {
    key: &'a str,
    db: &'a Database,
    message: &'a Message,
    problems: &'p mut Vec<MapError>,
}

impl Companions<'_, '_> {
    /// `name`'s index in the value's message; a signal of another message is a problem,
    /// since a companion must describe the same sample.
    fn find(&mut self, sub: &str, name: &str) -> Option<usize> {
        let k = format!("{}.{sub}", self.key);
        match lookup(&k, name, self.db) {
            Ok((m, i)) if m.id == self.message.id => Some(i),
            Ok((m, _)) => {
                self.problems.push(MapError::Invalid {
                    key: k,
                    problem: format!(
                        "{name} is in message {}, not in {} with the value",
                        m.name, self.message.name
                    ),
                });
                None
            }
            Err(e) => {
                self.problems.push(e);
                None
            }
        }
    }

    /// A sign signal: one bit.
    fn sign(&mut self, name: &str) -> Option<usize> {
        let si = self.find("sign", name)?;
        let bits = self.message.signals[si].layout.size();
        if bits != 1 {
            self.problems.push(MapError::Invalid {
                key: format!("{}.sign", self.key),
                problem: format!(
                    "a sign signal must be one bit; {} is {bits} bits",
                    self.message.signals[si].name
                ),
            });
        }
        Some(si)
    }

    /// A quality signal and its valid raw values (at least one).
    fn quality(&mut self, q: &Quality) -> Option<(usize, Vec<u64>)> {
        if q.valid.is_empty() {
            self.problems.push(MapError::Invalid {
                key: format!("{}.quality.valid", self.key),
                problem: "lists no valid value: every frame would be invalid".into(),
            });
        }
        self.find("quality", &q.signal)
            .map(|i| (i, q.valid.clone()))
    }
}

/// The raw values of `sig` that mean "not available": numbers as given, labels looked
/// up in the DBC's value table.
fn not_available_raws(
    key: &str,
    signal: &str,
    sig: &Signal,
    listed: &[NotAvailable],
    problems: &mut Vec<MapError>,
) -> Vec<i64> {
    let mut raws = Vec::new();
    for na in listed {
        match na {
            NotAvailable::Raw(v) => raws.push(*v),
            NotAvailable::Label(label) => match sig.choices.iter().find(|(_, l)| l == label) {
                Some((v, _)) => raws.push(*v),
                None => problems.push(MapError::Invalid {
                    key: format!("{key}.not_available"),
                    problem: format!(
                        "{signal} has no value labelled {label:?} in the DBC's value table{}",
                        if sig.choices.is_empty() {
                            " (it has none)".to_string()
                        } else {
                            format!(
                                " (its labels: {})",
                                sig.choices
                                    .iter()
                                    .map(|(v, l)| format!("{v} {l:?}"))
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            )
                        }
                    ),
                }),
            },
        }
    }
    raws
}

/// `MESSAGE.SIGNAL` in `db`.
pub fn lookup<'a>(
    key: &str,
    signal: &str,
    db: &'a Database,
) -> Result<(&'a Message, usize), MapError> {
    let (m, sig) = signal.split_once('.').ok_or_else(|| MapError::Malformed {
        key: key.to_owned(),
        signal: signal.to_owned(),
    })?;
    let message = db.message_by_name(m).ok_or_else(|| MapError::NoMessage {
        key: key.to_owned(),
        message: m.to_owned(),
    })?;
    let idx = message
        .signal_index(sig)
        .ok_or_else(|| MapError::NoSignal {
            key: key.to_owned(),
            message: m.to_owned(),
            signal: sig.to_owned(),
        })?;
    Ok((message, idx))
}
