//! The offline tools behind the `sideslip` binary.

pub mod capture;
pub mod decode;
pub mod replay;
