//! The seeded random training drive (`training`): rich enough to excite the network
//! over speed, friction, steering frequency and amplitude, and rear torques.
//!
//! The drive is a chain of segments of 4–12 s, each with its own target speed
//! (30–140 km/h, reached at up to 0.35·μ·g: acceleration and regeneration), friction
//! (0.2–1.0), one to three steering tones (0.05–2 Hz) — or, in 30 % of them, a steering
//! step (ramped in 0.15–1 s, then held) — sized for 20–98 % of μ·g in a steady turn
//! (skewed toward the limit), and, in half of them, a left/right rear torque difference
//! of up to ±300·μ N·m. The road under each segment has its own bank and grade (up to
//! ±[`MAX_BANK_DEG`] and ±[`MAX_GRADE_DEG`]), blended in over its first [`ROAD_BLEND_S`],
//! so a body-fixed accelerometer sees gravity as it does on real roads.
//!
//! [`Envelope::Full`] (`training-envelope`; config/train.toml `[data] envelope = "full"`)
//! fills the rest of the driving envelope, which the drive above leaves out and where
//! the estimate was found wrong (issue 23: low-speed tight turns on a dry road): a share
//! [`LOW_SPEED_SHARE`] of the segments targets 18–40 km/h, mostly on high friction, (the rest 30–160 km/h), with
//! slower steering there (the wheel angles are large), and a share
//! [`IN_TURN_SPEED_CHANGE_SHARE`] of the turning segments changes its target speed in
//! mid-turn, braking or accelerating within the friction circle (|a| ≤ 0.9·μ·g). The
//! default [`Envelope::Classic`] is the drive as it always was: the eval's and the
//! generalization suite's long drives are drives of it and must not move.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Command, Drive, Maneuver, Road};
use crate::vehicle::{G, State, VehicleParams, sideslip, speed};

/// Crossfade at both ends of a segment, s: steering and yaw torque fade to zero there,
/// so friction and speed-target jumps between segments happen while driving straight.
const FADE_S: f64 = 0.75;
/// Largest road bank of a segment, deg: highway superelevation reaches 6–8 % (3.4–4.6°);
/// ordinary crossfall is 2–2.5 % (about 1.3°).
pub const MAX_BANK_DEG: f64 = 4.0;
/// Largest grade of a segment, deg (7 %, a steep main road).
pub const MAX_GRADE_DEG: f64 = 4.0;
/// Time over which one segment's road slopes blend into the next's, s.
pub const ROAD_BLEND_S: f64 = 3.0;
/// [`Envelope::Full`]: share of the segments driven at 18–40 km/h.
pub const LOW_SPEED_SHARE: f64 = 0.3;
/// [`Envelope::Full`]: lowest target speed, km/h. The simulation ends below 14.4 km/h,
/// and a 15 km/h target in a tight turn under traction control undershoots to it.
const LOW_SPEED_MIN_KMH: f64 = 18.0;
/// [`Envelope::Full`]: share of the turning segments whose target speed changes in the turn.
pub const IN_TURN_SPEED_CHANGE_SHARE: f64 = 0.4;
/// [`Envelope::Full`]: the friction share the tyres may use in lateral and longitudinal
/// acceleration together while the speed changes in a turn.
const COMBINED_SHARE: f64 = 0.9;

/// Which part of the driving envelope the drive covers.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Envelope {
    /// 30–140 km/h, speed changes ramped from segment to segment (maneuver `training`).
    #[default]
    Classic,
    /// Also 18–40 km/h tight turns, up to 160 km/h, and braking and accelerating in
    /// turns (maneuver `training-envelope`).
    Full,
}

impl Envelope {
    /// The maneuver name of a drive of this envelope.
    pub fn maneuver_name(self) -> &'static str {
        match self {
            Envelope::Classic => "training",
            Envelope::Full => "training-envelope",
        }
    }
}

#[derive(Clone, Debug)]
struct Segment {
    start: f64,
    len: f64,
    speed_mps: f64,
    mu: f64,
    ay_fraction: f64,
    /// (frequency Hz, phase rad, weight)
    tones: Vec<(f64, f64, f64)>,
    yaw_torque_nm: f64,
    /// Instead of the tones, a steering step: ramp time s and sign, then held.
    step: Option<(f64, f64)>,
    /// Road slopes, rad.
    road: Road,
    /// From this time into the segment (s), this target speed (m/s), ramped at the
    /// acceleration the friction circle leaves over by the turn.
    speed_change: Option<(f64, f64)>,
}

/// A random drive, reproducible from its seed.
#[derive(Clone, Debug)]
pub struct TrainingDrive {
    segments: Vec<Segment>,
    duration: f64,
    seed: u64,
    envelope: Envelope,
    params: VehicleParams,
    ramped_target: f64,
    last_t: f64,
}

