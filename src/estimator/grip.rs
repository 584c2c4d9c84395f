//! The road's friction μ, estimated online from how the car works its tyres.
//!
//! μ shows only where a tyre nears its limit: in the linear range every μ above the one
//! the forces need predicts the same force. So the estimate is a grid Bayes filter over
//! μ: each axle's lateral force (from the equations of motion: m·a_y, I_z·γ̇ and the
//! rear motors' yaw moment) is compared, for every candidate μ, with what a tyre curve
//! gives at the axle's slip angle (from the published β of the previous tick, the yaw
//! rate and the steering). Gentle driving rules out only the μ below what the forces
//! need; the posterior keeps its place and widens ("holds its last value, σ growing");
//! near the limit the candidates separate and σ shrinks. A road change is a jump the
//! filter allows at every update (a small share of the posterior spread over the grid),
//! so it reconverges once the tyres are worked again.
//!
//! The tyre curve's shape is not known on a real road, so every update weighs μ under
//! two shapes that bracket it, one linear up to half its grip (Dugoff's) and one that
//! bends from the start (the Magic Formula with the car file's shape and curvature
//! factors), and takes their mean: where they disagree on μ the posterior keeps both.
//! μ̂ is the posterior's mean; MU_SIGMA its spread. VALID needs a small
//! spread and the tyres worked within the last second.
//!
//! Why not the other methods the issue lists: the slip slope (drive torque against
//! wheel slip) needs the longitudinal stiffness to depend on μ, which neither tyre
//! model here (nor the brush model) has; the understeer reference (δ − L·γ/v_x against
//! the two axles' slip) is β-free but cancels on a car whose axles saturate together,
//! which the shipped car almost does (front and rear F_z/C within 3 %).

use serde::{Deserialize, Serialize};

use crate::vehicle::{G, VehicleParams};

/// Candidate μ: from [`MU_MIN`] in steps of [`MU_STEP`].
pub const MU_MIN: f64 = 0.1;
/// Grid step.
pub const MU_STEP: f64 = 0.05;
/// Number of candidates (0.10 … 2.00: a race car with downforce reaches 1.7 g).
pub const MU_CELLS: usize = 39;
/// The grid is updated this often, s (μ changes slowly; the frames go out at this rate).
pub const UPDATE_S: f64 = 0.05;
/// MU_SIGMA at or below this: μ is observed (VALID).
pub const VALID_SIGMA: f64 = 0.1;
/// μ is confirmed only while the car uses at least this share of μ̂·g...
pub const WORKED: f64 = 0.5;
/// ...or did so at most this long ago, s: after that a new road may have come unseen.
const HOLD_S: f64 = 1.0;
/// Below this speed the slip angles are not defined well enough to use, m/s.
pub const MIN_SPEED_MPS: f64 = 5.0;
/// Time constant of the inputs' low-pass, s (an accelerometer's vibration averages out).
const LOWPASS_S: f64 = 0.1;
/// The force errors are correlated over this, s: each update counts for UPDATE_S of it.
const ERROR_TIME_S: f64 = 0.5;
/// The tyre curve's own error, share of the axle's grip μ·F_z.
const CURVE_ERROR: f64 = 0.06;
/// Measurement error of the lateral acceleration after the low-pass, m/s².
const AY_ERROR_MPS2: f64 = 0.15;
/// Error of the slip angle besides β's own σ (steering offset, compliance), rad.
const SLIP_ERROR_RAD: f64 = 0.005;
/// μ's random walk, per √s: the posterior widens by this when nothing is seen.
const MU_WALK_PER_SQRT_S: f64 = 0.02;
/// Share of the posterior spread over the whole grid at every update: a road change.
const JUMP_SHARE: f64 = 0.002;

