//! Learning the axles online, from a relation that needs no β.
//!
//! The single-track model's slip angles are α_f = δ − β − l_f·γ/v_x and
//! α_r = −β + l_r·γ/v_x; their difference, δ − L·γ/v_x, holds no β. With linear tyres
//! (α = F/C) and the axle forces from the equations of motion (m·a_y = F_f + F_r,
//! I_z·γ̇ = l_f·F_f − l_r·F_r + M_z, M_z the rear motors' yaw moment),
//!
//!   δ_measured − L·γ/v_x = F_f·(1/C_f) − F_r·(1/C_r) + δ_0,
//!
//! linear in θ = (1/C_f, 1/C_r, δ_0): a Kalman filter on θ (recursive least squares with
//! a random walk instead of a forgetting factor, so nothing winds up while the car runs
//! straight). In steady cornering F_f/F_r = l_r/l_f, the two regressors are collinear and
//! only the understeer gradient l_r/C_f − l_f/C_r is learned; the yaw-inertia term
//! I_z·γ̇ of every transient separates front from rear, and the prior (the car file's
//! stiffnesses, ±30 %) holds the direction the drive has not excited. The same relation
//! names the steering offset δ_0 (a constant regressor).
//!
//! Only the linear range teaches: the update runs while the tyres use less than
//! [`LINEAR_UTILISATION`] of the grip μ could at least be (μ̂ − 2σ), above
//! [`MIN_SPEED_MPS`], with little longitudinal acceleration, and only in quasi-steady
//! cornering ([`MIN_AY_MPS2`], [`MAX_YAW_ACCEL`]): the tyres' forces lag their slip in
//! a fast transient, which the static relation does not know. So the slow transients
//! (a bend's entry and exit) are what separate front from rear; mostly the prior does. Every signal is low-passed
//! by the same first-order filter, and γ̇ is the filtered derivative of the same γ, so
//! the relation holds between the filtered signals as it does between the raw ones;
//! a noisy accelerometer ([`QUIET_AY_MPS2`]) teaches nothing.
//! The parameters are bounded to [`BOUNDS`] of the prior (a wrong steering ratio or a
//! bank cannot drive them anywhere unphysical). What the relation leaves unexplained
//! (its low-passed residual) is the model's misfit: outside the linear range it grows
//! with the axles' nonlinearity, and the physical σ grows with it.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::estimator::baselines::Measurements;
use crate::vehicle::G;

/// Learning stops above this share of the lowest plausible grip.
pub const LINEAR_UTILISATION: f64 = 0.4;
/// Without a friction estimate: learning stops above this |a_y|, m/s².
pub const LINEAR_AY_MPS2: f64 = 3.0;
/// Learning needs at least this |a_y| (low-passed), m/s²: below it the forces' terms
/// are the size of the relation's own error, and a few samples of a lagging tyre (its
/// relaxation length) ran the rear stiffness 26 % off in one 6 s lane change.
pub const MIN_AY_MPS2: f64 = 1.0;
/// Learning needs the yaw rate steady within this, rad/s² (low-passed γ̇): the static
/// tyre relation does not hold while the tyres' forces lag their slip.
pub const MAX_YAW_ACCEL: f64 = 0.1;
/// Learning stops above this |a_x|, m/s² (combined slip).
pub const LINEAR_AX_MPS2: f64 = 2.0;
/// Learning stops while a_y's white noise is above this, m/s² RMS: a noisy regressor
/// biases least squares toward stiffer axles.
pub const QUIET_AY_MPS2: f64 = 0.3;
/// Below this speed L·γ/v_x is too sensitive to the speed to learn from, m/s.
pub const MIN_SPEED_MPS: f64 = 8.0;
/// The compliances stay within this factor range of the prior's.
pub const BOUNDS: (f64, f64) = (0.4, 2.5);
/// Time constant of the inputs' low-pass, s.
const LOWPASS_S: f64 = 0.1;
/// An update every this long, s (the residuals are correlated over the low-pass).
const UPDATE_S: f64 = 0.1;
/// Relative standard deviation of the prior compliances.
const PRIOR_SHARE: f64 = 0.3;
/// Standard deviation of the prior steering offset, rad (1°).
const PRIOR_OFFSET_RAD: f64 = 0.017_453_3;
/// Random walk of the compliances, share of the prior per √s (tyre wear, temperature,
/// load, a new road surface).
const WALK_SHARE_PER_SQRT_S: f64 = 0.01;
/// Random walk of the steering offset, rad/√s.
const WALK_OFFSET_RAD_PER_SQRT_S: f64 = 1e-4;
/// The relation's measurement error per update, rad: steering sensor, L·γ/v_x noise,
/// the forces' error through the compliances.
const RELATION_ERROR_RAD: f64 = 0.005;
/// Time constant of the misfit's mean square, s.
const MISFIT_S: f64 = 0.5;

