//! The adaptive physical model: a first-class estimate of β that needs no network.
//!
//! A linear single-track Kalman filter (the linear-KF baseline's filter, states β and γ,
//! input δ, measurements γ and a_y) whose axle stiffnesses and steering offset are
//! learned online ([`identify`]: from δ − L·γ/v_x, which holds no β) and whose tyres
//! are limited by the friction estimate: each axle's stiffness is the secant of a brush
//! tyre at μ̂ through the axle's present force, so the model's slip grows as the force
//! nears μ̂·F_z instead of staying linear to any force.
//!
//! Its σ says where the model holds: the filter's own variance, the learned rear
//! compliance's uncertainty through the rear force, the relation's misfit (the axles
//! leaving their linear range show in δ − L·γ/v_x before anywhere else, unless both
//! saturate together), and the tyre curve's shape beyond the linear range: the brush
//! tyre's extra slip over the linear one at the utilisation of the lowest plausible μ
//! (μ̂ − 2σ_μ), as the error of a curve whose shape is not known. In the linear range
//! the physical model is the best estimate there is; near the limit its σ hands the
//! estimate to the network ([`super::fusion`] weighs the two by their σ).
//!
//! Noise measured, not assumed: a_y's white noise (tick to tick, as the fused filter
//! measures it) is added to the filter's a_y noise, so a vibrating accelerometer moves
//! the filter onto the model and γ, and its variance shows it. What is left, a model
//! that does not fit the car here, shows in the innovations: their normalised square,
//! low-passed, is 2 when model and noise are right, and σ grows by √(NIS/2) beyond.

pub mod identify;

use identify::{AxleCar, AxleIdentifier, AxleInputs, Axles};

use super::baselines::linear_kf::LinearBicycleKf;
use super::baselines::{Measurements, Observer};
use super::grip::GripParams;
use super::prior::{BRUSH_CAP, brush_slip};
use crate::vehicle::G;

/// The physical β's σ is at least this, deg: the sensors' and the model's own error
/// in the linear range (the linear KF with the true car's parameters: 0.045° RMSE on a
/// gentle road course).
pub const SIGMA_FLOOR_DEG: f64 = 0.1;
/// Below this speed the model holds β at 0 with a wide σ, m/s.
const MIN_SPEED_MPS: f64 = 3.0;
/// σ below [`MIN_SPEED_MPS`], deg.
const SLOW_SIGMA_DEG: f64 = 5.0;
/// A gap longer than this forgets the filters' signals, s.
const GAP_S: f64 = 0.5;
/// The filter's a_y noise before the measured noise is added, (m/s²)².
const AY_VARIANCE: f64 = 0.09;
/// Time constant of the innovations' low-passed NIS, s.
const NIS_TIME_S: f64 = 1.0;

/// The ratio of the brush tyre's slip to the linear tyre's at a force `u` of μ·F_z:
/// 3(1 − (1 − u)^⅓)/u, 1 at u = 0, 2.2 at the cap.
pub fn brush_slip_ratio(u: f64) -> f64 {
    let u = u.abs().min(BRUSH_CAP);
    if u < 1e-6 { 1.0 } else { brush_slip(u) / u }
}

/// The physical estimate of one tick.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PhysicalBeta {
    /// β at the CG, deg.
    pub beta_deg: f64,
    /// Its standard deviation, deg.
    pub sigma_deg: f64,
}

/// The friction the model's tyres are limited by.
#[derive(Copy, Clone, Debug)]
pub struct Friction {
    /// μ̂ (NaN: unknown: linear tyres).
    pub mu: f64,
    /// Its σ.
    pub mu_sigma: f64,
}

/// The adaptive single-track model.
#[derive(Clone, Debug)]
pub struct PhysicalModel {
    ident: AxleIdentifier,
    kf: LinearBicycleKf,
    /// The first tick's and the last tick's time, ns: times are kept as integers, as
    /// seconds since the first tick (an absolute epoch time in f64 seconds has 0.2 µs
    /// steps: an MF4 file's and its CSV's estimates differed).
    t0_ns: Option<i64>,
    last_t_ns: Option<i64>,
    /// a_y's white noise, variance, (m/s²)², and the last a_y.
    ay_noise_var: f64,
    last_ay: Option<f64>,
    /// The innovations' NIS, low-passed (2 when the model fits).
    nis: f64,
}