/// GRIP STATUS bits (see dbc/sideslip.dbc).
pub mod status {
    /// An input is stale: nothing was learned this update.
    pub const STALE: u8 = 1 << 0;
    /// MU_SIGMA is above [`super::VALID_SIGMA`], or the car has not used
    /// [`super::WORKED`] of μ̂·g within the last second: the tyres have not been worked
    /// enough, lately, to tell μ (a new road may have come unseen).
    pub const UNOBSERVABLE: u8 = 1 << 1;
    /// The slip angles' reference (the published β) is not valid: nothing was learned.
    pub const NO_SLIP_REFERENCE: u8 = 1 << 2;
    /// Slower than [`super::MIN_SPEED_MPS`]: nothing was learned.
    pub const LOW_SPEED: u8 = 1 << 3;
    /// Bits that clear VALID.
    pub const INVALIDATING: u8 = STALE | UNOBSERVABLE | NO_SLIP_REFERENCE | LOW_SPEED;
}

/// The car's parameters the estimator needs, stored in the model file so the daemon,
/// replay and eval use those of the car the model was trained for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripParams {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw inertia, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// CG to front axle, m.
    pub lf_m: f64,
    /// CG to rear axle, m.
    pub lr_m: f64,
    /// CG height, m (longitudinal load transfer).
    pub cg_height_m: f64,
    /// Track width, m (the rear motors' yaw moment).
    pub track_m: f64,
    /// Wheel radius, m (motor torque to force).
    pub wheel_radius_m: f64,
    /// Front axle cornering stiffness (both tyres), N/rad.
    pub c_front_axle_n_per_rad: f64,
    /// Rear axle cornering stiffness, N/rad.
    pub c_rear_axle_n_per_rad: f64,
    /// Magic Formula shape factor C of the lateral curve.
    pub mf_shape_c: f64,
    /// Magic Formula curvature factor E.
    pub mf_curvature_e: f64,
    /// Accelerometer ahead of the CG, m.
    pub imu_x_m: f64,
}

impl GripParams {
    /// The parameters of car `p`.
    pub fn for_vehicle(p: &VehicleParams) -> GripParams {
        let (cf, cr) = p.axle_cornering_stiffness();
        GripParams {
            mass_kg: p.mass_kg,
            yaw_inertia_kgm2: p.yaw_inertia_kgm2,
            lf_m: p.lf_m,
            lr_m: p.lr_m,
            cg_height_m: p.cg_height_m,
            track_m: p.track_m,
            wheel_radius_m: p.wheel_radius_m,
            c_front_axle_n_per_rad: cf,
            c_rear_axle_n_per_rad: cr,
            mf_shape_c: p.mf_lateral_shape_c,
            mf_curvature_e: p.mf_lateral_curvature_e,
            imu_x_m: p.imu_x_m,
        }
    }

    /// Range checks; the first problem.
    pub fn check(&self) -> Result<(), String> {
        crate::config_file::check_positive(
            "grip",
            &[
                ("mass_kg", self.mass_kg),
                ("yaw_inertia_kgm2", self.yaw_inertia_kgm2),
                ("lf_m", self.lf_m),
                ("lr_m", self.lr_m),
                ("cg_height_m", self.cg_height_m),
                ("track_m", self.track_m),
                ("wheel_radius_m", self.wheel_radius_m),
                ("c_front_axle_n_per_rad", self.c_front_axle_n_per_rad),
                ("c_rear_axle_n_per_rad", self.c_rear_axle_n_per_rad),
            ],
        )?;
        if !(self.mf_shape_c.is_finite() && self.mf_shape_c > 1.0 && self.mf_shape_c < 2.0) {
            return Err(format!(
                "grip.mf_shape_c = {}: expected a number between 1 and 2 (a lateral curve with a peak)",
                self.mf_shape_c
            ));
        }
        if !(self.mf_curvature_e.is_finite() && self.mf_curvature_e < 1.0) {
            return Err(format!(
                "grip.mf_curvature_e = {}: expected a number below 1",
                self.mf_curvature_e
            ));
        }
        if !self.imu_x_m.is_finite() {
            return Err(format!(
                "grip.imu_x_m = {}: expected a number",
                self.imu_x_m
            ));
        }
        Ok(())
    }
}