/// What the identifier needs of the car.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxleCar {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw inertia, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// CG to front axle, m.
    pub lf_m: f64,
    /// CG to rear axle, m.
    pub lr_m: f64,
    /// Track width, m.
    pub track_m: f64,
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
    /// Accelerometer ahead of the CG, m.
    pub imu_x_m: f64,
    /// Front axle cornering stiffness of the car file, N/rad (the prior).
    pub c_front_n_per_rad: f64,
    /// Rear, N/rad.
    pub c_rear_n_per_rad: f64,
}

impl AxleCar {
    /// The wheelbase, m.
    pub fn wheelbase(&self) -> f64 {
        self.lf_m + self.lr_m
    }

    /// The axle lateral forces (front, rear), N, from a_y at the IMU, γ̇ and the rear
    /// motors' torques (N·m; NaN: none).
    pub fn axle_forces(&self, ay: f64, yaw_accel: f64, torque: [f64; 2]) -> (f64, f64) {
        let l = self.wheelbase();
        let ay_cg = ay - self.imu_x_m * yaw_accel;
        let mz = if torque.iter().all(|t| t.is_finite()) {
            (torque[1] - torque[0]) / self.wheel_radius_m * 0.5 * self.track_m
        } else {
            0.0
        };
        let iz_g = self.yaw_inertia_kgm2 * yaw_accel - mz;
        (
            (self.lr_m * self.mass_kg * ay_cg + iz_g) / l,
            (self.lf_m * self.mass_kg * ay_cg - iz_g) / l,
        )
    }

    /// The static axle loads (front, rear), N.
    pub fn axle_loads(&self) -> (f64, f64) {
        let w = self.mass_kg * G / self.wheelbase();
        (w * self.lr_m, w * self.lf_m)
    }
}

/// The learned parameters, as persisted and published.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axles {
    /// Front axle cornering stiffness, N/rad.
    pub c_front_n_per_rad: f64,
    /// Rear, N/rad.
    pub c_rear_n_per_rad: f64,
    /// Steering offset (road wheel), rad.
    pub delta_offset_rad: f64,
    /// Relative standard deviation of the front compliance.
    pub front_share_sigma: f64,
    /// Relative standard deviation of the rear compliance.
    pub rear_share_sigma: f64,
    /// Updates learned from since the start.
    pub updates: u64,
}

/// The low-passed signals.
#[derive(Copy, Clone, Debug)]
struct Smoothed {
    delta: f64,
    yaw_rate: f64,
    ax: f64,
    ay: f64,
    torque: [f64; 2],
    /// γ̇ as the filtered derivative of γ, rad/s².
    yaw_accel: f64,
}

/// The online identification of the axles.
#[derive(Clone, Debug)]
pub struct AxleIdentifier {
    car: AxleCar,
    prior: Vector3<f64>,
    theta: Vector3<f64>,
    p: Matrix3<f64>,
    smooth: Option<Smoothed>,
    since_update_s: f64,
    misfit_var: f64,
    updates: u64,
}

/// One tick's inputs: the signals as the baselines see them (SI units; a_y at the IMU,
/// δ as measured) and what the tyres' linear range is judged by.
#[derive(Copy, Clone, Debug)]
pub struct AxleInputs {
    /// The signals.
    pub m: Measurements,
    /// The lowest μ the grip could plausibly be (NaN: unknown).
    pub mu_lower: f64,
    /// a_y's white noise as measured, variance, (m/s²)².
    pub ay_noise_var: f64,
}