impl TrainingDrive {
    /// A drive of `duration` seconds from `seed`. `mu` and `speed_kmh`, when given, pin
    /// friction or speed instead of drawing them.
    pub fn new(
        seed: u64,
        duration: f64,
        mu: Option<f64>,
        speed_kmh: Option<f64>,
        params: &VehicleParams,
    ) -> TrainingDrive {
        TrainingDrive::with_envelope(seed, duration, mu, speed_kmh, params, Envelope::Classic)
    }

    /// As [`new`](TrainingDrive::new), over `envelope`. [`Envelope::Classic`] gives
    /// exactly the drive of `new`: the extra draws of [`Envelope::Full`] come after a
    /// segment's classic ones.
    pub fn with_envelope(
        seed: u64,
        duration: f64,
        mu: Option<f64>,
        speed_kmh: Option<f64>,
        params: &VehicleParams,
        envelope: Envelope,
    ) -> TrainingDrive {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut segments = Vec::new();
        let mut t = 0.0;
        while t < duration {
            let len = rng.random_range(4.0..12.0);
            let straight = rng.random_bool(0.15);
            let n_tones = rng.random_range(1..=3);
            let tones = (0..n_tones)
                .map(|_| {
                    // Log-uniform frequency 0.05..2 Hz.
                    let f = 0.05 * (40f64).powf(rng.random_range(0.0..1.0));
                    (
                        f,
                        rng.random_range(0.0..2.0 * PI),
                        rng.random_range(0.3..1.0),
                    )
                })
                .collect();
            let mut seg = Segment {
                start: t,
                len,
                speed_mps: speed_kmh.unwrap_or_else(|| rng.random_range(30.0..140.0)) / 3.6,
                mu: mu.unwrap_or_else(|| rng.random_range(0.2..1.0)),
                ay_fraction: if straight {
                    0.0
                } else {
                    // Skewed toward the limit, where β is hardest to know.
                    0.2 + 0.78 * rng.random_range(0.0f64..1.0).sqrt()
                },
                tones,
                yaw_torque_nm: if rng.random_bool(0.5) {
                    rng.random_range(-300.0..300.0)
                } else {
                    0.0
                },
                step: rng.random_bool(0.3).then(|| {
                    (
                        rng.random_range(0.15..1.0),
                        if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                    )
                }),
                road: Road {
                    bank_rad: rng.random_range(-MAX_BANK_DEG..=MAX_BANK_DEG).to_radians(),
                    grade_rad: rng
                        .random_range(-MAX_GRADE_DEG..=MAX_GRADE_DEG)
                        .to_radians(),
                },
                speed_change: None,
            };
            if envelope == Envelope::Full {
                full_envelope(&mut seg, &mut rng, mu.is_some(), speed_kmh.is_some());
            }
            segments.push(seg);
            t += len;
        }
        let first = segments[0].speed_mps;
        TrainingDrive {
            segments,
            duration,
            seed,
            envelope,
            params: params.clone(),
            ramped_target: first,
            last_t: 0.0,
        }
    }

    /// The segment's target speed and the fastest it may be ramped at, `s` into it.
    fn speed_target(seg: &Segment, s: f64) -> (f64, f64) {
        match seg.speed_change {
            Some((at, target)) if s >= at => {
                let f = seg.ay_fraction.min(COMBINED_SHARE);
                let share = (COMBINED_SHARE * COMBINED_SHARE - f * f).sqrt().min(0.5);
                (target, share * seg.mu * G)
            }
            _ => (seg.speed_mps, 0.35 * seg.mu * G),
        }
    }

    fn index(&self, t: f64) -> usize {
        self.segments
            .partition_point(|s| s.start <= t)
            .saturating_sub(1)
    }

    fn segment(&self, t: f64) -> &Segment {
        &self.segments[self.index(t)]
    }

    /// The road at `t`: the segment's slopes, blended from the previous segment's.
    fn road(&self, t: f64) -> Road {
        let i = self.index(t);
        let now = self.segments[i].road;
        let Some(prev) = i.checked_sub(1).map(|p| self.segments[p].road) else {
            return now;
        };
        let u = ((t - self.segments[i].start) / ROAD_BLEND_S).clamp(0.0, 1.0);
        let w = u * u * (3.0 - 2.0 * u);
        Road {
            bank_rad: prev.bank_rad + w * (now.bank_rad - prev.bank_rad),
            grade_rad: prev.grade_rad + w * (now.grade_rad - prev.grade_rad),
        }
    }
}