/// One tick's grip estimate.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GripEstimate {
    /// μ̂: the posterior's mean.
    pub mu: f64,
    /// Its spread (the posterior's standard deviation).
    pub mu_sigma: f64,
    /// How much of μ̂·g the car uses: √(a_x² + a_y²)/(μ̂·g), low-passed.
    pub utilisation: f64,
    /// No invalidating [`status`] bit.
    pub valid: bool,
    /// [`status`] bits.
    pub status: u8,
    /// The grid was updated at this tick: a GRIP frame is due.
    pub fresh: bool,
}

/// What the estimator reads at each tick (SI units; NaN where not mapped).
#[derive(Copy, Clone, Debug)]
pub struct GripInputs {
    /// Longitudinal speed, m/s.
    pub vx: f64,
    /// Longitudinal acceleration, m/s².
    pub ax: f64,
    /// Lateral acceleration at the IMU, m/s².
    pub ay: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Road-wheel steering angle, rad.
    pub delta: f64,
    /// Rear motor torques, N·m (NaN: the car does not send them).
    pub torque_rl: f64,
    /// See `torque_rl`.
    pub torque_rr: f64,
    /// Some input is stale.
    pub stale: bool,
    /// The published β of the previous tick, deg.
    pub beta_deg: f64,
    /// Its σ, deg.
    pub beta_sigma_deg: f64,
    /// It was VALID.
    pub beta_valid: bool,
}

/// The two tyre shapes the grid runs over.
#[derive(Copy, Clone, Debug)]
enum Shape {
    Dugoff,
    MagicFormula { c: f64, e: f64 },
}

impl Shape {
    /// The force as a share of the grip at the normalised slip x = C·|tan α|/(μ·F_z),
    /// and its slope d share/dx (for the slip angle's share of the error).
    #[inline]
    fn share_and_slope(self, x: f64) -> (f64, f64) {
        match self {
            // Dugoff, pure slip: linear while λ = 1/(2x) ≥ 1, then (2 − λ)λ·x.
            Shape::Dugoff => {
                if x <= 0.5 {
                    (x, 1.0)
                } else {
                    (1.0 - 0.25 / x, 0.25 / (x * x))
                }
            }
            // y = sin(C·atan φ), φ = Bs − E(Bs − atan Bs), B·s = x/C (slope 1 at 0).
            Shape::MagicFormula { c, e } => {
                let bs = x / c;
                let phi = bs - e * (bs - bs.atan());
                let (sin, cos) = (c * phi.atan()).sin_cos();
                let bs2 = bs * bs;
                (sin, cos / (1.0 + phi * phi) * (1.0 - e * bs2 / (1.0 + bs2)))
            }
        }
    }
}

/// One axle's measured state at an update.
#[derive(Copy, Clone, Debug)]
struct Axle {
    /// Lateral force, N (sign as the slip gives it: F_y = −C·α in the linear range).
    fy: f64,
    /// Longitudinal force, N.
    fx: f64,
    /// Normal load, N.
    fz: f64,
    /// tan of the slip angle.
    tan_alpha: f64,
    /// Cornering stiffness, N/rad.
    c: f64,
    /// The slip angle's σ, rad.
    alpha_sigma: f64,
}

/// The inputs after the low-pass, SI units (β in rad).
#[derive(Copy, Clone, Debug)]
struct Filtered {
    vx: f64,
    ax: f64,
    ay: f64,
    yaw_rate: f64,
    yaw_accel: f64,
    delta: f64,
    /// Rear motor torques summed (0 without them), and right minus left.
    torque_sum: f64,
    torque_diff: f64,
    /// The car sends its rear motor torques.
    torques: bool,
    beta: f64,
}

/// First-order low-pass with its own start.
#[derive(Copy, Clone, Debug, Default)]
struct LowPass {
    y: Option<f64>,
}