impl AxleIdentifier {
    /// Starts from the car file's stiffnesses and no steering offset.
    pub fn new(car: AxleCar) -> AxleIdentifier {
        let prior = Vector3::new(1.0 / car.c_front_n_per_rad, 1.0 / car.c_rear_n_per_rad, 0.0);
        let p = Matrix3::from_diagonal(&Vector3::new(
            (PRIOR_SHARE * prior[0]).powi(2),
            (PRIOR_SHARE * prior[1]).powi(2),
            PRIOR_OFFSET_RAD.powi(2),
        ));
        AxleIdentifier {
            car,
            prior,
            theta: prior,
            p,
            smooth: None,
            since_update_s: 0.0,
            misfit_var: 0.0,
            updates: 0,
        }
    }

    /// Restores learned parameters (from a state file); values outside the bounds are
    /// clamped, the uncertainty is the saved one.
    pub fn restore(&mut self, a: &Axles) {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(ok(a.c_front_n_per_rad) && ok(a.c_rear_n_per_rad) && a.delta_offset_rad.is_finite()) {
            return;
        }
        self.theta = Vector3::new(
            1.0 / a.c_front_n_per_rad,
            1.0 / a.c_rear_n_per_rad,
            a.delta_offset_rad,
        );
        self.bound();
        for (k, share) in [(0, a.front_share_sigma), (1, a.rear_share_sigma)] {
            if share.is_finite() && share > 0.0 {
                self.p[(k, k)] = (share.min(PRIOR_SHARE) * self.prior[k]).powi(2);
            }
        }
        self.updates = a.updates;
    }

    /// The car.
    pub fn car(&self) -> &AxleCar {
        &self.car
    }

    /// The learned parameters.
    pub fn axles(&self) -> Axles {
        Axles {
            c_front_n_per_rad: 1.0 / self.theta[0],
            c_rear_n_per_rad: 1.0 / self.theta[1],
            delta_offset_rad: self.theta[2],
            front_share_sigma: self.p[(0, 0)].sqrt() / self.prior[0],
            rear_share_sigma: self.p[(1, 1)].sqrt() / self.prior[1],
            updates: self.updates,
        }
    }

    /// The rear compliance's standard deviation, rad/N.
    pub fn rear_compliance_sigma(&self) -> f64 {
        self.p[(1, 1)].sqrt()
    }

    /// The relation's misfit, rad (root mean square of its residual, low-passed).
    pub fn misfit_rad(&self) -> f64 {
        self.misfit_var.sqrt()
    }

    /// The low-passed γ̇, rad/s² (0 before the first tick).
    pub fn yaw_accel(&self) -> f64 {
        self.smooth.map_or(0.0, |s| s.yaw_accel)
    }

    /// The low-passed (a_x, a_y), m/s² (NaN before the first tick).
    pub fn accel(&self) -> (f64, f64) {
        self.smooth.map_or((f64::NAN, f64::NAN), |s| (s.ax, s.ay))
    }

    /// The axle forces from the low-passed signals, N (0 before the first tick).
    pub fn forces(&self) -> (f64, f64) {
        self.smooth.map_or((0.0, 0.0), |s| {
            self.car.axle_forces(s.ay, s.yaw_accel, s.torque)
        })
    }

    /// Forgets the low-pass (after a gap); the parameters stay.
    pub fn reset_signals(&mut self) {
        self.smooth = None;
    }

