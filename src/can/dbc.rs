//! DBC files loaded at run time, and the signal codec built from them.
//!
//! Parsing is can-dbc's; the codec is ours because no well-kept crate decodes a runtime
//! DBC correctly (Motorola layouts, float signals, multiplexing). Every signal's bit
//! window is computed once at load time ([`BitLayout`]), so decoding a frame is a
//! table lookup plus a few shifts.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rustc_hash::FxHashMap;

use super::bits::{BitLayout, ByteOrder, LayoutError};
use super::frame::{CanId, MAX_DATA_LEN};

/// A DBC that cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    /// The file cannot be read.
    #[error("{path}: cannot read DBC: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The text is not DBC syntax (the message names line and column).
    #[error("{path}: not a valid DBC: {message}")]
    Syntax {
        /// File.
        path: PathBuf,
        /// can-dbc's description, with line and column.
        message: String,
    },
    /// Two DBC files of one list define the same message ID or name.
    #[error(
        "{second}: message {message} ({id}) is also defined in {first}: expected each message in one DBC of the list"
    )]
    Conflict {
        /// The file that defined it first.
        first: PathBuf,
        /// The file that defines it again.
        second: PathBuf,
        /// Message name.
        message: String,
        /// Its ID.
        id: String,
    },
    /// A signal whose bits cannot exist.
    #[error("{path}: message {message} signal {signal}: {source}")]
    Layout {
        /// File.
        path: PathBuf,
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
        /// What is wrong.
        source: LayoutError,
    },
    /// Float signals must be 32 or 64 bits.
    #[error(
        "{path}: message {message} signal {signal}: SIG_VALTYPE_ says {kind} but the signal has {size} bits"
    )]
    FloatSize {
        /// File.
        path: PathBuf,
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
        /// "float" or "double".
        kind: &'static str,
        /// Size in bits.
        size: u64,
    },
    /// A message identifier that does not fit 29 bits.
    #[error("{path}: message {message}: identifier {id:#X} does not fit 29 bits")]
    BadId {
        /// File.
        path: PathBuf,
        /// Message name.
        message: String,
        /// The identifier as written.
        id: u64,
    },
}

/// How a signal's raw bits become a number.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum ValueKind {
    /// Unsigned integer.
    Unsigned,
    /// Two's complement integer.
    Signed,
    /// IEEE 754 single precision (32 bits).
    Float32,
    /// IEEE 754 double precision (64 bits).
    Float64,
}

/// When a multiplexed signal is present.
#[derive(Clone, Debug, PartialEq)]
pub enum Mux {
    /// Always present.
    Always,
    /// Never present: a multiplexed signal (`mN`) in a message that defines no
    /// multiplexer switch (`M`). cantools leaves such signals out, and so do we.
    Never,
    /// Present when signal `switch` (index in the message) is present and its raw value
    /// lies in one of the inclusive ranges.
    When {
        /// Index of the multiplexer switch signal.
        switch: usize,
        /// Inclusive raw-value ranges.
        ranges: Vec<(u64, u64)>,
    },
}

/// One decoded signal definition.
#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    /// Name as in the DBC.
    pub name: String,
    /// Bit position.
    pub layout: BitLayout,
    /// Integer or float, signed or not.
    pub kind: ValueKind,
    /// physical = raw × factor + offset.
    pub factor: f64,
    /// physical = raw × factor + offset.
    pub offset: f64,
    /// Physical minimum (with `max`, `[0|0]` means unbounded).
    pub min: f64,
    /// Physical maximum.
    pub max: f64,
    /// Unit string.
    pub unit: String,
    /// Presence condition.
    pub mux: Mux,
    /// Value table (raw value → text), kept for display.
    pub choices: Vec<(i64, String)>,
}

/// A raw signal value, before scaling.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Raw {
    /// Unsigned integer bits.
    Unsigned(u64),
    /// Sign-extended integer.
    Signed(i64),
    /// Float (from f32 or f64 bits).
    Float(f64),
}

