//! The built-in maneuvers: the paper's two tests and the standard handling tests.

use std::f64::consts::PI;

use super::{Command, Drive, Maneuver, Road};
use crate::vehicle::{G, State, VehicleParams, idx, speed};

/// Fraction of μ·g that the default amplitudes aim at.
pub const TARGET_AY_FRACTION: f64 = 0.85;
/// Straight driving before any maneuver starts, s.
const LEAD_IN_S: f64 = 1.0;

/// The built-in maneuver names.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum BuiltinKind {
    /// One sine period of steering (paper Fig. 7).
    SingleLaneChange,
    /// A fast steering step, then hold (paper Fig. 8, ISO 7401).
    StepSteer,
    /// ISO 3888-1 double lane change, followed by a path-tracking driver.
    DoubleLaneChange,
    /// NHTSA FMVSS 126 sine with dwell.
    SineWithDwell,
    /// Slow steering ramp into saturation.
    RampSteer,
    /// Steady circle at constant steer.
    Circle,
    /// Steering chirp 0.1 → 2 Hz.
    Sweep,
    /// A steady turn, then the road's friction falls to [`MU_DROP_FACTOR`] of its value
    /// (wet paint, ice): the car spins.
    MuDrop,
    /// A steady turn, then a braking at constant steer (ISO 7975).
    BrakeInTurn,
    /// A steady turn, then a burst of torque on both rear motors: the rear breaks away.
    PowerOversteer,
    /// A slalom on a road that turns wet and dry again: the friction estimator's steps.
    MuSteps,
}

/// Friction after the drop of `mu-drop`, as a share of the friction before (0.8 → 0.35).
pub const MU_DROP_FACTOR: f64 = 0.35 / 0.8;
/// Friction of the wet stretch of `mu-steps`, as a share of the dry road's (0.9 → 0.4).
pub const WET_FACTOR: f64 = 0.4 / 0.9;
/// Where `mu-steps` turns wet, and dry again, s.
pub const WET_FROM_TO_S: (f64, f64) = (11.0, 21.0);
/// Slalom frequency of `mu-steps`, Hz.
const MU_STEPS_HZ: f64 = 0.4;

/// When the loss-of-grip maneuvers (`mu-drop`, `power-oversteer`) start it, s.
pub const GRIP_LOSS_T_S: f64 = 6.0;
/// How long `power-oversteer` holds its torque, s.
const POWER_ON_S: f64 = 1.0;
/// Share of the motors' maximum torque `power-oversteer` applies.
const POWER_ON_SHARE: f64 = 0.3;
/// When `brake-in-turn` starts braking, s, and at what share of μ·g.
const BRAKE_T_S: f64 = 5.0;
const BRAKE_SHARE: f64 = 0.4;

/// A named maneuver and its defaults.
#[derive(Copy, Clone, Debug)]
pub struct ManeuverInfo {
    /// Name on the command line.
    pub name: &'static str,
    /// The built-in kind (None: the training drive).
    pub kind: Option<BuiltinKind>,
    /// Default speed, km/h.
    pub speed_kmh: f64,
    /// Default friction.
    pub mu: f64,
    /// Default duration, s.
    pub duration_s: f64,
    /// What it does.
    pub description: &'static str,
}

const fn info(
    name: &'static str,
    kind: Option<BuiltinKind>,
    speed_kmh: f64,
    mu: f64,
    duration_s: f64,
    description: &'static str,
) -> ManeuverInfo {
    ManeuverInfo {
        name,
        kind,
        speed_kmh,
        mu,
        duration_s,
        description,
    }
}