impl PhysicalModel {
    /// The model of the car described by `grip` (the model file's car parameters).
    pub fn new(grip: &GripParams) -> PhysicalModel {
        let car = AxleCar {
            mass_kg: grip.mass_kg,
            yaw_inertia_kgm2: grip.yaw_inertia_kgm2,
            lf_m: grip.lf_m,
            lr_m: grip.lr_m,
            track_m: grip.track_m,
            wheel_radius_m: grip.wheel_radius_m,
            imu_x_m: grip.imu_x_m,
            c_front_n_per_rad: grip.c_front_axle_n_per_rad,
            c_rear_n_per_rad: grip.c_rear_axle_n_per_rad,
        };
        let kf = LinearBicycleKf::for_axles(
            car.mass_kg,
            car.yaw_inertia_kgm2,
            (car.lf_m, car.lr_m),
            (car.c_front_n_per_rad, car.c_rear_n_per_rad),
        );
        PhysicalModel {
            ident: AxleIdentifier::new(car),
            kf,
            t0_ns: None,
            last_t_ns: None,
            ay_noise_var: 0.0,
            last_ay: None,
            nis: 2.0,
        }
    }

    /// The learned parameters.
    pub fn axles(&self) -> Axles {
        self.ident.axles()
    }

    /// The car whose axles are learned.
    pub fn car(&self) -> &AxleCar {
        self.ident.car()
    }

    /// Restores learned parameters (a state file's).
    pub fn restore(&mut self, a: &Axles) {
        self.ident.restore(a);
    }