impl Raw {
    fn as_f64(self) -> f64 {
        match self {
            Raw::Unsigned(v) => v as f64,
            Raw::Signed(v) => v as f64,
            Raw::Float(v) => v,
        }
    }
}

/// Why a value could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// NaN or infinite input.
    #[error("signal {0}: value is not finite")]
    NotFinite(String),
    /// The payload buffer is shorter than the signal needs.
    #[error("signal {signal}: needs {needed} bytes, buffer has {len}")]
    BufferTooShort {
        /// Signal name.
        signal: String,
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        len: usize,
    },
}

impl Signal {
    /// The raw value in `data`, `None` when the payload is too short.
    #[inline]
    pub fn decode_raw(&self, data: &[u8]) -> Option<Raw> {
        let bits = self.layout.extract(data)?;
        Some(match self.kind {
            ValueKind::Unsigned => Raw::Unsigned(bits),
            ValueKind::Signed => {
                let size = self.layout.size();
                let v = if size < 64 && bits & (1 << (size - 1)) != 0 {
                    (bits | (u64::MAX << size)) as i64
                } else {
                    bits as i64
                };
                Raw::Signed(v)
            }
            ValueKind::Float32 => Raw::Float(f64::from(f32::from_bits(bits as u32))),
            ValueKind::Float64 => Raw::Float(f64::from_bits(bits)),
        })
    }

    /// Raw to physical: raw × factor + offset.
    #[inline]
    pub fn scale(&self, raw: Raw) -> f64 {
        raw.as_f64() * self.factor + self.offset
    }

    /// The physical value in `data`, `None` when the payload is too short.
    #[inline]
    pub fn decode(&self, data: &[u8]) -> Option<f64> {
        self.decode_raw(data).map(|r| self.scale(r))
    }

    /// True when the physical value equals the raw integer (factor 1, offset 0, integer),
    /// so it can be shown exactly even beyond 2^53.
    pub fn is_identity_integer(&self) -> bool {
        self.factor == 1.0
            && self.offset == 0.0
            && matches!(self.kind, ValueKind::Unsigned | ValueKind::Signed)
    }

    /// The value-table text for a raw value, if any.
    pub fn choice(&self, raw: Raw) -> Option<&str> {
        let key = match raw {
            Raw::Unsigned(v) => i64::try_from(v).ok()?,
            Raw::Signed(v) => v,
            Raw::Float(_) => return None,
        };
        self.choices
            .iter()
            .find(|(v, _)| *v == key)
            .map(|(_, s)| s.as_str())
    }

    /// Writes a physical value, clamped to the DBC's [min|max] (unless `[0|0]`) and to
    /// what the bits can hold; integers are rounded to the nearest raw step.
    pub fn encode(&self, data: &mut [u8], physical: f64) -> Result<(), EncodeError> {
        let mut v = physical;
        if !(self.min == 0.0 && self.max == 0.0) && self.min <= self.max {
            v = v.clamp(self.min, self.max);
        }
        self.encode_in_bits(data, v)
    }

    /// Writes a physical value clamped only to what the bits can hold. Production DBCs
    /// often give [min|max] in raw units or not at all (opendbc's `[0|255]` on a signal
    /// with offset −18.9), so the simulator writes a car's signals this way, as an ECU
    /// would.
    pub fn encode_in_bits(&self, data: &mut [u8], physical: f64) -> Result<(), EncodeError> {
        if !physical.is_finite() {
            return Err(EncodeError::NotFinite(self.name.clone()));
        }
        let v = physical;
        let scaled = (v - self.offset) / self.factor;
        let size = self.layout.size();
        let bits = match self.kind {
            ValueKind::Unsigned => {
                let max = if size == 64 {
                    u64::MAX as f64
                } else {
                    ((1u64 << size) - 1) as f64
                };
                let r = scaled.round().clamp(0.0, max);
                if r >= u64::MAX as f64 {
                    u64::MAX
                } else {
                    r as u64
                }
            }
            ValueKind::Signed => {
                let (lo, hi) = if size == 64 {
                    (i64::MIN as f64, i64::MAX as f64)
                } else {
                    (
                        -((1i64 << (size - 1)) as f64),
                        ((1i64 << (size - 1)) - 1) as f64,
                    )
                };
                (scaled.round().clamp(lo, hi) as i64) as u64
            }
            ValueKind::Float32 => u64::from((scaled as f32).to_bits()),
            ValueKind::Float64 => scaled.to_bits(),
        };
        let len = data.len();
        self.layout
            .insert(data, bits)
            .ok_or_else(|| EncodeError::BufferTooShort {
                signal: self.name.clone(),
                needed: self.layout.bytes_needed(),
                len,
            })
    }
}