impl LowPass {
    fn push(&mut self, x: f64, dt: f64, tau: f64) -> f64 {
        // A value that is not a number (a signal not yet seen) is held over; the
        // first number starts the filter.
        let y = match self.y {
            Some(y) if y.is_finite() && x.is_finite() => y + (x - y) * (dt / (tau + dt)),
            Some(y) if y.is_finite() => y,
            _ => x,
        };
        self.y = Some(y);
        y
    }
}

/// The online friction estimator.
#[derive(Clone, Debug)]
pub struct GripEstimator {
    p: GripParams,
    shapes: [Shape; 2],
    /// Posterior over the μ cells, normalised.
    posterior: [f64; MU_CELLS],
    filt: [LowPass; 8],
    last_t_ns: Option<i64>,
    last_update_ns: Option<i64>,
    /// When the car last used at least [`WORKED`] of μ̂·g.
    last_worked_ns: Option<i64>,
    last_yaw_rate: f64,
    yaw_accel: LowPass,
    out: GripEstimate,
}

/// Index of each low-passed input in `filt`.
mod lp {
    pub const VX: usize = 0;
    pub const AX: usize = 1;
    pub const AY: usize = 2;
    pub const YAW: usize = 3;
    pub const DELTA: usize = 4;
    pub const T_SUM: usize = 5;
    pub const T_DIFF: usize = 6;
    pub const BETA: usize = 7;
}

fn cell_mu(k: usize) -> f64 {
    MU_MIN + MU_STEP * k as f64
}

impl GripEstimator {
    /// An estimator for the car `p` (checked by the model file), starting with every μ
    /// on the grid equally likely.
    pub fn new(p: GripParams) -> GripEstimator {
        let shapes = [
            Shape::Dugoff,
            Shape::MagicFormula {
                c: p.mf_shape_c,
                e: p.mf_curvature_e,
            },
        ];
        let mut g = GripEstimator {
            p,
            shapes,
            posterior: [1.0 / MU_CELLS as f64; MU_CELLS],
            filt: Default::default(),
            last_t_ns: None,
            last_update_ns: None,
            last_worked_ns: None,
            last_yaw_rate: f64::NAN,
            yaw_accel: LowPass::default(),
            out: GripEstimate {
                mu: f64::NAN,
                mu_sigma: f64::NAN,
                utilisation: f64::NAN,
                valid: false,
                status: status::UNOBSERVABLE,
                fresh: false,
            },
        };
        g.summarise(status::UNOBSERVABLE, 0.0, false);
        g
    }

    /// Takes one tick at `t_ns`; returns the estimate (fresh every [`UPDATE_S`]).
    pub fn update(&mut self, t_ns: i64, x: &GripInputs) -> GripEstimate {
        let dt = match self.last_t_ns {
            Some(t0) if t_ns > t0 => (t_ns - t0) as f64 * 1e-9,
            _ => 0.0,
        };
        self.last_t_ns = Some(t_ns);
        let f = self.low_pass(dt, x);

        let due = self
            .last_update_ns
            .is_none_or(|t0| (t_ns - t0) as f64 * 1e-9 >= UPDATE_S - 1e-6);
        if !due {
            self.out.fresh = false;
            return self.out;
        }
        let step_s = self
            .last_update_ns
            .map_or(UPDATE_S, |t0| (t_ns - t0) as f64 * 1e-9);
        self.last_update_ns = Some(t_ns);
        self.predict(step_s);

        let mut st = 0u8;
        let inputs = [f.vx, f.ax, f.ay, f.yaw_rate, f.delta];
        if x.stale || inputs.iter().any(|v| !v.is_finite()) {
            st |= status::STALE;
        }
        if !(x.beta_valid && f.beta.is_finite()) {
            st |= status::NO_SLIP_REFERENCE;
        }
        if f.vx.is_nan() || f.vx < MIN_SPEED_MPS {
            st |= status::LOW_SPEED;
        }
        if st == 0 {
            let axles = self.axles(&f, x.beta_sigma_deg.to_radians());
            self.learn(&axles, step_s);
        }
        let a = f.ax.hypot(f.ay);
        if st == 0 && a >= WORKED * self.out.mu * G {
            self.last_worked_ns = Some(t_ns);
        }
        let recent = self
            .last_worked_ns
            .is_some_and(|t0| (t_ns - t0) as f64 * 1e-9 <= HOLD_S);
        if !recent {
            st |= status::UNOBSERVABLE;
        }
        self.summarise(st, a, true)
    }

