//! Vector BLF (binary logging format): [`read`] streams a file container by container,
//! [`write`] writes one.

pub mod read;
pub mod write;

pub use read::BlfReader;
pub use write::BlfWriter;
