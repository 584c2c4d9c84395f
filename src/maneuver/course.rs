//! The seeded road course (`course`): a drive from another generator than the training
//! drive's, for the generalization suite. Where the training drive commands steering
//! tones and speed targets segment by segment, here a driver follows a road: a seeded
//! chain of straights and arcs (radius 20–600 m, log-uniform, turning 30–160°) joined by
//! clothoid ramps of curvature, at the speed a driver picks for each bend (a share of
//! μ·g of lateral acceleration drawn per bend, 30–70 %, never above the drive's top
//! speed), braking for the bend ahead (planned at 0.12·μ·g, within what the rear motors' regeneration
//! gives) and accelerating out of it (0.2·μ·g), so braking and accelerating happen on the
//! way into and out of the bends, not between them. Steering is closed loop: pure
//! pursuit of the road's centre line.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::builtin::pure_pursuit;
use super::{Command, Drive, Maneuver, Road};
use crate::vehicle::{G, State, VehicleParams, idx};

/// Road sampling step, m.
const DS_M: f64 = 0.5;
/// Length of the curvature ramp between two pieces of road, m.
const RAMP_M: f64 = 25.0;
/// Braking and accelerating the driver plans with, × μ·g. The plan brakes gently: the
/// speed controller lags the profile and then brakes harder to catch up, and rear-axle
/// braking into a bend near the limit spins the car.
const BRAKE_SHARE: f64 = 0.12;
const ACCEL_SHARE: f64 = 0.2;
/// The driver's speed preview, s: the target is the profile this far ahead.
const PREVIEW_S: f64 = 1.0;
/// The steering's look-ahead, s of travel (at least [`MIN_LOOK_M`]): longer than the
/// lane change's 0.4 s, which at motorway speed would weave on a long bend.
const LOOK_S: f64 = 0.9;
const MIN_LOOK_M: f64 = 6.0;

/// One sample of the road: position, curvature and the driver's speed there.
#[derive(Copy, Clone, Debug)]
struct RoadPoint {
    x: f64,
    y: f64,
    speed_mps: f64,
}

/// A random road course, reproducible from its seed.
#[derive(Clone, Debug)]
pub struct CourseDrive {
    road: Vec<RoadPoint>,
    /// The sample nearest the car, searched forward from the last one.
    nearest: usize,
    duration: f64,
    seed: u64,
    mu: f64,
    top_speed_mps: f64,
    bends: usize,
    params: VehicleParams,
}

impl CourseDrive {
    /// A course for `duration` seconds from `seed`; `mu` and `top_speed_kmh`, when
    /// given, pin friction (else drawn, 0.3–1.0) and the top speed (else 90–150 km/h).
    pub fn new(
        seed: u64,
        duration: f64,
        mu: Option<f64>,
        top_speed_kmh: Option<f64>,
        params: &VehicleParams,
    ) -> CourseDrive {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mu = mu.unwrap_or_else(|| rng.random_range(0.3..1.0));
        let top = top_speed_kmh.unwrap_or_else(|| rng.random_range(90.0..150.0)) / 3.6;
        let length = top * duration * 1.2 + 300.0;
        let (curvature, limit, bends) = pieces(&mut rng, length, mu, top);
        let speed = speed_profile(&limit, mu);
        let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
        let road = curvature
            .iter()
            .zip(&speed)
            .map(|(k, v)| {
                let p = RoadPoint {
                    x,
                    y,
                    speed_mps: *v,
                };
                heading += k * DS_M;
                x += heading.cos() * DS_M;
                y += heading.sin() * DS_M;
                p
            })
            .collect();
        CourseDrive {
            road,
            nearest: 0,
            duration,
            seed,
            mu,
            top_speed_mps: top,
            bends,
            params: params.clone(),
        }
    }

    /// The road sample nearest the car, looked for a little ahead of the last one.
    fn track(&mut self, x: &State) -> usize {
        let (px, py) = (x[idx::X], x[idx::Y]);
        let d2 = |p: &RoadPoint| (p.x - px).powi(2) + (p.y - py).powi(2);
        let end = (self.nearest + 400).min(self.road.len());
        if let Some((i, _)) = self.road[self.nearest..end]
            .iter()
            .enumerate()
            .min_by(|a, b| d2(a.1).total_cmp(&d2(b.1)))
        {
            self.nearest += i;
        }
        self.nearest
    }
}