    /// One tick `dt` seconds after the last.
    pub fn update(&mut self, dt: f64, inputs: &AxleInputs) {
        let x = &inputs.m;
        let finite = [x.vx, x.ax, x.ay, x.yaw_rate, x.delta]
            .iter()
            .all(|v| v.is_finite());
        if !finite || dt.is_nan() || dt <= 0.0 {
            return;
        }
        let torque = if x.torque.iter().all(|t| t.is_finite()) {
            x.torque
        } else {
            [f64::NAN; 2]
        };
        let a = 1.0 - (-dt / LOWPASS_S).exp();
        let s = match self.smooth {
            None => Smoothed {
                delta: x.delta,
                yaw_rate: x.yaw_rate,
                ax: x.ax,
                ay: x.ay,
                torque,
                yaw_accel: 0.0,
            },
            Some(s) => {
                let yaw_rate = s.yaw_rate + a * (x.yaw_rate - s.yaw_rate);
                let lp = |old: f64, new: f64| {
                    if old.is_finite() && new.is_finite() {
                        old + a * (new - old)
                    } else {
                        new
                    }
                };
                Smoothed {
                    delta: s.delta + a * (x.delta - s.delta),
                    yaw_accel: (yaw_rate - s.yaw_rate) / dt,
                    yaw_rate,
                    ax: s.ax + a * (x.ax - s.ax),
                    ay: s.ay + a * (x.ay - s.ay),
                    torque: [lp(s.torque[0], torque[0]), lp(s.torque[1], torque[1])],
                }
            }
        };
        self.smooth = Some(s);
        // The parameters wander between updates.
        for (k, sd) in [
            WALK_SHARE_PER_SQRT_S * self.prior[0],
            WALK_SHARE_PER_SQRT_S * self.prior[1],
            WALK_OFFSET_RAD_PER_SQRT_S,
        ]
        .into_iter()
        .enumerate()
        {
            self.p[(k, k)] = (self.p[(k, k)] + sd * sd * dt).min(self.prior_var(k));
        }
        if x.vx < MIN_SPEED_MPS {
            return;
        }
        let (ff, fr) = self.car.axle_forces(s.ay, s.yaw_accel, s.torque);
        let y = s.delta - self.car.wheelbase() * s.yaw_rate / x.vx;
        let phi = Vector3::new(ff, -fr, 1.0);
        let residual = y - phi.dot(&self.theta);
        let m = 1.0 - (-dt / MISFIT_S).exp();
        self.misfit_var += m * (residual * residual - self.misfit_var);
        self.since_update_s += dt;
        let steady = s.ay.abs() >= MIN_AY_MPS2 && s.yaw_accel.abs() <= MAX_YAW_ACCEL;
        if self.since_update_s < UPDATE_S || !steady || !Self::linear(inputs) {
            return;
        }
        self.since_update_s = 0.0;
        let ph = self.p * phi;
        let s_var = phi.dot(&ph) + RELATION_ERROR_RAD.powi(2);
        let k = ph / s_var;
        self.theta += k * residual;
        self.p -= k * ph.transpose();
        self.p = 0.5 * (self.p + self.p.transpose());
        self.bound();
        self.updates += 1;
    }

    /// The variance the prior allows parameter `k`.
    fn prior_var(&self, k: usize) -> f64 {
        match k {
            2 => PRIOR_OFFSET_RAD.powi(2),
            _ => (PRIOR_SHARE * self.prior[k]).powi(2),
        }
    }

    /// The tyres are in their linear range: gentle, steady enough, known grip.
    fn linear(inputs: &AxleInputs) -> bool {
        let x = &inputs.m;
        let a = x.ax.hypot(x.ay);
        let gentle = if inputs.mu_lower.is_finite() && inputs.mu_lower > 0.0 {
            a < LINEAR_UTILISATION * inputs.mu_lower * G
        } else {
            x.ay.abs() < LINEAR_AY_MPS2
        };
        let noisy = inputs.ay_noise_var > QUIET_AY_MPS2.powi(2);
        gentle && x.ax.abs() < LINEAR_AX_MPS2 && !noisy
    }