    /// The inputs low-passed (the yaw acceleration from the low-passed yaw rate), at a
    /// tick `dt` after the last.
    fn low_pass(&mut self, dt: f64, x: &GripInputs) -> Filtered {
        let f = &mut self.filt;
        let torques = x.torque_rl.is_finite() && x.torque_rr.is_finite();
        let (t_sum, t_diff) = if torques {
            (x.torque_rl + x.torque_rr, x.torque_rr - x.torque_rl)
        } else {
            (0.0, 0.0)
        };
        let yaw_rate = f[lp::YAW].push(x.yaw_rate, dt, LOWPASS_S);
        let yaw_accel_raw = if dt > 0.0 && self.last_yaw_rate.is_finite() {
            (yaw_rate - self.last_yaw_rate) / dt
        } else {
            0.0
        };
        self.last_yaw_rate = yaw_rate;
        Filtered {
            vx: f[lp::VX].push(x.vx, dt, LOWPASS_S),
            ax: f[lp::AX].push(x.ax, dt, LOWPASS_S),
            ay: f[lp::AY].push(x.ay, dt, LOWPASS_S),
            yaw_rate,
            yaw_accel: self.yaw_accel.push(yaw_accel_raw, dt, LOWPASS_S),
            delta: f[lp::DELTA].push(x.delta, dt, LOWPASS_S),
            torque_sum: f[lp::T_SUM].push(t_sum, dt, LOWPASS_S),
            torque_diff: f[lp::T_DIFF].push(t_diff, dt, LOWPASS_S),
            torques,
            // β enters low-passed like the forces, so slip and force are of one instant.
            beta: f[lp::BETA].push(x.beta_deg.to_radians(), dt, LOWPASS_S),
        }
    }

    /// The two axles' forces and slip from the low-passed inputs; `beta_sigma` rad.
    fn axles(&self, f: &Filtered, beta_sigma: f64) -> [Axle; 2] {
        let Filtered {
            vx,
            ax,
            ay,
            yaw_rate: yaw,
            yaw_accel,
            delta,
            torque_sum: t_sum,
            torque_diff: t_diff,
            torques,
            beta,
        } = *f;
        let p = &self.p;
        let l = p.lf_m + p.lr_m;
        let ay_cg = ay - p.imu_x_m * yaw_accel;
        let mz = t_diff / p.wheel_radius_m * 0.5 * p.track_m;
        // m·a_y = F_yf + F_yr, I_z·γ̇ = l_f·F_yf − l_r·F_yr + M_z.
        let fyf = (p.lr_m * p.mass_kg * ay_cg + p.yaw_inertia_kgm2 * yaw_accel - mz) / l;
        let fyr = (p.lf_m * p.mass_kg * ay_cg - p.yaw_inertia_kgm2 * yaw_accel + mz) / l;
        let transfer = p.mass_kg * ax * p.cg_height_m / l;
        let fzf = (p.mass_kg * G * p.lr_m / l - transfer).max(0.0);
        let fzr = (p.mass_kg * G * p.lf_m / l + transfer).max(0.0);
        let fx_total = p.mass_kg * ax;
        let (fxf, fxr) = if torques {
            let fxr = t_sum / p.wheel_radius_m;
            (fx_total - fxr, fxr)
        } else {
            let share = fzf / (fzf + fzr).max(1.0);
            (fx_total * share, fx_total * (1.0 - share))
        };
        let alpha_f = beta + p.lf_m * yaw / vx - delta;
        let alpha_r = beta - p.lr_m * yaw / vx;
        let alpha_sigma = beta_sigma.hypot(SLIP_ERROR_RAD);
        [
            Axle {
                fy: fyf,
                fx: fxf,
                fz: fzf,
                tan_alpha: alpha_f.tan(),
                c: p.c_front_axle_n_per_rad,
                alpha_sigma,
            },
            Axle {
                fy: fyr,
                fx: fxr,
                fz: fzr,
                tan_alpha: alpha_r.tan(),
                c: p.c_rear_axle_n_per_rad,
                alpha_sigma,
            },
        ]
    }