/// Every named maneuver.
pub const LIST: &[ManeuverInfo] = &[
    info(
        "single-lane-change",
        Some(BuiltinKind::SingleLaneChange),
        90.0,
        0.4,
        8.0,
        "one 2.5 s sine period of steering after 1 s straight (paper Fig. 7)",
    ),
    info(
        "step-steer",
        Some(BuiltinKind::StepSteer),
        90.0,
        0.4,
        8.0,
        "steering step at 400 deg/s after 1 s, then held (paper Fig. 8, ISO 7401)",
    ),
    info(
        "double-lane-change",
        Some(BuiltinKind::DoubleLaneChange),
        80.0,
        1.0,
        9.0,
        "ISO 3888-1 path (15/30/25/25/15 m sections), pure-pursuit driver; lane offset sized for the target ay, at most 3.5 m",
    ),
    info(
        "sine-with-dwell",
        Some(BuiltinKind::SineWithDwell),
        80.0,
        1.0,
        7.0,
        "NHTSA FMVSS 126: 0.7 Hz sine, 0.5 s dwell at the second peak",
    ),
    info(
        "ramp-steer",
        Some(BuiltinKind::RampSteer),
        60.0,
        1.0,
        18.0,
        "steering ramp over 16 s at constant speed up to twice the linear-model amplitude for mu*g: drives ay into saturation (not sized)",
    ),
    info(
        "circle",
        Some(BuiltinKind::Circle),
        60.0,
        0.8,
        20.0,
        "steering ramped in over 2 s, then held at constant speed: steady cornering (ISO 4138)",
    ),
    info(
        "sweep",
        Some(BuiltinKind::Sweep),
        70.0,
        1.0,
        24.0,
        "steering chirp, 0.1 to 2 Hz over 20 s",
    ),
    info(
        "mu-drop",
        Some(BuiltinKind::MuDrop),
        50.0,
        0.8,
        12.0,
        "steady turn at 85 % of mu*g (steering ramped in over 2 s), then at 6 s the friction falls to 0.44 of mu (0.8 to 0.35): loss of grip, a spin (not sized)",
    ),
    info(
        "brake-in-turn",
        Some(BuiltinKind::BrakeInTurn),
        80.0,
        0.8,
        10.0,
        "steady turn (steering ramped in over 2 s), then from 5 s the rear motors brake toward 0.4 mu*g (within the traction control's limit) with the steering held, toward half the speed (ISO 7975)",
    ),
    info(
        "power-oversteer",
        Some(BuiltinKind::PowerOversteer),
        60.0,
        0.6,
        12.0,
        "steady turn at 85 % of mu*g, then at 6 s 30 % of the maximum torque on both rear motors for 1 s: the rear breaks away (not sized)",
    ),
    info(
        "mu-steps",
        Some(BuiltinKind::MuSteps),
        60.0,
        0.9,
        31.0,
        "0.4 Hz slalom at 85 % of the road's current mu*g; at 11 s the road turns wet (0.44 of mu: 0.9 to 0.4), at 21 s dry again (the steering amplitude follows the road, as a driver who sees the wet patch)",
    ),
    info(
        "training",
        None,
        90.0,
        0.6,
        600.0,
        "seeded random drive for training: speed 30-140 km/h, mu 0.2-1.0 per segment, steering up to ~2 Hz at 20-95 % of mu*g, acceleration, regeneration and left/right torque differences",
    ),
    info(
        "course",
        None,
        120.0,
        0.8,
        300.0,
        "seeded road course, another generator than training's: a driver follows straights and bends of 20-600 m radius at 30-70 % of mu*g, braking into (planned at 0.12 mu*g) and accelerating out of them; --speed is the top speed, --mu the friction (else drawn from the seed)",
    ),
];

impl BuiltinKind {
    /// Looks a name up in [`LIST`].
    pub fn by_name(name: &str) -> Option<BuiltinKind> {
        LIST.iter().find(|e| e.name == name).and_then(|e| e.kind)
    }
}

/// The ISO 3888-1 double-lane-change centre line: y as a function of distance x.
#[derive(Copy, Clone, Debug)]
pub struct Iso3888Path {
    /// Distance driven straight before section 1, m.
    pub start_m: f64,
    /// Lateral offset of the middle lane, m.
    pub offset_m: f64,
}

impl Iso3888Path {
    const ENTRY: f64 = 15.0;
    const CHANGE: f64 = 30.0;
    const HOLD: f64 = 25.0;
    const BACK: f64 = 25.0;

    /// Lateral position of the centre line at distance `x`, cosine-blended sections.
    pub fn y(&self, x: f64) -> f64 {
        let s = x - self.start_m - Self::ENTRY;
        let blend = |u: f64| 0.5 * (1.0 - (PI * u.clamp(0.0, 1.0)).cos());
        if s < Self::CHANGE + Self::HOLD {
            self.offset_m * blend(s / Self::CHANGE)
        } else {
            self.offset_m * (1.0 - blend((s - Self::CHANGE - Self::HOLD) / Self::BACK))
        }
    }

    /// Offset that keeps the path's peak lateral acceleration v²·y'' at `ay_max`.
    pub fn sized_offset(v: f64, ay_max: f64) -> f64 {
        // y'' peak of a cosine blend of length Lc and height h: h/2·(π/Lc)²; the shorter
        // (return) blend sets the limit.
        let lc = Self::BACK;
        let h = ay_max * 2.0 * lc * lc / (v * v * PI * PI);
        h.min(ISO_OFFSET_M)
    }
}

