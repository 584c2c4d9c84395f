//! Baseline (b): a Kalman filter on the linear 2-DOF bicycle model with the nominal
//! axle cornering stiffnesses, states (β, γ), input δ, measurements γ and ay; the model
//! matrices are re-evaluated at the measured speed every step. The adaptive physical
//! model ([`crate::estimator::physical`]) runs this same filter with the axle stiffnesses
//! and steering offset it learns ([`LinearBicycleKf::set_axles`]).

use nalgebra::{Matrix2, Matrix2x1, Vector2};

use super::{MIN_SPEED_MPS, Measurements, Observer, step};
use crate::vehicle::VehicleParams;

/// The linear bicycle-model Kalman filter.
#[derive(Clone, Debug)]
pub struct LinearBicycleKf {
    m: f64,
    iz: f64,
    lf: f64,
    lr: f64,
    cf: f64,
    cr: f64,
    x: Vector2<f64>,
    p: Matrix2<f64>,
    q: Matrix2<f64>,
    r: Matrix2<f64>,
    last_t: Option<f64>,
    /// Steering offset subtracted from the measured δ, rad.
    delta_offset: f64,
    /// The last update's normalised innovation squared y'·S⁻¹·y (2 on average when the
    /// model and its noise are right).
    nis: f64,
}

impl LinearBicycleKf {
    /// A filter for the car `p` (axle stiffness = 2 × the per-tyre value).
    pub fn new(p: &VehicleParams) -> LinearBicycleKf {
        let (cf, cr) = p.axle_cornering_stiffness();
        LinearBicycleKf::for_axles(p.mass_kg, p.yaw_inertia_kgm2, (p.lf_m, p.lr_m), (cf, cr))
    }

    /// A filter for a car of mass `m` (kg), yaw inertia `iz` (kg·m²), CG to the axles
    /// `(lf, lr)` (m) and axle cornering stiffnesses `(cf, cr)` (N/rad).
    pub fn for_axles(
        m: f64,
        iz: f64,
        (lf, lr): (f64, f64),
        (cf, cr): (f64, f64),
    ) -> LinearBicycleKf {
        LinearBicycleKf {
            m,
            iz,
            lf,
            lr,
            cf,
            cr,
            x: Vector2::zeros(),
            p: Matrix2::from_diagonal(&Vector2::new(1e-4, 1e-4)),
            // Process noise per second: β and γ model error.
            q: Matrix2::from_diagonal(&Vector2::new(1e-5, 1e-4)),
            // Yaw-rate noise plus bias (0.2 deg/s); lateral acceleration noise, bias and
            // the model's own error at high slip.
            r: Matrix2::from_diagonal(&Vector2::new(0.004f64.powi(2), 0.3f64.powi(2))),
            last_t: None,
            delta_offset: 0.0,
            nis: f64::NAN,
        }
    }

    /// The a_y measurement's noise variance from now on, (m/s²)² (the default 0.3²:
    /// a measured noise is added to it by the adaptive model).
    pub fn set_ay_variance(&mut self, var: f64) {
        self.r[(1, 1)] = var;
    }

    /// The last update's normalised innovation squared (NaN: none yet).
    pub fn nis(&self) -> f64 {
        self.nis
    }

    /// From now on the model has axle cornering stiffnesses `cf`, `cr` (N/rad) and reads
    /// δ − `delta_offset` (rad) as the road-wheel angle.
    pub fn set_axles(&mut self, cf: f64, cr: f64, delta_offset: f64) {
        self.cf = cf;
        self.cr = cr;
        self.delta_offset = delta_offset;
    }

    /// The filter's variance of β, rad².
    pub fn beta_variance(&self) -> f64 {
        self.p[(0, 0)]
    }

    /// (A, B, C, D) of the bicycle at speed v: ẋ = A x + B δ, [γ, ay] = C x + D δ.
    fn matrices(&self, v: f64) -> (Matrix2<f64>, Matrix2x1<f64>, Matrix2<f64>, Matrix2x1<f64>) {
        let (m, iz, lf, lr, cf, cr) = (self.m, self.iz, self.lf, self.lr, self.cf, self.cr);
        let a = Matrix2::new(
            -(cf + cr) / (m * v),
            (cr * lr - cf * lf) / (m * v * v) - 1.0,
            (cr * lr - cf * lf) / iz,
            -(cf * lf * lf + cr * lr * lr) / (iz * v),
        );
        let b = Matrix2x1::new(cf / (m * v), cf * lf / iz);
        // ay = v (β̇ + γ)
        let c = Matrix2::new(0.0, 1.0, v * a[(0, 0)], v * (a[(0, 1)] + 1.0));
        let d = Matrix2x1::new(0.0, v * b[0]);
        (a, b, c, d)
    }
}

impl Observer for LinearBicycleKf {
    fn name(&self) -> &'static str {
        "linear KF"
    }

    fn update(&mut self, z: &Measurements) -> f64 {
        let Some(dt) = step(&mut self.last_t, z.t) else {
            return self.x[0].to_degrees();
        };
        if z.vx <= MIN_SPEED_MPS {
            self.x = Vector2::zeros();
            return 0.0;
        }
        let (a, b, c, d) = self.matrices(z.vx);
        let f = Matrix2::identity() + a * dt;
        let delta = z.delta - self.delta_offset;
        self.x = f * self.x + b * (delta * dt);
        self.p = f * self.p * f.transpose() + self.q * dt;
        let y = Vector2::new(z.yaw_rate, z.ay) - (c * self.x + d * delta);
        let s = c * self.p * c.transpose() + self.r;
        if let Some(s_inv) = s.try_inverse() {
            self.nis = (y.transpose() * s_inv * y)[(0, 0)];
            let k = self.p * c.transpose() * s_inv;
            self.x += k * y;
            self.p = (Matrix2::identity() - k * c) * self.p;
        }
        self.x[0].to_degrees()
    }
}