    /// One tick at `t_ns`: the measurements `m` (the baselines' view of the same
    /// signals; its `t` is set here) and the friction estimate.
    pub fn update(&mut self, t_ns: i64, m: &Measurements, friction: Friction) -> PhysicalBeta {
        let dt = self.last_t_ns.map_or(0.0, |t| (t_ns - t) as f64 * 1e-9);
        self.last_t_ns = Some(t_ns);
        let t0 = *self.t0_ns.get_or_insert(t_ns);
        let m = &Measurements {
            t: (t_ns - t0) as f64 * 1e-9,
            ..*m
        };
        if !(dt > 0.0 && dt <= GAP_S) {
            self.ident.reset_signals();
            self.last_ay = None;
        } else if m.ay.is_finite() {
            super::noise::white_variance(&mut self.ay_noise_var, &mut self.last_ay, dt, m.ay);
        }
        let mu_lower = if friction.mu.is_finite() {
            (friction.mu - 2.0 * friction.mu_sigma.max(0.0)).max(super::grip::MU_MIN)
        } else {
            f64::NAN
        };
        self.ident.update(
            dt,
            &AxleInputs {
                m: *m,
                mu_lower,
                ay_noise_var: self.ay_noise_var,
            },
        );
        let axles = self.ident.axles();
        let (ff, fr) = self.ident.forces();
        let (fzf, fzr) = self.ident.car().axle_loads();
        // Each axle's secant stiffness at μ̂ through its present force.
        let secant = |c: f64, f: f64, fz: f64| {
            if friction.mu.is_finite() && friction.mu > 0.0 {
                c / brush_slip_ratio(f / (friction.mu * fz))
            } else {
                c
            }
        };
        self.kf.set_axles(
            secant(axles.c_front_n_per_rad, ff, fzf),
            secant(axles.c_rear_n_per_rad, fr, fzr),
            axles.delta_offset_rad,
        );
        if ![m.vx, m.ay, m.yaw_rate, m.delta]
            .iter()
            .all(|v| v.is_finite())
        {
            // A NaN in the filter's state would stay there for good.
            return PhysicalBeta {
                beta_deg: 0.0,
                sigma_deg: SLOW_SIGMA_DEG,
            };
        }
        self.kf.set_ay_variance(AY_VARIANCE + self.ay_noise_var);
        // The filter's β is the CG's (its model is the CG's).
        let beta = self.kf.update(m).to_radians();
        let nis = self.kf.nis();
        if nis.is_finite() && dt > 0.0 {
            self.nis += (1.0 - (-dt / NIS_TIME_S).exp()) * (nis - self.nis);
        }
        if m.vx < MIN_SPEED_MPS || !beta.is_finite() {
            return PhysicalBeta {
                beta_deg: 0.0,
                sigma_deg: SLOW_SIGMA_DEG,
            };
        }
        // The rear slip the linear tyre gives, and what an unknown curve shape may add
        // at the utilisation of the lowest plausible μ.
        let alpha_lin = (fr / axles.c_rear_n_per_rad).abs();
        // The low-passed accelerations: a vibrating accelerometer's noise is no use.
        let (ax, ay) = self.ident.accel();
        let shape = if mu_lower.is_finite() {
            let u = ax.hypot(ay) / (mu_lower * G);
            alpha_lin * (brush_slip_ratio(u) - 1.0)
        } else {
            // No friction estimate: nothing bounds the curve; grow with the force.
            alpha_lin * (brush_slip_ratio(ay.abs() / G) - 1.0)
        };
        let param = fr.abs() * self.ident.rear_compliance_sigma();
        let var = self.kf.beta_variance()
            + param * param
            + shape * shape
            + self.ident.misfit_rad().powi(2)
            + SIGMA_FLOOR_DEG.to_radians().powi(2);
        let misfit = (0.5 * self.nis).max(1.0).sqrt();
        PhysicalBeta {
            beta_deg: beta.to_degrees(),
            sigma_deg: misfit * var.sqrt().to_degrees(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    #[test]
    fn the_brush_tyre_slips_as_the_linear_one_when_gentle_and_2_2_times_at_its_cap() {
        assert!((brush_slip_ratio(0.0) - 1.0).abs() < 1e-12);
        assert!((brush_slip_ratio(0.05) - 1.0).abs() < 0.02);
        assert!((brush_slip_ratio(1.5) - brush_slip_ratio(BRUSH_CAP)).abs() < 1e-12);
        assert!((2.1..2.3).contains(&brush_slip_ratio(BRUSH_CAP)));
        // Monotonic: more force, more slip per newton.
        let r: Vec<f64> = (0..10).map(|k| brush_slip_ratio(k as f64 / 10.0)).collect();
        assert!(r.windows(2).all(|w| w[1] > w[0]), "{r:?}");
    }

    #[test]
    fn is_sure_in_a_gentle_turn_and_unsure_near_the_limit() {
        let p = VehicleParams::default_sedan();
        let mut model = PhysicalModel::new(&GripParams::for_vehicle(&p));
        let mut m = Measurements {
            vx: 20.0,
            ..Measurements::default()
        };
        let (l, (cf, cr)) = (p.lf_m + p.lr_m, p.axle_cornering_stiffness());
        let mut turn = |model: &mut PhysicalModel, ay: f64, mu: f64| {
            // A steady turn of the linear car: γ = a_y/v_x, δ from the understeer.
            let k_us = p.mass_kg / l * (p.lr_m / cf - p.lf_m / cr);
            let mut last = None;
            for i in 0..500 {
                m.t = i as f64 * 0.01;
                m.ay = ay;
                m.yaw_rate = ay / m.vx;
                m.delta = l * m.yaw_rate / m.vx + k_us * ay;
                last = Some(model.update((m.t * 1e9) as i64, &m, Friction { mu, mu_sigma: 0.05 }));
            }
            last.unwrap()
        };
        // Without a friction estimate the tyres are linear: the linear car's β.
        let gentle = turn(&mut model, 1.5, f64::NAN);
        let want = (p.lr_m * 1.5 / 400.0 - p.mass_kg * p.lf_m * 1.5 / (l * cr)).to_degrees();
        assert!(
            (gentle.beta_deg - want).abs() < 0.01,
            "{gentle:?} vs {want}"
        );
        // On μ 1 the brush tyre at 15 % of its grip slips 5.6 % more: β moves by that
        // share of the rear slip angle, and σ stays small.
        let gentle = turn(&mut model, 1.5, 1.0);
        let slip = want - (p.lr_m * 1.5 / 400.0).to_degrees();
        let brush = want + slip * (brush_slip_ratio(0.153) - 1.0);
        assert!(
            (gentle.beta_deg - brush).abs() < 0.01,
            "{gentle:?} vs {brush}"
        );
        assert!(gentle.sigma_deg < 0.25, "{gentle:?}");
        let hard = turn(&mut model, 5.0, 0.6);
        assert!(
            hard.sigma_deg > 3.0 * gentle.sigma_deg,
            "{hard:?} {gentle:?}"
        );
    }
}
