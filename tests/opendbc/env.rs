//! Where tests/setup.sh put opendbc 0.3.1 (the wheel, and its generated DBC files),
//! shared by tests/e2e_opendbc.rs and tests/cars.rs.

use std::path::PathBuf;

/// The unpacked wheel; fails (does not skip) when tests/setup.sh has not run.
pub fn opendbc() -> PathBuf {
    let cache = match std::env::var_os("SIDESLIP_CACHE") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/sideslip"),
    };
    let d = cache.join("opendbc-0.3.1");
    assert!(
        d.join("generated/.complete").is_file(),
        "{} is incomplete: run tests/setup.sh first",
        d.display()
    );
    d
}

/// The DBC file tests/setup.sh installed for `name` (plain or generated).
pub fn installed(name: &str) -> PathBuf {
    let plain = opendbc().join("opendbc/dbc").join(format!("{name}.dbc"));
    if plain.is_file() {
        plain
    } else {
        opendbc().join("generated").join(format!("{name}.dbc"))
    }
}