/// One message definition.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Identifier.
    pub id: CanId,
    /// Name as in the DBC.
    pub name: String,
    /// Payload length in bytes (over 8 for CAN FD).
    pub size: usize,
    /// Signals, in DBC order.
    pub signals: Vec<Signal>,
}

impl Message {
    /// Index of a signal by name.
    pub fn signal_index(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }

    /// A signal by name.
    pub fn signal(&self, name: &str) -> Option<&Signal> {
        self.signals.iter().find(|s| s.name == name)
    }

    /// True when signal `idx` is present in `data`: its multiplexer chain selects it
    /// (cantools semantics: only the active multiplexer value's signals are decoded).
    pub fn is_active(&self, idx: usize, data: &[u8]) -> bool {
        self.is_active_depth(idx, data, 0)
    }

    fn is_active_depth(&self, idx: usize, data: &[u8], depth: usize) -> bool {
        match &self.signals[idx].mux {
            Mux::Always => true,
            Mux::Never => false,
            Mux::When { switch, ranges } => {
                // A cycle of switches is malformed; treat as absent instead of recursing forever.
                if depth > self.signals.len() || !self.is_active_depth(*switch, data, depth + 1) {
                    return false;
                }
                match self.signals[*switch].layout.extract(data) {
                    Some(v) => ranges.iter().any(|(lo, hi)| (*lo..=*hi).contains(&v)),
                    None => false,
                }
            }
        }
    }

    /// Every signal present in `data` as (index, signal, raw value): multiplexing
    /// applied, signals beyond a short payload left out.
    pub fn decode_iter<'a>(
        &'a self,
        data: &'a [u8],
    ) -> impl Iterator<Item = (usize, &'a Signal, Raw)> + 'a {
        self.signals.iter().enumerate().filter_map(move |(i, s)| {
            if !self.is_active(i, data) {
                return None;
            }
            s.decode_raw(data).map(|raw| (i, s, raw))
        })
    }

    /// Calls `f(index, signal, raw)` for every signal [`decode_iter`](Self::decode_iter) yields.
    pub fn decode_each(&self, data: &[u8], mut f: impl FnMut(usize, &Signal, Raw)) {
        for (i, s, raw) in self.decode_iter(data) {
            f(i, s, raw);
        }
    }

    /// A zeroed payload of the message's size.
    pub fn zeroed(&self) -> Vec<u8> {
        vec![0; self.size]
    }
}

/// A loaded DBC: messages by identifier.
#[derive(Clone, Debug, PartialEq)]
pub struct Database {
    /// The file it came from (for messages).
    pub path: PathBuf,
    messages: Vec<Message>,
    by_id: FxHashMap<CanId, usize>,
}