/// The road's curvature per sample (1/m, positive left), the speed limit each sample's
/// bend allows, and the number of bends: straights and arcs in turn, joined by ramps.
fn pieces(rng: &mut ChaCha8Rng, length: f64, mu: f64, top: f64) -> (Vec<f64>, Vec<f64>, usize) {
    let n = (length / DS_M) as usize;
    // Each piece: its curvature and the lateral share of μ·g the driver takes in it.
    let mut plan: Vec<(f64, f64, f64)> = vec![(150.0, 0.0, 0.0)];
    let mut total = 150.0;
    let mut bends = 0;
    while total < length {
        let (len, k, share) = if rng.random_bool(0.35) {
            (rng.random_range(40.0..250.0), 0.0, 0.0)
        } else {
            let radius = 20.0 * 30f64.powf(rng.random_range(0.0..1.0));
            let turn = rng.random_range(30.0f64..160.0).to_radians();
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            bends += 1;
            (radius * turn, side / radius, rng.random_range(0.3..0.7))
        };
        plan.push((len, k, share));
        total += len;
    }
    let mut curvature = Vec::with_capacity(n);
    let mut limit = Vec::with_capacity(n);
    let (mut piece, mut start) = (0usize, 0.0f64);
    for i in 0..n {
        let s = i as f64 * DS_M;
        while piece + 1 < plan.len() && s >= start + plan[piece].0 {
            start += plan[piece].0;
            piece += 1;
        }
        let (_, k, share) = plan[piece];
        // Ramp from the previous piece's curvature over the first RAMP_M of this one.
        let prev = piece.checked_sub(1).map_or(k, |p| plan[p].1);
        let u = ((s - start) / RAMP_M).clamp(0.0, 1.0);
        let kappa = prev + (k - prev) * u * u * (3.0 - 2.0 * u);
        curvature.push(kappa);
        let lateral = share.max(plan[piece.saturating_sub(1)].2) * mu * G;
        limit.push(if kappa.abs() > 1e-6 {
            (lateral / kappa.abs()).sqrt().min(top)
        } else {
            top
        });
    }
    (curvature, limit, bends)
}

/// The driver's speed along the road: each sample's limit, reached by braking at most
/// [`BRAKE_SHARE`]·μ·g before it and accelerating at most [`ACCEL_SHARE`]·μ·g after.
fn speed_profile(limit: &[f64], mu: f64) -> Vec<f64> {
    let mut v = limit.to_vec();
    let (brake, accel) = (BRAKE_SHARE * mu * G, ACCEL_SHARE * mu * G);
    for i in (0..v.len().saturating_sub(1)).rev() {
        v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * brake * DS_M).sqrt());
    }
    for i in 1..v.len() {
        v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * accel * DS_M).sqrt());
    }
    v
}

impl Maneuver for CourseDrive {
    fn command(&mut self, _t: f64, x: &State) -> Command {
        let i = self.track(x);
        let v = crate::vehicle::speed(x);
        let at = |ahead_m: f64| {
            let k = i + (ahead_m / DS_M) as usize;
            self.road[k.min(self.road.len() - 1)]
        };
        let target = at((LOOK_S * v).max(MIN_LOOK_M));
        let steer = pure_pursuit(&self.params, x, target.x, target.y);
        let max = self.params.max_steering_wheel_deg.to_radians();
        Command {
            steering_wheel_rad: steer.clamp(-max, max),
            drive: Drive::TargetSpeed {
                speed_mps: at(PREVIEW_S * v).speed_mps,
                yaw_torque_nm: 0.0,
            },
            mu: self.mu,
            road: Road::FLAT,
        }
    }

    fn duration(&self) -> f64 {
        self.duration
    }

    fn initial_speed(&self) -> f64 {
        self.road[0].speed_mps
    }

    fn describe(&self) -> String {
        format!(
            "road course, seed {}, {} bends over {:.1} km, top speed {:.0} km/h, mu {:.2}",
            self.seed,
            self.bends,
            self.road.len() as f64 * DS_M / 1000.0,
            self.top_speed_mps * 3.6,
            self.mu
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_speed_profile_brakes_before_a_bend_and_accelerates_after_it() {
        // 300 m straight at 30 m/s, a 20 m bend at 10 m/s, then straight again.
        let mut limit = vec![30.0; 1400];
        limit[800..840].fill(10.0);
        let v = speed_profile(&limit, 1.0);
        assert_eq!(v[820], 10.0);
        // Braking at 0.12 g: v² = 10² + 2·1.18·d reaches 30 m/s 339.8 m before the bend.
        let brake_start = v.iter().position(|&s| s < 30.0).unwrap();
        let d = (800 - brake_start) as f64 * DS_M;
        assert!((339.0..=340.5).contains(&d), "{d}");
        let decel = (v[760].powi(2) - v[770].powi(2)) / (2.0 * 10.0 * DS_M);
        assert!((decel - BRAKE_SHARE * G).abs() < 1e-9, "{decel}");
        assert!(v[841] < v[900] && v[900] < 30.0, "accelerating out");
    }

    #[test]
    fn a_course_is_reproducible_and_its_road_is_continuous() {
        let p = VehicleParams::default_sedan();
        let a = CourseDrive::new(7, 60.0, None, None, &p);
        let b = CourseDrive::new(7, 60.0, None, None, &p);
        assert_eq!(a.describe(), b.describe());
        assert!(a.bends > 3, "{}", a.describe());
        for w in a.road.windows(2) {
            let step = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            assert!((step - DS_M).abs() < 1e-9);
        }
        assert!(a.road.len() as f64 * DS_M > a.top_speed_mps * 60.0);
    }
}
