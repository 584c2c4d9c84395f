//! The test set: one [`Case`] per simulated run (maneuver, speed, friction, tyre model
//! of the truth, or a long random drive), the paper's cases and the whole set, and the
//! sensor and drive seeds they run on.

use serde::Serialize;

use crate::sim::{Scenario, Variation};
use crate::vehicle::TireModel;

/// Sensor seeds of every simulated row (`--seeds`): none is a training drive's (those
/// start at 1000).
pub const DEFAULT_SEEDS: std::ops::RangeInclusive<u64> = 1..=20;
/// Drive seeds of the long test drives: random drives like the training drives, on
/// seeds far from theirs (1000 and up, one per drive).
pub const LONG_DRIVE_SEEDS: [u64; 3] = [90_001, 90_002, 90_003];
/// Length of a long drive, s.
pub const LONG_DRIVE_S: f64 = 600.0;
/// Sensor seeds of the generalization suite (`--generalization`): neither the eval
/// table's nor a training drive's.
pub const GENERALIZATION_SEEDS: std::ops::RangeInclusive<u64> = 201..=220;
/// Drive seed and length (s) of the generalization suite's random drive: a drive of the
/// training generator that no training or eval run drives.
pub const GENERALIZATION_DRIVE: (u64, f64) = (95_001, 120.0);
/// Sensor seeds of the friction suite (`--friction`): neither the eval table's, the
/// generalization suite's nor a training drive's.
pub const FRICTION_SEEDS: std::ops::RangeInclusive<u64> = 301..=320;
/// Drive seed and length (s) of the friction suite's mixed drive: the training
/// generator's μ segments (0.2–1.0), a drive no training or other eval run drives.
pub const FRICTION_DRIVE: (u64, f64) = (97_001, 300.0);
/// Road seeds and length (s) of the generalization suite's road courses: another
/// generator than the training drive's (`course`, a driver following a road).
pub const GENERALIZATION_COURSES: ([u64; 2], f64) = ([96_001, 96_002], 180.0);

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
    /// A change of the simulated car or sensors (the generalization suite).
    #[serde(skip_serializing_if = "is_nominal")]
    pub variation: Variation,
}