impl Database {
    /// Loads and compiles a DBC file. Non-UTF-8 files are read as Windows-1252, the
    /// encoding DBC editors write.
    pub fn load(path: impl AsRef<Path>) -> Result<Database, DbcError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| DbcError::Io {
            path: path.to_owned(),
            source,
        })?;
        let text = match String::from_utf8(bytes) {
            Ok(s) => s,
            Err(e) => can_dbc::decode_cp1252(e.as_bytes())
                .map(|c| c.into_owned())
                .unwrap_or_else(|| String::from_utf8_lossy(e.as_bytes()).into_owned()),
        };
        Self::parse(&text, path)
    }

    /// Compiles DBC text; `path` is used in error messages only.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Database, DbcError> {
        let path = path.as_ref().to_owned();
        let fixed = flag_wide_standard_ids(text);
        let dbc = can_dbc::Dbc::try_from(fixed.as_str()).map_err(|e| DbcError::Syntax {
            path: path.clone(),
            message: e.to_string(),
        })?;
        build(&dbc, path)
    }

    /// The messages of several DBC files as one database (a car's own DBC plus the one
    /// holding the output message); a message ID or name defined twice is an error.
    pub fn merge(parts: Vec<Database>) -> Result<Database, DbcError> {
        let mut it = parts.into_iter();
        let Some(mut out) = it.next() else {
            return Ok(Database::empty());
        };
        let mut origin: Vec<PathBuf> = vec![out.path.clone(); out.messages.len()];
        let mut names: Vec<PathBuf> = vec![out.path.clone()];
        for part in it {
            for m in part.messages {
                if let Some(i) = out
                    .messages
                    .iter()
                    .position(|o| o.id == m.id || o.name == m.name)
                {
                    return Err(DbcError::Conflict {
                        first: origin[i].clone(),
                        second: part.path.clone(),
                        message: m.name.clone(),
                        id: format!("{:?}", m.id),
                    });
                }
                out.by_id.insert(m.id, out.messages.len());
                origin.push(part.path.clone());
                out.messages.push(m);
            }
            names.push(part.path);
        }
        out.path = PathBuf::from(
            names
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" + "),
        );
        Ok(out)
    }

    /// A database without messages (a car profile for measurement files only).
    pub fn empty() -> Database {
        Database {
            path: PathBuf::from("(no DBC)"),
            messages: Vec::new(),
            by_id: FxHashMap::default(),
        }
    }

    /// All messages, in DBC order.
    pub fn messages(&self) -> &[Message] {
        &self.messages
    }

    /// The message with this identifier.
    #[inline]
    pub fn message(&self, id: CanId) -> Option<&Message> {
        self.by_id.get(&id).map(|&i| &self.messages[i])
    }

    /// The message with this name.
    pub fn message_by_name(&self, name: &str) -> Option<&Message> {
        self.messages.iter().find(|m| m.name == name)
    }
}

/// can-dbc keeps only 16 bits of a `BO_` identifier above 0x7FF that lacks the extended
/// flag (bit 31). Real DBCs (opendbc) write 29-bit IDs that way, so such identifiers are
/// given the flag here, in every statement that names a message, before parsing. The
/// rewrite keeps line numbers, so syntax errors still point at the right line.
fn flag_wide_standard_ids(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    for line in text.split_inclusive('\n') {
        out.push_str(&flag_line(line));
    }
    out
}

fn flag_line(line: &str) -> std::borrow::Cow<'_, str> {
    let trimmed = line.trim_start();
    let tokens: Vec<&str> = trimmed.split_whitespace().take(4).collect();
    let id_token = match tokens.as_slice() {
        [
            "BO_" | "BO_TX_BU_" | "SG_MUL_VAL_" | "SIG_VALTYPE_" | "VAL_",
            id,
            ..,
        ] => Some(*id),
        ["CM_", "BO_" | "SG_", id, ..] => Some(*id),
        ["BA_", _, "BO_" | "SG_", id, ..] => Some(*id),
        _ => None,
    };
    let Some(tok) = id_token else {
        return line.into();
    };
    let digits: &str = tok.trim_end_matches(|c: char| !c.is_ascii_digit());
    let Ok(id) = digits.parse::<u64>() else {
        return line.into();
    };
    if id <= u64::from(CanId::MAX_STANDARD) || id & (1 << 31) != 0 {
        return line.into();
    }
    // Replace the first occurrence of the token (at its position) with the flagged ID.
    let start = line.len() - trimmed.len() + trimmed.find(tok).unwrap_or(0);
    let mut s = String::with_capacity(line.len() + 4);
    s.push_str(&line[..start]);
    s.push_str(&(id | (1 << 31)).to_string());
    s.push_str(&line[start + digits.len()..]);
    s.into()
}

