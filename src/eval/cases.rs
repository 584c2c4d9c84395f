//! The test set: one [`Case`] per simulated run (maneuver, speed, friction, tyre model
//! of the truth, or a long random drive), the paper's cases and the whole set, and the
//! sensor and drive seeds they run on.

use serde::Serialize;

use crate::sim::Scenario;
use crate::vehicle::TireModel;

/// Sensor seeds of every simulated row (`--seeds`): none is a training drive's (those
/// start at 1000).
pub const DEFAULT_SEEDS: std::ops::RangeInclusive<u64> = 1..=20;
/// Drive seeds of the long test drives: random drives like the training drives, on
/// seeds far from theirs (1000 and up, one per drive).
pub const LONG_DRIVE_SEEDS: [u64; 3] = [90_001, 90_002, 90_003];
/// Length of a long drive, s.
pub const LONG_DRIVE_S: f64 = 600.0;

/// One test run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    /// Built-in maneuver name (`training` for a long drive).
    pub maneuver: String,
    /// Speed, km/h (long drives: 0, the drive chooses).
    pub speed_kmh: f64,
    /// Friction (long drives: 0, the drive chooses).
    pub mu: f64,
    /// Tyre model of the truth.
    pub tire: TireModel,
    /// One of the paper's two maneuvers.
    pub paper: bool,
    /// A long drive: its drive seed and length, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub long_drive: Option<(u64, f64)>,
}

impl Case {
    fn new(maneuver: &str, speed_kmh: f64, mu: f64, tire: TireModel, paper: bool) -> Case {
        Case {
            maneuver: maneuver.into(),
            speed_kmh,
            mu,
            tire,
            paper,
            long_drive: None,
        }
    }

    /// A long drive: the random drive of `seed`, [`LONG_DRIVE_S`] long.
    pub fn long(seed: u64, tire: TireModel) -> Case {
        Case {
            long_drive: Some((seed, LONG_DRIVE_S)),
            ..Case::new("training", 0.0, 0.0, tire, false)
        }
    }

    /// e.g. `step-steer 90 km/h mu 0.4 dugoff`, `long drive 90001 600 s dugoff`.
    pub fn label(&self) -> String {
        match self.long_drive {
            Some((seed, len)) => format!("long drive {seed} {len:.0} s {}", self.tire),
            None => format!(
                "{} {:.0} km/h mu {} {}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        }
    }

    /// File-name stem.
    pub fn stem(&self) -> String {
        match self.long_drive {
            Some((seed, _)) => format!("long-drive-{seed}-{}", self.tire),
            None => format!(
                "{}-{:.0}kmh-mu{}-{}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        }
    }

    /// The scenario of this case with sensor seed `seed`.
    pub fn scenario(&self, seed: u64) -> Scenario {
        let mut sc = Scenario::named(&self.maneuver);
        match self.long_drive {
            Some((drive, len)) => {
                sc.seed = drive;
                sc.sensor_seed = Some(seed);
                sc.duration_s = Some(len);
            }
            None => {
                sc.speed_kmh = Some(self.speed_kmh);
                sc.mu = Some(self.mu);
                sc.seed = seed;
            }
        }
        sc.tire = self.tire;
        sc
    }
}

/// The paper's two maneuvers, both tyre models.
pub fn paper_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        v.push(Case::new("single-lane-change", 90.0, 0.4, tire, true));
        v.push(Case::new("step-steer", 90.0, 0.4, tire, true));
    }
    v
}

/// The whole test set: the paper's maneuvers, the other built-ins, the loss-of-grip
/// maneuvers and the long drives, each with both tyre models as truth.
pub fn all_cases() -> Vec<Case> {
    let mut v = paper_cases();
    let unseen: [(&str, f64, f64); 11] = [
        ("single-lane-change", 130.0, 0.7),
        ("step-steer", 40.0, 0.3),
        ("step-steer", 120.0, 1.0),
        ("double-lane-change", 80.0, 1.0),
        ("double-lane-change", 60.0, 0.3),
        ("sine-with-dwell", 100.0, 0.5),
        ("circle", 60.0, 0.8),
        ("circle", 110.0, 0.5),
        ("sweep", 70.0, 1.0),
        ("mu-drop", 50.0, 0.8),
        ("power-oversteer", 60.0, 0.6),
    ];
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for (m, s, mu) in unseen {
            v.push(Case::new(m, s, mu, tire, false));
        }
    }
    for tire in [TireModel::Dugoff, TireModel::MagicFormula] {
        for seed in LONG_DRIVE_SEEDS {
            v.push(Case::long(seed, tire));
        }
    }
    v
}