    /// The road may have changed: μ walks, and a small share jumps anywhere.
    fn predict(&mut self, step_s: f64) {
        let spread = MU_WALK_PER_SQRT_S * step_s.max(0.0).sqrt() / MU_STEP;
        // A three-tap kernel with the walk's variance (spread² cells²), reflecting ends.
        let side = (0.5 * spread * spread).min(0.25);
        let jump = JUMP_SHARE * (step_s / UPDATE_S).min(10.0);
        let uniform = jump / MU_CELLS as f64;
        let old = self.posterior;
        for k in 0..MU_CELLS {
            let left = old[k.saturating_sub(1)];
            let right = old[(k + 1).min(MU_CELLS - 1)];
            let walked = (1.0 - 2.0 * side) * old[k] + side * (left + right);
            self.posterior[k] = (1.0 - jump) * walked + uniform;
        }
        self.normalise();
    }

    /// Weighs every μ by how well it predicts the axles' lateral forces, under either
    /// tyre shape (the likelihood of an update is the shapes' mean: neither is assumed
    /// to be the road's for good, so where they disagree on μ the posterior keeps both).
    fn learn(&mut self, axles: &[Axle; 2], step_s: f64) {
        let weight = (step_s / ERROR_TIME_S).min(1.0);
        let ay_var = (AY_ERROR_MPS2 * self.p.mass_kg * 0.5).powi(2);
        for k in 0..MU_CELLS {
            let mu = cell_mu(k);
            // Per axle, whatever the shape: its lateral grip (what the longitudinal
            // force leaves of μ·F_z) and the normalised slip.
            let at = axles.map(|a| {
                let grip = ((mu * a.fz).powi(2) - a.fx * a.fx).max(0.0).sqrt().max(1.0);
                (grip, a.c * a.tan_alpha.abs() / grip)
            });
            let mut likelihood = 0.0;
            for shape in &self.shapes {
                let mut chi2 = 0.0;
                for (a, &(grip, x)) in axles.iter().zip(&at) {
                    let (share, slope) = shape.share_and_slope(x);
                    let predicted = -a.tan_alpha.signum() * grip * share;
                    // dF/dα = grip · slope · dx/dα, and dx/dα = C/grip.
                    let slip_part = slope * a.c * a.alpha_sigma;
                    let var = (CURVE_ERROR * grip).powi(2) + ay_var + slip_part * slip_part;
                    chi2 += (a.fy - predicted).powi(2) / var;
                }
                likelihood += 0.5 * (-0.5 * weight * chi2).exp();
            }
            self.posterior[k] *= likelihood;
        }
        self.normalise();
    }