fn is_nominal(v: &Variation) -> bool {
    *v == Variation::Nominal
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
            variation: Variation::Nominal,
        }
    }

    /// The built-in maneuver `name` at `speed_kmh` on friction `mu`, `tire` the truth's
    /// (not one of the paper's rows).
    pub fn maneuver(name: &str, speed_kmh: f64, mu: f64, tire: TireModel) -> Case {
        Case::new(name, speed_kmh, mu, tire, false)
    }

    /// A long drive: the random drive of `seed`, [`LONG_DRIVE_S`] long.
    pub fn long(seed: u64, tire: TireModel) -> Case {
        Case::drive(seed, LONG_DRIVE_S, tire)
    }

    /// The random drive of `seed`, `len_s` long.
    pub fn drive(seed: u64, len_s: f64, tire: TireModel) -> Case {
        Case {
            long_drive: Some((seed, len_s)),
            ..Case::new("training", 0.0, 0.0, tire, false)
        }
    }

    /// The road course of `seed`, `len_s` long (its friction and top speed drawn from
    /// the seed).
    pub fn course(seed: u64, len_s: f64, tire: TireModel) -> Case {
        Case {
            long_drive: Some((seed, len_s)),
            ..Case::new("course", 0.0, 0.0, tire, false)
        }
    }

    /// The same case under `variation`.
    pub fn varied(self, variation: Variation) -> Case {
        Case { variation, ..self }
    }

    /// e.g. `step-steer 90 km/h mu 0.4 dugoff`, `long drive 90001 600 s dugoff`,
    /// `drive 95001 120 s dugoff, mass +25 %`.
    pub fn label(&self) -> String {
        let base = match self.long_drive {
            Some((seed, len)) if len == LONG_DRIVE_S && self.is_training_drive() => {
                format!("long drive {seed} {len:.0} s {}", self.tire)
            }
            Some((seed, len)) => format!("{} {seed} {len:.0} s {}", self.drive_kind(), self.tire),
            None => format!(
                "{} {:.0} km/h mu {} {}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        };
        match self.variation {
            Variation::Nominal => base,
            v => format!("{base}, {}", v.label()),
        }
    }

    /// File-name stem.
    pub fn stem(&self) -> String {
        let base = match self.long_drive {
            Some((seed, len)) if len == LONG_DRIVE_S && self.is_training_drive() => {
                format!("long-drive-{seed}-{}", self.tire)
            }
            Some((seed, len)) => format!("{}-{seed}-{len:.0}s-{}", self.drive_kind(), self.tire),
            None => format!(
                "{}-{:.0}kmh-mu{}-{}",
                self.maneuver, self.speed_kmh, self.mu, self.tire
            ),
        };
        match self.variation {
            Variation::Nominal => base,
            v => format!("{base}-{}", v.stem()),
        }
    }

    fn is_training_drive(&self) -> bool {
        self.maneuver == "training"
    }

    /// What a seeded drive is called in labels: `drive` (the training generator's) or
    /// the maneuver's name (`course`).
    fn drive_kind(&self) -> &str {
        if self.is_training_drive() {
            "drive"
        } else {
            &self.maneuver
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
        sc.variation = self.variation;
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

/// The friction suite (`--friction`, issue 24): the road turning wet and dry again in a
/// slalom, circles on μ 0.2–1.0, lane changes on a dry and a wet road, and a mixed
/// drive of the training generator (μ per segment), the tyre models alternating.
pub fn friction_cases() -> Vec<Case> {
    use TireModel::{Dugoff, MagicFormula};
    let mut v = vec![
        Case::new("mu-steps", 60.0, 0.9, Dugoff, false),
        Case::new("mu-steps", 60.0, 0.9, MagicFormula, false),
    ];
    for (k, mu) in [0.2, 0.4, 0.6, 0.8, 1.0].into_iter().enumerate() {
        let tire = if k % 2 == 0 { Dugoff } else { MagicFormula };
        v.push(Case::new("circle", 60.0, mu, tire, false));
    }
    v.push(Case::new(
        "double-lane-change",
        80.0,
        1.0,
        MagicFormula,
        false,
    ));
    v.push(Case::new("double-lane-change", 60.0, 0.3, Dugoff, false));
    let (seed, len) = FRICTION_DRIVE;
    v.push(Case::drive(seed, len, Dugoff));
    v
}

/// The generalization suite: cars, sensors and maneuvers that no training drive and no
/// row of [`all_cases`] has. The random drive comes first as it is, then under each
/// change of the car and its sensors (the estimators keep the nominal car's
/// parameters); then low-speed tight turns (25–35 km/h, ay 5–6.7 m/s²), braking in
/// a turn, and two road courses (another drive generator than training's).
pub fn generalization_cases() -> Vec<Case> {
    use TireModel::{Dugoff, MagicFormula};
    let (seed, len) = GENERALIZATION_DRIVE;
    let drive = |tire| Case::drive(seed, len, tire);
    vec![
        drive(Dugoff),
        drive(Dugoff).varied(Variation::Mass { factor: 1.25 }),
        drive(Dugoff).varied(Variation::CgForward { share: 0.10 }),
        drive(Dugoff).varied(Variation::AxleStiffness { factor: 0.75 }),
        drive(MagicFormula),
        drive(MagicFormula).varied(Variation::OtherMagicFormula),
        drive(Dugoff).varied(Variation::SensorErrors { factor: 2.0 }),
        drive(Dugoff).varied(Variation::RawAccelerometer { rms_mps2: 2.0 }),
        Case::new("circle", 25.0, 0.6, Dugoff, false),
        Case::new("circle", 35.0, 0.8, MagicFormula, false),
        Case::new("brake-in-turn", 80.0, 0.8, Dugoff, false),
        Case::new("brake-in-turn", 60.0, 0.5, MagicFormula, false),
        Case::course(
            GENERALIZATION_COURSES.0[0],
            GENERALIZATION_COURSES.1,
            Dugoff,
        ),
        Case::course(
            GENERALIZATION_COURSES.0[1],
            GENERALIZATION_COURSES.1,
            MagicFormula,
        ),
    ]
}