/// A built-in maneuver with its parameters resolved.
#[derive(Clone, Debug)]
pub struct BuiltinManeuver {
    kind: BuiltinKind,
    name: &'static str,
    speed_mps: f64,
    mu: f64,
    duration_s: f64,
    /// Steering-wheel amplitude, rad.
    amplitude: f64,
    /// `mu-steps`: the amplitude on the wet stretch, rad.
    amplitude_wet: f64,
    path: Iso3888Path,
    params: VehicleParams,
}

/// Largest ISO 3888-1 lane offset, m.
const ISO_OFFSET_M: f64 = 3.5;

impl BuiltinManeuver {
    /// The maneuver `kind` at `speed_kmh` on friction `mu` (defaults from [`LIST`] when None).
    pub fn new(
        kind: BuiltinKind,
        speed_kmh: Option<f64>,
        mu: Option<f64>,
        params: &VehicleParams,
    ) -> BuiltinManeuver {
        let entry = LIST
            .iter()
            .find(|e| e.kind == Some(kind))
            .expect("every kind is listed");
        let speed_mps = speed_kmh.unwrap_or(entry.speed_kmh) / 3.6;
        let mu = mu.unwrap_or(entry.mu);
        let target = TARGET_AY_FRACTION * mu * G;
        let ay_for_amplitude = match kind {
            BuiltinKind::RampSteer => 2.0 * mu * G,
            _ => target,
        };
        let delta = match kind {
            BuiltinKind::RampSteer => params.steady_state_delta_for_ay(speed_mps, ay_for_amplitude),
            _ => params.steady_state_delta_nonlinear(speed_mps, ay_for_amplitude, mu),
        };
        let amplitude = params.steering_ratio * delta;
        let wet = mu * WET_FACTOR;
        let amplitude_wet = params.steering_ratio
            * params.steady_state_delta_nonlinear(speed_mps, TARGET_AY_FRACTION * wet * G, wet);
        BuiltinManeuver {
            kind,
            name: entry.name,
            speed_mps,
            mu,
            duration_s: entry.duration_s,
            amplitude,
            amplitude_wet,
            path: Iso3888Path {
                start_m: speed_mps * LEAD_IN_S,
                offset_m: Iso3888Path::sized_offset(speed_mps, target),
            },
            params: params.clone(),
        }
    }

    /// Steering-wheel amplitude in degrees.
    pub fn amplitude_deg(&self) -> f64 {
        self.amplitude.to_degrees()
    }

    /// The maneuver's kind.
    pub fn kind(&self) -> BuiltinKind {
        self.kind
    }

    /// Target peak lateral acceleration of the default sizing, m/s².
    pub fn target_ay(&self) -> f64 {
        TARGET_AY_FRACTION * self.mu * G
    }

    /// Scales the maneuver's size (steering amplitude, or the lane offset of the double
    /// lane change, which stays within ISO 3888-1's 3.5 m). Returns false when the
    /// offset hit that cap.
    pub fn scale(&mut self, factor: f64) -> bool {
        match self.kind {
            BuiltinKind::DoubleLaneChange => {
                let want = self.path.offset_m * factor;
                self.path.offset_m = want.min(ISO_OFFSET_M);
                want <= ISO_OFFSET_M
            }
            _ => {
                self.amplitude *= factor;
                self.amplitude_wet *= factor;
                true
            }
        }
    }

    fn open_loop_steering(&self, t: f64) -> f64 {
        let a = self.amplitude;
        let s = t - LEAD_IN_S;
        if s < 0.0 {
            return 0.0;
        }
        match self.kind {
            BuiltinKind::SingleLaneChange => {
                let period = 2.5;
                if s < period {
                    a * (2.0 * PI * s / period).sin()
                } else {
                    0.0
                }
            }
            BuiltinKind::StepSteer => {
                let rate = 400f64.to_radians();
                (rate * s).min(a)
            }
            BuiltinKind::SineWithDwell => {
                let f = 0.7;
                let w = 2.0 * PI * f;
                let t34 = 0.75 / f; // end of the third quarter (second peak, negative)
                if s < t34 {
                    a * (w * s).sin()
                } else if s < t34 + 0.5 {
                    -a
                } else if s < t34 + 0.5 + 0.25 / f {
                    a * (w * (s - 0.5)).sin()
                } else {
                    0.0
                }
            }
            BuiltinKind::RampSteer => a * (s / 16.0).min(1.0),
            BuiltinKind::Circle
            | BuiltinKind::MuDrop
            | BuiltinKind::PowerOversteer
            | BuiltinKind::BrakeInTurn => a * (s / 2.0).min(1.0),
            BuiltinKind::Sweep => {
                let (f0, f1, len) = (0.1, 2.0, 20.0);
                if s < len {
                    let phase = 2.0 * PI * (f0 * s + (f1 - f0) * s * s / (2.0 * len));
                    a * phase.sin()
                } else {
                    0.0
                }
            }
            BuiltinKind::MuSteps => {
                let a = if self.wet(t) { self.amplitude_wet } else { a };
                a * (2.0 * PI * MU_STEPS_HZ * s).sin()
            }
            BuiltinKind::DoubleLaneChange => 0.0,
        }
    }

