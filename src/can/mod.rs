//! The CAN layer: frames, DBC signal codec, end-to-end protection, candump logs.
//!
//! A CAN frame carries an identifier (11-bit standard or 29-bit extended) and up to 8
//! data bytes (64 for CAN FD). What the bytes mean is described by a DBC file: each
//! message (identifier) holds signals, each a bit field with a byte order, signedness,
//! scale and offset. Everything above this layer speaks in decoded physical values.

pub mod asc;
pub mod bits;
pub mod blf;
pub mod blf_writer;
pub mod bus;
pub mod candump;
pub mod channels;
pub mod dbc;
pub mod e2e;
pub mod frame;
pub mod log_file;
pub mod mf4;
pub mod stamp_clock;

pub use dbc::{Database, DbcError, Message, Signal};
pub use frame::{CanId, Frame, FrameKind, TimedFrame, Timestamp};
