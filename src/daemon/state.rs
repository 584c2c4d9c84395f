//! The daemon's state file (`state_file` in the config): what the estimator learned
//! about the car and should not have to learn again after every restart: the physical
//! model's axle stiffnesses and steering offset ([`crate::estimator::physical`]).
//!
//! Written whole or not at all ([`crate::output::AtomicFile`]) every
//! [`SAVE_EVERY_S`] and at stop. Read at start: a file learned on another car (other
//! prior parameters: another model file) is left unused, so a new model starts from its
//! own car file; a file that cannot be read is named in the log and kept (renamed
//! `*.unreadable`) rather than overwritten unseen.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::estimator::physical::identify::{AxleCar, Axles};

/// The state is saved this often, s.
pub const SAVE_EVERY_S: u64 = 60;

/// The file's version.
const FORMAT: u32 = 1;

/// The file's content.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Saved {
    format: u32,
    /// The car the axles were learned on (the model's prior).
    car: AxleCar,
    axles: Axles,
}

/// What a start found in the state file.
#[derive(Debug, PartialEq)]
pub enum Found {
    /// Learned axles of this car.
    Axles(Axles),
    /// No file yet.
    None,
    /// The file is of another car (another model's prior): not used.
    OtherCar,
}

/// Reads `path` for `car`. A file that does not parse is an error naming it and the
/// problem (it is renamed `*.unreadable` so the next save does not destroy it).
pub fn load(path: &Path, car: &AxleCar) -> Result<Found, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Found::None),
        Err(e) => return Err(format!("{}: cannot read: {e}", path.display())),
    };
    let saved: Saved = match serde_json::from_str(&text) {
        Ok(s) => s,
        Err(e) => {
            let kept = keep_unreadable(path);
            return Err(format!(
                "{}: line {}, column {}: {e}: expected the state sideslipd writes (kept as {})",
                path.display(),
                e.line(),
                e.column(),
                kept.display()
            ));
        }
    };
    if saved.format != FORMAT {
        let kept = keep_unreadable(path);
        return Err(format!(
            "{}: format {}: expected {FORMAT} (kept as {})",
            path.display(),
            saved.format,
            kept.display()
        ));
    }
    if saved.car != *car {
        return Ok(Found::OtherCar);
    }
    Ok(Found::Axles(saved.axles))
}

fn keep_unreadable(path: &Path) -> PathBuf {
    let mut kept = path.as_os_str().to_owned();
    kept.push(".unreadable");
    let kept = PathBuf::from(kept);
    let _ = std::fs::rename(path, &kept);
    kept
}

/// Writes `axles` of `car` to `path`, whole or not at all.
pub fn save(path: &Path, car: &AxleCar, axles: &Axles) -> anyhow::Result<()> {
    let f = crate::output::AtomicFile::create(path)?;
    let mut w = f.writer()?;
    let saved = Saved {
        format: FORMAT,
        car: car.clone(),
        axles: *axles,
    };
    serde_json::to_writer_pretty(&mut w, &saved)?;
    writeln!(w)?;
    crate::output::flush(&mut w, path)?;
    drop(w);
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car() -> AxleCar {
        AxleCar {
            mass_kg: 1610.0,
            yaw_inertia_kgm2: 2059.2,
            lf_m: 1.05,
            lr_m: 1.61,
            track_m: 1.565,
            wheel_radius_m: 0.316,
            imu_x_m: 0.3,
            c_front_n_per_rad: 135_724.0,
            c_rear_n_per_rad: 91_428.0,
        }
    }

    fn axles() -> Axles {
        Axles {
            c_front_n_per_rad: 120_000.0,
            c_rear_n_per_rad: 99_000.0,
            delta_offset_rad: 0.004,
            front_share_sigma: 0.05,
            rear_share_sigma: 0.1,
            updates: 1234,
        }
    }

    #[test]
    fn what_is_saved_is_what_a_restart_reads_for_the_same_car_only() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state.json");
        assert_eq!(load(&path, &car()), Ok(Found::None));
        save(&path, &car(), &axles()).unwrap();
        assert_eq!(load(&path, &car()), Ok(Found::Axles(axles())));
        let mut other = car();
        other.c_rear_n_per_rad = 120_000.0;
        assert_eq!(load(&path, &other), Ok(Found::OtherCar));
    }

    #[test]
    fn an_unreadable_file_is_named_and_kept_not_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state.json");
        std::fs::write(&path, "{\"format\": 1,\n \"car\": 7}").unwrap();
        let e = load(&path, &car()).unwrap_err();
        assert!(e.contains("state.json: line 2"), "{e}");
        assert!(e.contains("state.json.unreadable"), "{e}");
        assert!(dir.path().join("state.json.unreadable").exists());
        assert!(!path.exists());
    }
}
