//! Loading DBC files: parsing by can-dbc, compiling its syntax tree into our
//! [`Database`], and merging the databases of a list of DBC files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rustc_hash::FxHashMap;

use super::model::{Database, Message, Mux, Signal, ValueKind};
use crate::can::bits::{BitLayout, ByteOrder, LayoutError};
use crate::can::frame::{CanId, MAX_DATA_LEN};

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

/// What a DBC says about signals outside their `SG_` lines, keyed by (message, signal).
struct SignalTables<'a> {
    /// `SIG_VALTYPE_`: the float signals.
    float_kinds: HashMap<(can_dbc::MessageId, &'a str), ValueKind>,
    /// `VAL_`: value tables.
    choices: HashMap<(can_dbc::MessageId, &'a str), Vec<(i64, String)>>,
    /// `SG_MUL_VAL_`: the extended multiplexing.
    ext_mux: ExtMux<'a>,
}

impl<'a> SignalTables<'a> {
    fn new(dbc: &'a can_dbc::Dbc) -> SignalTables<'a> {
        SignalTables {
            float_kinds: float_kinds(dbc),
            choices: value_tables(dbc),
            ext_mux: extended_mux(dbc),
        }
    }
}

fn float_kinds(dbc: &can_dbc::Dbc) -> HashMap<(can_dbc::MessageId, &str), ValueKind> {
    let mut float_kinds = HashMap::new();
    for e in &dbc.signal_extended_value_type_list {
        let kind = match e.signal_extended_value_type {
            can_dbc::SignalExtendedValueType::SignedOrUnsignedInteger => continue,
            can_dbc::SignalExtendedValueType::IEEEfloat32Bit => ValueKind::Float32,
            can_dbc::SignalExtendedValueType::IEEEdouble64bit => ValueKind::Float64,
        };
        float_kinds.insert((e.message_id, e.signal_name.as_str()), kind);
    }
    float_kinds
}

fn value_tables(dbc: &can_dbc::Dbc) -> HashMap<(can_dbc::MessageId, &str), Vec<(i64, String)>> {
    let mut choices = HashMap::new();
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
    choices
}

/// (message, signal) -> (switch signal, inclusive raw ranges)
type ExtMux<'a> = HashMap<(can_dbc::MessageId, &'a str), (&'a str, Vec<(u64, u64)>)>;

fn extended_mux(dbc: &can_dbc::Dbc) -> ExtMux<'_> {
    let mut ext_mux: ExtMux = HashMap::new();
    for em in &dbc.extended_multiplex {
        let entry = ext_mux
            .entry((em.message_id, em.signal_name.as_str()))
            .or_insert((em.multiplexor_signal_name.as_str(), Vec::new()));
        entry
            .1
            .extend(em.mappings.iter().map(|m| (m.min_value, m.max_value)));
    }
    ext_mux
}

fn build(dbc: &can_dbc::Dbc, path: PathBuf) -> Result<Database, DbcError> {
    let tables = SignalTables::new(dbc);
    let mut messages = Vec::with_capacity(dbc.messages.len());
    let mut by_id = FxHashMap::default();
    for m in &dbc.messages {
        // VECTOR__INDEPENDENT_SIG_MSG is a container for unplaced signals, not a frame.
        if m.name == "VECTOR__INDEPENDENT_SIG_MSG" {
            continue;
        }
        let message = build_message(m, &tables, &path)?;
        // A later definition of the same identifier wins, as in cantools' lookup by frame id.
        by_id.insert(message.id, messages.len());
        messages.push(message);
    }
    Ok(Database {
        path,
        messages,
        by_id,
    })
}

fn build_message(
    m: &can_dbc::Message,
    tables: &SignalTables,
    path: &Path,
) -> Result<Message, DbcError> {
    let id = convert_id(m.id).ok_or_else(|| DbcError::BadId {
        path: path.to_owned(),
        message: m.name.clone(),
        id: u64::from(m.id.raw()),
    })?;
    let plain_switch = plain_switch(m);
    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        signals.push(build_signal(m, s, plain_switch, tables, path)?);
    }
    let size = (m.size as usize).min(MAX_DATA_LEN);
    Ok(Message {
        id,
        name: m.name.clone(),
        size,
        signals,
    })
}

/// The message's plain multiplexer switch (`M`), else the first extended one (`mNM`).
fn plain_switch(m: &can_dbc::Message) -> Option<usize> {
    m.signals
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
        })
}

fn build_signal(
    m: &can_dbc::Message,
    s: &can_dbc::Signal,
    plain_switch: Option<usize>,
    tables: &SignalTables,
    path: &Path,
) -> Result<Signal, DbcError> {
    let order = match s.byte_order {
        can_dbc::ByteOrder::LittleEndian => ByteOrder::LittleEndian,
        can_dbc::ByteOrder::BigEndian => ByteOrder::BigEndian,
    };
    let layout = BitLayout::new(s.start_bit, s.size, order).map_err(|source| DbcError::Layout {
        path: path.to_owned(),
        message: m.name.clone(),
        signal: s.name.clone(),
        source,
    })?;
    let kind = signal_kind(m, s, tables, path)?;
    Ok(Signal {
        name: s.name.clone(),
        layout,
        kind,
        factor: s.factor,
        offset: s.offset,
        min: numeric(&s.min),
        max: numeric(&s.max),
        unit: s.unit.clone(),
        mux: signal_mux(m, s, plain_switch, &tables.ext_mux),
        choices: tables
            .choices
            .get(&(m.id, s.name.as_str()))
            .cloned()
            .unwrap_or_default(),
    })
}

/// Integer from the `SG_` line, unless `SIG_VALTYPE_` makes it a float of the right size.
fn signal_kind(
    m: &can_dbc::Message,
    s: &can_dbc::Signal,
    tables: &SignalTables,
    path: &Path,
) -> Result<ValueKind, DbcError> {
    Ok(match tables.float_kinds.get(&(m.id, s.name.as_str())) {
        Some(k) => {
            let (want, name) = match k {
                ValueKind::Float32 => (32, "float"),
                _ => (64, "double"),
            };
            if s.size != want {
                return Err(DbcError::FloatSize {
                    path: path.to_owned(),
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
    })
}

fn signal_mux(
    m: &can_dbc::Message,
    s: &can_dbc::Signal,
    plain_switch: Option<usize>,
    ext_mux: &ExtMux,
) -> Mux {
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
    match (multiplexed, explicit, plain_switch) {
        (None, _, _) => Mux::Always,
        (Some(_), Some((switch, ranges)), _) => Mux::When { switch, ranges },
        (Some(v), None, Some(switch)) if m.signals[switch].name != s.name => Mux::When {
            switch,
            ranges: vec![(v, v)],
        },
        (Some(_), None, _) => Mux::Never,
    }
}
