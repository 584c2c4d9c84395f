//! The wire: CAN frames, bit fields, the DBC signal codec and end-to-end protection
//! (counters and checksums). Log files are [`crate::logs`], live buses [`crate::bus`].
//!
//! A CAN frame carries an identifier (11-bit standard or 29-bit extended) and up to 8
//! data bytes (64 for CAN FD). What the bytes mean is described by a DBC file: each
//! message (identifier) holds signals, each a bit field with a byte order, signedness,
//! scale and offset. Everything above this layer speaks in decoded physical values.

pub mod bits;
pub mod dbc;
pub mod e2e;
pub mod frame;

pub use dbc::{Database, DbcError, Message, Signal};
pub use frame::{CanId, Frame, FrameKind, TimedFrame, Timestamp};