    fn bound(&mut self) {
        for k in 0..2 {
            let (lo, hi) = (BOUNDS.0 * self.prior[k], BOUNDS.1 * self.prior[k]);
            self.theta[k] = self.theta[k].clamp(lo, hi);
        }
        self.theta[2] = self.theta[2].clamp(-3.0 * PRIOR_OFFSET_RAD, 3.0 * PRIOR_OFFSET_RAD);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car() -> AxleCar {
        AxleCar {
            mass_kg: 1600.0,
            yaw_inertia_kgm2: 2500.0,
            lf_m: 1.1,
            lr_m: 1.6,
            track_m: 1.6,
            wheel_radius_m: 0.3,
            imu_x_m: 0.0,
            c_front_n_per_rad: 120_000.0,
            c_rear_n_per_rad: 100_000.0,
        }
    }

    /// A linear single-track car with axle stiffnesses `cf`, `cr` and steering offset
    /// `d0`, driven through bends of varying length at varying speed; the identifier
    /// sees its measured δ, γ, a_y.
    fn drive(ident: &mut AxleIdentifier, cf: f64, cr: f64, d0: f64, seconds: f64) {
        let c = car();
        let (m, iz, lf, lr) = (c.mass_kg, c.yaw_inertia_kgm2, c.lf_m, c.lr_m);
        let dt = 0.01;
        let (mut beta, mut r) = (0.0f64, 0.0f64);
        let steps = (seconds / dt) as usize;
        for i in 0..steps {
            let t = i as f64 * dt;
            let v = 20.0 + 8.0 * (0.05 * t).sin();
            // Bends of 7-30 s (entries and exits slow enough to learn from).
            let phase = std::f64::consts::TAU * (0.03 * t + 0.6 * (0.011 * t).sin());
            let steer = 0.02 * phase.sin();
            let af = steer - beta - lf * r / v;
            let ar = -beta + lr * r / v;
            let (ff, fr) = (cf * af, cr * ar);
            let beta_dot = (ff + fr) / (m * v) - r;
            let r_dot = (lf * ff - lr * fr) / iz;
            let ay = v * (beta_dot + r);
            beta += beta_dot * dt;
            r += r_dot * dt;
            ident.update(
                dt,
                &AxleInputs {
                    m: Measurements {
                        vx: v,
                        ay,
                        yaw_rate: r,
                        delta: steer + d0,
                        torque: [f64::NAN; 2],
                        ..Measurements::default()
                    },
                    mu_lower: 1.0,
                    ay_noise_var: 0.0,
                },
            );
        }
    }

    #[test]
    fn learns_both_axles_and_the_steering_offset_of_a_car_unlike_its_file() {
        let mut ident = AxleIdentifier::new(car());
        // The real car: front 20 % softer, rear 15 % stiffer, 0.3° offset.
        drive(&mut ident, 96_000.0, 115_000.0, 0.3f64.to_radians(), 300.0);
        let a = ident.axles();
        // The understeer gradient (what steady cornering shows) within 2 %.
        let (lf, lr) = (car().lf_m, car().lr_m);
        let k = |cf: f64, cr: f64| lr / cf - lf / cr;
        let want = k(96_000.0, 115_000.0);
        let got = k(a.c_front_n_per_rad, a.c_rear_n_per_rad);
        assert!((got / want - 1.0).abs() < 0.02, "{got} vs {want}: {a:?}");
        // Each axle (told apart by the bends' entries and exits only) nearer the truth
        // than the car file, within 3σ of it, σ below the prior's.
        for (learned, truth, prior, share) in [
            (
                a.c_front_n_per_rad,
                96_000.0,
                120_000.0,
                a.front_share_sigma,
            ),
            (a.c_rear_n_per_rad, 115_000.0, 100_000.0, a.rear_share_sigma),
        ] {
            let err = (1.0 / learned - 1.0 / truth).abs();
            assert!(err < (1.0 / prior - 1.0 / truth).abs(), "{a:?}");
            assert!(err < 3.0 * share / prior, "{a:?}");
            assert!(share < PRIOR_SHARE, "{a:?}");
        }
        assert!(
            (a.delta_offset_rad.to_degrees() - 0.3).abs() < 0.03,
            "{a:?}"
        );
        assert!(ident.misfit_rad() < 1e-3, "{}", ident.misfit_rad());
    }

    #[test]
    fn holds_its_bounds_and_learns_nothing_beyond_the_linear_range() {
        let mut ident = AxleIdentifier::new(car());
        // A car ten times softer than its file: the parameters run to a bound and stay
        // within them.
        drive(&mut ident, 12_000.0, 10_000.0, 0.0, 120.0);
        let a = ident.axles();
        let mut at_bound = false;
        for (c, prior) in [
            (a.c_front_n_per_rad, 120_000.0),
            (a.c_rear_n_per_rad, 100_000.0),
        ] {
            let (lo, hi) = (prior / BOUNDS.1, prior / BOUNDS.0);
            assert!(c >= lo - 1.0 && c <= hi + 1.0, "{a:?}");
            at_bound |= (c / lo - 1.0).abs() < 0.01 || (c / hi - 1.0).abs() < 0.01;
        }
        assert!(at_bound, "{a:?}");
        // Hard cornering on a slippery road: no update.
        let mut ident = AxleIdentifier::new(car());
        for _ in 0..1000 {
            ident.update(
                0.01,
                &AxleInputs {
                    m: Measurements {
                        vx: 20.0,
                        ay: 4.0,
                        yaw_rate: 0.2,
                        delta: 0.05,
                        torque: [f64::NAN; 2],
                        ..Measurements::default()
                    },
                    mu_lower: 0.5,
                    ay_noise_var: 0.0,
                },
            );
        }
        assert_eq!(ident.axles().updates, 0);
        assert_eq!(ident.axles().c_front_n_per_rad, 120_000.0);
    }
}