    fn normalise(&mut self) {
        let total: f64 = self.posterior.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            // Every candidate ruled out at once (a force beyond any grid μ): start over.
            self.posterior = [1.0 / MU_CELLS as f64; MU_CELLS];
            return;
        }
        for v in &mut self.posterior {
            *v /= total;
        }
    }

    /// μ̂ (the posterior's mean), σ (its spread) and the utilisation of the total
    /// acceleration `a` into `out`, with the status bits `st`.
    fn summarise(&mut self, st: u8, a: f64, fresh: bool) -> GripEstimate {
        let marginal = self.posterior;
        // The mean, not the mode: where the tyres have not told μ the posterior is flat
        // above what the forces need, and its mode sits at whichever end of the grid.
        let mu: f64 = (0..MU_CELLS).map(|k| marginal[k] * cell_mu(k)).sum();
        let var: f64 = (0..MU_CELLS)
            .map(|k| marginal[k] * (cell_mu(k) - mu).powi(2))
            .sum();
        // A cell's width is the least the grid can tell.
        let sigma = (var + MU_STEP * MU_STEP / 12.0).sqrt();
        let mut st = st;
        if sigma > VALID_SIGMA {
            st |= status::UNOBSERVABLE;
        }
        self.out = GripEstimate {
            mu,
            mu_sigma: sigma,
            utilisation: a / (mu * G),
            valid: st & status::INVALIDATING == 0,
            status: st,
            fresh,
        };
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> GripParams {
        GripParams::for_vehicle(&VehicleParams::default_sedan())
    }

    /// The inputs of a steady turn on a road of friction `mu` under the Dugoff shape
    /// (the axles' slip angles solved from their forces), β exact.
    fn steady_turn(p: &GripParams, mu: f64, vx: f64, ay: f64) -> GripInputs {
        let l = p.lf_m + p.lr_m;
        let yaw = ay / vx;
        let fyf = p.lr_m * p.mass_kg * ay / l;
        let fyr = p.lf_m * p.mass_kg * ay / l;
        let slip = |fy: f64, fz: f64, c: f64| {
            let rho = fy / (mu * fz);
            assert!(rho < 1.0, "beyond the grip");
            let x = if rho <= 0.5 { rho } else { 0.25 / (1.0 - rho) };
            (x * mu * fz / c).atan()
        };
        let alpha_f = -slip(fyf, p.mass_kg * G * p.lr_m / l, p.c_front_axle_n_per_rad);
        let alpha_r = -slip(fyr, p.mass_kg * G * p.lf_m / l, p.c_rear_axle_n_per_rad);
        let beta = alpha_r + p.lr_m * yaw / vx;
        let delta = beta + p.lf_m * yaw / vx - alpha_f;
        GripInputs {
            vx,
            ax: 0.0,
            ay,
            yaw_rate: yaw,
            delta,
            torque_rl: 0.0,
            torque_rr: 0.0,
            stale: false,
            beta_deg: beta.to_degrees(),
            beta_sigma_deg: 0.2,
            beta_valid: true,
        }
    }

    fn run(g: &mut GripEstimator, x: &GripInputs, from_s: f64, seconds: f64) -> GripEstimate {
        let mut out = None;
        for i in 0..(seconds * 100.0) as i64 {
            let t = ((from_s + i as f64 * 0.01) * 1e9) as i64;
            out = Some(g.update(t, x));
        }
        out.unwrap()
    }

    #[test]
    fn near_the_limit_mu_is_found() {
        let p = params();
        for mu in [0.4, 0.8, 1.0] {
            let mut g = GripEstimator::new(p.clone());
            let x = steady_turn(&p, mu, 20.0, 0.85 * mu * G);
            let e = run(&mut g, &x, 0.0, 3.0);
            // Within the GRIP tolerance of 0.1, and within 2σ: the Magic Formula shape
            // reads the same Dugoff forces as a somewhat lower μ.
            let err = (e.mu - mu).abs();
            assert!(
                err < 0.1 && err <= 2.0 * e.mu_sigma.max(0.025),
                "μ {mu}: {e:?}"
            );
            assert!(e.valid && e.mu_sigma <= VALID_SIGMA, "{e:?}");
        }
    }

    #[test]
    fn in_gentle_driving_mu_is_unobservable_but_bounded_below() {
        let p = params();
        let mut g = GripEstimator::new(p.clone());
        let x = steady_turn(&p, 0.9, 25.0, 2.0);
        let e = run(&mut g, &x, 0.0, 10.0);
        assert!(!e.valid && e.status & status::UNOBSERVABLE != 0, "{e:?}");
        assert!(e.mu_sigma > VALID_SIGMA, "{e:?}");
        // The forces need at least a_y/g ≈ 0.2: no mass on the grid below it.
        assert!(e.mu > 0.25, "{e:?}");
    }

    #[test]
    fn after_a_road_change_it_reconverges_and_holds_in_between() {
        let p = params();
        let mut g = GripEstimator::new(p.clone());
        let dry = steady_turn(&p, 1.0, 20.0, 0.85 * G);
        let e = run(&mut g, &dry, 0.0, 3.0);
        assert!((e.mu - 1.0).abs() < 0.1, "{e:?}");
        // Gentle driving: the last value held, σ growing.
        let gentle = steady_turn(&p, 1.0, 20.0, 1.0);
        let held = run(&mut g, &gentle, 3.0, 5.0);
        assert!((held.mu - 1.0).abs() < 0.1, "{held:?}");
        assert!(held.mu_sigma > e.mu_sigma, "{held:?} after {e:?}");
        // A wet road, worked hard: within 0.1 in 2 s.
        let wet = steady_turn(&p, 0.4, 20.0, 0.85 * 0.4 * G);
        let e = run(&mut g, &wet, 8.0, 2.0);
        assert!((e.mu - 0.4).abs() < 0.1, "{e:?}");
    }

    #[test]
    fn an_invalid_slip_reference_or_stale_input_teaches_nothing() {
        let p = params();
        let mut g = GripEstimator::new(p.clone());
        let mut x = steady_turn(&p, 0.4, 20.0, 0.85 * 0.4 * G);
        x.beta_valid = false;
        let e = run(&mut g, &x, 0.0, 3.0);
        assert!(
            e.status & status::NO_SLIP_REFERENCE != 0 && !e.valid,
            "{e:?}"
        );
        assert!(e.mu_sigma > 0.3, "nothing learned: {e:?}");
        x.beta_valid = true;
        x.stale = true;
        let e = run(&mut g, &x, 3.0, 3.0);
        assert!(e.status & status::STALE != 0 && e.mu_sigma > 0.3, "{e:?}");
    }

    #[test]
    fn frames_are_due_every_update_period() {
        let p = params();
        let mut g = GripEstimator::new(p.clone());
        let x = steady_turn(&p, 0.8, 20.0, 3.0);
        let fresh = (0..100)
            .filter(|i| g.update(i * 10_000_000, &x).fresh)
            .count();
        assert_eq!(fresh, 20, "1 s at 100 Hz, one update per 50 ms");
    }

    #[test]
    fn the_shapes_slopes_are_their_derivatives() {
        let p = params();
        let shapes = [
            Shape::Dugoff,
            Shape::MagicFormula {
                c: p.mf_shape_c,
                e: p.mf_curvature_e,
            },
        ];
        for shape in shapes {
            for x in [0.01, 0.3, 0.7, 1.0, 2.0, 5.0] {
                let h = 1e-6;
                let (y, slope) = shape.share_and_slope(x);
                let numeric =
                    (shape.share_and_slope(x + h).0 - shape.share_and_slope(x - h).0) / (2.0 * h);
                assert!(
                    (slope - numeric).abs() < 1e-5,
                    "{shape:?} at {x}: {slope} vs {numeric}"
                );
                assert!((0.0..=1.0).contains(&y), "{shape:?} at {x}: {y}");
            }
            assert!(
                (shape.share_and_slope(1e-9).1 - 1.0).abs() < 1e-6,
                "slope 1 at 0"
            );
        }
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let mut p = params();
        p.track_m = 0.0;
        assert!(p.check().unwrap_err().contains("grip.track_m"));
        let mut p = params();
        p.mf_shape_c = 0.9;
        assert!(p.check().unwrap_err().contains("grip.mf_shape_c"));
    }
}