fn convert_id(id: can_dbc::MessageId) -> Option<CanId> {
    match id {
        can_dbc::MessageId::Standard(v) => CanId::standard(u32::from(v)),
        can_dbc::MessageId::Extended(v) => CanId::extended(v),
    }
}

fn numeric(v: &can_dbc::NumericValue) -> f64 {
    match v {
        can_dbc::NumericValue::Uint(u) => *u as f64,
        can_dbc::NumericValue::Int(i) => *i as f64,
        can_dbc::NumericValue::Double(d) => *d,
    }
}

fn build(dbc: &can_dbc::Dbc, path: PathBuf) -> Result<Database, DbcError> {
    let mut float_kinds: HashMap<(can_dbc::MessageId, &str), ValueKind> = HashMap::new();
    for e in &dbc.signal_extended_value_type_list {
        let kind = match e.signal_extended_value_type {
            can_dbc::SignalExtendedValueType::SignedOrUnsignedInteger => continue,
            can_dbc::SignalExtendedValueType::IEEEfloat32Bit => ValueKind::Float32,
            can_dbc::SignalExtendedValueType::IEEEdouble64bit => ValueKind::Float64,
        };
        float_kinds.insert((e.message_id, e.signal_name.as_str()), kind);
    }
    let mut choices: HashMap<(can_dbc::MessageId, &str), Vec<(i64, String)>> = HashMap::new();
    for vd in &dbc.value_descriptions {
        if let can_dbc::ValueDescription::Signal {
            message_id,
            name,
            value_descriptions,
        } = vd
        {
            choices.insert(
                (*message_id, name.as_str()),
                value_descriptions
                    .iter()
                    .map(|d| (d.id, d.description.clone()))
                    .collect(),
            );
        }
    }
    // (message, signal) -> (switch signal, inclusive raw ranges)
    type ExtMux<'a> = HashMap<(can_dbc::MessageId, &'a str), (&'a str, Vec<(u64, u64)>)>;
    let mut ext_mux: ExtMux = HashMap::new();
    for em in &dbc.extended_multiplex {
        let entry = ext_mux
            .entry((em.message_id, em.signal_name.as_str()))
            .or_insert((em.multiplexor_signal_name.as_str(), Vec::new()));
        entry
            .1
            .extend(em.mappings.iter().map(|m| (m.min_value, m.max_value)));
    }

    let mut messages = Vec::with_capacity(dbc.messages.len());
    let mut by_id = FxHashMap::default();
    for m in &dbc.messages {
        // VECTOR__INDEPENDENT_SIG_MSG is a container for unplaced signals, not a frame.
        if m.name == "VECTOR__INDEPENDENT_SIG_MSG" {
            continue;
        }
        let id = convert_id(m.id).ok_or_else(|| DbcError::BadId {
            path: path.clone(),
            message: m.name.clone(),
            id: u64::from(m.id.raw()),
        })?;
        let plain_switch = m
            .signals
            .iter()
            .position(|s| {
                matches!(
                    s.multiplexer_indicator,
                    can_dbc::MultiplexIndicator::Multiplexor
                )
            })
            .or_else(|| {
                m.signals.iter().position(|s| {
                    matches!(
                        s.multiplexer_indicator,
                        can_dbc::MultiplexIndicator::MultiplexorAndMultiplexedSignal(_)
                    )
                })
            });
        let mut signals = Vec::with_capacity(m.signals.len());
        for s in &m.signals {
            let order = match s.byte_order {
                can_dbc::ByteOrder::LittleEndian => ByteOrder::LittleEndian,
                can_dbc::ByteOrder::BigEndian => ByteOrder::BigEndian,
            };
            let layout =
                BitLayout::new(s.start_bit, s.size, order).map_err(|source| DbcError::Layout {
                    path: path.clone(),
                    message: m.name.clone(),
                    signal: s.name.clone(),
                    source,
                })?;
            let kind = match float_kinds.get(&(m.id, s.name.as_str())) {
                Some(k) => {
                    let (want, name) = match k {
                        ValueKind::Float32 => (32, "float"),
                        _ => (64, "double"),
                    };
                    if s.size != want {
                        return Err(DbcError::FloatSize {
                            path: path.clone(),
                            message: m.name.clone(),
                            signal: s.name.clone(),
                            kind: name,
                            size: s.size,
                        });
                    }
                    *k
                }
                None => match s.value_type {
                    can_dbc::ValueType::Signed => ValueKind::Signed,
                    can_dbc::ValueType::Unsigned => ValueKind::Unsigned,
                },
            };
            let is_switch = |i: usize| {
                matches!(
                    m.signals[i].multiplexer_indicator,
                    can_dbc::MultiplexIndicator::Multiplexor
                        | can_dbc::MultiplexIndicator::MultiplexorAndMultiplexedSignal(_)
                )
            };
            let multiplexed = match s.multiplexer_indicator {
                can_dbc::MultiplexIndicator::MultiplexedSignal(v)
                | can_dbc::MultiplexIndicator::MultiplexorAndMultiplexedSignal(v) => Some(v),
                _ => None,
            };
            // SG_MUL_VAL_ names the switch explicitly (extended multiplexing); it counts
            // only when that signal really is a switch, as in cantools.
            let explicit = ext_mux
                .get(&(m.id, s.name.as_str()))
                .and_then(|(name, ranges)| {
                    m.signals
                        .iter()
                        .position(|x| x.name == *name)
                        .filter(|&i| is_switch(i))
                        .map(|i| (i, ranges.clone()))
                });
            let mux = match (multiplexed, explicit, plain_switch) {
                (None, _, _) => Mux::Always,
                (Some(_), Some((switch, ranges)), _) => Mux::When { switch, ranges },
                (Some(v), None, Some(switch)) if m.signals[switch].name != s.name => Mux::When {
                    switch,
                    ranges: vec![(v, v)],
                },
                (Some(_), None, _) => Mux::Never,
            };
            signals.push(Signal {
                name: s.name.clone(),
                layout,
                kind,
                factor: s.factor,
                offset: s.offset,
                min: numeric(&s.min),
                max: numeric(&s.max),
                unit: s.unit.clone(),
                mux,
                choices: choices
                    .get(&(m.id, s.name.as_str()))
                    .cloned()
                    .unwrap_or_default(),
            });
        }
        let size = (m.size as usize).min(MAX_DATA_LEN);
        // A later definition of the same identifier wins, as in cantools' lookup by frame id.
        by_id.insert(id, messages.len());
        messages.push(Message {
            id,
            name: m.name.clone(),
            size,
            signals,
        });
    }
    Ok(Database {
        path,
        messages,
        by_id,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = r#"VERSION ""
NS_ :
BS_:
BU_: ECU
BO_ 291 TEST: 8 ECU
 SG_ INTEL_U : 0|12@1+ (0.5,10) [10|2000] "km/h" ECU
 SG_ MOTO_S : 23|10@0- (0.1,0) [0|0] "deg" ECU
 SG_ FLT : 32|32@1- (1,0) [0|0] "" ECU
BO_ 2566848766 EXT_FLAGGED: 8 ECU
 SG_ A : 0|8@1+ (1,0) [0|0] "" ECU
BO_ 419361278 WIDE_NO_FLAG: 8 ECU
 SG_ B : 7|8@0+ (1,0) [0|0] "" ECU
BO_ 512 MUXED: 8 ECU
 SG_ SW M : 0|2@1+ (1,0) [0|0] "" ECU
 SG_ S0 m0 : 8|8@1+ (1,0) [0|0] "" ECU
 SG_ S1 m1 : 8|8@1- (1,0) [0|0] "" ECU
 SG_ ALWAYS : 16|8@1+ (1,0) [0|0] "" ECU
SIG_VALTYPE_ 291 FLT : 1;
VAL_ 512 SW 0 "zero" 1 "one" ;
"#;

    fn db() -> Database {
        Database::parse(SAMPLE, "sample.dbc").unwrap()
    }

    #[test]
    fn hand_computed_frame() {
        let db = db();
        let m = db.message(CanId::Standard(291)).unwrap();
        // INTEL_U raw 0x123 = 291 -> 291*0.5+10 = 155.5
        // MOTO_S: start bit 23 (byte 2 bit 7), 10 bits: byte2 all + byte3 bits 7..6.
        //   raw 0b11_1111_1111 - all ones = -1 -> -0.1
        // FLT: bytes 4..8 little-endian f32 1.5
        let f = 1.5f32.to_le_bytes();
        let data = [0x23, 0x01, 0xFF, 0xC0, f[0], f[1], f[2], f[3]];
        let s = |n: &str| m.signal(n).unwrap().decode(&data).unwrap();
        assert_eq!(s("INTEL_U"), 155.5);
        assert!((s("MOTO_S") + 0.1).abs() < 1e-12);
        assert_eq!(s("FLT"), 1.5);
    }

    #[test]
    fn encode_clamps_to_min_max_and_roundtrips() {
        let db = db();
        let m = db.message(CanId::Standard(291)).unwrap();
        let sig = m.signal("INTEL_U").unwrap();
        let mut d = [0u8; 8];
        sig.encode(&mut d, 5000.0).unwrap();
        assert_eq!(sig.decode(&d), Some(2000.0));
        sig.encode(&mut d, 0.0).unwrap();
        assert_eq!(sig.decode(&d), Some(10.0));
        let moto = m.signal("MOTO_S").unwrap();
        moto.encode(&mut d, -12.3).unwrap();
        assert!((moto.decode(&d).unwrap() + 12.3).abs() < 1e-9);
        // Neighbour untouched.
        assert_eq!(sig.decode(&d), Some(10.0));
        assert!(sig.encode(&mut d, f64::NAN).is_err());
    }

    #[test]
    fn extended_ids_flagged_and_wide_unflagged() {
        let db = db();
        assert!(db.message(CanId::Extended(0x18FF_00FE)).is_some());
        // 419361278 = 0x18FEF1FE written without bit 31: must stay 29-bit, never truncated.
        let m = db.message(CanId::Extended(0x18FE_F1FE)).unwrap();
        assert_eq!(m.name, "WIDE_NO_FLAG");
        assert!(
            db.message(CanId::Standard((0x18FE_F1FEu32 & 0xFFFF) as u16))
                .is_none()
        );
    }

    #[test]
    fn multiplexed_signals_follow_switch() {
        let db = db();
        let m = db.message_by_name("MUXED").unwrap();
        let names = |data: &[u8]| {
            let mut v = vec![];
            m.decode_each(data, |_, s, _| v.push(s.name.clone()));
            v
        };
        assert_eq!(names(&[0, 5, 7, 0, 0, 0, 0, 0]), ["SW", "S0", "ALWAYS"]);
        assert_eq!(names(&[1, 5, 7, 0, 0, 0, 0, 0]), ["SW", "S1", "ALWAYS"]);
        assert_eq!(names(&[2, 5, 7, 0, 0, 0, 0, 0]), ["SW", "ALWAYS"]);
        let sw = m.signal("SW").unwrap();
        assert_eq!(sw.choice(Raw::Unsigned(1)), Some("one"));
    }

    #[test]
    fn syntax_error_names_file_and_line() {
        let err = Database::parse("VERSION \"\"\nBO_ x\n", "bad.dbc").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("bad.dbc"), "{msg}");
        assert!(msg.contains('2'), "line number missing: {msg}");
    }

    #[test]
    fn float_signal_size_checked() {
        let text = SAMPLE.replace("FLT : 32|32@1-", "FLT : 32|16@1-");
        let err = Database::parse(&text, "f.dbc").unwrap_err();
        assert!(matches!(err, DbcError::FloatSize { .. }), "{err}");
    }
}
