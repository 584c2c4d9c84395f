//! The database types of a loaded DBC: messages by identifier, their signals, and what
//! a signal's raw bits are (integer or float, multiplexed or not).

use std::path::PathBuf;

use rustc_hash::FxHashMap;

use crate::can::bits::BitLayout;
use crate::can::frame::CanId;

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
    pub(super) fn as_f64(self) -> f64 {
        match self {
            Raw::Unsigned(v) => v as f64,
            Raw::Signed(v) => v as f64,
            Raw::Float(v) => v,
        }
    }
}

impl Signal {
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
    pub(super) messages: Vec<Message>,
    pub(super) by_id: FxHashMap<CanId, usize>,
}

impl Database {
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

    /// Gives the message `name` the identifier `id` (a car profile's `output_id`); false
    /// when this database has no such message.
    pub fn relocate(&mut self, name: &str, id: CanId) -> bool {
        let Some(i) = self.messages.iter().position(|m| m.name == name) else {
            return false;
        };
        self.messages[i].id = id;
        self.reindex();
        true
    }

    /// Drops the message `name` (one whose identifier an output message takes).
    pub fn drop_message(&mut self, name: &str) {
        self.messages.retain(|m| m.name != name);
        self.reindex();
    }

    fn reindex(&mut self) {
        self.by_id = self
            .messages
            .iter()
            .enumerate()
            .map(|(i, m)| (m.id, i))
            .collect();
    }
}
