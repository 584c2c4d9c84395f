//! The offline tools behind the `sideslip` binary: each takes its options and returns a
//! report (printable), so the binary only parses arguments and maps errors.

pub mod capture;
pub mod convert;
pub mod decode;
pub mod eval;
pub mod identify;
pub mod replay;
pub mod train;