    /// `mu-steps` is on its wet stretch at `t`.
    fn wet(&self, t: f64) -> bool {
        self.kind == BuiltinKind::MuSteps && t >= WET_FROM_TO_S.0 && t < WET_FROM_TO_S.1
    }

    /// Pure-pursuit steering towards the ISO 3888-1 centre line.
    fn path_steering(&self, x: &State) -> f64 {
        let tx = x[idx::X] + lookahead_m(x);
        pure_pursuit(&self.params, x, tx, self.path.y(tx))
    }
}

/// The pure-pursuit driver's look-ahead distance at the car's speed, m.
fn lookahead_m(x: &State) -> f64 {
    (0.4 * speed(x)).max(5.0)
}

/// Pure pursuit: the steering-wheel angle (rad) that puts the car on the arc through
/// the ground point (`tx`, `ty`), with the linear model's understeer added.
pub(crate) fn pure_pursuit(p: &VehicleParams, x: &State, tx: f64, ty: f64) -> f64 {
    let v = speed(x).max(1.0);
    let (px, py, psi) = (x[idx::X], x[idx::Y], x[idx::PSI]);
    let (s, c) = psi.sin_cos();
    let (dx, dy) = (tx - px, ty - py);
    let lateral = -s * dx + c * dy;
    let dist2 = (dx * dx + dy * dy).max(1e-6);
    let curvature = 2.0 * lateral / dist2;
    let delta = (p.wheelbase_m() * curvature).atan() + p.understeer_gradient() * v * v * curvature;
    p.steering_ratio * delta
}

impl Maneuver for BuiltinManeuver {
    fn command(&mut self, t: f64, x: &State) -> Command {
        let sw = match self.kind {
            BuiltinKind::DoubleLaneChange => self.path_steering(x),
            _ => self.open_loop_steering(t),
        };
        let max = self.params.max_steering_wheel_deg.to_radians();
        // Speed is held by the controller during the lead-in; from the first steering
        // input the driver holds the accelerator still (ISO 7401, ISO 3888-1), except on
        // the steady circle and the ramp steer, driven at constant speed (ISO 4138).
        let grip_loss = t >= GRIP_LOSS_T_S;
        let drive = if self.kind == BuiltinKind::PowerOversteer
            && grip_loss
            && t < GRIP_LOSS_T_S + POWER_ON_S
        {
            let burst = self.params.max_motor_torque_nm * POWER_ON_SHARE;
            Drive::Torques {
                rl: burst,
                rr: burst,
            }
        } else if self.kind == BuiltinKind::BrakeInTurn {
            let braking = (t - BRAKE_T_S).max(0.0) * BRAKE_SHARE * self.mu * G;
            Drive::TargetSpeed {
                speed_mps: (self.speed_mps - braking).max(0.5 * self.speed_mps),
                yaw_torque_nm: 0.0,
            }
        } else if t < LEAD_IN_S
            || matches!(
                self.kind,
                BuiltinKind::Circle
                    | BuiltinKind::RampSteer
                    | BuiltinKind::MuDrop
                    | BuiltinKind::PowerOversteer
                    | BuiltinKind::MuSteps
            )
        {
            Drive::TargetSpeed {
                speed_mps: self.speed_mps,
                yaw_torque_nm: 0.0,
            }
        } else {
            Drive::HoldTorque { yaw_torque_nm: 0.0 }
        };
        let mu = if self.kind == BuiltinKind::MuDrop && grip_loss {
            self.mu * MU_DROP_FACTOR
        } else if self.wet(t) {
            self.mu * WET_FACTOR
        } else {
            self.mu
        };
        Command {
            steering_wheel_rad: sw.clamp(-max, max),
            drive,
            mu,
            road: Road::FLAT,
        }
    }

    fn duration(&self) -> f64 {
        self.duration_s
    }

    fn initial_speed(&self) -> f64 {
        self.speed_mps
    }

    fn describe(&self) -> String {
        let extra = match self.kind {
            BuiltinKind::DoubleLaneChange => format!(", lane offset {:.2} m", self.path.offset_m),
            _ => format!(", steering-wheel amplitude {:.1} deg", self.amplitude_deg()),
        };
        format!(
            "{} at {:.0} km/h, mu {:.2}{extra}",
            self.name,
            self.speed_mps * 3.6,
            self.mu
        )
    }
}