/// The draws [`Envelope::Full`] adds to a classic segment (`pinned_mu`, `pinned_speed`:
/// friction or speed are given, so kept).
fn full_envelope(seg: &mut Segment, rng: &mut ChaCha8Rng, pinned_mu: bool, pinned_speed: bool) {
    let low = rng.random_bool(LOW_SPEED_SHARE);
    let kmh = if low {
        rng.random_range(LOW_SPEED_MIN_KMH..40.0)
    } else {
        rng.random_range(30.0..160.0)
    };
    let dry = rng.random_range(0.2..1.0);
    let change = rng.random_bool(IN_TURN_SPEED_CHANGE_SHARE);
    let at = FADE_S + rng.random_range(0.2..0.6) * (seg.len - 2.0 * FADE_S);
    let factor = rng.random_range(0.5..1.6);
    if pinned_speed {
        return;
    }
    seg.speed_mps = kmh / 3.6;
    if low {
        if !pinned_mu {
            // Tight low-speed turns are mostly driven on dry roads (junctions, car
            // parks): the larger of two friction draws.
            seg.mu = seg.mu.max(dry);
        }
        // A tight turn at low speed takes hundreds of degrees of steering wheel: a
        // driver turns it at 0.01–0.5 Hz, or ramps a step in over 0.3–2 s.
        for tone in &mut seg.tones {
            tone.0 *= 0.25;
        }
        if let Some((ramp, _)) = &mut seg.step {
            *ramp *= 2.0;
        }
    }
    if change && seg.ay_fraction > 0.0 {
        // Braking or accelerating in the turn: the turn keeps at most 80 % of μ·g so
        // the friction circle leaves at least 0.4·μ·g for the speed change.
        seg.ay_fraction = seg.ay_fraction.min(0.8);
        seg.speed_change = Some((at, (kmh * factor).clamp(LOW_SPEED_MIN_KMH, 160.0) / 3.6));
    }
}

impl Maneuver for TrainingDrive {
    fn command(&mut self, t: f64, x: &State) -> Command {
        let seg = self.segment(t).clone();
        let s = t - seg.start;
        let fade = |u: f64| (0.5 * (1.0 - (PI * (u / FADE_S).clamp(0.0, 1.0)).cos())).min(1.0);
        let window = fade(s) * fade(seg.len - s);
        let v = speed(x).max(5.0);
        // Normalise the tone sum so its peak is about 1, then size it like the built-ins.
        let weight: f64 = seg.tones.iter().map(|t| t.2).sum();
        let wave: f64 = match seg.step {
            // Smooth ramp from FADE_S on, then held until the segment fades out.
            Some((ramp, sign)) => {
                let u = ((s - FADE_S) / ramp).clamp(0.0, 1.0);
                sign * u * u * (3.0 - 2.0 * u)
            }
            None => {
                seg.tones
                    .iter()
                    .map(|(f, ph, w)| w * (2.0 * PI * f * s + ph).sin())
                    .sum::<f64>()
                    / weight.max(1e-9)
            }
        };
        let amplitude = self.params.steering_ratio
            * self
                .params
                .steady_state_delta_nonlinear(v, seg.ay_fraction * seg.mu * G, seg.mu);
        // Speed target ramps at most 0.35·μ·g, so acceleration and regeneration phases
        // stay within what the tyres can carry.
        let dt = (t - self.last_t).max(0.0);
        self.last_t = t;
        let (target, max_rate) = Self::speed_target(&seg, s);
        let err = target - self.ramped_target;
        self.ramped_target += err.clamp(-max_rate * dt, max_rate * dt);
        let max = self.params.max_steering_wheel_deg.to_radians();
        // A test driver catches a slide: past 4° of sideslip the steering blends into
        // counter-steer (road wheels along the velocity, δ = β) and the torque split
        // fades, fully at 8°. Training data stays on the road, not in a spin.
        let beta = sideslip(x);
        let keep = (1.0 - (beta.abs().to_degrees() - 4.0) / 4.0).clamp(0.0, 1.0);
        let steer =
            amplitude * wave * window * keep + self.params.steering_ratio * beta * (1.0 - keep);
        Command {
            steering_wheel_rad: steer.clamp(-max, max),
            drive: Drive::TargetSpeed {
                speed_mps: self.ramped_target,
                yaw_torque_nm: seg.yaw_torque_nm * seg.mu * window * keep,
            },
            mu: seg.mu,
            road: self.road(t),
        }
    }

    fn duration(&self) -> f64 {
        self.duration
    }

    fn initial_speed(&self) -> f64 {
        self.segments[0].speed_mps
    }

    fn describe(&self) -> String {
        format!(
            "{} drive, seed {}, {} segments over {:.0} s",
            self.envelope.maneuver_name(),
            self.seed,
            self.segments.len(),
            self.duration
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_is_the_old_drive_and_full_fills_the_envelope() {
        let p = VehicleParams::default_sedan();
        let old = TrainingDrive::new(90_001, 600.0, None, None, &p);
        let classic =
            TrainingDrive::with_envelope(90_001, 600.0, None, None, &p, Envelope::Classic);
        assert_eq!(
            format!("{:?}", old.segments),
            format!("{:?}", classic.segments)
        );
        let full = TrainingDrive::with_envelope(1000, 600.0, None, None, &p, Envelope::Full);
        let kmh: Vec<f64> = full.segments.iter().map(|s| s.speed_mps * 3.6).collect();
        assert!(kmh.iter().any(|&v| v < 30.0) && kmh.iter().any(|&v| v > 140.0));
        assert!(
            kmh.iter()
                .all(|&v| (LOW_SPEED_MIN_KMH..=160.0).contains(&v))
        );
        assert!(full.segments.iter().any(|s| s.speed_change.is_some()));
    }
}
