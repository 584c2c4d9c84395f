//! ASAM MDF 4 bus logging (`.mf4`): CAN frames as the records of `CAN_DataFrame`,
//! `CAN_RemoteFrame` and `CAN_ErrorFrame` channel groups (ASAM MDF 4.1, "bus logging").
//!
//! A file is a 64-byte identification, a header block (HD, with the start time in ns)
//! and a tree of blocks linked by file offsets: data groups (DG), each with channel
//! groups (CG, one per record layout) of channels (CN); a channel's name is a text
//! block (TX), its conversion a CC block. A frame channel group has a time channel
//! (seconds after the start) and a structure channel whose components
//! (`CAN_DataFrame.ID`, `.IDE`, `.DLC`, `.DataLength`, `.DataBytes`, `.BusChannel`,
//! `.EDL`, `.BRS`, `.ESI`, …) are bit fields of the record. A data group's records are
//! in DT blocks, zlib-compressed DZ blocks, or lists of them (DL, HL).
//!
//! [`read`] streams: one data block at a time per data group, the groups' frames
//! merged by time. What it shares with the reader of measurement files
//! ([`crate::recorded::mf4_measurement`]) is public: [`tree`] reads the block tree
//! (blocks, links, channels, the chain walk), `data` a data group's data blocks as one
//! stream, and [`merge`] the records of all data groups merged by time. [`write`] writes one data group of three channel groups (data,
//! remote and error frames, told apart by a 1-byte record ID), as Vector's loggers do,
//! and completes the counts and lengths when the log ends.
//!
//! Written by hand: `mdf4-rs` 0.3 (the crate for this that builds on our Rust) keeps a
//! whole log in memory before writing it, writes `CAN_DataFrame` as one byte array
//! without the component channels other tools look for, and has no remote or error
//! frames or per-frame channel.

mod data;
pub mod merge;
pub mod read;
pub mod tree;
pub mod write;

pub use read::Mf4Reader;
pub use write::Mf4Writer;

/// Block header: id, reserved, length, link count.
pub(crate) const HEADER: usize = 24;
/// The identification block before the first block.
pub(crate) const ID_BLOCK: usize = 64;

/// Channel types.
pub(crate) const CN_FIXED: u8 = 0;
pub(crate) const CN_MASTER: u8 = 2;
pub(crate) const CN_VIRTUAL_MASTER: u8 = 3;
/// Data types.
pub(crate) const DT_UINT_LE: u8 = 0;
pub(crate) const DT_UINT_BE: u8 = 1;
pub(crate) const DT_INT_LE: u8 = 2;
pub(crate) const DT_INT_BE: u8 = 3;
pub(crate) const DT_FLOAT_LE: u8 = 4;
pub(crate) const DT_FLOAT_BE: u8 = 5;
pub(crate) const DT_BYTES: u8 = 10;
/// Conversions.
pub(crate) const CC_IDENTITY: u8 = 0;
pub(crate) const CC_LINEAR: u8 = 1;
/// Channel group flags: bus event, plain bus event.
pub(crate) const CG_BUS_EVENT: u16 = 0x2 | 0x4;
/// Channel flag: bus event.
pub(crate) const CN_BUS_EVENT: u32 = 0x400;
/// Source: bus; bus type CAN.
pub(crate) const SI_BUS: u8 = 2;
pub(crate) const SI_CAN: u8 = 2;

/// Component names of each frame structure, as this crate writes them.
pub(crate) const DATA_FRAME: &str = "CAN_DataFrame";
pub(crate) const REMOTE_FRAME: &str = "CAN_RemoteFrame";
pub(crate) const ERROR_FRAME: &str = "CAN_ErrorFrame";
/// Our component of an error frame: SocketCAN's error class (other tools skip it).
pub(crate) const SOCKETCAN_CLASS: &str = "SocketCanErrorClass";

pub(crate) fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
pub(crate) fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
pub(crate) fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}
pub(crate) fn f64_at(b: &[u8], at: usize) -> Option<f64> {
    Some(f64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}
